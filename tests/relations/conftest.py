"""Fixtures for the relations tests: one WordNet per test session, in a private cache."""

from __future__ import annotations

import pytest

from agents.relations.wordnet import WordNet, load_wordnet


@pytest.fixture(scope="session")
def wordnet(tmp_path_factory: pytest.TempPathFactory) -> WordNet:
    # A fresh cache per session exercises the CRLF → LF preparation each run instead of
    # trusting a copy some earlier version left in ~/.cache.
    return load_wordnet(tmp_path_factory.mktemp("gestalt-team-cache"))
