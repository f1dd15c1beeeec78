"""Every `team train|tune|eval|bench WHAT`: its function, the episodes it plays, its range.

The `team` CLI dispatches here lazily, by name (`run`), so that `team --help` stays fast and
nothing at run time imports the lab. Each entry names the function that does it and, if it
plays simulator episodes or renders random scenes, the function that plans them
(`plan(args) -> {range name: numbers}`), which the entry itself calls: a test walks every
entry and checks that its numbers stay in the ranges of lab.seeds it may use (train and
tune for training, tune for tuning, eval for evaluations and benchmarks).

Bad input — episodes outside the range, a missing model, an unknown scenario — ends the
command with one line naming what is wrong (`EntryError`), never a traceback.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from team.config import import_object

Plan = dict[str, list[int]]


class EntryError(Exception):
    """What a person can fix about a train, tune, eval or bench request, in one line."""


@dataclass(frozen=True, slots=True)
class Entry:
    run: str  # "module:function", called with the parsed arguments
    plan: str | None  # "module:function" -> Plan; None: no episodes nor renders
    help: str

    def planned(self, args: argparse.Namespace) -> Plan:
        if self.plan is None:
            return {}
        plan: Plan = import_object(self.plan)(args)
        return plan


TRAINERS: dict[str, Entry] = {
    "classifier": Entry(
        "lab.perception:train_classifier_task", "lab.perception:plan_train", "both classifiers"
    ),
    "detector": Entry(
        "lab.perception:train_detector_task", "lab.perception:plan_train", "the robot detector"
    ),
    "open-set": Entry(
        "lab.perception:refit_open_set_task",
        "lab.perception:plan_refit",
        "the classifiers' open-set densities only",
    ),
    "situation": Entry(
        "lab.eval.situation:train_situation",
        "lab.eval.situation:plan_train",
        "the LDA situation model",
    ),
}
EVALUATIONS: dict[str, Entry] = {
    "classifier": Entry(
        "lab.perception:eval_classifier_task", "lab.perception:plan_eval", "top-1/top-3, open set"
    ),
    "detector": Entry(
        "lab.perception:eval_detector_task", "lab.perception:plan_eval", "IoU, mAP@0.5"
    ),
    "tracking": Entry(
        "lab.perception:eval_tracking_task", "lab.perception:plan_tracking", "tracks vs truth"
    ),
    "situation": Entry(
        "lab.eval.situation:eval_situation", "lab.eval.situation:plan_eval", "CR, AP, warnings"
    ),
    "roi": Entry("lab.eval.roi:eval_roi", "lab.eval.roi:plan_eval", "P per annotator"),
    "viewpoint": Entry(
        "lab.eval.viewpoint:eval_viewpoint",
        "lab.eval.viewpoint:plan_eval",
        "the local view, baselines, the bound",
    ),
    "task": Entry(
        "lab.eval.task:eval_task",
        "lab.eval.task:plan_eval",
        "task mode accuracy, the close view while manipulating",
    ),
    "all": Entry("lab.eval.all:eval_all", "lab.eval.all:plan_all", "every figure of DESIGN §9"),
}
#: `team tune WHAT`: the evaluation on the tune range, for any parameter search (`--set`).
TUNERS: dict[str, Entry] = {
    **{name: EVALUATIONS[name] for name in ("roi", "situation", "viewpoint")},
    "classifier": Entry(
        "lab.eval.classifier_tune:tune_classifier",
        "lab.eval.classifier_tune:plan_tune",
        "the wide classifier's open-set thresholds (--write: into its card)",
    ),
}
BENCHES: dict[str, Entry] = {
    "bus": Entry("lab.entries:bench_bus", None, "typed bus against raw zenoh"),
    "e2e": Entry("lab.entries:bench_e2e", None, "camera stamp -> warning, whole team"),
    "wide": Entry("lab.entries:bench_wide", None, "wide-view perception per frame"),
    "local": Entry("lab.entries:bench_local", "lab.entries:plan_bench_local", "local view step"),
    "sim": Entry("lab.entries:bench_sim", "lab.entries:plan_bench_sim", "simulator renders"),
    "team": Entry("lab.entries:bench_team", None, "the whole team: CPU, rates, latency"),
}
TABLES: dict[str, dict[str, Entry]] = {
    "train": TRAINERS,
    "tune": TUNERS,
    "eval": EVALUATIONS,
    "bench": BENCHES,
}
#: The seed ranges each command may draw from (lab.seeds).
ALLOWED_RANGES: dict[str, frozenset[str]] = {
    "train": frozenset({"train", "tune"}),
    "tune": frozenset({"tune"}),
    "eval": frozenset({"eval"}),
    "bench": frozenset({"eval"}),
}


def check_scenario(args: argparse.Namespace) -> None:
    """An unknown `--scenario` is refused before anything runs."""
    from agents.worker_sim.scenario import SCENARIOS

    name = getattr(args, "scenario", None)
    if name and name not in SCENARIOS:
        raise EntryError(f"unknown scenario {name!r} (known: {', '.join(sorted(SCENARIOS))})")


def run(command: str, what: str, args: argparse.Namespace) -> Any:
    """Do `team COMMAND WHAT`; raises EntryError with one line for bad input."""
    from agents.perception.weights import WeightsError
    from agents.situation.model import SituationModelError
    from agents.worker_sim.scenario import ScenarioError
    from lab.seeds import SeedError

    entry = TABLES[command][what]
    args.purpose = "tune" if command == "tune" else getattr(args, "purpose", "eval")
    try:
        check_scenario(args)
        entry.planned(args)  # the seeds are checked before anything renders
        fn: Callable[[argparse.Namespace], Any] = import_object(entry.run)
        return fn(args)
    except EntryError as exc:
        text = str(exc)
        raise EntryError(
            text if text.startswith("team ") else f"team {command} {what}: {text}"
        ) from None
    except (SeedError, ScenarioError, WeightsError, SituationModelError) as exc:
        raise EntryError(f"team {command} {what}: {exc}") from None
    except FileNotFoundError as exc:
        raise EntryError(f"team {command} {what}: missing file: {exc}") from None


# --- benchmarks: the CLI's arguments to the bench modules ---------------------------------


def bench_bus(args: argparse.Namespace) -> dict[str, Any]:
    from lab.bench.bus import bench_bus as measure

    return measure(
        samples=args.samples,
        shared_memory=not args.no_shm,
        repeat=args.repeat,
        security=args.security,
    )


def bench_e2e(args: argparse.Namespace) -> dict[str, Any]:
    from lab.bench.bus import bench_e2e as measure

    return measure(duration_s=args.duration, warmup_s=args.warmup, config=args.config)


def bench_wide(args: argparse.Namespace) -> dict[str, Any]:
    from lab.bench.wide import run as measure

    result = dict(measure(args.objects, args.width, args.frames))
    times = {n: result[str(n)]["median_ms"] for n in args.objects}  # type: ignore[index]
    if 5 in times and 50 in times:
        result["ratio_50_over_5"] = round(times[50] / times[5], 2)
    return result


def plan_bench_local(args: argparse.Namespace) -> Plan:
    from lab import seeds

    return {"eval": [seeds.EVAL.first]}


def bench_local(args: argparse.Namespace) -> dict[str, Any]:
    from lab.bench.local import bench

    return dict(bench(repeat=args.repeat, episode=plan_bench_local(args)["eval"][0]))


def plan_bench_sim(args: argparse.Namespace) -> Plan:
    from lab import seeds

    return {"eval": [seeds.EVAL.first]}


def bench_sim(args: argparse.Namespace) -> dict[str, Any]:
    from lab.bench.sim import bench

    return dict(bench(repeat=args.repeat, episode=plan_bench_sim(args)["eval"][0]))


def bench_team(args: argparse.Namespace) -> dict[str, Any]:
    from lab.bench.team import bench_team as measure

    return measure(
        duration_s=args.duration,
        warmup_s=args.warmup,
        config=args.config,
        overrides=tuple(args.set),
    )


# --- endurance: `team chaos` and `team soak` (exit codes of their own) ---------------------


def endurance(command: str, args: argparse.Namespace) -> tuple[dict[str, Any], int]:
    """Run `team chaos` or `team soak`; the report and the exit code (chaos: 0 if passed)."""
    if command == "soak":
        from lab.soak import run_soak

        return run_soak(duration_s=args.duration, every_s=args.every, config=args.config), 0
    from lab.chaos import ChaosError, passed, run_chaos

    try:
        report = run_chaos(
            duration_s=args.duration,
            every_s=args.every,
            seed=args.seed,
            config=args.config,
            faults=tuple(args.fault),
            netns=not args.no_netns,
        )
    except ChaosError as exc:
        raise EntryError(f"team chaos: {exc}") from None
    return report, 0 if passed(report) else 1
