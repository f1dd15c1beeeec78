"""What each trained model is on disk, named without importing torch or gensim.

The launcher checks that a team's models are there before it starts anything
(an agent that imports torch for a second only to find no weights wastes the
start); the loaders read the same names.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from team.config import REPO_ROOT, ConfigError

# A network is `<name>.pt` (a torch state_dict) beside `<name>.json` (its model card).
NETWORK_SUFFIXES = (".pt", ".json")
# The situation model is a directory of its card and its arrays.
SITUATION_DIR = "situation"
SITUATION_CARD_FILE = "situation_model.json"
SITUATION_ARRAYS_FILE = "situation_lda.npz"


def resolve_model_dir(model_dir: str) -> Path:
    """A config's model directory; relative paths are from the repository's root."""
    path = Path(model_dir)
    return path if path.is_absolute() else REPO_ROOT / path


def make_command(model: str) -> str:
    """The command that makes `model` (`team train classifier` makes both classifiers)."""
    return f"team train {model.removesuffix('_local')}"


def check_model_files(model_dir: str, networks: Iterable[str], *, situation: bool = False) -> None:
    """Raise ConfigError naming every missing model file and the command that makes it."""
    root = resolve_model_dir(model_dir)
    missing: list[str] = []
    for name in networks:
        for suffix in NETWORK_SUFFIXES:
            path = root / f"{name}{suffix}"
            if not path.is_file():
                missing.append(f"{path} (make it with `{make_command(name)}`)")
    if situation:
        for file in (SITUATION_CARD_FILE, SITUATION_ARRAYS_FILE):
            path = root / SITUATION_DIR / file
            if not path.is_file():
                missing.append(f"{path} (make it with `{make_command('situation')}`)")
    if missing:
        raise ConfigError(f"model file missing: {'; '.join(missing)}")
