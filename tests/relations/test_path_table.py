"""The path-length table that lets a monitor start without loading WordNet."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from agents.relations import path_table, semantic
from agents.relations.wordnet import WordNet


@pytest.fixture(autouse=True)
def fresh_known(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(semantic, "KNOWN_PATH_LENGTHS", {})


def test_missing_pairs_are_computed_with_wordnet_and_written(
    tmp_path: Path, wordnet: WordNet, monkeypatch: pytest.MonkeyPatch
) -> None:
    loads: list[Path | None] = []

    def load(cache_dir: Path | None = None) -> WordNet:
        loads.append(cache_dir)
        return wordnet

    monkeypatch.setattr(path_table, "load_wordnet", load)
    computed = path_table.warm_path_lengths(
        ["Valve", "pipe", "unknown"], ["hand tool"], cache_dir=tmp_path
    )
    assert computed == 2  # valve and pipe against hand_tool; unknown never has a relation
    assert loads == [tmp_path]
    table = path_table.read_table(path_table.table_path(tmp_path))
    # DESIGN §5's worked example: len(hand_tool, valve) = 5
    assert table[("hand_tool", "valve")] == 5
    assert table[("hand_tool", "pipe")] == semantic.wordnet_path_length(
        "pipe", "hand_tool", wordnet=wordnet
    )
    # known now without WordNet, and equal to what WordNet gives
    assert semantic.semantic_similarity("valve", "hand_tool") == semantic.semantic_similarity(
        "valve", "hand_tool", wordnet=wordnet
    )
    # a second warm-up finds everything on disk and loads nothing
    assert path_table.warm_path_lengths(["valve", "pipe"], ["hand_tool"], cache_dir=tmp_path) == 0
    assert loads == [tmp_path]


def test_a_damaged_table_is_rebuilt(
    tmp_path: Path, wordnet: WordNet, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(path_table, "load_wordnet", lambda cache_dir=None: wordnet)
    path = path_table.table_path(tmp_path)
    path.write_text('{"format": 1, "wordnet": "3.0", "path_lengths": {"hand_tool|valve": -3}}')
    assert path_table.read_table(path) == {}
    assert path_table.warm_path_lengths(["valve"], ["hand_tool"], cache_dir=tmp_path) == 1
    assert path_table.read_table(path) == {("hand_tool", "valve"): 5}


def test_a_monitor_starts_from_the_table_without_nltk(tmp_path: Path) -> None:
    # The table alone, written by hand: a fresh process computes E_s from it and never
    # imports nltk. sim(len 5) = 1 - exp(-(ln(5/40)/R_s)^2), about 0.72 (DESIGN §5).
    path = path_table.table_path(tmp_path)
    path.write_text(json.dumps({"format": 1, "wordnet": "3.0", "path_lengths": {"pipe|valve": 5}}))
    code = (
        "import sys; from pathlib import Path\n"
        "from agents.relations.path_table import warm_path_lengths\n"
        "from agents.relations.semantic import expected_semantic_relation as es\n"
        f"assert warm_path_lengths(['valve'], ['pipe'], cache_dir=Path({str(tmp_path)!r})) == 0\n"
        "print(round(es([('valve', 1.0)], ['pipe']), 4), 'nltk' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    ).stdout.split()
    assert out == [str(round(semantic.similarity_from_path_length(5), 4)), "False"]
    assert 0.71 < float(out[0]) < 0.73
