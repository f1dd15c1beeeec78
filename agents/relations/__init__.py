"""Gestalt relations between the working robot and the objects near it, and the ROI (DESIGN §5).

Pure algorithms shared by the monitors: numpy and nltk only, never Zenoh or torch, no I/O
except preparing the WordNet cache once per machine.
"""

from agents.relations.factors import (
    Vector2,
    common_fate,
    continuity,
    geometric_relation,
    proximity,
    relation_value,
    relation_value_with_factors,
)
from agents.relations.latch import CommonFateLatch, common_fate_step
from agents.relations.params import (
    ALL_FACTORS,
    FACTORS,
    Factor,
    FactorWeights,
    RelationParams,
    check_factors,
    factor_weights,
)
from agents.relations.roi import RoiSelection, select_roi
from agents.relations.semantic import (
    UNKNOWN,
    expected_semantic_relation,
    names_missing_from_wordnet,
    semantic_similarity,
    similarity_from_path_length,
    wordnet_path_length,
)
from agents.relations.table import (
    RelationTable,
    common_fate_array,
    continuity_array,
    geometric_relation_array,
    proximity_array,
    relation_value_array,
    relations_for_objects,
)
from agents.relations.wordnet import (
    WordNet,
    WordNetUnavailable,
    load_wordnet,
    prepare_wordnet,
)

__all__ = [
    "ALL_FACTORS",
    "FACTORS",
    "UNKNOWN",
    "CommonFateLatch",
    "Factor",
    "FactorWeights",
    "RelationParams",
    "RelationTable",
    "RoiSelection",
    "Vector2",
    "WordNet",
    "WordNetUnavailable",
    "check_factors",
    "common_fate",
    "common_fate_array",
    "common_fate_step",
    "continuity",
    "continuity_array",
    "expected_semantic_relation",
    "factor_weights",
    "geometric_relation",
    "geometric_relation_array",
    "load_wordnet",
    "names_missing_from_wordnet",
    "prepare_wordnet",
    "proximity",
    "proximity_array",
    "relation_value",
    "relation_value_array",
    "relation_value_with_factors",
    "relations_for_objects",
    "select_roi",
    "semantic_similarity",
    "similarity_from_path_length",
    "wordnet_path_length",
]
