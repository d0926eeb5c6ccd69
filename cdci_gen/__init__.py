"""cdci-gen: continuous-discrete confidence interval observers.

The package follows the data flow of the method:

``model`` (symbolic model) -> ``analysis`` (Müller bound derivation) ->
``emit`` (generated predictor source) -> ``runtime`` (loading, evaluating and
integrating a generated predictor) -> ``observer`` (prediction/correction
loop), with ``algebra`` (confidence intervals and the correction search),
``baselines`` (EKF, guaranteed observer) and ``studies`` (the paper's cases).

Public names are imported lazily, so that ``import cdci_gen.runtime`` and a
generated predictor never import sympy.
"""

from __future__ import annotations

import importlib
from typing import Any

from cdci_gen._version import __version__
from cdci_gen.errors import (
    BoundingError,
    CdciError,
    ConfidenceError,
    DivergenceError,
    GenerationError,
    InputFileError,
    ModelError,
    ObjectiveUnreachable,
    ScenarioError,
    SimulationError,
    TableError,
)

_LAZY = {
    "CI": "cdci_gen.algebra",
    "best_combination": "cdci_gen.algebra",
    "intersect_dependent": "cdci_gen.algebra",
    "union_dependent": "cdci_gen.algebra",
    "Model": "cdci_gen.model",
    "Derived": "cdci_gen.model",
    "generate": "cdci_gen.emit",
    "load_predictor": "cdci_gen.runtime",
    "Scenario": "cdci_gen.scenario",
    "Observer": "cdci_gen.observer",
    "simulate": "cdci_gen.simulation",
}

__all__ = [
    "__version__",
    "BoundingError",
    "CdciError",
    "ConfidenceError",
    "DivergenceError",
    "GenerationError",
    "InputFileError",
    "ModelError",
    "ObjectiveUnreachable",
    "ScenarioError",
    "SimulationError",
    "TableError",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'cdci_gen' has no attribute {name!r}")
