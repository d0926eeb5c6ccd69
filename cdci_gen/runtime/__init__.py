"""The runtime: interval kernels, tables, loading and running generated predictors.

Imports numpy, scipy and casadi, never sympy.
"""

from __future__ import annotations

from typing import Any

__all__ = ["load_predictor"]


def __getattr__(name: str) -> Any:
    if name == "load_predictor":
        from cdci_gen.runtime.predictor import load_predictor

        return load_predictor
    raise AttributeError(f"module 'cdci_gen.runtime' has no attribute {name!r}")
