"""The teleop's key -> command state machine, with the clock in the test's hands."""

from __future__ import annotations

import argparse

import pytest

from agents.teleop.cli import add_arguments, teleop_config
from agents.teleop.config import TeleopConfig
from agents.teleop.control import HELP, RELEASE_REPEATS, Teleop
from agents.teleop.terminal import KeyDecoder
from team.config import ConfigError
from team.messages import WorkerState

CONFIG = TeleopConfig(hold_s=0.5, linear_speed=0.3, angular_speed=0.8, arm_step=0.05)


def state_with_arm(arm: list[float], gripper: float = 0.0) -> WorkerState:
    return WorkerState(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), arm, gripper, False, False)


def heard_robot(config: TeleopConfig = CONFIG) -> Teleop:
    """A teleop that has heard the working robot's state (an open gripper, no arm)."""
    t = Teleop(config)
    t.on_worker_state(state_with_arm([]))
    return t


def test_nothing_is_commanded_before_the_gripper_target_is_known() -> None:
    t = Teleop(CONFIG)
    t.press("w", 0.0)
    assert t.worker_command(0.1, 0.0) is None
    assert "waiting for the robot's state" in t.status_line(0.1)
    t.press("c", 0.1)  # the operator names it: commands start
    cmd = t.worker_command(0.2, 0.0)
    assert cmd is not None and cmd.gripper == 1.0 and cmd.linear == pytest.approx(0.3)


def test_a_drive_key_holds_for_the_hold_time_then_decays_to_zero() -> None:
    t = heard_robot()
    t.press("w", now=10.0)
    assert t.worker_command(10.2, 0.0).linear == pytest.approx(0.3)  # type: ignore[union-attr]
    assert t.worker_command(10.5, 0.0).linear == pytest.approx(0.3)  # type: ignore[union-attr]
    assert t.worker_command(10.51, 0.0).linear == 0.0  # type: ignore[union-attr]
    # Key repeat renews the hold.
    t.press("w", now=10.4)
    assert t.worker_command(10.8, 0.0).linear == pytest.approx(0.3)  # type: ignore[union-attr]


def test_opposite_keys_replace_each_other_and_axes_are_independent() -> None:
    t = heard_robot()
    t.press("w", 0.0)
    t.press("s", 0.1)
    t.press("a", 0.2)
    cmd = t.worker_command(0.3, 5.0)
    assert cmd is not None
    assert (cmd.linear, cmd.angular) == pytest.approx((-0.3, 0.8))
    t.press("d", 0.35)
    assert t.worker_command(0.4, 5.0).angular == pytest.approx(-0.8)  # type: ignore[union-attr]


def test_space_stops_at_once_and_commands_are_numbered_with_the_wall_time() -> None:
    t = heard_robot()
    t.press("w", 0.0)
    t.press("a", 0.0)
    first = t.worker_command(0.1, 1000.0)
    assert t.press(" ", 0.1) == "stop"
    second = t.worker_command(0.15, 1000.05)
    assert first is not None and second is not None
    assert (second.linear, second.angular) == (0.0, 0.0)
    assert (first.seq, second.seq) == (1, 2)
    assert second.sent_wall == 1000.05 and second.source == "teleop"


def test_the_arm_starts_from_the_robots_state_and_moves_the_selected_joint() -> None:
    t = Teleop(CONFIG)
    assert t.press("+", 0.0) == "no arm state from the robot yet"
    t.on_worker_state(state_with_arm([]))
    assert t.worker_command(0.0, 0.0).arm == []  # type: ignore[union-attr]  # keeps the arm
    t.on_worker_state(state_with_arm([0.0, 0.5, -0.5, 0.0]))
    assert t.press("2", 0.0) == "joint 2"
    t.press("+", 0.0)
    t.press("=", 0.0)
    t.press("3", 0.0)
    t.press("-", 0.0)
    arm = t.worker_command(0.0, 0.0).arm  # type: ignore[union-attr]
    assert arm == pytest.approx([0.0, 0.6, -0.55, 0.0])
    assert t.press("7", 0.0) == "the arm has 4 joints"
    assert t.joint == 2


def test_arm_targets_stay_within_the_limit() -> None:
    t = Teleop(TeleopConfig(arm_step=1.0, arm_limit=1.5))
    t.on_worker_state(state_with_arm([1.0]))
    t.press("+", 0.0)
    t.press("+", 0.0)
    assert t.worker_command(0.0, 0.0).arm == [1.5]  # type: ignore[union-attr]


