"""Config loading and its errors: file, key and what was expected, in one paragraph."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from team.config import ConfigError, ZenohConfig, load_team_config
from tests.conftest import FIXTURES, REPO


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "team.toml"
    path.write_text(text)
    return path


def test_default_team_file_loads() -> None:
    team = load_team_config(REPO / "config" / "team.toml")
    assert team.team == "default"
    assert team.zenoh.listen == ("tcp/127.0.0.1:7447",)
    assert team.zenoh.multicast_scouting is False


def test_test_team_loads_agent_settings_into_their_dataclass() -> None:
    team = load_team_config(FIXTURES / "test_team.toml")
    assert set(team.agents) == {"pinger", "echo"}
    assert team.agents["pinger"].settings.rate_hz == 20.0
    assert team.agents["echo"].settings.note == "from-echo"


def test_unknown_key_names_file_and_key(tmp_path: Path) -> None:
    path = write(tmp_path, '[zenoh]\nlisten = ["tcp/127.0.0.1:7447"]\nmulticast = true\n')
    with pytest.raises(ConfigError) as err:
        load_team_config(path)
    assert str(path) in str(err.value)
    assert "zenoh.multicast" in str(err.value)
    assert "multicast_scouting" in str(err.value)  # the known keys are listed


def test_wrong_type_says_what_was_expected(tmp_path: Path) -> None:
    path = write(tmp_path, "[zenoh]\nmulticast_scouting = 'yes'\n")
    with pytest.raises(ConfigError, match=r"zenoh\.multicast_scouting' must be true or false"):
        load_team_config(path)


def test_unusable_endpoint_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path, '[zenoh]\nlisten = ["tcp/127.0.0.1:99999"]\n')
    with pytest.raises(ConfigError, match="port in 0..65535"):
        load_team_config(path)


def test_agent_setting_checked_by_its_dataclass(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        '[agents.p]\nkind = "tests.fixtures.agents:Pinger"\n[agents.p.settings]\nrate_hz = -1\n',
    )
    with pytest.raises(ConfigError, match=r"agents\.p\.settings.*rate_hz must be within"):
        load_team_config(path)


def test_unknown_agent_kind(tmp_path: Path) -> None:
    path = write(tmp_path, '[agents.x]\nkind = "teleporter"\n')
    with pytest.raises(ConfigError, match=r"agents\.x\.kind.*unknown agent kind 'teleporter'"):
        load_team_config(path)


def test_set_overrides_apply_before_validation() -> None:
    team = load_team_config(
        FIXTURES / "test_team.toml",
        ["agents.pinger.settings.rate_hz=5", "zenoh.shared_memory=false", "team=other"],
    )
    assert team.agents["pinger"].settings.rate_hz == 5.0
    assert team.zenoh.shared_memory is False
    assert team.team == "other"
    with pytest.raises(ConfigError, match="rate_hz' must be a number"):
        load_team_config(FIXTURES / "test_team.toml", ["agents.pinger.settings.rate_hz=fast"])
    with pytest.raises(ConfigError, match="expected key=value"):
        load_team_config(FIXTURES / "test_team.toml", ["rate_hz"])


def test_not_toml(tmp_path: Path) -> None:
    path = write(tmp_path, "[zenoh\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_team_config(path)


def test_agent_connect_defaults_to_launcher_listen() -> None:
    z = ZenohConfig(listen=("tcp/127.0.0.1:7000",))
    assert z.agent_connect == ("tcp/127.0.0.1:7000",)
    assert ZenohConfig(connect=("tcp/192.0.2.1:7447",)).agent_connect == ("tcp/192.0.2.1:7447",)


def test_cli_config_error_is_one_paragraph_without_traceback(
    tmp_path: Path, team_cmd: list[str], child_env: dict[str, str]
) -> None:
    path = write(tmp_path, "[launcher]\nmax_restarts = 'many'\n")
    proc = subprocess.run(
        [*team_cmd, "up", "--config", str(path), "--duration", "1"],
        capture_output=True,
        text=True,
        env=child_env,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "launcher.max_restarts' must be an integer" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
