"""The package layers, checked on every import the source holds (those inside functions too):
the cell's model (dlo.model) sits under the simulator, the real backend, planning and control;
planning, control and the real backend never reach into the simulator, nor it into them."""

import ast
from pathlib import Path

from tests.conftest import ROOT

# package -> the project's packages it may not import
FORBIDDEN = {
    "dlo.model": ("dlo.sim", "dlo.planning", "dlo.control", "dlo.real", "dlo.perception", "stages", "cli"),
    "dlo.planning": ("dlo.sim", "dlo.real", "stages", "cli"),
    "dlo.control": ("dlo.sim", "dlo.real", "stages", "cli"),
    "dlo.real": ("dlo.sim", "stages", "cli"),
    "dlo.sim": ("dlo.planning", "dlo.control", "dlo.real", "stages", "cli"),
    "dlo.perception": ("dlo.sim", "dlo.planning", "dlo.control", "dlo.real", "stages", "cli"),
}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports(source: str, module: str) -> list[tuple[int, str]]:
    """(line, imported module) of every import statement in ``source``, relative ones resolved."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(module.split(".")[: -node.level] + ([base] if base else []))
            # `from dlo import sim` imports dlo.sim
            out += [(node.lineno, f"{base}.{a.name}") for a in node.names] + [(node.lineno, base)]
    return out


def violations(source: str, module: str) -> list[str]:
    layer = next((p for p in FORBIDDEN if module == p or module.startswith(p + ".")), None)
    if layer is None:
        return []
    bad = []
    for line, name in imports(source, module):
        for f in FORBIDDEN[layer]:
            if name == f or name.startswith(f + "."):
                bad.append(f"{module}:{line} imports {name} ({layer} may not import {f})")
                break
    return sorted(set(bad))


def test_no_module_crosses_its_layer():
    found = []
    for path in sorted((ROOT / "dlo").rglob("*.py")):
        found += violations(path.read_text(), module_name(path))
    assert found == [], "\n".join(found)


def test_the_check_catches_a_wrong_import():
    # a deliberately wrong import, at module top and inside a function, plain and relative
    assert violations("from dlo.sim.cell import SimCell\n", "dlo.planning.scene")
    assert violations("def f():\n    from dlo.sim import tactile\n", "dlo.real.cell")
    assert violations("from ..sim import clips\n", "dlo.planning.scene")
    assert violations("import dlo.planning.motion\n", "dlo.sim.cell")
    assert not violations("from dlo.model.kinematics import Arm\n", "dlo.sim.cell")
