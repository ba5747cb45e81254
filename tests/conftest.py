"""Shared test configuration.

Hypothesis runs derandomized by default so that CI is reproducible; set
``HYPOTHESIS_PROFILE=explore`` locally to search with fresh random seeds and more examples.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from hapnet.keys import generate_key_file

settings.register_profile(
    "ci",
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile(
    "explore",
    deadline=None,
    max_examples=2000,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

SLOW_DIRECTORIES = ("cli", "deploy", "perceive", "sim")
"""Real processes and namespaces (cli, deploy) and minutes of simulation (perceive, sim): the
``slow`` tier. The rest (``-m 'not slow'``, under a minute here) is the inner loop's."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark every test under a slow directory ``slow``."""
    root = Path(__file__).parent
    for item in items:
        parts = Path(str(item.path)).relative_to(root).parts
        if parts and parts[0] in SLOW_DIRECTORIES:
            item.add_marker(pytest.mark.slow)


@pytest.fixture
def key_file(tmp_path: Path) -> Path:
    """A fresh pre-shared key file (mode 600)."""
    path = tmp_path / "link.key"
    generate_key_file(path)
    return path
