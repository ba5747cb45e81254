"""The namespace lab as a fixture: skips only where namespaces cannot be made (never in CI)."""

from __future__ import annotations

import os

import pytest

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
