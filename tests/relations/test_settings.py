"""Both monitors nest the relation constants as RelationParams: one default, one place."""

from __future__ import annotations

import pytest

from agents.local_view.config import LocalViewConfig
from agents.relations import RelationParams
from agents.wide_view.config import WideViewConfig
from team.config import ConfigError, load_dataclass

CHANGED = {
    "delta": 0.3,
    "v_min": 0.07,
    "eps_cf": 0.04,
    "d_max": 3.0,
    "lambda_g": 0.6,
    "lam": 0.8,
    "tool_names": ["wrench", "pipe"],
}


@pytest.mark.parametrize("config_type", [WideViewConfig, LocalViewConfig])
def test_a_nested_relations_table_becomes_relation_params(config_type: type) -> None:
    config = load_dataclass(config_type, {"relations": CHANGED}, source="t.toml", where="s")
    assert config.relations == RelationParams(**{**CHANGED, "tool_names": ("wrench", "pipe")})
    # Left out, both monitors judge with the same constants, RelationParams' own defaults.
    assert config_type().relations == RelationParams()


@pytest.mark.parametrize("config_type", [WideViewConfig, LocalViewConfig])
def test_a_bad_relation_value_names_the_nested_key(config_type: type) -> None:
    with pytest.raises(ConfigError) as bad:
        load_dataclass(config_type, {"relations": {"lam": 2.0}}, source="t.toml", where="s")
    assert str(bad.value) == "t.toml: key 's.relations': lam must lie in [0, 1], got 2.0"
    with pytest.raises(ConfigError, match=r"unknown key 's\.relations\.lambda'"):
        load_dataclass(config_type, {"relations": {"lambda": 0.5}}, source="t.toml", where="s")
    with pytest.raises(ConfigError, match=r"key 's\.tool_names'"):  # no flat copies remain
        load_dataclass(config_type, {"tool_names": ["pipe"]}, source="t.toml", where="s")


def test_the_running_tool_is_the_default_teams_pipe() -> None:
    # The transportation scenario's gripper carries a pipe; DESIGN §5 gives no default.
    assert RelationParams().tool_names == ("pipe",)
