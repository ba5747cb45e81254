"""Shared test configuration.

Hypothesis runs derandomized by default so that CI is reproducible; set
``HYPOTHESIS_PROFILE=explore`` locally to search with fresh random seeds and more examples.
"""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Iterator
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


def _children() -> set[int]:
    """This process's live child processes (Linux's /proc; elsewhere: none known)."""
    found: set[int] = set()
    with contextlib.suppress(OSError):
        for task in os.listdir(f"/proc/{os.getpid()}/task"):
            with (
                contextlib.suppress(OSError),
                open(f"/proc/{os.getpid()}/task/{task}/children") as f,
            ):
                found.update(int(pid) for pid in f.read().split())
    return found


@pytest.fixture(autouse=True)
def _no_process_outlives_its_test() -> Iterator[None]:
    """A test that fails between starting a daemon and stopping it must not leave the daemon
    running (one without ``--seconds`` ran on, and the rest of the suite ran beside it): every
    child process a test started and left is killed and reaped at its teardown."""
    before = _children()
    yield
    for pid in _children() - before:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)


@pytest.fixture
def key_file(tmp_path: Path) -> Path:
    """A fresh pre-shared key file (mode 600)."""
    path = tmp_path / "link.key"
    generate_key_file(path)
    return path
