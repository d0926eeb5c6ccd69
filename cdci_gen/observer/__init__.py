"""The runtime observer: scenario, prediction/correction loop.

``from cdci_gen.observer import Scenario, Observer`` is the entry point:
build a :class:`Scenario` (sensors, inputs, priors, objectives, correction
rule), load a predictor with ``cdci_gen.load_predictor`` and run
:meth:`Observer.run` on a :class:`MeasurementLog` (batch) or
:meth:`Observer.push` one :class:`Reading` at a time (streaming).
The log files' readers and writers are :mod:`cdci_gen.logs` (re-exported
here), the ``--plot`` figure :mod:`cdci_gen.cli.plot`. Imports no sympy.
"""

from cdci_gen.logs import (
    MeasurementLog,
    Reading,
    read_measurements,
    read_table,
    write_estimates,
)
from cdci_gen.observer.observer import Condition, Estimate, Observer, ObserverResult
from cdci_gen.scenario import (
    CORRECTION_RULES,
    ModelNames,
    Prior,
    Scenario,
    Sensor,
    model_names,
)

__all__ = [
    "CORRECTION_RULES",
    "Condition",
    "Estimate",
    "MeasurementLog",
    "ModelNames",
    "Observer",
    "ObserverResult",
    "Prior",
    "Reading",
    "Scenario",
    "Sensor",
    "model_names",
    "read_measurements",
    "read_table",
    "write_estimates",
]
