"""tools/check_imports.py: the tree follows docs/architecture.md, and a planted forbidden import fails the check."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"


def _load_checker():
    spec = importlib.util.spec_from_file_location("check_imports", ROOT / "tools" / "check_imports.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


check_imports = _load_checker()


@pytest.fixture
def tree(tmp_path) -> Path:
    """A copy of src/ to plant imports in."""
    shutil.copytree(SRC / "handprior", tmp_path / "src" / "handprior", ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path / "src"


def test_the_tree_has_no_forbidden_import_statement():
    assert check_imports.static_violations(SRC) == []


def test_importing_metrics_loads_neither_the_simulator_nor_gymnasium():
    code = "import handprior.metrics, sys; assert 'handprior.sim' not in sys.modules and 'gymnasium' not in sys.modules"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                          env={"PYTHONPATH": str(SRC), "PATH": ""})
    assert done.returncode == 0, done.stderr


def test_a_planted_import_statement_fails_the_check(tree):
    rates = tree / "handprior" / "metrics" / "rates.py"
    rates.write_text(rates.read_text() + "\n\ndef _planted():\n    from handprior.sim.scene import APPLE_XY\n")
    report = tree / "handprior" / "report" / "figures.py"
    report.write_text(report.read_text().replace("import numpy as np\n", "import numpy as np\n\nimport handprior.sim\n", 1))
    found = {(v.part, v.imported) for v in check_imports.static_violations(tree)}
    assert found == {("metrics", "handprior.sim.scene"), ("report", "handprior.sim")}
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "check_imports.py"), "--src", str(tree),
                           "--static-only"], capture_output=True, text=True)
    assert done.returncode == 1 and "metrics/rates.py" in done.stderr and "forbidden import" in done.stderr


def test_an_import_hidden_in_a_package_init_fails_the_run_time_check(tree):
    # No import statement names the simulator: only running `import handprior.metrics` shows it.
    init = tree / "handprior" / "__init__.py"
    init.write_text(init.read_text() + '\nimport importlib\n\nimportlib.import_module("handprior." + "sim")\n')
    assert check_imports.static_violations(tree) == []
    found = check_imports.runtime_violations(tree, parts=("metrics",))
    loaded = {v.imported for v in found}
    assert "handprior.sim" in loaded and "gymnasium" in loaded


def test_the_tree_has_no_import_cycle():
    assert check_imports.cycle_violations(SRC) == []


def test_a_planted_function_level_import_cycle_fails_the_check(tree):
    # metrics/cells.py imports metrics/window.py; a lazy import back closes a circle no part rule forbids.
    window = tree / "handprior" / "metrics" / "window.py"
    window.write_text(window.read_text() + "\n\ndef _planted():\n    from handprior.metrics.cells import MetricParams\n")
    # an import only a type checker runs is no cycle
    rates = tree / "handprior" / "metrics" / "rates.py"
    rates.write_text(rates.read_text().replace("import numpy as np\n", "import numpy as np\nfrom typing import "
                     "TYPE_CHECKING\n\nif TYPE_CHECKING:\n    from handprior.metrics.cells import CellStats\n", 1))
    assert check_imports.static_violations(tree) == []
    found = check_imports.cycle_violations(tree)
    assert len(found) == 1 and found[0].why in (
        "import cycle: handprior.metrics.cells → handprior.metrics.window → handprior.metrics.cells",
        "import cycle: handprior.metrics.window → handprior.metrics.cells → handprior.metrics.window")
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "check_imports.py"), "--src", str(tree),
                           "--static-only"], capture_output=True, text=True)
    assert done.returncode == 1 and "import cycle" in done.stderr
