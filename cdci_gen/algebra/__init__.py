"""Confidence intervals, their algebra and the correction search.

* :mod:`~cdci_gen.algebra.interval`: :class:`CI` and the rules (9)-(12).
* :mod:`~cdci_gen.algebra.rules`: expression trees and their exact confidence.
* :mod:`~cdci_gen.algebra.kofn`: relaxed (k-of-n) intersections.
* :mod:`~cdci_gen.algebra.combination`: :func:`best_combination`, the paper's
  search (section 3.2) precomputed per number of inputs.
* :mod:`~cdci_gen.algebra.selection`: the selection-aware confidence.

Imports numpy only (never sympy).
"""

from cdci_gen.algebra.combination import (
    best_combination,
    candidate_table,
    eligible_candidates,
    meets_objective,
    objective_threshold,
)
from cdci_gen.algebra.interval import (
    CI,
    intersect_dependent,
    joint_risk_dependent,
    joint_risk_independent,
    union_dependent,
)
from cdci_gen.algebra.kofn import at_least_risk, relaxed_intersection, relaxed_intersections
from cdci_gen.algebra.rules import evaluate, exact_risk, parse, rule_risk

__all__ = [
    "CI",
    "at_least_risk",
    "best_combination",
    "candidate_table",
    "eligible_candidates",
    "evaluate",
    "exact_risk",
    "intersect_dependent",
    "joint_risk_dependent",
    "joint_risk_independent",
    "meets_objective",
    "objective_threshold",
    "parse",
    "relaxed_intersection",
    "relaxed_intersections",
    "rule_risk",
    "union_dependent",
]
