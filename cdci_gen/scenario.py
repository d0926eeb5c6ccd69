"""Declarative observer settings: sensors, inputs, priors, objectives, rules.

A :class:`Scenario` says everything the observer needs beyond the model: what
each sensor measures (a state, or a :class:`Derived` quantity of the model such
as the railway's acceleration), the input channels of the log, the initial box
and the parameters with their confidences, the integrity objective of each
corrected quantity, which prior intervals may be dependent on which, and the
correction rule. It is validated when constructed (every mistake a
:class:`~cdci_gen.errors.ScenarioError` naming the symbol at fault) and
imports no sympy: a model file builds it from the names of its model.

Probabilities are carried as risks (1 - confidence) so that risks far below
1e-16 survive.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from cdci_gen.algebra.interval import risk_of_confidence
from cdci_gen.errors import ScenarioError
from cdci_gen.suggest import as_fraction, valid_names

CORRECTION_RULES = ("aware", "paper", "intersection")
"""The correction rules: ``"aware"`` (selection-aware search, the default),
``"paper"`` (the paper's search and left-to-right confidence) and
``"intersection"`` (the guaranteed observer: intersections only)."""


def _finite(value: Any, what: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"{what}: {value!r} is not a number") from None
    if not math.isfinite(number):
        raise ScenarioError(f"{what}: {value!r} is not finite")
    return number


def _flag(value: Any, what: str) -> bool:
    if not isinstance(value, bool):
        raise ScenarioError(f"{what}: {value!r} is not True or False")
    return bool(value)


def _conditions(given: Any, sensor: str) -> tuple[tuple[str, float, float], ...]:
    """``Sensor.reads_while`` as sorted ``(name, lower, upper)`` (ends may be infinite)."""
    what = f"sensor '{sensor}' reads_while"
    if given is None:
        return ()
    if isinstance(given, Mapping):
        items = [(name, *ends) if isinstance(ends, Sequence) and not isinstance(ends, str)
                 else (name, ends) for name, ends in given.items()]
    elif isinstance(given, Sequence) and not isinstance(given, str):
        items = [tuple(item) if isinstance(item, Sequence) else (item,) for item in given]
    else:
        raise ScenarioError(f"{what}: give {{quantity: (lower, upper)}}, not {given!r}")
    out = []
    for item in items:
        if len(item) != 3 or not isinstance(item[0], str):
            raise ScenarioError(f"{what}: {item!r} is not a quantity's name and "
                                "(lower, upper)")
        name, lower, upper = item
        ends = []
        for end in (lower, upper):
            try:
                ends.append(float(end))
            except (TypeError, ValueError):
                raise ScenarioError(f"{what} '{name}': {end!r} is not a number") from None
        if math.isnan(ends[0]) or math.isnan(ends[1]) or not ends[0] <= ends[1]:
            raise ScenarioError(f"{what} '{name}': ({lower!r}, {upper!r}) is not an interval "
                                "lower <= upper")
        out.append((name, ends[0], ends[1]))
    if len({name for name, _lo, _hi in out}) < len(out):
        raise ScenarioError(f"{what}: a quantity is named twice")
    return tuple(sorted(out))


def _risk(confidence: Any, risk: Any, what: str) -> float:
    if confidence is not None and risk is not None:
        raise ScenarioError(f"{what}: give a confidence or a risk, not both")
    if risk is None:
        level = _finite(1.0 if confidence is None else confidence, f"{what} confidence")
        if not 0.0 < level <= 1.0:
            raise ScenarioError(
                f"{what}: confidence {level!r} is not in (0, 1]{as_fraction(level)}"
            )
        return risk_of_confidence(level)
    value = _finite(risk, f"{what} risk")
    if not 0.0 <= value < 1.0:
        raise ScenarioError(f"{what}: risk {value!r} is not in [0, 1)")
    return value


def _known(what: str, name: str, known: Sequence[str], kind: str, plural: str) -> None:
    """A ScenarioError unless ``name`` is one of ``known`` (the model's names of a kind)."""
    if name not in known:
        raise ScenarioError(
            f"{what}: '{name}' is not {kind} of the model ({valid_names(name, known, plural)})",
            name=name,
        )


@dataclass(frozen=True)
class Prior:
    """An interval known before the log starts: an initial state or a parameter.

    Parameters
    ----------
    lower, upper : float
        Finite bounds, ``lower <= upper`` (a point when equal), in the unit of
        the symbol.
    confidence : float, optional
        Probability that the true value lies in ``[lower, upper]``, in (0, 1];
        1 (certain) when neither it nor `risk` is given.
    risk : float, optional
        ``1 - confidence``, given directly so that tiny risks keep their digits.
    """

    lower: float
    upper: float
    risk: float = 0.0

    def __init__(
        self, lower: float, upper: float, *, confidence: float | None = None,
        risk: float | None = None, name: str = "interval",
    ) -> None:
        lo = _finite(lower, f"{name} lower bound")
        hi = _finite(upper, f"{name} upper bound")
        if lo > hi:
            raise ScenarioError(f"{name}: lower bound {lo!r} > upper bound {hi!r}")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        object.__setattr__(self, "risk", _risk(confidence, risk, name))

    @property
    def confidence(self) -> float:
        """``1 - risk`` (rounds to 1 for risks below 1e-16; use `risk`)."""
        return 1.0 - self.risk


def _prior(value: Any, name: str) -> Prior:
    """A Prior from a Prior, a number (a certain point), ``(lo, hi)`` or ``(lo, hi, conf)``."""
    if isinstance(value, Prior):
        return value
    if isinstance(value, int | float):
        return Prior(value, value, name=name)
    if isinstance(value, Sequence) and not isinstance(value, str) and len(value) in (2, 3):
        confidence = value[2] if len(value) == 3 else None
        return Prior(value[0], value[1], confidence=confidence, name=name)
    raise ScenarioError(
        f"{name}: {value!r} is not an interval (give lo, (lo, hi), (lo, hi, confidence) or a Prior)"
    )


@dataclass(frozen=True)
class Sensor:
    """A sensor channel of the log and the quantity it measures.

    Exactly one of `state` and `derived` is given.

    Parameters
    ----------
    name : str
        The channel name in the log (``gps``).
    state : str, optional
        The state the reading bounds directly (``p``).
    derived : str, optional
        The name of a ``Derived`` measurement of the model (``acceleration``):
        the readings bound a function of the state, which the model's inverse
        map turns into an interval of its target state.
    period : float, optional
        For an angle read modulo a period (a compass: ``2*pi``), with
        `state`: a reading ``[lo, hi]`` says the state lies in
        ``[lo, hi] + period*k`` for some whole k. The observer shifts each
        reading to the representative nearest the state's prediction
        before the correction (docs/observer.md, "Angles"); the model must
        be periodic in that state with this period. With `derived`: the
        model's ``Derived`` must have this period (a derived reading with a
        period is wrapped whether or not its sensor says so). None: not
        wrapped.
    rate : float, optional
        Readings per second (Hz), > 0 and finite: how often the sensor
        reads, for simulating it (``cdci-gen simulate``, coverage). The
        observer takes readings whenever the log has them and ignores it.
    half_width : float, optional
        Half-width of the sensor's window (the unit of what it measures),
        > 0 and finite: a reading is reported as ``[y - half_width,
        y + half_width]``, for simulating it. The observer reads each
        window from the log and ignores it.
    reads_while : mapping of str to (float, float), optional
        The sensor reads only while every named quantity (a state or a
        derived quantity of the model) lies in its closed interval (either
        end may be infinite): a GNSS course over ground only while
        ``{"v": (2.0, inf)}``. For simulating it (a reading whose true
        quantities are outside is not in the log); the observer takes
        whatever readings the log has. Kept as a tuple of
        ``(name, lower, upper)``.
    """

    name: str
    state: str | None = None
    derived: str | None = None
    period: float | None = None
    rate: float | None = None
    half_width: float | None = None
    reads_while: Any = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ScenarioError(f"sensor name {self.name!r} is not an identifier")
        if self.state is None and self.derived is None:
            raise ScenarioError(f"sensor '{self.name}' measures nothing: give state= or derived=")
        if self.state is not None and self.derived is not None:
            raise ScenarioError(
                f"sensor '{self.name}' measures both state '{self.state}' and derived "
                f"'{self.derived}': give one"
            )
        if self.period is not None:
            period = _finite(self.period, f"sensor '{self.name}' period")
            if not period > 0.0:
                raise ScenarioError(f"sensor '{self.name}': period {period!r} is not positive")
            object.__setattr__(self, "period", period)
        for field_name, what in (("rate", "rate"), ("half_width", "half-width")):
            value = getattr(self, field_name)
            if value is None:
                continue
            if isinstance(value, bool):
                raise ScenarioError(f"sensor '{self.name}' {what}: {value!r} is not a number")
            number = _finite(value, f"sensor '{self.name}' {what}")
            if not number > 0.0:
                raise ScenarioError(f"sensor '{self.name}': {what} {number!r} is not positive")
            object.__setattr__(self, field_name, number)
        object.__setattr__(self, "reads_while", _conditions(self.reads_while, self.name))

    @property
    def quantity(self) -> str:
        """The name of what it measures: a state or a derived quantity."""
        return self.state if self.state is not None else self.derived  # type: ignore[return-value]


@dataclass(frozen=True)
class Horizon:
    """Horizon fusion settings (docs/correction.md, "Horizon fusion").

    Over a sliding horizon of the last instants, assume at most q of its
    readings fail; the hull of the intersection-only estimates over every
    way of leaving out at most q readings holds the truth unless more than
    q fail or the horizon's start box fails.

    Attributes
    ----------
    lengths : tuple of int or float
        The horizon lengths N allowed, in instants (with sensor readings),
        or the lengths T in seconds (`unit`).
    faults : tuple of int
        The numbers q of failed readings allowed.
    stride : int or float
        A horizon starts every `stride` instants, so the one used for N
        spans between ``N - stride + 1`` and N instants (1: exactly N, at
        N times the cost of N // 4); in seconds, at the first instant at or
        after each multiple of `stride` from the first horizon's start, the
        one used for T spanning more than ``T - stride`` and at most T seconds.
    """

    lengths: tuple[float, ...]
    faults: tuple[int, ...]
    stride: float
    unit: str = "instants"
    """``"instants"`` (with sensor readings) or ``"seconds"``: what `lengths` and `stride` count."""
    classes: str = "quantity"
    """The failure classes a horizon keeps a box for each multiset of
    (docs/correction.md, "Horizon fusion"): ``"quantity"``, one class per
    measured quantity (C(c + q, q) boxes for c quantities: tighter), or
    ``"any"``, one class for every reading (q + 1 boxes: cheaper)."""

    @property
    def longest(self) -> float:
        """The longest horizon, in `unit`."""
        return max(self.lengths)

    @property
    def most_faults(self) -> int:
        """The largest q allowed."""
        return max(self.faults)


def _whole_numbers(value: Any, what: str, least: int) -> tuple[int, ...]:
    values = (value,) if isinstance(value, int | float | str) else tuple(value)
    out = []
    for item in values:
        if isinstance(item, bool) or not isinstance(item, int) or item < least:
            raise ScenarioError(f"{what}: {item!r} is not a whole number >= {least}")
        out.append(item)
    if not out:
        raise ScenarioError(f"{what}: give at least one value")
    return tuple(sorted(set(out)))


HORIZON_CLASSES = ("quantity", "any")
"""The values of :attr:`Horizon.classes`."""


def horizon_settings(
    horizon: Any, faults: Any = 1, stride: float | None = None, unit: str = "instants",
    classes: str = "quantity",
) -> Horizon | None:
    """Validated :class:`Horizon` settings (None when `horizon` is None).

    Parameters
    ----------
    horizon : int or sequence of int or None
        Horizon lengths N (instants), each >= 1.
    faults : int or sequence of int
        Numbers q of failed readings, each >= 0.
    stride : int, optional
        Instants between horizon starts, 1 to the shortest N (default: a
        quarter of the shortest N, at least 1).
    unit : {"instants", "seconds"}
    classes : {"quantity", "any"}
        :attr:`Horizon.classes`.
    """
    if horizon is None:
        return None
    if isinstance(horizon, Horizon):
        return horizon
    if classes not in HORIZON_CLASSES:
        raise ScenarioError(
            f"horizon classes {classes!r} is not one of {', '.join(map(repr, HORIZON_CLASSES))}"
        )
    counts = _whole_numbers(faults, "faults", 0)
    if unit == "seconds":
        values = (horizon,) if isinstance(horizon, int | float | str) else tuple(horizon)
        lengths = tuple(sorted({_finite(t, "horizon (s)") for t in values}))
        if not lengths or lengths[0] <= 0.0:
            raise ScenarioError(f"horizon (s): {horizon!r} is not one or more positive lengths")
        step = lengths[0] / 4 if stride is None else _finite(stride, "horizon stride (s)")
        if not 0.0 < step <= lengths[0]:
            raise ScenarioError(
                f"horizon stride {stride!r} s is not in (0, the shortest horizon {lengths[0]!r} s]"
            )
        return Horizon(lengths, counts, step, unit, classes)
    if unit != "instants":
        raise ScenarioError(f"horizon unit {unit!r} is neither 'instants' nor 'seconds'")
    lengths = _whole_numbers(horizon, "horizon", 1)
    if stride is None:
        stride = max(1, min(lengths) // 4)
    if isinstance(stride, bool) or not isinstance(stride, int) or not 1 <= stride <= min(lengths):
        raise ScenarioError(
            f"horizon stride {stride!r} is not a whole number from 1 to the shortest horizon "
            f"({min(lengths)})"
        )
    return Horizon(lengths, counts, stride, classes=classes)


@dataclass(frozen=True)
class ModelNames:
    """The names of a model the scenario refers to (no sympy needed).

    Built by :func:`model_names` from a ``cdci_gen.Model`` or a loaded
    predictor.
    """

    states: tuple[str, ...]
    inputs: tuple[str, ...]
    parameters: tuple[str, ...]
    derived: Mapping[str, str] = field(default_factory=dict)
    """Derived measurement name -> the state its inverse map bounds."""
    derived_uses: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    """Derived measurement name -> the states its inverse map reads (all the
    other states when unknown)."""

    def states_read_by(self, derived: str) -> tuple[str, ...]:
        """The states the inverse map of a derived measurement reads."""
        if derived in self.derived_uses:
            return self.derived_uses[derived]
        target = self.derived[derived]
        return tuple(state for state in self.states if state != target)


def model_names(model: Any) -> ModelNames:
    """Read the state, input, parameter and derived names of a model or predictor.

    Parameters
    ----------
    model : cdci_gen.Model, Predictor or ModelNames
        Anything with ``states``, ``inputs`` and ``parameters`` (symbols or
        names) and either ``derived`` (``Derived`` objects with ``name`` and
        ``target``) or ``derived_names`` with ``derived_targets``.
    """
    if isinstance(model, ModelNames):
        return model
    try:
        states = tuple(str(s) for s in model.states)
        inputs = tuple(str(u) for u in model.inputs)
        parameters = tuple(str(q) for q in model.parameters)
    except AttributeError as error:
        raise ScenarioError(f"{model!r} is not a model: {error}") from None
    derived: dict[str, str] = {}
    uses: dict[str, tuple[str, ...]] = {}
    if hasattr(model, "derived_targets"):
        derived = {str(k): str(v) for k, v in model.derived_targets.items()}
    else:
        for item in getattr(model, "derived", None) or ():
            derived[str(item.name)] = str(item.target)
            free = getattr(getattr(item, "inverse", None), "free_symbols", None)
            if free is not None:
                read = {str(symbol) for symbol in free}
                uses[str(item.name)] = tuple(s for s in states if s in read)
    return ModelNames(states, inputs, parameters, derived, uses)


@dataclass(frozen=True)
class Scenario:
    """What the observer needs beyond the model, validated at construction.

    Parameters
    ----------
    model : cdci_gen.Model, Predictor or ModelNames
        Supplies the names everything below is checked against.
    sensors : sequence of Sensor
        The sensor channels; names are unique and distinct from the inputs.
    inputs : sequence of str
        The input channels of the log, each an input of the model; an input
        row holds that input's interval from its time on. Every model input
        must be listed.
    initial : mapping state -> interval
        The initial box at the time of the log's first row: a
        :class:`Prior`, ``(lo, hi)`` or ``(lo, hi, confidence)``, one for
        every state.
    initial_confidence : float, optional
        Confidence of each initial component given as ``(lo, hi)`` without
        its own (default 1: certain).
    parameters : mapping parameter -> value or interval
        One per model parameter: a number (a certain point) or an interval
        as for `initial`.
    objectives : mapping name -> confidence
        The integrity objective in (0, 1) of every corrected state (every
        state a sensor or a derived measurement bounds) and of every derived
        quantity a sensor measures (the railway's ``acceleration``).
    dependent : sequence of sequences of str, optional
        Groups of prior sources (state names for the initial box, parameter
        and input names) whose intervals may be dependent: the joint
        confidence within a group uses the dependent rule (eq. 11: risks
        add). Groups sharing a source are merged into one (dependence
        through a shared source is transitive: ``("M", "g")`` and
        ``("g", "A")`` make one group of the three, which :attr:`dependent`
        then holds); distinct groups and ungrouped sources are independent (their
        confidences multiply, Corollary 3.1). Sensor readings are always
        independent of each other and of the past (fresh noise), as the
        method assumes.
    correction : {"aware", "paper", "intersection"}
        The correction rule (see :data:`CORRECTION_RULES`).
    horizon : int or sequence of int, optional
        Horizon fusion (:class:`Horizon`): the horizon lengths N in instants.
        Each state is then reported as the narrowest of the correction
        rule's result and the horizon estimates whose risks meet its
        objective (docs/correction.md). None (default): off.
    faults : int or sequence of int
        With `horizon`: the numbers q of failed readings allowed (default 1).
    horizon_stride : int or float, optional
        With `horizon`: instants (or seconds) between horizon starts (see
        :class:`Horizon`).
    horizon_unit : {"instants", "seconds"}
        What `horizon` and `horizon_stride` count (default instants).
    horizon_classes : {"quantity", "any"}
        With `horizon`: a box per failure multiset of the measured
        quantities (default), or of one class for every reading (q + 1
        boxes per horizon; :attr:`Horizon.classes`).
    bounds : mapping state -> (lo, hi), optional
        Bounds that hold with certainty (physical facts, risk 0). With them
        every horizon starts from them at risk 0 instead of the correction
        rule's box: a finite memory, whose risk does not grow with the log
        (docs/correction.md, "Finite memory"); a state then needs a bound
        here, a finite domain, or a wrapped sensor (an angle is certain on
        any interval a period wide).
    validated : bool
        Predict with the validated mode (``propagate(..., validated=True)``,
        docs/reference.md §3): a rigorous enclosure of the bound dynamics,
        truncation and rounding included, instead of the default's
        error-controlled one (default False).
    """

    names: ModelNames
    sensors: tuple[Sensor, ...]
    inputs: tuple[str, ...]
    initial: Mapping[str, Prior]
    parameters: Mapping[str, Prior]
    objectives: Mapping[str, float]
    dependent: tuple[frozenset[str], ...] = ()
    correction: str = "aware"
    horizon: Horizon | None = None
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    validated: bool = False

    def __init__(
        self,
        model: Any,
        *,
        sensors: Iterable[Sensor],
        inputs: Iterable[str] = (),
        initial: Mapping[str, Any],
        initial_confidence: float | None = None,
        parameters: Mapping[str, Any] | None = None,
        objectives: Mapping[str, float],
        dependent: Iterable[Iterable[str]] = (),
        correction: str = "aware",
        horizon: Any = None,
        faults: Any = 1,
        horizon_stride: float | None = None,
        horizon_unit: str = "instants",
        horizon_classes: str = "quantity",
        bounds: Mapping[str, Any] | None = None,
        validated: bool = False,
    ) -> None:
        names = model_names(model)
        set_ = object.__setattr__
        set_(self, "names", names)
        set_(self, "sensors", tuple(sensors))
        set_(self, "inputs", tuple(inputs))
        set_(self, "initial", self._initial(names, initial, initial_confidence))
        set_(self, "parameters", self._parameters(names, parameters or {}))
        set_(self, "objectives", dict(objectives))
        set_(self, "dependent", _merged_groups(dependent))
        set_(self, "correction", correction)
        set_(self, "horizon", horizon_settings(
            horizon, faults, horizon_stride, horizon_unit, horizon_classes
        ))
        set_(self, "bounds", self._bounds(names, bounds or {}))
        set_(self, "validated", _flag(validated, "validated"))
        self._check()

    @staticmethod
    def _bounds(names: ModelNames, bounds: Mapping[str, Any]) -> dict[str, tuple[float, float]]:
        out = {}
        for state, value in bounds.items():
            _known("bounds", state, names.states, "a state", "states")
            try:
                lo, hi = value
            except (TypeError, ValueError):
                raise ScenarioError(f"bounds: '{state}' is not a pair (lo, hi)") from None
            lo, hi = _finite(lo, f"bounds {state} lower"), _finite(hi, f"bounds {state} upper")
            if not lo <= hi:
                raise ScenarioError(f"bounds: '{state}' has lower {lo!r} above upper {hi!r}")
            out[state] = (lo, hi)
        return out

    @staticmethod
    def _initial(
        names: ModelNames, initial: Mapping[str, Any], confidence: float | None
    ) -> dict[str, Prior]:
        for state in sorted(initial):
            _known("initial box", state, names.states, "a state", "states")
        box = {}
        for state in names.states:
            if state not in initial:
                raise ScenarioError(f"initial box: state '{state}' has no initial interval")
            value = initial[state]
            if (
                confidence is not None
                and isinstance(value, Sequence)
                and not isinstance(value, str)
                and len(value) == 2
            ):
                value = (value[0], value[1], confidence)
            box[state] = _prior(value, f"initial {state}")
        return box

    @staticmethod
    def _parameters(names: ModelNames, parameters: Mapping[str, Any]) -> dict[str, Prior]:
        for name in sorted(parameters):
            _known("parameters", name, names.parameters, "a parameter", "parameters")
        values = {}
        for name in names.parameters:
            if name not in parameters:
                raise ScenarioError(f"parameters: parameter '{name}' has no value")
            values[name] = _prior(parameters[name], f"parameter {name}")
        return values

    def _check(self) -> None:
        names = self.names
        if self.correction not in CORRECTION_RULES:
            raise ScenarioError(
                f"correction rule {self.correction!r} is not one of {', '.join(CORRECTION_RULES)}"
            )
        for sensor in self.sensors:
            if not isinstance(sensor, Sensor):
                raise ScenarioError(f"sensor {sensor!r} is not a Sensor")
        seen: set[str] = set()
        for channel in [s.name for s in self.sensors] + list(self.inputs):
            if channel in seen:
                raise ScenarioError(f"channel '{channel}' is declared twice")
            seen.add(channel)
        for sensor in self.sensors:
            if sensor.state is not None:
                _known(f"sensor '{sensor.name}'", sensor.state, names.states, "a state",
                       "states")
            if sensor.derived is not None:
                _known(f"sensor '{sensor.name}'", sensor.derived, tuple(names.derived),
                       "a derived measurement", "derived")
            for name, _lo, _hi in sensor.reads_while:
                _known(f"sensor '{sensor.name}' reads_while", name,
                       [*names.states, *names.derived], "a state or derived measurement",
                       "states and derived")
        for channel in self.inputs:
            if channel not in names.inputs:
                raise ScenarioError(
                    f"input channel '{channel}' is not an input of the model "
                    f"({valid_names(channel, names.inputs, 'inputs')})",
                    name=channel,
                )
        for model_input in names.inputs:
            if model_input not in self.inputs:
                raise ScenarioError(f"model input '{model_input}' has no input channel")
        for name, objective in self.objectives.items():
            if name not in names.states and name not in names.derived:
                known = [*names.states, *names.derived]
                raise ScenarioError(
                    f"objective for '{name}': not a state or derived measurement of the model "
                    f"({valid_names(name, known, 'states and derived')})",
                    name=name,
                )
            level = _finite(objective, f"objective for '{name}'")
            if not 0.0 < level < 1.0:
                raise ScenarioError(
                    f"objective for '{name}': {level!r} is not in (0, 1){as_fraction(level)}"
                )
        for name in self.corrected_states + self.measured_derived:
            if name not in self.objectives:
                raise ScenarioError(f"'{name}' is measured but has no objective")
        sources = set(names.states) | set(names.parameters) | set(names.inputs)
        for group in self.dependent:
            for name in sorted(group):
                if name not in sources:
                    known = [*names.states, *names.parameters, *names.inputs]
                    raise ScenarioError(
                        f"dependent group: '{name}' is not a state, parameter or input "
                        f"({valid_names(name, known, 'names')})",
                        name=name,
                    )

    @property
    def corrected_states(self) -> list[str]:
        """States a sensor bounds, directly or through a derived measurement, in model order."""
        targets = {s.state for s in self.sensors if s.state is not None}
        targets |= {self.names.derived[s.derived] for s in self.sensors if s.derived is not None}
        return [state for state in self.names.states if state in targets]

    @property
    def measured_derived(self) -> list[str]:
        """Derived quantities some sensor measures, in model order."""
        measured = {s.derived for s in self.sensors if s.derived is not None}
        return [name for name in self.names.derived if name in measured]

    def objective_risk(self, name: str) -> float:
        """``1 - objective`` of a state or derived quantity."""
        return 1.0 - float(self.objectives[name])

    def with_correction(self, correction: str) -> Scenario:
        """The same scenario with another correction rule (validated)."""
        if correction not in CORRECTION_RULES:
            raise ScenarioError(
                f"correction rule {correction!r} is not one of {', '.join(CORRECTION_RULES)}"
            )
        return self._replace(correction=correction)

    def with_validated(self, validated: bool = True) -> Scenario:
        """The same scenario predicting with the validated mode (or not)."""
        return self._replace(validated=_flag(validated, "validated"))

    def with_objectives(self, objectives: Mapping[str, float]) -> Scenario:
        """The same scenario with other objectives (validated as at construction)."""
        other = self._replace(objectives=dict(objectives))
        other._check()
        return other

    def with_horizon(
        self, horizon: Any, faults: Any = 1, stride: float | None = None,
        unit: str = "instants", classes: str = "quantity",
    ) -> Scenario:
        """The same scenario with other horizon fusion settings (None: off), validated."""
        return self._replace(horizon=horizon_settings(horizon, faults, stride, unit, classes))

    def with_bounds(self, bounds: Mapping[str, Any]) -> Scenario:
        """The same scenario with these certain bounds (horizons start from them), validated."""
        return self._replace(bounds=self._bounds(self.names, bounds))

    def _replace(self, **fields: Any) -> Scenario:
        """A copy with these fields replaced (each already validated by the caller)."""
        other = copy.copy(self)
        for name, value in fields.items():
            object.__setattr__(other, name, value)
        return other

    def group_of(self, source: str) -> str:
        """The dependence group label of a prior source (itself when ungrouped).

        Sources of overlapping declared groups share one label (the groups
        are merged when the scenario is built).
        """
        for index, group in enumerate(self.dependent):
            if source in group:
                return f"group{index}"
        return source


def _merged_groups(groups: Iterable[Iterable[str]]) -> tuple[frozenset[str], ...]:
    """Declared dependence groups with overlapping ones merged, in first-declared order."""
    merged: list[frozenset[str]] = []
    for group in groups:
        current = frozenset(group)
        kept = []
        at = None
        for k, other in enumerate(merged):
            if other & current:
                current |= other
                at = k if at is None else at
            else:
                kept.append(other)
        if at is None:
            kept.append(current)
        else:
            kept.insert(at, current)
        merged = kept
    return tuple(merged)
