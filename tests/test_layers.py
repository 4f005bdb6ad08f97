"""The layer rule (docs/architecture.md, "Layers"), checked on every import of every module.

`shared` imports no `services`; a service package `services/X` imports only `shared` and
`services.X`; the launchers (`services/commands`, `services/cli.py`, `services/__main__.py`)
may import anything. Imports inside functions count too: a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAUNCHERS = ("services.commands", "services.cli", "services.__main__")


def module_name(rel: Path) -> str:
    """`services/sim/world.py` -> `services.sim.world` (a package's `__init__` is the package)."""
    parts = list(rel.with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer(module: str) -> str | None:
    """`shared`, `launcher`, `services.X`, or None for a module outside the project."""
    head = module.split(".")
    if head[0] == "shared":
        return "shared"
    if head[0] != "services":
        return None
    if len(head) == 1 or any(module == p or module.startswith(p + ".") for p in LAUNCHERS):
        return "launcher"
    return f"services.{head[1]}"


def imported_modules(tree: ast.Module, package: str) -> list[tuple[int, str]]:
    """Every module an `import` or `from … import` names, relative imports resolved."""
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            if target in ("services", "shared"):  # `from services import sim` names sim
                found += [(node.lineno, f"{target}.{alias.name}") for alias in node.names]
            else:
                found.append((node.lineno, target))
    return found


def may_import(source: str, target: str) -> bool:
    if source == "launcher":
        return True
    if source == "shared":
        return target == "shared"
    return target in ("shared", source)


def violations(root: Path) -> list[str]:
    """`file:line: module imports target (layer → layer)` for each import against the rule."""
    out: list[str] = []
    files = sorted([*root.glob("shared/**/*.py"), *root.glob("services/**/*.py")])
    for path in files:
        rel = path.relative_to(root)
        module = module_name(rel)
        source = layer(module)
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(rel))
        for lineno, target in imported_modules(tree, package):
            target_layer = layer(target)
            if source is None or target_layer is None or may_import(source, target_layer):
                continue
            out.append(f"{rel}:{lineno}: {module} imports {target} ({source} → {target_layer})")
    return sorted(set(out))


def test_imports_follow_the_layers() -> None:
    found = violations(ROOT)
    assert not found, "imports against the layer rule (docs/architecture.md):\n" + "\n".join(found)


def test_the_check_names_the_offending_import(tmp_path: Path) -> None:
    """The checker itself: each wrong direction is reported with file and line."""
    files = {
        "shared/__init__.py": "",
        "shared/pure.py": "import math\n\nfrom services.sim import world\n",
        "services/__init__.py": "",
        "services/cli.py": "from services.sim.world import World\n",
        "services/sim/__init__.py": "",
        "services/sim/world.py": "from shared import pure\nfrom services.sensor_czt.gr1 import X\n",
        "services/sensor_czt/__init__.py": "",
        "services/sensor_czt/gr1.py": "def f():\n    from ..commands import _args\n",
        "services/commands/__init__.py": "",
        "services/commands/_args.py": "from services.sim import world\n",
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    found = violations(tmp_path)
    assert found == [
        "services/sensor_czt/gr1.py:2: services.sensor_czt.gr1 imports services.commands"
        " (services.sensor_czt → launcher)",
        "services/sim/world.py:2: services.sim.world imports services.sensor_czt.gr1"
        " (services.sim → services.sensor_czt)",
        "shared/pure.py:3: shared.pure imports services.sim (shared → services.sim)",
    ]
