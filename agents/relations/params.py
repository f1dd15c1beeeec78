"""Parameters of the gestalt relations (DESIGN §5) and the factor set used for ablation."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Final, Literal, TypeVar, get_args

Factor = Literal["common_fate", "proximity", "continuity", "similarity"]
#: "paper": DESIGN §5's four factors and Otsu, exactly; "team": the path and the task
#: (agents.relations.team), the default.
RelationModel = Literal["team", "paper"]

#: The four gestalt factors of DESIGN §5, in the order the paper introduces them.
FACTORS: Final[tuple[Factor, ...]] = get_args(Factor)
ALL_FACTORS: Final[frozenset[Factor]] = frozenset(FACTORS)
GEOMETRIC_FACTORS: Final[frozenset[Factor]] = frozenset(("common_fate", "proximity", "continuity"))


@dataclass(frozen=True)
class RelationParams:
    """Constants of DESIGN §5; the defaults are the ones DESIGN gives."""

    # Common fate: |v_ro| / |v_r| at most this counts as moving together.
    delta: float = 0.25
    # Below this robot speed (m/s) velocities are noise: no new common fate, no continuity.
    v_min: float = 0.05
    # A latched common fate survives while the relative offset moves less than this (m).
    eps_cf: float = 0.05
    # The depth camera's range (m); R_d = d_max / 2 scales proximity.
    d_max: float = 3.5
    # Weight of proximity against continuity inside E_g.
    lambda_g: float = 0.7
    # Weight of E_g against E_s in E.
    lam: float = 0.75
    # What the end effector handles; E_s takes the best match among them. DESIGN gives no
    # default: the default team's gripper carries the transportation scenario's pipe.
    tool_names: tuple[str, ...] = ("pipe",)

    # --- the team model (agents.relations.team); `paper` reads none of these ---------------
    model: RelationModel = "team"
    # Where what the gripper handles goes, "carried:destination" (the goal factor's partners).
    partners: tuple[str, ...] = ("pipe:valve", "pencil:holder")
    # The robot's footprint: a capsule of this radius (m) around its spine, which reaches
    # this far ahead of (gripper included) and behind the tracked position.
    robot_radius: float = 0.22
    robot_front: float = 0.45
    robot_back: float = 0.1
    # Clearance: footprints this close now count half (m).
    near_margin: float = 0.5
    # Sweep: footprints this close along the path count half (m), over this horizon (s),
    # sampled every sweep_step_s.
    path_margin: float = 0.3
    sweep_horizon_s: float = 2.5
    sweep_step_s: float = 0.1
    # Goal: the goal counts half at this gap (m); only names at least this similar count.
    goal_reach_m: float = 1.5
    goal_similarity_floor: float = 0.8
    # ... and, while the robot moves, only within this cosine of its heading.
    goal_heading_cos: float = 0.8
    # The destination (a partner of what it handles) while the robot moves: within this
    # cosine of its heading (−1: any bearing; docs/tuning.md).
    destination_heading_cos: float = -1.0
    # ... and counts half at this gap (m) between it and the capsule (cart and gripper).
    destination_reach_m: float = 1.5
    # A carried object's disc: this share of half its long side (it may be held at any
    # angle; 0 keeps its own mean radius).
    load_reach: float = 1.0
    # A velocity turned about within this long (s) of the last motion is the robot backing
    # up (after a longer stop it may have turned on the spot); 0: only between frames it
    # moved in (docs/tuning.md: 0 beat 1 s on the tune range).
    reverse_within_s: float = 0.0
    # The yaw rate's smoothing time constant (s).
    yaw_rate_tau_s: float = 0.4
    # A member stays while E is at least this (it entered at 1/2; docs/tuning.md).
    stay_threshold: float = 0.4

    @property
    def semantic_targets(self) -> tuple[str, ...]:
        """Every name E_s is taken against: the tools and both sides of each partner pair
        (what a monitor warms its WordNet path table with before its loop starts)."""
        names = list(self.tool_names)
        for pair in self.partners:
            carried, _, partner = str(pair).partition(":")
            names += [carried.strip(), partner.strip()]
        return tuple(dict.fromkeys(n for n in names if n))

    def __post_init__(self) -> None:
        positive = {
            "delta": self.delta,
            "v_min": self.v_min,
            "eps_cf": self.eps_cf,
            "d_max": self.d_max,
            "robot_radius": self.robot_radius,
            "near_margin": self.near_margin,
            "path_margin": self.path_margin,
            "sweep_horizon_s": self.sweep_horizon_s,
            "sweep_step_s": self.sweep_step_s,
            "goal_reach_m": self.goal_reach_m,
            "destination_reach_m": self.destination_reach_m,
            "yaw_rate_tau_s": self.yaw_rate_tau_s,
        }
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        non_negative = {
            "robot_front": self.robot_front,
            "robot_back": self.robot_back,
            "reverse_within_s": self.reverse_within_s,
        }
        for name, value in non_negative.items():
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        if self.model not in get_args(RelationModel):
            raise ValueError(f"model must be one of {get_args(RelationModel)}, got {self.model!r}")
        for pair in self.partners:
            carried, sep, partner = str(pair).partition(":")
            if not sep or not carried.strip() or not partner.strip():
                raise ValueError(f"partners take 'carried:destination', got {pair!r}")
        checks = {
            "lambda_g": self.lambda_g,
            "lam": self.lam,
            "goal_similarity_floor": self.goal_similarity_floor,
            "stay_threshold": self.stay_threshold,
            "load_reach": self.load_reach,
        }
        for name, cosine in (
            ("goal_heading_cos", self.goal_heading_cos),
            ("destination_heading_cos", self.destination_heading_cos),
        ):
            if not (math.isfinite(cosine) and -1.0 <= cosine <= 1.0):
                raise ValueError(f"{name} must lie in [-1, 1], got {cosine!r}")
        if not self.goal_similarity_floor < 1.0:
            raise ValueError("goal_similarity_floor must be < 1")
        for name, value in checks.items():
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise ValueError(f"{name} must lie in [0, 1], got {value!r}")
        if (
            not isinstance(self.tool_names, tuple)
            or not self.tool_names
            or not all(isinstance(name, str) and name.strip() for name in self.tool_names)
        ):
            raise ValueError(f"tool_names must name at least one tool, got {self.tool_names!r}")


F = TypeVar("F", bound=str)


def kept_subset(kept: Iterable[str], factors: tuple[F, ...], what: str) -> frozenset[F]:
    """A non-empty subset of `factors` (a model's factor names), or one clear error."""
    kept_set = frozenset(kept)
    unknown = sorted(kept_set - frozenset(factors))
    if unknown:
        raise ValueError(f"unknown {what} {unknown}; expected a subset of {factors}")
    if not kept_set:
        raise ValueError(f"keep at least one of {factors}")
    return frozenset(factor for factor in factors if factor in kept_set)


def check_factors(kept: Iterable[str]) -> frozenset[Factor]:
    """Validate a set of kept factors: a non-empty subset of FACTORS."""
    return kept_subset(kept, FACTORS, "gestalt factors")


@dataclass(frozen=True)
class FactorWeights:
    """How much each factor counts once some are dropped (a dropped factor gets no weight).

    E_g = 1 if use_common_fate and CF; otherwise exp(-(w_proximity D + w_continuity Φ)) when
    use_distance, else 0 (common fate alone: carried or not). E = w_geometric E_g +
    w_semantic E_s. With every factor kept these are DESIGN §5's λ_g, 1 − λ_g, λ, 1 − λ.
    """

    use_common_fate: bool
    # Proximity or continuity kept (their weights may still be 0 when λ_g is 0 or 1).
    use_distance: bool
    w_proximity: float
    w_continuity: float
    w_geometric: float
    w_semantic: float


def factor_weights(kept: Iterable[str], *, lambda_g: float, lam: float) -> FactorWeights:
    """Weights of the kept factors, renormalised among the kept ones within each group.

    Inside E_g, proximity and continuity share the weight: both kept → λ_g and 1 − λ_g, one
    kept → it alone (weight 1). Common fate is an override, not a weight: it applies only when
    kept. Between groups: geometry (any of the three) and similarity both kept → λ and 1 − λ;
    one group dropped → the other alone.
    """
    kept_set = check_factors(kept)
    proximity_kept = "proximity" in kept_set
    continuity_kept = "continuity" in kept_set
    if proximity_kept and continuity_kept:
        w_proximity, w_continuity = lambda_g, 1.0 - lambda_g
    else:
        w_proximity, w_continuity = float(proximity_kept), float(continuity_kept)
    geometric_kept = bool(kept_set & GEOMETRIC_FACTORS)
    similarity_kept = "similarity" in kept_set
    if geometric_kept and similarity_kept:
        w_geometric, w_semantic = lam, 1.0 - lam
    else:
        w_geometric, w_semantic = float(geometric_kept), float(similarity_kept)
    return FactorWeights(
        use_common_fate="common_fate" in kept_set,
        use_distance=proximity_kept or continuity_kept,
        w_proximity=w_proximity,
        w_continuity=w_continuity,
        w_geometric=w_geometric,
        w_semantic=w_semantic,
    )
