"""Cspaces: one arm's collision-free Cartesian graph, its construction and its disk cache."""

from planner.cspace.build import SINGULARITY_SAMPLES, build_cspace, singularity_reference
from planner.cspace.cache import CACHE_FORMAT, CspaceCache, cspace_key, default_cache_dir
from planner.cspace.graph import REMOVAL_REASONS, ArmCspace, NodeStatus, cspace_from_arrays
from planner.cspace.motions import check_motions, margin_rates, node_margins
from planner.cspace.options import CspaceOptions

__all__ = [
    "CACHE_FORMAT",
    "REMOVAL_REASONS",
    "SINGULARITY_SAMPLES",
    "ArmCspace",
    "CspaceCache",
    "CspaceOptions",
    "NodeStatus",
    "build_cspace",
    "check_motions",
    "cspace_from_arrays",
    "cspace_key",
    "default_cache_dir",
    "margin_rates",
    "node_margins",
    "singularity_reference",
]
