"""Saving and loading the networks' weights with their model cards.

A model is two files under `models/`: `<name>.pt` (a torch state_dict, loaded
with `weights_only=True`, never a pickle of code) and `<name>.json` (the model
card: architecture hyper-parameters, classes, data size, seed, epochs, scores).
A missing or unreadable file raises `WeightsError` naming the path, the reason
and the command that makes it; an agent refuses to start on it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from team.config import ConfigError

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_MODEL_DIR = REPO_ROOT / "models"


class WeightsError(ConfigError, RuntimeError):
    """A weight file or model card that cannot be used; the text says how to make it.

    A ConfigError: restarting the agent cannot make the file appear.
    """


def remedy(name: str) -> str:
    command = name.removesuffix("_local")  # `team train classifier` makes both classifiers
    return f"make it with `team train {command}` (writes models/{name}.pt and models/{name}.json)"


def load_card(model_dir: Path, name: str) -> dict[str, Any]:
    path = Path(model_dir) / f"{name}.json"
    if not path.is_file():
        raise WeightsError(f"{path}: model card missing; {remedy(name)}")
    try:
        card = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise WeightsError(f"{path}: model card unreadable ({exc}); {remedy(name)}") from exc
    if not isinstance(card, dict) or card.get("model") != name:
        raise WeightsError(f"{path}: not a {name} model card; {remedy(name)}")
    return card


def load_state(model_dir: Path, name: str) -> dict[str, torch.Tensor]:
    path = Path(model_dir) / f"{name}.pt"
    if not path.is_file():
        raise WeightsError(f"{path}: weight file missing; {remedy(name)}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds on a corrupt file
        raise WeightsError(
            f"{path}: weight file corrupt ({type(exc).__name__}: {exc}); {remedy(name)}"
        ) from exc
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise WeightsError(f"{path}: not a state_dict of tensors; {remedy(name)}")
    return state


def load_into(
    module: torch.nn.Module, state: dict[str, torch.Tensor], path: Path, name: str
) -> None:
    try:
        module.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).splitlines()[0]
        raise WeightsError(
            f"{path}: weights do not fit the {name} network ({first}); {remedy(name)}"
        ) from exc


def save_model(
    model_dir: Path, name: str, module: torch.nn.Module, card: dict[str, Any]
) -> tuple[Path, Path]:
    model_dir = Path(model_dir)
    model_dir.mkdir(parents=True, exist_ok=True)
    pt, js = model_dir / f"{name}.pt", model_dir / f"{name}.json"
    state = {k: v.detach().cpu().clone() for k, v in module.state_dict().items()}
    torch.save(state, pt)
    card = {"model": name, **card, "weights_bytes": pt.stat().st_size}
    js.write_text(json.dumps(card, indent=2, sort_keys=False) + "\n")
    return pt, js
