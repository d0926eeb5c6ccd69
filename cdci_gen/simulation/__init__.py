"""The truth simulator: any model with a scenario, simulated from its own right-hand side.

``cdci_gen.simulate("vessel", duration=60, seed=1)`` draws the parameters and
the initial state inside the scenario's intervals, drives the inputs by the
model file's ``truth_inputs(t, x)``, integrates the truth (Dormand-Prince
5(4), tolerances far inside any sensor window) and reads every sensor at its
``rate`` with its ``half_width`` under an error law of
:mod:`cdci_gen.coverage.laws` (docs/simulation.md). It reads the model with
sympy; the observer's runtime never imports this package.
"""

from cdci_gen.simulation.run import Plan, Simulation, simulate

__all__ = ["Plan", "Simulation", "simulate"]
