"""`team eval all`: every evaluation and benchmark of DESIGN §9, one JSON object.

Each part runs through its own entry (lab.entries) on the eval range, with the episode
counts below (sized so that the whole takes well under an hour on the shared 2-core machine;
`--quick` for a smoke run). A part that fails is there as null with the reason, and the table
lists it. `--report FILE.md` writes the README's "where the method stands"
table from the result (`report_table`), and every model card gets the scores measured here
(`lab.cards`), so that no figure is typed in by hand.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: Each part of the run: the evaluation it runs, the options that make it that part (always
#: given), and its size in a full run (episodes per scenario, or renders; `--quick` keeps the
#: evaluation's own smoke size instead).
PARTS: dict[str, tuple[str, dict[str, Any], dict[str, Any]]] = {
    "classifier": ("classifier", {}, {"scenes": 80}),
    "detector": ("detector", {}, {"scenes": 80}),  # every fifth without the robot
    "situation": ("situation", {}, {"episodes": 2}),  # x 5 scenarios
    "roi": ("roi", {}, {"episodes": 1}),  # x 5 scenarios, with the 15-subset ablation
    "viewpoint": ("viewpoint", {}, {"episodes": 1}),  # x 5, with the baselines and the bound
    # 1, 2 and 3 monitors on the same episodes, the wide view's ROI, each cut at 30 sim s
    "monitors": (
        "viewpoint",
        {"monitors": 3, "monitors_only": True},
        {"episodes": 1, "seconds": 30.0},
    ),
    "task": ("task", {}, {"episodes": 1}),  # x 5: the mode and the close view
}
#: The whole team on this machine for the end-to-end latency (s): measured, then warm-up.
E2E_S = {"full": (30.0, 20.0), "quick": (10.0, 10.0)}


def _parts(args: argparse.Namespace) -> dict[str, argparse.Namespace]:
    quick = bool(getattr(args, "quick", False))
    parts = {}
    for name, (what, fixed, size) in PARTS.items():
        part = argparse.Namespace(**vars(args))
        part.what = what
        part.report = None
        for key, value in {**fixed, **({} if quick else size)}.items():
            setattr(part, key, value)
        parts[name] = part
    return parts


def plan_all(args: argparse.Namespace) -> dict[str, list[int]]:
    """Every part's episodes and render seeds (all in the eval range)."""
    from lab import entries

    numbers: set[int] = set()
    for part in _parts(args).values():
        for values in entries.EVALUATIONS[part.what].planned(part).values():
            numbers.update(values)
    return {"eval": sorted(numbers)}


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def eval_all(args: argparse.Namespace) -> dict[str, Any]:
    from lab import entries

    started = time.perf_counter()
    out: dict[str, Any] = {}
    walls: dict[str, float] = {}
    for name, part in _parts(args).items():
        t0 = time.perf_counter()
        _log(f"eval all: {name} ...")
        fn: Callable[[argparse.Namespace], Any] = entries.import_object(
            entries.EVALUATIONS[part.what].run
        )
        out[name] = _guarded(name, fn, part)
        walls[name] = round(time.perf_counter() - t0, 1)
        _log(f"eval all: {name} done in {walls[name]} s")
    duration, warmup = E2E_S["quick" if args.quick else "full"]
    benches = {
        "bench_wide": bench_args("wide", frames=5 if args.quick else 20),
        "bench_local": bench_args("local"),
        "bench_bus": bench_args("bus", samples=50 if args.quick else 200),
        "end_to_end": bench_args(
            "e2e", duration=duration, warmup=warmup, config=getattr(args, "config", None)
        ),
    }
    for name, bench in benches.items():
        t0 = time.perf_counter()
        run: Callable[[argparse.Namespace], Any] = entries.import_object(
            entries.BENCHES[bench.bench].run
        )
        out[name] = _guarded(name, run, bench)
        walls[name] = round(time.perf_counter() - t0, 1)
    out["wall_s"] = {**walls, "total": round(time.perf_counter() - started, 1)}
    out["quick"] = bool(args.quick)
    if not args.quick:
        from lab import cards

        cards.record(out)
    if getattr(args, "report", None):
        Path(args.report).write_text(report_table(out))
        _log(f"eval all: wrote {args.report}")
    return out


