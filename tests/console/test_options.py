"""`team up --viewer / --record / --serve` as console settings, and the sinks they open."""

from __future__ import annotations

import argparse
import os
import socket
from pathlib import Path

import pytest

from agents.console.config import ConsoleConfig
from agents.console.options import (
    add_arguments,
    console_overrides,
    display_available,
    overrides_from_args,
    plan_sinks,
)
from team.config import ConfigError, load_team_config
from tests.conftest import FIXTURES

WITH_CONSOLE = Path(__file__).with_name("console_team.toml")
WITHOUT_CONSOLE = FIXTURES / "test_team.toml"


def test_no_flags_and_no_run_dir_change_nothing() -> None:
    team = load_team_config(WITH_CONSOLE)
    assert console_overrides(False, None, False, team=team) == []


def test_the_run_dir_reaches_the_console_as_an_absolute_path(tmp_path: Path) -> None:
    team = load_team_config(WITH_CONSOLE)
    items = console_overrides(False, None, False, team=team, run_dir=tmp_path / "runs" / "t")
    loaded = load_team_config(WITH_CONSOLE, items)
    assert loaded.agents["console"].settings == ConsoleConfig(
        image_rate_hz=20.0, status_period_s=0.3, run_dir=str(tmp_path / "runs" / "t")
    )


def test_flags_become_settings_and_a_relative_record_path_becomes_absolute(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    team = load_team_config(WITH_CONSOLE)
    items = console_overrides(True, "out/run.rrd", True, team=team)
    settings = load_team_config(WITH_CONSOLE, items).agents["console"].settings
    assert settings.viewer and settings.serve
    assert settings.record_path == str(tmp_path / "out" / "run.rrd")


def test_a_team_without_a_console_gets_one_only_when_a_flag_asks(tmp_path: Path) -> None:
    team = load_team_config(WITHOUT_CONSOLE)
    assert console_overrides(False, None, False, team=team, run_dir=tmp_path) == []
    items = console_overrides(True, None, False, team=team, run_dir=tmp_path)
    loaded = load_team_config(WITHOUT_CONSOLE, items)
    assert set(loaded.agents) == {"pinger", "echo", "console"}
    console = loaded.agents["console"]
    assert console.kind == "console" and console.enabled
    assert console.settings == ConsoleConfig(viewer=True, run_dir=str(tmp_path.resolve()))


def test_without_the_team_the_overrides_still_name_the_consoles_kind() -> None:
    items = console_overrides(False, None, True)
    assert items[0] == 'agents.console.kind="console"'
    assert "agents.console.settings.serve=true" in items
    assert console_overrides(False, None, False) == []


def test_a_record_path_that_is_not_an_rrd_fails_at_start_up() -> None:
    team = load_team_config(WITH_CONSOLE)
    items = console_overrides(False, "run.txt", False, team=team)
    with pytest.raises(ConfigError, match="record_path"):
        load_team_config(WITH_CONSOLE, items)


def test_a_display_is_an_x11_or_wayland_server_that_answers(tmp_path: Path) -> None:
    assert not display_available({})
    assert not display_available({"DISPLAY": ""})
    assert not display_available({"DISPLAY": "nonsense"})
    # A DISPLAY that names no server: the viewer would start and die, so it is no display.
    assert not display_available({"DISPLAY": ":197"})
    # A listening X socket answers (a stand-in server on a display number nobody uses).
    number = 150 + os.getpid() % 40
    socket_dir = Path("/tmp/.X11-unix")
    socket_dir.mkdir(exist_ok=True)
    path = socket_dir / f"X{number}"
    with socket.socket(socket.AF_UNIX) as server:
        server.bind(str(path))
        server.listen()
        try:
            assert display_available({"DISPLAY": f":{number}"})
            assert display_available({"DISPLAY": f":{number}.0"})
        finally:
            path.unlink()
    (tmp_path / "wayland-0").touch()
    assert display_available({"WAYLAND_DISPLAY": "wayland-0", "XDG_RUNTIME_DIR": str(tmp_path)})
    assert not display_available({"WAYLAND_DISPLAY": "wayland-9", "XDG_RUNTIME_DIR": str(tmp_path)})


def test_plan_records_by_default_and_falls_back_from_a_viewer_without_display() -> None:
    default = Path("runs/x/team.rrd")
    plan = plan_sinks(
        viewer=False, serve=False, record_path="", default_record_path=default, display=False
    )
    assert (plan.viewer, plan.serve, plan.record_path, plan.notes) == (False, False, default, ())

    plan = plan_sinks(
        viewer=True, serve=False, record_path="", default_record_path=default, display=False
    )
    assert not plan.viewer and plan.record_path == default
    assert "cannot spawn a viewer" in plan.notes[0]

    plan = plan_sinks(
        viewer=True, serve=False, record_path="", default_record_path=default, display=True
    )
    assert plan.viewer and plan.record_path is None and not plan.notes

    plan = plan_sinks(
        viewer=False, serve=True, record_path="a.rrd", default_record_path=default, display=False
    )
    assert plan.serve and plan.record_path == Path("a.rrd")


def test_the_up_flags_parse_into_overrides(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    team = load_team_config(WITH_CONSOLE)
    args = parser.parse_args(["--serve", "--record", str(tmp_path / "a.rrd")])
    assert overrides_from_args(args, team, run_dir=None) == [
        "agents.console.settings.serve=true",
        f'agents.console.settings.record_path="{tmp_path / "a.rrd"}"',
    ]
    none = parser.parse_args([])
    assert (none.viewer, none.record, none.serve) == (False, None, False)


def test_a_restarted_console_records_beside_the_file_it_would_overwrite(tmp_path: Path) -> None:
    from agents.console.sinks import unused_path

    first = tmp_path / "team.rrd"
    assert unused_path(first) == first
    first.write_bytes(b"what the killed console recorded")
    assert unused_path(first) == tmp_path / "team.1.rrd"
    (tmp_path / "team.1.rrd").write_bytes(b"and the one after it")
    assert unused_path(first) == tmp_path / "team.2.rrd"
