"""Registers the scenarios that ship with PRISM."""

from prism_core.scenarios import register


def _block_brake():
    from prism_core.scenarios.block_brake import BlockBrakeScenario

    return BlockBrakeScenario()


def _g1_conveyor():
    from prism_core.scenarios.g1_conveyor import G1ConveyorScenario

    return G1ConveyorScenario()


register("block_brake", _block_brake)
register("g1_conveyor", _g1_conveyor)


def _g1_warehouse():
    from prism_core.scenarios.g1_warehouse import G1WarehouseScenario

    return G1WarehouseScenario()


register("g1_warehouse", _g1_warehouse)