def test_the_gripper_starts_where_it_is_and_toggles_opens_closes() -> None:
    t = Teleop(CONFIG)
    t.on_worker_state(state_with_arm([], gripper=1.0))  # holding something: stay closed
    assert t.worker_command(0.0, 0.0).gripper == 1.0  # type: ignore[union-attr]
    assert t.press("g", 0.0) == "gripper open"
    assert t.press("c", 0.0) == "gripper closed"
    assert t.press("o", 0.0) == "gripper open"
    t.on_worker_state(state_with_arm([], gripper=1.0))  # the robot's state no longer overrides
    assert t.worker_command(0.0, 0.0).gripper == 0.0  # type: ignore[union-attr]


def test_local_override_is_a_lease_renewed_each_tick_and_released_when_given_back() -> None:
    t = heard_robot()
    assert t.press("up", 0.0) == "the local robot is autonomous: l takes it"
    assert t.override_command(0.0, 0.0) is None
    t.press("l", 1.0)
    t.press("up", 1.0)
    t.press("]", 1.0)
    lease = t.override_command(1.1, 50.0)
    assert lease is not None and not lease.release
    assert lease.lease_s == CONFIG.lease_s and lease.sent_wall == 50.0
    assert lease.twist == pytest.approx((0.25, 0.0, -0.6))
    # Keys let go: the lease is still renewed, with the robot held still.
    still = t.override_command(2.0, 51.0)
    assert still is not None and still.twist == (0.0, 0.0, 0.0) and not still.release
    t.press("l", 2.0)
    releases = [t.override_command(2.0 + i, 52.0) for i in range(RELEASE_REPEATS + 2)]
    expected = [True] * RELEASE_REPEATS + [False] * 2
    assert [r is not None and r.release for r in releases] == expected
    seqs = [lease.seq, still.seq] + [r.seq for r in releases if r is not None]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)


def test_an_idle_override_hands_the_local_robot_back_by_itself() -> None:
    t = Teleop(TeleopConfig(override_idle_s=3.0))
    t.press("l", 0.0)
    assert t.override_command(2.9, 0.0) is not None and t.override
    release = t.override_command(3.1, 0.0)
    assert release is not None and release.release and not t.override


def test_pause_lets_the_worker_go_and_quit_sends_a_stop_and_a_release() -> None:
    t = heard_robot()
    t.press("p", 0.0)
    assert t.worker_command(0.0, 0.0) is None
    t.press("p", 0.0)
    t.press("w", 0.0)
    t.press("l", 0.0)
    assert t.press("q", 0.1) == "quit" and t.quit
    command, release = t.final_commands(9.0)
    assert command is not None and command.linear == 0.0
    assert release is not None and release.release


def test_ctrl_c_and_ctrl_d_quit_and_help_is_at_hand() -> None:
    for key in ("\x03", "\x04", "Q"):
        t = Teleop(CONFIG)
        t.press(key, 0.0)
        assert t.quit
    assert Teleop(CONFIG).press("?", 0.0) == HELP


def test_the_decoder_turns_escape_sequences_into_arrows() -> None:
    d = KeyDecoder()
    assert d.feed(b"w\x1b[Aa\x1bOB") == ["w", "up", "a", "down"]
    assert d.feed(b"\x1b[1;5C") == ["right"]  # ctrl-arrow: the modifier is ignored
    assert d.feed(b"\x1b[15~x") == ["x"]  # F5: dropped
    # A sequence split across two reads.
    assert d.feed(b"\x1b") == []
    assert d.feed(b"[D") == ["left"]
    # ESC alone, then nothing follows.
    assert d.feed(b"\x1b") == []
    assert d.flush() == ["esc"]
    assert d.feed("é".encode()) == ["é"]


@pytest.mark.parametrize(
    ("field", "value"), [("rate_hz", 1.0), ("hold_s", 0.0), ("lease_s", 0.0), ("name", "a/b")]
)
def test_bad_settings_fail_at_start_up(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field.split("_")[0]):
        TeleopConfig(**{field: value})  # type: ignore[arg-type]


def test_the_flags_fit_under_a_parent_cli_and_override_the_settings() -> None:
    # As `team teleop` declares it: the team CLI's own --config/--set, then the teleop's flags.
    parser = argparse.ArgumentParser(prog="team")
    sub = parser.add_subparsers(dest="command")
    teleop = sub.add_parser("teleop")
    teleop.add_argument("--config")
    teleop.add_argument("--set", action="append", default=[])
    add_arguments(teleop, config_args=False)
    args = parser.parse_args(["teleop", "--rate", "30", "--hold", "0.3", "--name", "alice"])
    config = teleop_config(args)
    assert (config.rate_hz, config.hold_s, config.name) == (30.0, 0.3, "alice")
    assert config.linear_speed == TeleopConfig().linear_speed
    with pytest.raises(ConfigError, match="rate_hz"):
        teleop_config(parser.parse_args(["teleop", "--rate", "0.5"]))
