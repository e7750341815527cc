"""ferl's layers import only downward (ARCHITECTURE.md): every import of ``src/ferl``, those inside
functions included, goes to a part of the same layer or of a layer below it."""

from __future__ import annotations

import ast
from pathlib import Path

import ferl

PACKAGE = Path(ferl.__file__).resolve().parent

#: The layers, bottom first; each a tuple of parts (sub-packages or modules of ``ferl``).
LAYERS = (
    ("checks", "atomic", "compiled", "tasks", "methods"),  # definitions and tables
    ("data",),
    ("envs", "approximators", "wrappers", "__init__"),  # "__init__": the package itself registers the envs
    ("agents",),
    ("engine",),
    ("evaluation",),
    ("experiments",),
    ("analysis",),
    ("cli", "__main__"),
)
LAYER_OF = {part: height for height, parts in enumerate(LAYERS) for part in parts}


def part_of(module: str) -> str:
    """The part of ``ferl`` that ``module`` (dotted, starting with ``ferl``) belongs to."""
    names = module.split(".")
    return "__init__" if len(names) == 1 else names[1]


def imports(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` for every import of ferl in ``path``."""
    this = "ferl." + ".".join(path.relative_to(PACKAGE).with_suffix("").parts)
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "ferl"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = this.split(".")[: -node.level]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            if module.split(".")[0] == "ferl":
                found.append((node.lineno, module))
    return found


def test_every_part_has_a_layer():
    parts = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir() if p.suffix == ".py" or p.is_dir()}
    parts -= {"__pycache__", "presets"}
    assert parts <= set(LAYER_OF), f"parts without a layer: {sorted(parts - set(LAYER_OF))}"


def test_no_import_goes_up_a_layer():
    upward = []
    for path in sorted(PACKAGE.rglob("*.py")):
        own = part_of("ferl." + ".".join(path.relative_to(PACKAGE).with_suffix("").parts))
        for line, module in imports(path):
            target = part_of(module)
            if LAYER_OF[target] > LAYER_OF[own]:
                upward.append(f"{path.relative_to(PACKAGE)}:{line} imports {module}")
    assert not upward, "imports that go up a layer:\n" + "\n".join(upward)
