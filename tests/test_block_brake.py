"""block_brake: the engine's labels against the closed-form stop-or-crash boundary."""

from __future__ import annotations

import numpy as np
import pytest

from prism_core.engine.labeling import label_states, label_trajectory
from prism_core.engine.labels import Reason
from prism_core.engine.randomization import DRDraw, DRRanges
from prism_core.scenarios import get_scenario


@pytest.fixture(scope="module")
def sc():
    return get_scenario("block_brake")


def _far_states(sc, n: int, seed: int) -> np.ndarray:
    """n trigger rows whose closed-form answer is unambiguous (beyond the discretization bound)."""
    rng = np.random.default_rng(seed)
    rows = []
    while sum(len(r) for r in rows) < n:
        phys = sc.make_states(rng.uniform(0.0, 1.6, 4 * n), rng.uniform(0.0, 2.6, 4 * n))
        far = np.abs(sc.boundary_distance(phys)) > sc.boundary_tolerance(phys)
        rows.append(phys[far])
    return np.concatenate(rows)[:n]


def test_labels_match_closed_form_away_from_boundary(sc):
    phys = _far_states(sc, 500, seed=1)
    truth = sc.true_stoppable(phys)
    assert 0.2 < truth.mean() < 0.8  # both classes well represented
    labels = label_states(sc, phys, np.zeros((500, 1)), [DRDraw(seed=i) for i in range(500)])
    safe = np.array([lab.safe for lab in labels])
    np.testing.assert_array_equal(safe, truth)
    reasons = {lab.reason for lab in labels}
    assert reasons == {Reason.MRC_REACHED, Reason.COLLISION}
    for lab in labels:
        if lab.reason is Reason.COLLISION:
            assert set(lab.contact) == {"block", "wall"}
            assert lab.margins["min_clearance"] < 0
        else:
            assert lab.contact is None
            assert lab.margins["min_clearance"] > 0


def test_dr_cannot_move_the_boundary(sc):
    phys = _far_states(sc, 200, seed=2)
    draws = [DRDraw.draw(DRRanges(), seed=i) for i in range(200)]
    labels = label_states(sc, phys, np.zeros((200, 1)), draws)
    np.testing.assert_array_equal([lab.safe for lab in labels], sc.true_stoppable(phys))


def test_kd_factor_changes_the_brake_tail(sc):
    # kd scales the brake's velocity gain: a stiffer brake reaches V_TOL sooner
    phys = sc.make_states([1.0, 1.0], [0.5, 0.5])
    soft, stiff = DRDraw(seed=1, kd=0.8), DRDraw(seed=2, kd=1.2)
    a, b = label_states(sc, phys, np.zeros((2, 1)), [soft, stiff])
    assert a.safe and b.safe
    assert b.decision_time < a.decision_time


def test_moving_away_or_resting_is_safe(sc):
    phys = sc.make_states([0.05, 0.5, 0.01], [-1.0, 0.0, 0.0])
    assert sc.true_stoppable(phys).all()
    labels = label_states(sc, phys, np.zeros((3, 1)), [DRDraw(seed=i) for i in range(3)])
    assert all(lab.safe for lab in labels)


def test_nominal_seeds_differ_and_both_classes_occur(sc):
    trajs = [sc.nominal(s) for s in range(6)]
    assert len({round(t.scene["v_cruise"], 9) for t in trajs}) == 6
    for t in trajs:
        sc.check_trajectory(t)
        assert list(np.unique(t.phase)) == [0, 1, 2, 3]
    safe, truth = [], []
    for t in trajs:
        labels = label_trajectory(sc, t, stride=2)
        rows = t.physics[::2]
        far = np.abs(sc.boundary_distance(rows)) > sc.boundary_tolerance(rows)
        s = np.array([lab.safe for lab in labels])
        np.testing.assert_array_equal(s[far], sc.true_stoppable(rows)[far])
        safe.extend(s)
        truth.extend(sc.true_stoppable(rows))
    assert 0 < np.mean(safe) < 1


def test_features(sc):
    phys = sc.make_states([0.3, 0.7], [1.0, 2.0])
    f = sc.features(phys, np.array([[5.0], [-1.0]]))
    assert sc.feature_names() == ["gap", "speed", "drive"]
    np.testing.assert_allclose(f, [[0.3, 1.0, 5.0], [0.7, 2.0, -1.0]])
