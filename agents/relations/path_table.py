"""WordNet path lengths between the names a monitor uses, kept on disk, so it starts without nltk.

nltk indexes WordNet 3.0 in seconds when the machine is idle and in tens of seconds when it is
busy, and a monitor only ever asks for pairs of its classifier's classes and the tool names.
`warm_path_lengths` makes those pairs known to `semantic` before the loop starts: from the
table `<cache_dir>/wordnet-3.0-path-lengths.json` when it holds them all, else by loading
WordNet once, computing the missing pairs with the very function `semantic` uses, and
writing the table back (atomically: agents starting together may race). The table is a pure
function of WordNet 3.0, so it never goes stale; a damaged one is rebuilt. A name that
arrives later and is not in it still gets WordNet, loaded then.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Final

from agents.relations import semantic
from agents.relations.wordnet import WORDNET_VERSION, default_cache_dir, load_wordnet

#: Bump when the file's layout changes; an old table is then rebuilt.
TABLE_FORMAT: Final = 1


def table_path(cache_dir: Path | None = None) -> Path:
    base = (cache_dir if cache_dir is not None else default_cache_dir()).expanduser()
    return base / f"wordnet-{WORDNET_VERSION}-path-lengths.json"


def pairs_of(names: Iterable[str], tools: Iterable[str]) -> set[tuple[str, str]]:
    """The (sorted, normalised) pairs E_s can ask for: every name against every tool."""
    tool_list = [semantic.normalise_name(t) for t in tools]
    pairs = set()
    for name in names:
        a = semantic.normalise_name(name)
        for b in tool_list:
            if semantic.UNKNOWN not in (a, b) and a and b:
                first, second = sorted((a, b))
                pairs.add((first, second))
    return pairs


def read_table(path: Path) -> dict[tuple[str, str], int | None]:
    """The table on disk; empty when missing, of another format or damaged."""
    try:
        raw = json.loads(path.read_text())
        if raw.get("format") != TABLE_FORMAT or raw.get("wordnet") != WORDNET_VERSION:
            return {}
        table: dict[tuple[str, str], int | None] = {}
        for key, length in raw["path_lengths"].items():
            a, b = key.split("|")
            if length is not None and (not isinstance(length, int) or length < 0):
                return {}
            table[(a, b)] = length
        return table
    except (OSError, ValueError, KeyError, AttributeError, TypeError):
        return {}


def write_table(path: Path, table: dict[tuple[str, str], int | None]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    body = {
        "format": TABLE_FORMAT,
        "wordnet": WORDNET_VERSION,
        "path_lengths": {f"{a}|{b}": n for (a, b), n in sorted(table.items())},
    }
    fd, staging = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as out:
            json.dump(body, out, indent=0)
        os.replace(staging, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(staging)


def warm_path_lengths(
    names: Iterable[str], tools: Iterable[str], *, cache_dir: Path | None = None
) -> int:
    """Make every name-tool pair known to `semantic`; the number computed with WordNet now.

    Raises WordNetUnavailable only when a pair is missing from the table and WordNet cannot
    be loaded to compute it.
    """
    wanted = pairs_of(names, tools)
    path = table_path(cache_dir)
    table = read_table(path)
    missing = sorted(wanted - table.keys())
    if missing:
        wordnet = load_wordnet(cache_dir)
        for a, b in missing:
            table[(a, b)] = semantic.wordnet_path_length(a, b, wordnet=wordnet)
        with contextlib.suppress(OSError):  # a read-only home still runs, just slower
            write_table(path, table)
    semantic.KNOWN_PATH_LENGTHS.update({pair: table[pair] for pair in wanted})
    return len(missing)
