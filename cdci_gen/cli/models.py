"""``cdci-gen models``: the built-in models, with what a log for each may hold.

For each built-in model (``cdci_gen.builtin``): its states, inputs,
parameters, the sensors of its scenario (the log's channels and what each
measures) and its tables (the ``--table NAME=CSV`` it needs). Any of these
names can be given to ``cdci-gen observe`` or ``generate`` in place of a
model file.
"""

from __future__ import annotations

import argparse
from typing import Any

HELP = "list the built-in models: states, inputs, sensors, tables"

EXAMPLES = (
    ("cdci-gen models", "each built-in model with the names its log, tables and scenario use"),
)

NO_SCENARIO = "(no scenario: generate only; observe and coverage need one)"
"""Shown for a model whose file defines no ``scenario`` (no sensors to read)."""


def configure(parser: argparse.ArgumentParser) -> None:
    """``cdci-gen models`` takes no arguments."""


def _tables(model: Any) -> list[str]:
    """``r(p)``: each table with the argument it is read at."""
    import sympy as sp

    calls: dict[str, set[str]] = {}
    for expr in model.rhs:
        for call in expr.atoms(sp.core.function.AppliedUndef):
            calls.setdefault(str(call.func), set()).update(str(arg) for arg in call.args)
    return [f"{table}({', '.join(sorted(calls.get(str(table), ())))})" for table in model.tables]


def _sensors(scenario: Any) -> list[str]:
    """``gps -> p``: each sensor channel and what it measures."""
    return [f"{sensor.name} -> {sensor.quantity}" for sensor in scenario.sensors]


def describe(name: str) -> list[str]:
    """The lines describing one built-in model."""
    from cdci_gen.builtin import model_file
    from cdci_gen.model import load_model_file

    namespace = load_model_file(model_file(name))
    model = namespace["model"]
    scenario = namespace.get("scenario")
    rows = [
        ("states", [str(s) for s in model.states]),
        ("inputs", [str(u) for u in model.inputs]),
        ("parameters", [str(q) for q in model.parameters]),
        ("sensors", _sensors(scenario) if scenario is not None else [NO_SCENARIO]),
        ("tables", _tables(model)),
    ]
    return [name] + [f"  {label + ':':<12}{', '.join(items) or '-'}" for label, items in rows]


def run(args: argparse.Namespace) -> int:
    """Print every built-in model; returns 0."""
    from cdci_gen.builtin import model_names

    for index, name in enumerate(model_names()):
        if index:
            print()
        print("\n".join(describe(name)))
    return 0
