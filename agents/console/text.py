"""The console's text panels as markdown, and the warning level the operator must see.

Pure functions of messages (and the wall clock handed in): no rerun, no bus.
"""

from __future__ import annotations

from collections.abc import Mapping

from team.messages import (
    AgentStatus,
    DangerWarning,
    MergedRoi,
    RoiProposal,
    SituationReport,
    TaskEstimate,
    Viewpoint,
    WarningLevel,
    WorkerState,
)

# Markdown has no colour; these glyphs carry it into the text panels.
LEVEL_GLYPH = {
    WarningLevel.GREEN: "🟢",
    WarningLevel.YELLOW: "🟡",
    WarningLevel.RED: "🔴",
    WarningLevel.STALE: "🟣",
}


def effective_level(warning: DangerWarning | None, now_wall: float) -> WarningLevel:
    """The level to show: a warning past its expiry, or none at all, is stale (DESIGN §6)."""
    if warning is None or now_wall > warning.expires_wall:
        return WarningLevel.STALE
    return warning.level


def warning_markdown(warning: DangerWarning | None, now_wall: float) -> str:
    level = effective_level(warning, now_wall)
    head = f"# {LEVEL_GLYPH[level]} {level.value.upper()}"
    if warning is None:
        return f"{head}\n\nNo warning received yet: the wide view is not running or not heard."
    lines = [head, ""]
    if level is WarningLevel.STALE:
        age = now_wall - warning.expires_wall
        lines += [
            f"No fresh warning for {age:.1f} s past its expiry "
            f"(last: {warning.level.value}, stamp {warning.stamp:.2f} s).",
            "",
        ]
    if warning.sentence:
        lines += [f"**{_escape(warning.sentence)}**", ""]
    lines.append(f"θ_danger = {warning.theta_danger:.2f} · sim time {warning.stamp:.2f} s")
    if warning.dangerous:
        lines += [
            "",
            "| object | θ collision | time to contact | why |",
            "|---|---|---|---|",
        ]
        for obj in warning.dangerous:
            lines.append(
                f"| #{obj.id} {_escape(obj.name)} | {obj.theta_collision:.2f} | "
                f"{_time_to_contact(obj.time_to_contact)} | {_escape(obj.sentence)} |"
            )
    return "\n".join(lines)


def _time_to_contact(seconds: float | None) -> str:
    """The wide view's estimate, or a dash when the robot is not closing in on the object."""
    return "-" if seconds is None else f"{seconds:.1f} s"


def roi_markdown(proposal: RoiProposal) -> str:
    lines = [
        f"## ROI #{proposal.roi_seq} · T = {proposal.threshold:.3f}",
        f"sim time {proposal.stamp:.2f} s · {len(proposal.members)} in, {len(proposal.others)} out",
        "",
        "| object | E | E_g | E_s | CF | D | Φ |",
        "|---|---|---|---|---|---|---|",
    ]
    for m in sorted(proposal.members, key=lambda m: -m.relation.value):
        r = m.relation
        lines.append(
            f"| #{m.id} {_escape(m.name)} | **{r.value:.3f}** | {r.geometric:.3f} | "
            f"{r.semantic:.3f} | {'yes' if r.common_fate else '-'} | {r.proximity:.3f} | "
            f"{r.continuity:.3f} |"
        )
    if proposal.others:
        outside = ", ".join(f"#{o.id} ({o.value:.2f})" for o in proposal.others)
        lines += ["", f"outside: {outside}"]
    return "\n".join(lines)


def merged_markdown(merged: MergedRoi) -> str:
    based = f"ROI #{merged.based_on}" if merged.based_on >= 0 else "its own ROI"
    lines = [
        f"## merged ROI · mode {merged.mode} · based on {based}",
        f"T = {merged.threshold:.3f} · sim time {merged.stamp:.2f} s",
        "",
        "| object | E | seen by |",
        "|---|---|---|",
    ]
    for m in sorted(merged.members, key=lambda m: -m.value):
        lines.append(f"| #{m.id} {_escape(m.name)} | {m.value:.3f} | {m.source} |")
    return "\n".join(lines)


