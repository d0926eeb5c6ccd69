"""The guaranteed interval observer baseline (paper section 5).

The same generated predictor as the confidence interval observer, with
corrections by intersection only: at each reading time a state's interval
becomes the intersection of its prediction and its readings (the
observer's ``"intersection"`` correction rule). It is the bounded-error
view: every interval — initial box, parameters, inputs, readings — is taken
as certain (risk 0), so its intervals claim to be guaranteed. One reading
that does not hold the truth (an outlier) falsifies that claim and can make
an intersection empty, and then the estimate is lost. Instead of crashing,
the run stops there and reports when and on which state (or derived
quantity) the first empty intersection happened.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from cdci_gen.logs import Reading
from cdci_gen.observer import Observer, Scenario
from cdci_gen.observer.observer import Condition, ObserverResult
from cdci_gen.scenario import Prior

RULE = "intersection"
"""The observer correction rule of the guaranteed observer."""


@dataclass(frozen=True)
class GuaranteedResult:
    """A guaranteed observer run.

    Attributes
    ----------
    result : ObserverResult
        The estimates up to (excluding) the first failure.
    failure : Condition or None
        The first empty intersection: ``failure.time`` (s) and
        ``failure.state`` (the state or derived quantity whose intervals did
        not meet); None when every intersection was non-empty.
    condition : Condition or None
        Whatever stopped the run early (an empty intersection, or the
        observer's other conditions such as diverging bounds).
    """

    result: ObserverResult
    failure: Condition | None
    condition: Condition | None

    @property
    def failed(self) -> bool:
        """True when an intersection came out empty."""
        return self.failure is not None


class GuaranteedObserver:
    """Intersection-only interval observer over a generated predictor.

    Parameters
    ----------
    predictor : cdci_gen.runtime.predictor.Predictor
        The generated predictor (``cdci_gen.load_predictor``).
    scenario : Scenario
        The scenario of the confidence interval observer: its sensors,
        inputs and intervals, with the correction rule replaced by
        ``"intersection"`` and every prior made certain (see
        :func:`certain_scenario`).
    tables : mapping, optional
        Table data, as for :class:`~cdci_gen.observer.Observer`.
    """

    def __init__(
        self, predictor: Any, scenario: Scenario, *, tables: Mapping[str, Any] | None = None
    ) -> None:
        self.predictor = predictor
        self.scenario = certain_scenario(scenario)
        self.tables = tables
        Observer(predictor, self.scenario, tables=tables)  # refuse bad names and tables now

    def run(self, readings: Iterable[Reading]) -> GuaranteedResult:
        """Run over a log (in time order); never raises on an empty intersection.

        Each reading is taken as certain: its risk is set to 0.
        """
        observer = Observer(self.predictor, self.scenario, tables=self.tables)
        result = observer.run(reading._replace(risk=0.0) for reading in readings)
        condition = result.condition
        failure = (
            condition if condition is not None and condition.kind == "empty_intersection" else None
        )
        return GuaranteedResult(result=result, failure=failure, condition=condition)


def certain_scenario(scenario: Scenario) -> Scenario:
    """The scenario as a guaranteed observer sees it.

    The same sensors, inputs, intervals, objectives and dependence groups,
    every initial and parameter interval at risk 0, and the
    ``"intersection"`` correction rule.
    """

    def certain(prior: Prior) -> Prior:
        return Prior(prior.lower, prior.upper, risk=0.0)

    return Scenario(
        scenario.names,
        sensors=scenario.sensors,
        inputs=scenario.inputs,
        initial={name: certain(prior) for name, prior in scenario.initial.items()},
        parameters={name: certain(prior) for name, prior in scenario.parameters.items()},
        objectives=scenario.objectives,
        dependent=scenario.dependent,
        correction=RULE,
    )
