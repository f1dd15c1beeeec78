"""Both monitors' settings give the relation constants the same way."""

from __future__ import annotations

import dataclasses

import pytest

from agents.local_view.config import LocalViewConfig
from agents.relations import RelationParams, relation_params_of
from agents.wide_view.config import WideViewConfig

CHANGED = {
    "delta": 0.3,
    "v_min": 0.07,
    "eps_cf": 0.04,
    "d_max": 3.0,
    "lambda_g": 0.6,
    "lam": 0.8,
    "tool_names": ("wrench", "pipe"),
}


@pytest.mark.parametrize("config_type", [WideViewConfig, LocalViewConfig])
def test_settings_become_relation_params_field_by_field(config_type: type) -> None:
    settings = config_type(**CHANGED)
    params = relation_params_of(settings)
    assert dataclasses.asdict(params) == {**dataclasses.asdict(RelationParams()), **CHANGED}
    # the defaults are DESIGN's in both agents
    default = relation_params_of(config_type())
    assert dataclasses.replace(default, tool_names=RelationParams().tool_names) == RelationParams()