def situation_markdown(report: SituationReport) -> str:
    lines = [f"## situation · sim time {report.stamp:.2f} s", ""]
    if not report.entries:
        return "\n".join([*lines, "No object near the robot."])
    situations = sorted({k for e in report.entries for k in e.theta})
    lines += [
        "| object | sentence | " + " | ".join(f"θ {s}" for s in situations) + " |",
        "|---|---|" + "---|" * len(situations),
    ]
    for e in report.entries:
        thetas = " | ".join(f"{e.theta.get(s, 0.0):.2f}" for s in situations)
        lines.append(f"| #{e.id} {_escape(e.name)} | {_escape(e.sentence)} | {thetas} |")
    return "\n".join(lines)


def task_markdown(task: TaskEstimate) -> str:
    """The task mode (DESIGN §7), since when, the gripper and what the robot works on."""
    lines = [f"## task · {task.mode.value} since {task.since:.2f} s (sim time {task.stamp:.2f} s)"]
    if task.end_effector is not None:
        x, y, z = task.end_effector
        lines.append(f"end effector x {x:.2f} m, y {y:.2f} m, height {z:.2f} m")
    lines += [f"- #{o.id} {o.role}" for o in task.objects]
    return "\n".join(lines)


def viewpoint_markdown(viewpoint: Viewpoint) -> str:
    x, y, yaw = viewpoint.target
    lines = [
        f"## viewpoint · mode {viewpoint.mode}",
        f"target x {x:.2f} m, y {y:.2f} m, yaw {yaw:.2f} rad · score {viewpoint.score:.3f}",
        "",
        "| term | value |",
        "|---|---|",
    ]
    lines += [f"| {_escape(k)} | {v:.3f} |" for k, v in sorted(viewpoint.breakdown.items())]
    lines.append(f"\n{len(viewpoint.candidates)} candidates")
    return "\n".join(lines)


def worker_markdown(state: WorkerState) -> str:
    x, y, yaw = state.pose
    vx, vy, wz = state.velocity
    arm = ", ".join(f"{q:.2f}" for q in state.arm) or "-"
    flags = []
    if state.holding:
        flags.append("holding an object")
    if state.deadman_stopped:
        flags.append("**stopped by the deadman** (no fresh command)")
    return "\n".join(
        [
            f"## working robot · sim time {state.stamp:.2f} s",
            f"pose x {x:.2f} m, y {y:.2f} m, yaw {yaw:.2f} rad",
            f"velocity vx {vx:.2f}, vy {vy:.2f} m/s, wz {wz:.2f} rad/s",
            f"arm [{arm}] rad · gripper {state.gripper:.2f}",
            f"rejected commands {state.rejected_commands}",
            *(f"- {f}" for f in flags),
        ]
    )


def status_markdown(statuses: Mapping[str, AgentStatus]) -> str:
    if not statuses:
        return "## agents\n\nNo agent answered the status query."
    lines = [
        "## agents",
        "",
        "| agent | kind | state | host / pid | uptime | out /s | in /s | dropped | info |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in sorted(statuses):
        s = statuses[name]
        out_rate = sum(v for k, v in s.rates_hz.items() if k.startswith("out:"))
        in_rate = sum(v for k, v in s.rates_hz.items() if k.startswith("in:"))
        dropped = s.counters.get("dropped", 0)
        info = ", ".join(f"{k}={v}" for k, v in sorted(s.info.items()))
        lines.append(
            f"| {_escape(name)} | {_escape(s.kind)} | {s.state} | {_escape(s.host)} / {s.pid} | "
            f"{s.uptime_s:.0f} s | {out_rate:.1f} | {in_rate:.1f} | {dropped} | {_escape(info)} |"
        )
    return "\n".join(lines)


def _escape(text: str) -> str:
    # A '|' in a name or sentence would split a table cell; newlines would end the row.
    return text.replace("|", "\\|").replace("\n", " ")