def bench_args(what: str, **given: Any) -> argparse.Namespace:
    """`team bench WHAT`'s arguments exactly as the CLI gives them, `given` instead of the
    defaults: a bench that grows an option cannot leave eval all behind."""
    from team.cli import build_parser

    args = build_parser().parse_args(["bench", what])
    for key, value in given.items():
        if not hasattr(args, key):
            raise AttributeError(f"team bench {what} has no option {key!r}")
        setattr(args, key, value)
    return args


def _guarded(name: str, fn: Callable[[argparse.Namespace], Any], args: argparse.Namespace) -> Any:
    """One part's result; a part that fails is reported as such and the others still run
    (bad input, checked before anything runs, stops the whole command instead)."""
    try:
        return fn(args)
    except Exception as exc:  # the JSON says which part failed and why
        _log(f"eval all: {name} failed: {type(exc).__name__}: {exc}")
        return {"value": None, "reason": f"failed: {type(exc).__name__}: {exc}"}


# --- the README's table -------------------------------------------------------------------


def _f(value: Any, digits: int = 2) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _get(d: Any, *path: str) -> Any:
    for key in path:
        if not isinstance(d, dict) or key not in d:
            return None
        d = d[key]
    return d


def report_table(result: dict[str, Any]) -> str:
    """DESIGN §9's table with the figures of one `team eval all` run (markdown)."""
    r = result
    c, d, s, roi, v, team, task, e2e = (
        r.get(k) or {}
        for k in (
            "classifier",
            "detector",
            "situation",
            "roi",
            "viewpoint",
            "monitors",
            "task",
            "end_to_end",
        )
    )
    sizes = _get(team, "monitors") or {}
    situations = ("transportation", "avoidance", "collision")
    warn = _get(s, "warning") or {}
    by_site = warn.get("collision_episodes_warned_1s_by_site") or {}
    local = _get(v, "local") or {}
    panel = " / ".join(_f(x) for x in (roi.get("P_by_annotator") or {}).values())
    rows = [
        (
            "classifier top-1 / top-3 (missed objects count as errors)",
            f"{_f(c.get('top1'), 3)} / {_f(c.get('top3'), 3)}",
            "≥ 0.95 / ≥ 0.99",
        ),
        (
            "unknown objects rejected / learned objects rejected",
            f"{_f(c.get('unknown_rejected'), 3)} / {_f(c.get('learned_rejected'), 3)}",
            "≥ 0.80 / ≤ 0.05",
        ),
        (
            "robot detector IoU / mAP@0.5, published box (detector's own box), "
            f"{_f(d.get('robot_free_images'))} of {_f(d.get('n_images'))} images robot-free",
            f"{_f(d.get('mean_iou'), 3)} / {_f(d.get('map50'), 3)} "
            f"({_f(d.get('raw_mean_iou'), 3)} / {_f(d.get('raw_map50'), 3)})",
            "≥ 0.90 / ≥ 0.95",
        ),
        (
            "ROI agreement P, mean of the panel (near / task / plan); the paper's model",
            f"{_f(roi.get('P'))} ({panel}); {_f(roi.get('P_paper_model'))}",
            "mean ≥ 0.90, each ≥ 0.85",
        ),
        (
            "false ROI members per frame; P fed ground truth",
            f"{_f(roi.get('false_members_per_frame'))}; {_f(roi.get('P_truth_inputs'))}",
            "—",
        ),
        (
            "situation CR (" + " / ".join(situations) + "), situation frames",
            " / ".join(_f(_get(s, x, "CR")) for x in situations),
            "≥ 0.95",
        ),
        (
            "situation AP (" + " / ".join(situations) + ")",
            " / ".join(_f(_get(s, x, "AP")) for x in situations),
            "≥ 0.85",
        ),
        ("standing frames green", _f(s.get("standing_green")), "≥ 0.95"),
        (
            "collision red ≥ 1 s before contact (learned / unlearned site)",
            f"{_f(by_site.get('learned'))} / {_f(by_site.get('unlearned'))}",
            "≥ 0.95",
        ),
        ("red frames in transport", _f(warn.get("red_frames_in_transport"), 3), "≤ 0.03"),
        (
            f"local view: every `task` member seen whole, after the first 3 s "
            f"(first 3 s) [roi: {v.get('roi_source')}]",
            f"{_f(local.get('visible_all_frac'))} ({_f(local.get('first_3s_visible_all_frac'))})",
            "≥ 0.90",
        ),
        (
            "baselines: fixed corners / follow-behind",
            f"{_f(_get(v, 'fixed_corners', 'visible_all_frac'))} / "
            f"{_f(_get(v, 'follow_behind', 'visible_all_frac'))}",
            "below the local view",
        ),
        (
            "upper bound for a base of its speed and acceleration; local view's ratio to it",
            f"{_f(_get(v, 'upper_bound', 'visible_all_frac'))}; "
            f"{_f(v.get('local_over_upper_bound'))}",
            "ratio ≥ 0.95",
        ),
        (
            "ROI the local view published seen whole (phantom members are misses)",
            _f(_get(v, "published_roi", "visible_all_frac")),
            "—",
        ),
        (
            "motion: jerk RMS / switches per minute / least clearance",
            f"{_f(local.get('jerk_rms'))} m/s³ / {_f(local.get('switches_per_min'), 1)} / "
            f"{_f(local.get('min_clearance_m'), 3)} m",
            "≤ 1.5 / ≤ 6 / ≥ 0.3",
        ),
        (
            "local views, 1 / 2 / 3 monitors: every `task` member seen whole by at least one "
            f"(first {PARTS['monitors'][2]['seconds']:g} s of each episode, after "
            "its first 3 s) [roi: " + _f(team.get("roi_source")) + "]",
            " / ".join(_f(_get(sizes, n, "covered_frac")) for n in ("1", "2", "3")),
            "≥ 0.97 with 3",
        ),
        (
            "main monitor alone, 1 / 2 / 3 monitors; least free distance between two monitors",
            " / ".join(_f(_get(sizes, n, "main_visible_all_frac")) for n in ("1", "2", "3"))
            + f"; {_f(_get(sizes, '3', 'min_monitor_distance_m'))} m",
            "above 1's with 3; ≥ 0.3 m",
        ),
        (
            "task mode right (transitions within 0.5 s)",
            _f(_get(task, "mode_accuracy", "all")),
            "≥ 0.95",
        ),
        (
            "manipulation frames: end effector, held object and target seen whole by the main "
            "monitor (fixed corners / follow-behind)",
            f"{_f(task.get('manipulation_seen_frac'))} "
            f"({_f(_get(task, 'fixed_corners', 'manipulation_seen_frac'))} / "
            f"{_f(_get(task, 'follow_behind', 'manipulation_seen_frac'))})",
            "≥ 0.90",
        ),
        (
            "close view: jerk RMS / target switches while the mode holds",
            f"{_f(_get(task, 'close_view', 'jerk_rms'))} m/s³ / "
            f"{_f(_get(task, 'close_view', 'switches'))}",
            "≤ 1.5 / 0",
        ),
        (
            "end to end, whole team on this machine: camera stamp → warning p50 / p99",
            f"{_f(e2e.get('p50_ms'), 1)} / {_f(e2e.get('p99_ms'), 1)} ms",
            "≤ 50 / 100 ms",
        ),
        (
            "wide-view pipeline, 640×480, 20 objects, one core; 50 objects over 5",
            f"{_f(_get(r, 'bench_wide', '20', 'median_ms'), 1)} ms; "
            f"{_f(_get(r, 'bench_wide', 'ratio_50_over_5'))}×",
            "≤ 20 ms; ≤ 2×",
        ),
        (
            "bus, typed over raw zenoh (64 B / 4 kB)",
            _bus(r.get("bench_bus")),
            "≤ 1.2×",
        ),
    ]
    lines = [
        "| what | now | target |",
        "|---|---|---|",
        *[f"| {what} | {now} | {target} |" for what, now, target in rows],
    ]
    failed = [
        f"- `{name}`: {part['reason']}"
        for name, part in r.items()
        if isinstance(part, dict) and part.get("value", 0) is None and "reason" in part
    ]
    if failed:
        lines += ["", "Parts that did not run to the end (their rows say —):", *failed]
    wall = _get(r, "wall_s", "total")
    footer = (
        f"\nWritten by `team eval all --json --report` (eval range of lab.seeds; "
        f"{_f(wall / 60 if wall else None, 0)} min on this machine).\n"
    )
    return "\n".join(lines) + "\n" + footer


def _bus(bench: Any) -> str:
    targets = _get(bench, "targets") or {}
    parts = [
        f"{key.removesuffix('_p50_ratio').replace('_', ' ')} {_f(t.get('value'))}×"
        for key, t in targets.items()
        if key.endswith("_p50_ratio")
    ]
    return ", ".join(parts) or "—"
