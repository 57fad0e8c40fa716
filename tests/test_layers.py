"""The package's layers: no module imports from a layer above its own."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "exo_drake"
RANK = {"": 0, "human": 1, "robot": 1, "control": 2, "experiments": 3, "studies": 4, "cli": 5}


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and (ROOT / parts[1]).is_dir()) else ""


def test_no_import_runs_upward():
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        here = ".".join(rel.parts)
        src = _layer(here if not here.endswith("__init__") else here.replace(".__init__", ".x"))
        assert src in RANK, f"{path}: folder without a layer rank"
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([node.module or ""] if isinstance(node, ast.ImportFrom)
                     else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
            for name in names:
                if name.startswith("exo_drake.") and RANK[_layer(name)] > RANK[src]:
                    bad.append(f"{path.name}:{node.lineno} ({src or 'core'} -> {name})")
    assert not bad, bad
