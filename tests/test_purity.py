"""The pure core never imports clocks, sockets, randomness or I/O frameworks (DESIGN.md §9 rule 13).

Walks every module of the pure packages with ``ast``, and every hapnet module they import in
turn (transitively), and fails on a forbidden import or a call of ``open``, so a decision that
needs a socket, a file or a sleep cannot slip into the core through a helper either.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import hapnet

FORBIDDEN = {
    "asyncio",
    "socket",
    "time",
    "random",
    "uvloop",
    "mcap",
    "click",
    "threading",
    "selectors",
    "os",
    "subprocess",
    "secrets",
    "pathlib",
    "signal",
    "select",
    "ctypes",
    "tempfile",
    "shutil",
}
PURE_PACKAGES = ["core", "wire", "plant", "sim", "perceive"]
PURE_MODULES = [
    "session.py",
    "endpoint.py",
    "health.py",
    "record/topics.py",
    "status.py",
    "limits.py",
    "results.py",
    "summary.py",
    "devices/port.py",
    "devices/sim.py",
    "devices/mm.py",
]
"""The session layer, the endpoint, the health verdict and the recorder: sans-I/O, driven by
``now`` and bytes; the shell passes entropy in."""
ROOT = Path(hapnet.__file__).parent


def pure_modules() -> list[Path]:
    found = [ROOT / name for name in PURE_MODULES]
    for package in PURE_PACKAGES:
        found += sorted((ROOT / package).rglob("*.py"))
    return found


def _imports(path: Path) -> tuple[set[str], set[str], bool]:
    """The roots of ``path``'s imports, the hapnet modules it imports, and whether it calls
    ``open``."""
    roots: set[str] = set()
    local: set[str] = set()
    package = ".".join(("hapnet", *path.relative_to(ROOT).with_suffix("").parts[:-1]))
    calls_open = False
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                roots.add(alias.name.split(".")[0])
                if alias.name.startswith("hapnet."):
                    local.add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0 and node.module:
                roots.add(node.module.split(".")[0])
                if node.module.startswith("hapnet"):
                    local.add(node.module)
                    local |= {f"{node.module}.{a.name}" for a in node.names}
            elif node.level > 0:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                module = f"{base}.{node.module}" if node.module else base
                local.add(module)
                local |= {f"{module}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            calls_open = calls_open or node.func.id == "open"
    return roots, local, calls_open


def _path_of(module: str) -> Path | None:
    """The file of a hapnet module name (None for a name that is an attribute, not a module)."""
    parts = module.split(".")[1:]
    for candidate in (
        ROOT.joinpath(*parts).with_suffix(".py"),
        ROOT.joinpath(*parts, "__init__.py"),
    ):
        if parts and candidate.is_file():
            return candidate
    return ROOT / "__init__.py" if not parts else None


def closure(path: Path) -> dict[Path, tuple[set[str], bool]]:
    """``path`` and every hapnet module it imports, transitively: their import roots and whether
    they call ``open``. The package ``hapnet/__init__.py`` (the curated API) is not followed."""
    seen: dict[Path, tuple[set[str], bool]] = {}
    todo = [path]
    while todo:
        current = todo.pop()
        if current in seen:
            continue
        roots, local, calls_open = _imports(current)
        seen[current] = (roots, calls_open)
        for module in local:
            found = _path_of(module)
            if found is not None and found != ROOT / "__init__.py" and found not in seen:
                todo.append(found)
    return seen


def test_there_are_pure_modules_to_check() -> None:
    assert len(pure_modules()) >= 8


@pytest.mark.parametrize("path", pure_modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_pure_module_imports_nothing_impure(path: Path) -> None:
    for module, (roots, calls_open) in closure(path).items():
        bad = roots & FORBIDDEN
        via = "" if module == path else f" (through {module.relative_to(ROOT)})"
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}{via}"
        assert not calls_open, f"{path.relative_to(ROOT)} opens files{via}"


def test_the_walk_follows_imports_and_sees_a_forbidden_one() -> None:
    endpoint = closure(ROOT / "endpoint.py")
    assert ROOT / "session.py" in endpoint and ROOT / "wire" / "noise.py" in endpoint
    shell = closure(ROOT / "aio" / "service.py")  # the shell: it must be seen as impure
    assert any(roots & FORBIDDEN for roots, _ in shell.values())
