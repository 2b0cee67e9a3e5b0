import subprocess
import sys
from pathlib import Path

import pytest

# fixtures shared by several modules: the loopback HTTP server
pytest_plugins = ["tests.fakes.sensors"]

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "fixtures" / "scenes"


def run_dlo(*args, cwd=None, timeout=600):
    """Run the real `dlo` command in a subprocess; returns CompletedProcess (text)."""
    return subprocess.run(
        [sys.executable, "-m", "dlo.cli.main", *map(str, args)],
        capture_output=True, text=True, cwd=cwd or ROOT, timeout=timeout,
    )


@pytest.fixture(scope="session")
def scenes():
    return SCENES


# Markers by what a module's tests need (`pytest -m unit`, `-m "not slow"`; `make test-fast`):
# sim, a pybullet cell; slow, whole stage chains, experiments or many forked runs (a minute or
# more per module); unit, everything else.
SIM_MODULES = {"test_sim", "test_clips", "test_pick", "test_handover", "test_mount", "test_plan_handover",
               "test_reconstruct", "test_vitac_grasp", "test_real_stages", "test_pipeline", "test_outputs",
               "test_bag", "test_assembly_classify"}
SLOW_MODULES = {"test_mount", "test_pipeline", "test_handover", "test_outputs", "test_clips", "test_pick",
                "test_reconstruct", "test_sim", "test_real_stages", "test_sam2"}


def pytest_collection_modifyitems(items):
    for item in items:
        module = item.module.__name__.rsplit(".", 1)[-1]
        item.add_marker(pytest.mark.sim if module in SIM_MODULES else pytest.mark.unit)
        if module in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)
