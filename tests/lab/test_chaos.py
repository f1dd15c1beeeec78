"""`team chaos` on the default team: kills, a stopped stream and a cut link, each recovered.

The whole team starts (a minute or more on a loaded machine), so these are `slow`. The
cut needs a second host: a network namespace, made only as root with iproute2; elsewhere
that test skips and says why. The arithmetic of the report is checked fast below.
"""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from lab import netns
from lab.chaos import Chaos, ChaosError, FaultPlan, Observed, passed, run_chaos, summarise
from team.config import load_team_config


def _recovered(report: dict[str, object]) -> list[dict[str, object]]:
    faults = report["faults"]
    assert isinstance(faults, list)
    return faults


@pytest.mark.slow
def test_two_kills_and_a_stream_stop_all_recover_with_the_bases_stopped_and_no_green() -> None:
    report = run_chaos(
        faults=("sigkill:wide_view", "sigterm:operator", "stream_stop:wide"),
        recover_timeout_s=30.0,
        netns=False,
    )
    faults = _recovered(report)
    assert [f["kind"] for f in faults] == ["sigkill", "sigterm", "stream_stop"]
    for fault in faults:
        recovery = fault["recovery"]
        assert recovery["recovered"], fault
        assert recovery["orphans"] == [], fault
    wide, operator, stream = (f["recovery"] for f in faults)
    # Stale only if the standby took longer than the warning's validity (None: back in time).
    assert wide["back_s"] is not None and wide["turned_stale"] is not False
    assert wide["green_while_stale"] == 0
    assert stream["turned_stale"] and stream["green_while_stale"] == 0
    # The working robot stopped by its deadman (or its commander was back before it was due).
    deadman = operator["deadman_s"]
    assert operator["base_stop_s"] is None or operator["base_stop_s"] <= deadman + 0.1, operator
    assert report["orphans"] == [] and passed(report), report


@pytest.mark.slow
@pytest.mark.netns
def test_a_cut_link_to_the_local_view_on_a_second_host_recovers() -> None:
    reason = netns.why_not()
    if reason is not None:
        pytest.skip(reason)
    report = run_chaos(faults=("link_cut:local_view",), recover_timeout_s=30.0, netns=True)
    if str(report["link_cut"]).startswith("skipped"):
        pytest.skip(str(report["link_cut"]))
    (cut,) = _recovered(report)
    assert cut["merged_roi_during_cut"] == 0, "the cut link let the far agent's ROI through"
    assert cut["recovery"]["recovered"] and cut["recovery"]["orphans"] == [], cut
    assert passed(report), report


def test_a_fault_is_kind_colon_agent() -> None:
    assert FaultPlan.parse("sigkill:wide_view") == FaultPlan("sigkill", "wide_view")
    for bad in ("sigkill", "explode:wide_view", ":wide_view"):
        with pytest.raises(ChaosError, match="KIND:AGENT"):
            FaultPlan.parse(bad)


def _fault(recovery_s: float | None, recovered: bool, **more: object) -> dict[str, object]:
    recovery = {"recovery_s": recovery_s, "recovered": recovered, "orphans": [], **more}
    return {"kind": "sigkill", "agent": "a", "time_s": 1.0, "recovery": recovery}


def test_the_report_takes_the_worst_recovery_and_fails_on_green_stale_or_orphans() -> None:
    faults = [
        _fault(1.5, True, base_stop_s=0.53),
        _fault(4.0, True, turned_stale=True, green_while_stale=0),
    ]
    report = summarise(faults, [], 60.0, 0, [1.0, 1.0, 1.0], "not asked for")
    assert report["max_recovery_s"] == 4.0 and report["max_base_stop_s"] == 0.53
    assert report["faults_injected"] == 2 and report["recovered"] == 2 and passed(report)
    green = [*faults, _fault(2.0, True, turned_stale=True, green_while_stale=3)]
    assert not passed(summarise(green, [], 60.0, 0, [1.0] * 3, ""))
    lost = [*faults, _fault(None, False)]
    assert not passed(summarise(lost, [], 60.0, 0, [1.0] * 3, ""))
    left = summarise(faults, [{"pid": 7, "ppid": 1, "cmdline": "x"}], 60.0, 0, [1.0] * 3, "")
    assert left["orphans"] and not passed(left)


def _chaos_seeing(commands: list[float], stopped_from: float) -> Chaos:
    """A chaos run's view (no team): commands at these sim times, the base stopped after."""
    seen = Observed()
    wall = 1000.0  # wall = 1000 + sim time here
    seen.commands["worker"] = [(wall + t, t) for t in commands]
    ticks = [round(i / 30, 4) for i in range(0, 120)]
    seen.bases["worker"] = [
        (wall + t, t, 0.0 if t >= stopped_from else 0.3, t >= stopped_from) for t in ticks
    ]
    running = SimpleNamespace(team=load_team_config())
    return Chaos(running, None, seen, 30.0)  # type: ignore[arg-type]


def test_the_base_stop_counts_from_the_last_command_before_the_gap() -> None:
    commands = [i / 10 for i in range(11)] + [2.5, 2.6]  # silent from 1.0 to 2.5
    chaos = _chaos_seeing(commands, stopped_from=1.5333)
    out = chaos.base_stop("worker", t0=1001.05, sim0=1.05, until=1002.0)
    assert out["base_stop_s"] == round(1.5333 - 1.0, 3) and out["base_stopped"]
    assert out["longest_command_gap_s"] == 1.5


def test_no_stop_is_asked_when_the_commander_is_back_within_the_deadman() -> None:
    commands = [i / 10 for i in range(11)] + [1.3, 1.4]  # a 0.3 s gap: under the 0.4 s deadman
    chaos = _chaos_seeing(commands, stopped_from=10.0)
    out = chaos.base_stop("worker", t0=1001.05, sim0=1.05, until=1001.6)
    assert out["base_stop_s"] is None and out["longest_command_gap_s"] == 0.3


def test_a_new_episode_in_the_gap_is_no_late_stop() -> None:
    chaos = _chaos_seeing([i / 10 for i in range(11)], stopped_from=10.0)
    rows = chaos.seen.bases["worker"]
    rows.extend((2000.0 + t, t, 0.3, False) for t in (0.0, 0.033, 7.0))  # sim time from 0
    out = chaos.base_stop("worker", t0=1001.05, sim0=1.05, until=1002.0)
    assert out["episode_reset"] and not out["base_stopped"] and out["base_stop_s"] is None


def test_a_wide_view_back_before_its_warning_expired_owes_no_stale() -> None:
    chaos = _chaos_seeing([0.0], stopped_from=10.0)
    # Fresh again half a second after the kill: within frame timeout + warning validity.
    assert chaos.stale_check(t0=1000.0, fresh_again=1000.5)["turned_stale"] is None
    # Gone for a minute with no warning at all: the last one expired, which is stale.
    late = chaos.stale_check(t0=1000.0, fresh_again=1060.0)
    assert late["turned_stale"] is True and late["green_while_stale"] == 0
