"""No two modules of the Python package import each other, function-local imports included:
a circle is a sign that one file does two files' work (docs/ARCHITECTURE.md's layers)."""

import ast
import itertools
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "mckibben_env"


def _imports(path: Path) -> set[str]:
    """Every module of the package that ``path`` imports, at any depth of the file."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("mckibben_env"):
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names if alias.name.startswith("mckibben_env"))
    return found


def _modules() -> dict[str, set[str]]:
    modules = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        modules[name] = _imports(path)
    return modules


def test_no_two_modules_import_each_other():
    modules = _modules()
    # The package's __init__ re-exports the core's names for users; modules import those names
    # from it, and it imports no module that imports it back at load time.
    named = sorted(name for name in modules if name != "mckibben_env")
    circles = [(a, b) for a, b in itertools.combinations(named, 2) if b in modules[a] and a in modules[b]]
    assert circles == []
    assert "mckibben_env.experiments.train" in modules and len(named) > 20
