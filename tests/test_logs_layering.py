"""The log machinery knows no scenario: the dependency runs scenarios -> logs, never back."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from import_graph import imported_modules

from prism_core.errors import InputError
from prism_core.robots.g1 import constants as C
from prism_core.scenarios.g1_conveyor import G1ConveyorScenario
from prism_core.scenarios.g1_warehouse import G1WarehouseScenario

ROOT = Path(__file__).resolve().parents[1]
LOGS = ROOT / "prism_core" / "logs"
FORBIDDEN = "prism_core.scenarios"


def test_every_kind_of_import_is_seen() -> None:
    source = (
        "import a.b\nfrom typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from c import d\n"
        "def f():\n    from . import sibling\n    from ..scenarios import base\n"
    )
    got = imported_modules(source, "prism_core.logs")
    assert {"a.b", "c", "c.d", "prism_core.logs.sibling", "prism_core.scenarios.base"} <= got


@pytest.mark.parametrize("path", sorted(LOGS.rglob("*.py")), ids=lambda p: p.name)
def test_logs_modules_import_no_scenario(path: Path) -> None:
    package = ".".join(path.relative_to(ROOT).parent.parts)
    imports = imported_modules(path.read_text(), package)
    bad = sorted(m for m in imports if m == FORBIDDEN or m.startswith(FORBIDDEN + "."))
    assert not bad, f"{path.relative_to(ROOT)} imports {', '.join(bad)}"


def test_importing_the_logs_loads_no_scenario() -> None:
    code = (
        "import sys, prism_core.logs.convert\n"
        "print(sorted(m for m in sys.modules if m.startswith('prism_core.scenarios')))"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_each_g1_scenario_states_its_adapter() -> None:
    # no assets needed: neither the model nor the policy is built to name the joints
    conveyor = G1ConveyorScenario().log_adapter()
    assert conveyor.joint_names() == list(C.JOINT_NAMES) and conveyor.has_base
    with pytest.raises(InputError, match="scenario 'g1_warehouse' does not support log import"):
        G1WarehouseScenario().log_adapter()
