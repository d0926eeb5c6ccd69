"""Stage 2 of the data flow: derive Müller's bound dynamics from a model.

For every state x_i and side, :func:`analyze` bounds f_i over the box with
x_i on its face (lower side: min with x_i = x_i_lo; upper side: max with
x_i = x_i_hi), through the strategies of
:mod:`cdci_gen.analysis.strategies` in their order of preference, and
records how (the derivation report). Derived measurements get the range of
their inverse over the whole box and the reading interval.
"""

from __future__ import annotations

from cdci_gen.analysis.analyze import Analysis, DerivedBound, SideBound, StateBounds, analyze
from cdci_gen.analysis.strategies import METHODS, ORDER

__all__ = ["METHODS", "ORDER", "Analysis", "DerivedBound", "SideBound", "StateBounds", "analyze"]
