"""Registers the scenarios that ship with PRISM."""

from __future__ import annotations

from typing import TYPE_CHECKING

from prism_core.scenarios import register

if TYPE_CHECKING:  # each scenario's module is imported only when it is first asked for
    from prism_core.scenarios.block_brake import BlockBrakeScenario
    from prism_core.scenarios.block_brake_random import BlockBrakeRandomScenario
    from prism_core.scenarios.g1_conveyor import G1ConveyorScenario
    from prism_core.scenarios.g1_warehouse import G1WarehouseScenario


def _block_brake() -> BlockBrakeScenario:
    from prism_core.scenarios.block_brake import BlockBrakeScenario

    return BlockBrakeScenario()


def _block_brake_random() -> BlockBrakeRandomScenario:
    from prism_core.scenarios.block_brake_random import BlockBrakeRandomScenario

    return BlockBrakeRandomScenario()


def _g1_conveyor() -> G1ConveyorScenario:
    from prism_core.scenarios.g1_conveyor import G1ConveyorScenario

    return G1ConveyorScenario()


register("block_brake", _block_brake)
register("block_brake_random", _block_brake_random)
register("g1_conveyor", _g1_conveyor)


def _g1_warehouse() -> G1WarehouseScenario:
    from prism_core.scenarios.g1_warehouse import G1WarehouseScenario

    return G1WarehouseScenario()


register("g1_warehouse", _g1_warehouse)
