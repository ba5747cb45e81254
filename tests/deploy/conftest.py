"""The namespace lab as a fixture: skips only where namespaces cannot be made (never in CI)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from hapnet.keys import generate_key_file
from hapnet.netlab import can_make_namespaces


@pytest.fixture(scope="session")
def namespaces() -> None:
    """Skip (or, with HAPNET_CI set, fail) where network namespaces cannot be created."""
    reason = can_make_namespaces()
    if reason is None:
        return
    if os.environ.get("HAPNET_CI"):
        pytest.fail(f"CI runs as root and must run the namespace tests: {reason}")
    pytest.skip(f"network namespaces unavailable here: {reason}")


@pytest.fixture
def lab_key(tmp_path: Path) -> Iterator[str]:
    path = tmp_path / "lab.key"
    generate_key_file(path)
    yield str(path)
