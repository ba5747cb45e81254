"""The pure core never imports clocks, sockets, randomness or I/O frameworks (DESIGN.md §9 rule 13).

Walks every module of the pure packages with ``ast`` and fails on a forbidden import, so a
decision that needs a socket or a sleep cannot slip into the core.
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
}
PURE_PACKAGES = ["core", "wire", "plant", "sim", "perceive"]
PURE_MODULES = ["session.py", "endpoint.py", "health.py"]
"""The session layer and the endpoint: sans-I/O, driven by ``now`` and bytes; the shell passes
entropy in."""
ROOT = Path(hapnet.__file__).parent


def pure_modules() -> list[Path]:
    found = [ROOT / name for name in PURE_MODULES]
    for package in PURE_PACKAGES:
        found += sorted((ROOT / package).rglob("*.py"))
    return found


def imported_roots(path: Path) -> set[str]:
    roots = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            roots |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
    return roots


def test_there_are_pure_modules_to_check() -> None:
    assert len(pure_modules()) >= 8


@pytest.mark.parametrize("path", pure_modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_pure_module_imports_nothing_impure(path: Path) -> None:
    bad = imported_roots(path) & FORBIDDEN
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"
