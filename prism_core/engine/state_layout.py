"""Where each MjData field sits inside a MuJoCo state row (``mj_getState`` with a spec).

A row is the concatenation of the spec's components in the order of their mjtState bits, so the
offsets follow from ``mj_stateSize`` alone; this lets vectorized code read qpos or qvel straight
out of an (N, S) array of trigger states without restoring them one by one.
"""

from __future__ import annotations

import mujoco

# mjtState single-component bits in row order, with the MjData field each holds
_COMPONENTS: tuple[tuple[str, int], ...] = (
    ("time", int(mujoco.mjtState.mjSTATE_TIME)),
    ("qpos", int(mujoco.mjtState.mjSTATE_QPOS)),
    ("qvel", int(mujoco.mjtState.mjSTATE_QVEL)),
    ("act", int(mujoco.mjtState.mjSTATE_ACT)),
    ("history", int(mujoco.mjtState.mjSTATE_HISTORY)),
    ("qacc_warmstart", int(mujoco.mjtState.mjSTATE_WARMSTART)),
    ("ctrl", int(mujoco.mjtState.mjSTATE_CTRL)),
    ("qfrc_applied", int(mujoco.mjtState.mjSTATE_QFRC_APPLIED)),
    ("xfrc_applied", int(mujoco.mjtState.mjSTATE_XFRC_APPLIED)),
    ("eq_active", int(mujoco.mjtState.mjSTATE_EQ_ACTIVE)),
    ("mocap_pos", int(mujoco.mjtState.mjSTATE_MOCAP_POS)),
    ("mocap_quat", int(mujoco.mjtState.mjSTATE_MOCAP_QUAT)),
    ("userdata", int(mujoco.mjtState.mjSTATE_USERDATA)),
    ("plugin_state", int(mujoco.mjtState.mjSTATE_PLUGIN)),
    ("plastic", int(mujoco.mjtState.mjSTATE_PLASTIC)),
)


def state_slices(model: mujoco.MjModel, spec: int) -> dict[str, slice]:
    """Column slice of every component present in rows of ``spec`` (empty ones included)."""
    out: dict[str, slice] = {}
    offset = 0
    for name, bit in _COMPONENTS:
        if spec & bit:
            size = mujoco.mj_stateSize(model, bit)
            out[name] = slice(offset, offset + size)
            offset += size
    return out


def state_slice(model: mujoco.MjModel, spec: int, name: str) -> slice:
    """Column slice of one component, e.g. ``physics[:, state_slice(m, spec, 'qvel')]``."""
    slices = state_slices(model, spec)
    if name not in slices:
        raise KeyError(f"state spec {spec} has no component '{name}'")
    return slices[name]
