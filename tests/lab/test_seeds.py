"""The one seed policy: disjoint ranges, and every train, tune, eval and bench entry in its own."""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import pytest

from lab import entries, seeds


def test_the_ranges_never_overlap() -> None:
    for a, b in itertools.combinations(seeds.RANGES, 2):
        assert a.first + a.size <= b.first or b.first + b.size <= a.first
    assert seeds.range_of(5) is seeds.TRAIN
    assert seeds.range_of(seeds.TUNE.first + 3) is seeds.TUNE
    assert seeds.range_of(seeds.EVAL.first + seeds.EVAL.size) is None
    assert seeds.EVAL.episodes(3, 2) == [20_002, 20_003, 20_004]


def test_a_request_that_leaves_its_range_is_refused() -> None:
    with pytest.raises(seeds.SeedError, match="eval range"):
        seeds.EVAL.episodes(10, seeds.RANGE_SIZE - 5)
    with pytest.raises(seeds.SeedError):
        seeds.TRAIN.episodes(1, -1)


def _variants() -> list[argparse.Namespace]:
    base = {"seed": None, "quick": False, "scenario": None, "episodes": None, "out": None}
    return [
        argparse.Namespace(**base),
        argparse.Namespace(**{**base, "quick": True}),
        argparse.Namespace(**{**base, "seed": 7}),
        argparse.Namespace(**{**base, "seed": 3, "episodes": 4, "scenario": "collision"}),
    ]


#: Entries that play no simulator episode and render no random scene (bus and team benches,
#: the wide bench's analytic frames).
NO_EPISODES = {("bench", "bus"), ("bench", "e2e"), ("bench", "wide")}


@pytest.mark.parametrize(
    ("command", "what"),
    [(command, what) for command, table in entries.TABLES.items() for what in table],
)
def test_every_entry_stays_in_its_range(command: str, what: str) -> None:
    entry = entries.TABLES[command][what]
    if entry.plan is None:
        assert (command, what) in NO_EPISODES
        return
    allowed = entries.ALLOWED_RANGES[command]
    planned = 0
    for args in _variants():
        args.purpose = "tune" if command == "tune" else "eval"
        try:
            plan = entry.planned(args)
        except entries.EntryError:  # e.g. training the situations on one scenario
            continue
        planned += 1
        numbers = [n for values in plan.values() for n in values]
        assert numbers, f"{command} {what} plans nothing"
        for name, values in plan.items():
            by_name = {r.name: r for r in seeds.RANGES}
            # a range's name, or a scenario's: then the range is the command's own
            ranges = [by_name[name]] if name in by_name else [by_name[n] for n in allowed]
            for number in values:
                found = seeds.range_of(number)
                assert found is not None and found in ranges, (command, what, name, number)
                assert found.name in allowed, (command, what, found.name)
    assert planned


def test_tuning_sees_the_tune_range_only() -> None:
    args = argparse.Namespace(seed=None, quick=False, scenario=None, episodes=2, purpose="tune")
    for what in entries.TUNERS:
        plan = entries.TUNERS[what].planned(args)
        assert all(n in seeds.TUNE for values in plan.values() for n in values)


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["eval", "roi", "--seed", "9999", "--episodes", "4"], "do not fit"),
        (["eval", "situation", "--scenario", "nowhere"], "unknown scenario 'nowhere'"),
        (["eval", "viewpoint", "--out", "{empty}", "--scenario", "collision"], "is missing"),
    ],
)
def test_bad_input_ends_in_one_line_and_a_non_zero_exit(
    argv: list[str], says: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from team.cli import main

    code = main([a.replace("{empty}", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and says in err[0] and err[0].startswith(f"team {argv[0]} {argv[1]}:")
