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


@pytest.mark.parametrize("address", ["127.0.0.1:8765", "127.3.2.1:0", "[::1]:8765", "localhost:1"])
def test_the_live_view_binds_loopback_without_asking(address: str) -> None:
    assert load_config(None, "operator", {"foxglove": address}).foxglove == address


@pytest.mark.parametrize("address", ["0.0.0.0:8765", "[::]:8765", "10.0.0.2:8765", "viewer:8765"])
def test_the_live_view_elsewhere_needs_foxglove_public(address: str, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="--foxglove-public") as info:
        load_config(None, "operator", {"foxglove": address})
    assert info.value.field == "foxglove"
    public = load_config(None, "operator", {"foxglove": address, "foxglove_public": True})
    assert public.foxglove == address and public.foxglove_public
    config = tmp_path / "public.toml"  # the config file's key says the same
    config.write_text(f'foxglove = "{address}"\nfoxglove_public = true\n')
    assert load_config(config, "teleoperator", {}).foxglove_public
    # On the command line the refusal names the flag typed and exits 2, before anything binds.
    for command in (["operator", "--key-file", "k", "--peer", "127.0.0.1:9"], ["loopback"]):
        result = CliRunner().invoke(main, [*command, "--foxglove", address, "--seconds", "1"])
        assert result.exit_code == 2, result.output
        assert f"--foxglove {address}" in result.output
        assert "anyone who connects sees the hand's position and force" in result.output


def test_a_flag_key_takes_true_or_false_only(tmp_path: Path) -> None:
    config = tmp_path / "flag.toml"
    for text in ('"yes"', "1"):
        config.write_text(f"foxglove_public = {text}\n")
        with pytest.raises(ConfigError, match="is not true or false"):
            load_config(config, "operator", {})
    config.write_text("margin_ms = true\n")  # and true is no number
    with pytest.raises(ConfigError, match="is not a number"):
        load_config(config, "operator", {})
