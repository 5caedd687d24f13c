"""The two pieces that let a decoder skip messages: a JSON message's shape (json_template) and the
grid's choice of messages (grid.needed)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from prism_core.logs.grid import Grid
from prism_core.logs.json_template import template_of

REF = {"stamp_ns": 17, "name": ["hip_2", "knee"], "position": [1.5, -2e-3], "velocity": [0, 1]}


def _t():
    t = template_of(json.dumps(REF).encode(), 17)
    assert t is not None
    return t


@pytest.mark.parametrize(
    ("edit", "ok"),
    [
        ({}, True),
        ({"position": [2.75, 1e300]}, True),
        ({"stamp_ns": 99}, True),
        ({"name": ["hip_9", "knee"]}, False),  # digits inside a string are the string's, not a number slot
        ({"position": [True, 1.0]}, False),
        ({"position": ["1.5", 1.0]}, False),
        ({"velocity": []}, False),
        ({"extra": 1}, False),
    ],
)
def test_a_message_matches_only_its_channels_shape(edit, ok) -> None:
    data = json.dumps({**REF, **edit}).encode()
    matched, stamp = _t().match(data)
    assert matched is ok
    if ok:
        assert stamp == {**REF, **edit}["stamp_ns"]


@pytest.mark.parametrize("raw", [b"NaN", b"Infinity", b"-Infinity", b"01", b"1.", b".5", b"1e", b"--1"])
def test_anything_but_a_json_number_in_a_number_slot_does_not_match(raw) -> None:
    data = json.dumps(REF).encode().replace(b"1.5", raw)
    assert _t().match(data) == (False, None)


def test_a_stamp_with_leading_zeros_does_not_match() -> None:
    assert _t().match(json.dumps(REF).encode().replace(b": 17", b": 017")) == (False, None)


def test_no_template_when_stamp_ns_appears_twice() -> None:
    nested = {**REF, "meta": {"stamp_ns": 3}}
    assert template_of(json.dumps(nested).encode(), 17) is None


def test_integer_grid_reads_the_two_messages_around_each_instant() -> None:
    t = 1_700_000_000 * 10**9 + np.arange(0, 100_000_000, 2_000_000)  # 500 Hz, instants every 20 ms
    need = Grid(50.0).needed(t)
    on_grid = (t % 20_000_000) == 0
    after = np.roll(on_grid, 1)
    assert need[1:-1].tolist() == (on_grid | after)[1:-1].tolist()
    assert need[0] and need[-1]
    assert need.mean() == pytest.approx(0.2, abs=0.05)


def test_fractional_period_keeps_the_neighbours() -> None:
    rng = np.random.default_rng(0)
    t = np.sort(rng.integers(0, 10**9, 400))
    need = Grid(30.0).needed(t)  # 33 333 333.3 ns per period
    grid = np.ceil(t[0] * 30 / 1e9) / 30 * 1e9 + np.arange(0, 31) * 1e9 / 30
    for g in grid[grid < t[-1]]:
        i = int(np.searchsorted(t, g, side="right")) - 1
        assert need[i] and need[i + 1], g
