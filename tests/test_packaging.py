"""`pip install .` ships every package: the explicit list in pyproject.toml misses none.

The list is explicit (``hapnet.cli`` lives in ``cli/``), so a new subpackage must be added by
hand; twice one was not (``hapnet.devices``, then ``hapnet.core.mm``), which an editable install
hides and a user's ``pip install .`` does not."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_is_listed_for_installation() -> None:
    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    found = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for init in (ROOT / "hapnet").rglob("__init__.py")
    }
    assert found <= listed, f"missing from pyproject.toml's packages: {sorted(found - listed)}"
    assert "hapnet.cli" in listed
