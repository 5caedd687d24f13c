"""Scenario registry: name -> factory. Scenarios are built lazily (the G1 needs its assets)."""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

from prism_core.errors import UnknownScenarioError
from prism_core.scenarios.base import Scenario

_FACTORIES: dict[str, Callable[[], Scenario]] = {}


def register(name: str, factory: Callable[[], Scenario]) -> None:
    _FACTORIES[name] = factory


def available() -> list[str]:
    _load_builtin()
    return sorted(_FACTORIES)


@cache
def get_scenario(name: str) -> Scenario:
    _load_builtin()
    if name not in _FACTORIES:
        raise UnknownScenarioError(f"unknown scenario '{name}'; available: {', '.join(sorted(_FACTORIES))}")
    return _FACTORIES[name]()


def _load_builtin() -> None:
    # imported here, not at module top, so that importing the registry stays cheap
    from prism_core.scenarios import builtin  # noqa: F401
