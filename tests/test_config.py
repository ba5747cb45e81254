"""Daemon configuration: defaults that follow the codec, and limits with names."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner
from hapnet.cli.main import main

from hapnet.config import load_config
from hapnet.errors import ConfigError


def test_the_default_k_follows_the_codec_and_a_given_k_wins(tmp_path: Path) -> None:
    assert load_config(None, "operator", {"codec": "raw"}).k == 1
    assert load_config(None, "operator", {"codec": "eds"}).k == 10
    assert load_config(None, "operator", {}).k == 10
    with pytest.raises(ConfigError, match="raw codec"):
        load_config(None, "operator", {"codec": "raw", "k": 10})
    config = tmp_path / "raw.toml"
    config.write_text('codec = "raw"\n')
    assert load_config(config, "teleoperator", {}).k == 1


def test_simulate_raw_needs_no_k() -> None:
    result = CliRunner().invoke(main, ["simulate", "--codec", "raw", "--seconds", "0.5"])
    assert result.exit_code == 0, result.output
    assert "stable True" in result.output


@pytest.mark.parametrize(
    ("field", "value"),
    [("realtime", "maybe"), ("rt_priority", 0), ("cpu", -1), ("spin_us", 601)],
)
def test_real_time_keys_are_checked_by_name(field: str, value: object) -> None:
    with pytest.raises(ConfigError) as info:
        load_config(None, "operator", {field: value})
    assert info.value.field == field
