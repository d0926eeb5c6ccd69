"""The observer engine: prediction and correction, written once for one run or many.

Two uses of the same steps (docs/architecture.md, "The observer"):

- :class:`~cdci_gen.observer.Observer`: one run, streaming; bounds are
  Python floats (:class:`ScalarBounds`);
- :class:`~cdci_gen.observer.lockstep.LockstepObserver`: ``N`` runs that
  share every row but the bounds (Monte Carlo runs), in lockstep; bounds
  are arrays of ``N`` (:class:`ArrayBounds`).

Everything the steps decide from risks alone (supports, fresh risks, the
correction search's plan, the failure events) is computed once whatever the
bounds are; every operation on bounds goes through the backend. Where the
*data* would change a decision (a reading outside the state domain, a
derived reading that is not invertible, an empty intersection, bounds that
diverge, a search whose reported risk depends on the member chosen), the
backend's policy decides: one run drops the reading or stops with a
:class:`Condition`; a batch detaches the rows concerned (they are rerun
alone, and their estimates are then the one run's).

:class:`Layout` holds what is fixed for a predictor, scenario and tables
(validation, channels, domains, events of the parameters, objectives, the
box runner); horizon fusion (:mod:`cdci_gen.observer.horizon`) plugs into
the engine's two steps.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache, reduce
from operator import attrgetter
from typing import Any, NamedTuple

import numpy as np

from cdci_gen.algebra import objective_threshold
from cdci_gen.algebra.combination import (
    PAPER_MAX_N,
    SearchPlan,
    search_plan,
)
from cdci_gen.algebra.interval import or_risk
from cdci_gen.algebra.selection import consensus_choice_arrays
from cdci_gen.algebra.wrapped import nearest_copies, nearest_representative
from cdci_gen.errors import (
    BoundingError,
    ConfidenceError,
    DivergenceError,
    InputFileError,
    ScenarioError,
    TableError,
)
from cdci_gen.logs import Reading
from cdci_gen.observer.bookkeeping import (
    LEANS_ON_PAST,
    PAST,
    Event,
    footprint,
    joint_risk,
    merge_events,
    union_risk,
)
from cdci_gen.observer.horizon import HorizonFusion
from cdci_gen.scenario import Scenario

PREDICTION = "pred"
"""How estimates name the prediction in their expression column."""


@dataclass(frozen=True)
class Condition:
    """A result condition that ended the estimate.

    Attributes
    ----------
    kind : {"diverged", "empty_intersection", "bounding_failed"}
        ``diverged``: the predicted bounds became infinite or NaN (a long
        gap, a wrong model); ``empty_intersection``: under the
        ``"intersection"`` rule the intervals of one quantity do not meet (the
        guaranteed observer's failure); ``bounding_failed``: a bound could not
        be evaluated on the box (a table queried beyond its breakpoints...).
    time : float
        When it happened (s).
    state : str or None
        The state (or derived quantity) concerned, when known.
    message : str
        What happened, in words.
    """

    kind: str
    time: float
    state: str | None
    message: str

    def __str__(self) -> str:
        where = f" in '{self.state}'" if self.state else ""
        return f"{self.kind} at t={self.time!r}{where}: {self.message}"


class HeldInput(NamedTuple):
    """An input's interval at an instant, with the failure events it holds on."""

    lower: Any
    """float, or array of the runs; None before the input's first row."""
    upper: Any
    risk: float
    events: tuple[Event, ...]


_NOT_HELD = HeldInput(None, None, 0.0, ())


def box_tail(held: Sequence[HeldInput], theta: list[float]) -> list[Any]:
    """The predictor's box after the states: the inputs (lower ends, upper ends), the parameters."""
    return [*map(_LOWER, held), *map(_UPPER, held), *theta]


_LOWER, _UPPER = attrgetter("lower"), attrgetter("upper")


class Labels(NamedTuple):
    """The expressions of a batch's piece: run ``k``'s is ``names[codes[k]]``."""

    names: tuple[str, ...]
    codes: np.ndarray | None
    """None: ``names[0]`` for every run."""

    def code_array(self, size: int) -> np.ndarray:
        return np.zeros(size, dtype=np.intp) if self.codes is None else self.codes


@dataclass(slots=True)
class Piece:
    """An interval with its bookkeeping (see :mod:`cdci_gen.observer.bookkeeping`).

    ``lower``, ``upper``: floats (one run) or arrays of the runs; ``label``:
    a str (one run) or :class:`Labels`. The rest is shared by every run.
    """

    lower: Any
    upper: Any
    risk: float
    fresh: float
    support: frozenset[str]
    label: Any
    events: tuple[Event, ...]
    """Failure events whose union contains this piece's failure (see bookkeeping)."""


@lru_cache(maxsize=8192)
def _name_expression(expression: str, labels: tuple[str, ...]) -> str:
    return re.sub(r"\bx(\d+)\b", lambda m: labels[int(m.group(1)) - 1], expression)


def _joined(op: str, n: int) -> str:
    return "(" + f" {op} ".join(f"x{j + 1}" for j in range(n)) + ")"


# -- the layout ------------------------------------------------------------


class Layout:
    """What an observer of one predictor, scenario and tables is made of, built once.

    Parameters
    ----------
    predictor : cdci_gen.runtime.predictor.Predictor
    scenario : Scenario
    tables : mapping name -> Table or (breakpoints, values), optional

    Raises
    ------
    ScenarioError, TableError
        Names that do not match the predictor's, a derived measurement it
        does not have, a table without data or data for no table.
    """

    def __init__(
        self, predictor: Any, scenario: Scenario, tables: Mapping[str, Any] | None = None
    ) -> None:
        names = scenario.names
        for kind, ours, theirs in (
            ("states", names.states, tuple(predictor.states)),
            ("inputs", names.inputs, tuple(predictor.inputs)),
            ("parameters", names.parameters, tuple(predictor.parameters)),
        ):
            if tuple(ours) != tuple(theirs):
                raise ScenarioError(
                    f"scenario {kind} {list(ours)} do not match the predictor's {list(theirs)}"
                )
        derived_names = tuple(getattr(predictor, "derived_names", ()))
        for name in scenario.measured_derived:
            if name not in derived_names:
                raise ScenarioError(f"derived measurement '{name}' is not in the predictor")
        given = dict(tables or {})
        for name in predictor.tables:
            if name not in given:
                raise TableError(f"table '{name}' has no data: pass it (--table {name}=FILE)")
        unknown = sorted(set(given) - set(predictor.tables))
        if unknown:
            raise TableError(f"table '{unknown[0]}' is not a table of the model")
        self.predictor = predictor
        self.scenario = scenario
        self.tables = given or None
        self.states: tuple[str, ...] = tuple(predictor.states)
        self.inputs: tuple[str, ...] = tuple(predictor.inputs)
        self.index = {state: i for i, state in enumerate(self.states)}
        self.channels: dict[str, tuple[str, Any]] = {}
        """Channel -> ("state", index) | ("derived", name) | ("input", index)."""
        for sensor in scenario.sensors:
            if sensor.state is not None:
                self.channels[sensor.name] = ("state", self.index[sensor.state])
            else:
                self.channels[sensor.name] = ("derived", sensor.derived)
        for j, name in enumerate(predictor.inputs):
            self.channels[name] = ("input", j)
        known = getattr(predictor, "derived_periods", {})
        self.derived_periods = {d: known[d] for d in scenario.measured_derived if d in known}
        """Derived quantities read modulo a period (``Derived(..., period=)``)."""
        self.periods: dict[str, float] = {}
        """Wrapped sensors' periods (a derived one's: its quantity's)."""
        for sensor in scenario.sensors:
            period = sensor.period
            if sensor.derived is not None:
                period = self.derived_periods.get(sensor.derived)
                if sensor.period is not None and sensor.period != period:
                    has = "no period" if period is None else f"period {period!r}"
                    raise ScenarioError(
                        f"sensor '{sensor.name}': period {sensor.period!r}, but derived "
                        f"'{sensor.derived}' of the model has {has}"
                    )
            if period is not None:
                self.periods[sensor.name] = period
        # The model's state domain met with the scenario's certain bounds
        # (Scenario(bounds=), risk 0): both hold the true state at every time,
        # so every box is clipped to them and integrated inside them (the
        # invariant passed to the runner; None without certain bounds).
        domain_lo, domain_hi = predictor.state_domain
        self.domain_lo = [float(b) for b in domain_lo]
        self.domain_hi = [float(b) for b in domain_hi]
        certain = getattr(scenario, "bounds", None) or {}
        for i, state in enumerate(self.states):
            if state in certain:
                lo, hi = certain[state]
                self.domain_lo[i] = max(self.domain_lo[i], float(lo))
                self.domain_hi[i] = min(self.domain_hi[i], float(hi))
                if not self.domain_lo[i] <= self.domain_hi[i]:
                    raise ScenarioError(
                        f"bounds: '{state}' in [{lo!r}, {hi!r}] does not meet the model's "
                        f"domain of '{state}' [{predictor.state_domain[0][i]!r}, "
                        f"{predictor.state_domain[1][i]!r}]"
                    )
        self.invariant = (
            (np.array(self.domain_lo), np.array(self.domain_hi)) if certain else None
        )
        self.theta = [scenario.parameters[q].lower for q in predictor.parameters] + [
            scenario.parameters[q].upper for q in predictor.parameters
        ]
        self.input_supports = [frozenset({self.prior_tag(u)}) for u in predictor.inputs]
        # The parameters' failure events (one per parameter, the same at every
        # instant); one of risk 0 is certain and counts nowhere, so it is left out.
        self.parameter_events = [
            Event(("parameter", q), scenario.parameters[q].risk, frozenset({self.prior_tag(q)}))
            for q in predictor.parameters
            if scenario.parameters[q].risk > 0.0
        ]
        # Every tag of a support is PAST, a prior tag of this observer's, or
        # a reading's "<channel>@<instant>" (a channel is an identifier).
        self.prior_tags = frozenset(
            self.prior_tag(name)
            for name in (*self.states, *predictor.inputs, *predictor.parameters)
        )
        self.not_current = self.prior_tags | {PAST}
        measured = scenario.measured_derived
        self.target = {d: self.index[names.derived[d]] for d in measured}
        """Derived quantity -> the index of the state its inverse map bounds."""
        self.angle_periods = {self.index[s.state]: s.period for s in scenario.sensors
                              if s.state is not None and s.period is not None}
        """State index -> period, of the angles (read by a wrapped sensor, or the
        target of a wrapped derived reading: docs/observer.md, "Angles")."""
        self.angle_periods.update({self.target[d]: p for d, p in self.derived_periods.items()})
        self.read_by = {
            d: tuple(self.index[s] for s in names.states_read_by(d)) for d in measured
        }
        self.rule = scenario.correction
        self.objective = {name: float(level) for name, level in scenario.objectives.items()}
        self.threshold = {k: objective_threshold(b) for k, b in self.objective.items()}
        self.limits = [self.threshold.get(state) for state in self.states]
        """Each state's risk threshold (None: no objective)."""
        self._runner: Any = None

    def prior_tag(self, name: str) -> str:
        return f"prior:{self.scenario.group_of(name)}"

    @property
    def runner(self) -> Any:
        """The predictor's box runner for these tables (made on first use)."""
        if self._runner is None:
            self._runner = self.predictor.box_runner(
                self.tables, validated=self.scenario.validated
            )
        return self._runner

    def quantity_of(self, channel: str) -> Any:
        """What a sensor channel measures: a state index or a derived name."""
        return self.channels[channel][1]


# -- the bounds backends -----------------------------------------------------


class ScalarBounds:
    """Bounds as Python floats: one run. Its policy: drop the reading, or stop (a condition)."""

    size = 1
    """Runs."""

    def __init__(self) -> None:
        self.engine: Engine | None = None
        self._domain: list[tuple[float, float]] = []

    def bind(self, engine: Engine) -> None:
        """Serve ``engine`` (its layout's domain kept at hand for the per-instant clip)."""
        self.engine = engine
        layout = engine.layout
        self._domain = list(zip(layout.domain_lo, layout.domain_hi, strict=True))

    def detach(self, rows: np.ndarray, why: str) -> bool:
        """The one run cannot leave: False (the caller goes on with the one run's rule)."""
        return False

    def label_parts(self, label: str) -> tuple[list[str], np.ndarray]:
        return [label], np.zeros(1, dtype=np.intp)

    def choice(self, lower: np.ndarray, upper: np.ndarray, names: list[str], codes: np.ndarray):
        return float(lower[0]), float(upper[0]), names[int(codes[0])]

    def full(self, value: float) -> float:
        return value

    def name(self, text: str) -> str:
        return text

    def key(self, label: str) -> str:
        return label

    def relabel(self, template: str, label: str) -> str:
        return template.format(label)

    def compose(self, text: str, pieces: Sequence[Piece]) -> str:
        return _name_expression(text, tuple([p.label for p in pieces]))

    def rows(self, readings: list[Reading]) -> list[Reading]:
        """The instant's readings, their bounds those of the rows in the batch."""
        return readings

    def clip(self, i: int, lower: float, upper: float) -> tuple[float, float, bool]:
        """State ``i``'s interval clipped to the domain, and whether that moved it.

        ``min(max(lower, d_lo), d_hi)`` and ``max(min(upper, d_hi), d_lo)``, as
        comparisons (cheaper on the per-instant path; the same operand in every case).
        """
        if not lower <= upper:
            engine = self.engine
            raise BoundingError(
                f"state '{engine.layout.states[i]}': inverted interval [{lower!r}, {upper!r}] "
                f"at t={engine.time!r} (a bug in the predictor or the correction)"
            )
        d_lo, d_hi = self._domain[i]
        moved = False
        if d_lo > lower:
            lower, moved = d_lo, True
        if d_hi < lower:
            lower, moved = d_hi, True
        if d_hi < upper:
            upper, moved = d_hi, True
        if d_lo > upper:
            upper, moved = d_lo, True
        return lower, upper, moved

    def wrap(self, lower, upper, period, around: Piece):
        """The reading's copy nearest the prediction; None: drop the reading."""
        return nearest_representative(lower, upper, period, around.lower, around.upper)

    def within(self, lower, upper, d_lo, d_hi):
        """A reading clipped to the state domain; None: wholly outside, drop it."""
        if d_lo > lower:  # max(lo, domain_lo)
            lower = d_lo
        if d_hi < upper:  # min(hi, domain_hi)
            upper = d_hi
        if lower > upper:
            return None
        return lower, upper

    def hull_input(self, old: HeldInput, lower, upper) -> tuple[Any, Any]:
        return min(old.lower, lower), max(old.upper, upper)

    def intersection(self, time: float, name: str, pieces: Sequence[Piece]):
        """The intersection of the pieces; None after an empty one (a condition)."""
        lo = max(p.lower for p in pieces)
        hi = min(p.upper for p in pieces)
        if lo > hi:
            self.engine.condition = Condition(
                "empty_intersection",
                time,
                name,
                "the intervals "
                + ", ".join(f"{p.label}=[{p.lower!r}, {p.upper!r}]" for p in pieces)
                + " do not meet",
            )
            return None
        return lo, hi

    def union(self, pieces: Sequence[Piece], risks: tuple[float, ...]):
        lo = min(p.lower for p in pieces)
        hi = max(p.upper for p in pieces)
        return lo, hi, reduce(or_risk, risks)

    def search(self, plan: SearchPlan, pieces: Sequence[Piece], rule: str):
        """The plan member the rule chooses: (lo, hi, risk, label), None: no member holds."""
        lowers = [float(p.lower) for p in pieces]
        uppers = [float(p.upper) for p in pieces]
        pos, chosen = plan.choose(rule, lowers, uppers)
        if chosen is None:
            return None
        label = _name_expression(plan.texts[pos], tuple([p.label for p in pieces]))
        return chosen[0], chosen[1], plan.reported[pos], label

    def pair(self, base: Piece, other: Piece, better: Piece):
        """Eq. 11's intersection of two pieces, or ``better`` where they do not meet."""
        lo, hi = max(base.lower, other.lower), min(base.upper, other.upper)
        if lo <= hi:
            return lo, hi, f"({base.label} &dep {other.label})"
        return better.lower, better.upper, better.label

    def propagate(self, t0: float, t1: float, pieces: Sequence[Piece], inputs: list):
        """The box propagated from t0 to t1 (``inputs``: :attr:`Engine.inputs`): (lower,
        upper) lists; None after a condition."""
        engine = self.engine
        layout = engine.layout
        box = [p.lower for p in pieces] + [p.upper for p in pieces] + inputs
        try:
            y = layout.runner.propagate(t0, t1, box, domain=layout.invariant)
        except DivergenceError as error:
            engine.condition = Condition("diverged", t1, None, str(error))
            return None
        except BoundingError as error:
            engine.condition = Condition("bounding_failed", t1, None, str(error))
            return None
        n = len(pieces)
        lo, hi = y[:n], y[n:]
        if not all(map(math.isfinite, y)):
            for i, (a, b) in enumerate(zip(lo, hi, strict=True)):
                if not (math.isfinite(a) and math.isfinite(b)):
                    state = layout.states[i]
                    engine.condition = Condition(
                        "diverged",
                        t1,
                        state,
                        f"the predicted bounds of '{state}' became [{a!r}, {b!r}] "
                        f"after propagating from t={t0!r}",
                    )
                    return None
        return lo, hi

    def invert(self, name: str, columns: list, y_lo, y_hi, target: int):
        """The target interval the model's inverse map gives; None: not invertible."""
        layout = self.engine.layout
        try:
            lo, hi = layout.runner.derived(name, columns, y_lo, y_hi)
        except BoundingError:
            return None
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            return None
        if layout.domain_lo[target] > hi or lo > layout.domain_hi[target]:
            # the reading failed, or the bounds do not hold (Corrected.outside)
            engine = self.engine
            engine._outside.setdefault(target, engine._outside_note(
                target, f"{name}[{y_lo!r}, {y_hi!r}] as", lo, hi))
            return None
        return max(lo, layout.domain_lo[target]), min(hi, layout.domain_hi[target])

    def settle(self, time: float) -> None:
        """Rows to keep after this instant's correction (one run: no row ever leaves)."""
        return None


class ArrayBounds:
    """Bounds as arrays of the runs in lockstep. Its policy: detach the rows concerned.

    A detached row keeps a valid (ordered, finite) placeholder until the end
    of the instant, when the engine drops it (:meth:`settle`).
    """

    def __init__(self, runs: int) -> None:
        self.engine: Engine | None = None
        self.ids = np.arange(runs)
        """The log's run (column) of each row."""
        self.detached: dict[int, tuple[float, str]] = {}
        """Run -> (time, why) of the runs that left the lockstep."""
        self.bad = np.zeros(runs, dtype=bool)
        self.why: list[str] = []

    def bind(self, engine: Engine) -> None:
        """Serve ``engine``."""
        self.engine = engine

    @property
    def size(self) -> int:
        return self.ids.size

    def detach(self, rows: np.ndarray, why: str) -> bool:
        """Mark ``rows`` to leave at the end of the step: True."""
        self._mark(rows, why)
        return True

    def label_parts(self, label: Labels) -> tuple[list[str], np.ndarray]:
        return list(label.names), label.code_array(self.ids.size)

    def choice(self, lower: np.ndarray, upper: np.ndarray, names: list[str], codes: np.ndarray):
        return lower, upper, Labels(tuple(names), codes)

    def full(self, value: float) -> np.ndarray:
        return np.full(self.ids.size, value)

    def name(self, text: str) -> Labels:
        return Labels((text,), None)

    def key(self, label: Labels) -> tuple[str, ...]:
        # the one run names an event by its label; the labels a piece may
        # take over the runs name it as uniquely
        return label.names

    def relabel(self, template: str, label: Labels) -> Labels:
        return Labels(tuple(template.format(name) for name in label.names), label.codes)

    def compose(self, text: str, pieces: Sequence[Piece]) -> Labels:
        return self._compose([text], pieces, None)

    def _compose(self, texts: list[str], pieces: Sequence[Piece], pos) -> Labels:
        """Each run's expression: its plan member's text named by its inputs' labels."""
        columns, sizes = [], []
        if pos is not None:
            columns.append(pos)
            sizes.append(len(texts))
        for p in pieces:
            if p.label.codes is not None and len(p.label.names) > 1:
                columns.append(p.label.codes)
                sizes.append(len(p.label.names))
        if not columns:
            names = tuple(p.label.names[0] for p in pieces)
            return Labels((_name_expression(texts[0], names),), None)
        rows, codes = _merge_codes(columns, sizes)
        out = []
        for row in rows.tolist():
            it = iter(row)
            text = texts[next(it)] if pos is not None else texts[0]
            names = tuple(
                p.label.names[next(it)]
                if p.label.codes is not None and len(p.label.names) > 1
                else p.label.names[0]
                for p in pieces
            )
            out.append(_name_expression(text, names))
        return Labels(tuple(out), codes)

    def _mark(self, failed: np.ndarray, why: str) -> None:
        if failed.any():
            self.bad |= failed
            self.why.append(why)

    def rows(self, readings: list[Reading]) -> list[Reading]:
        ids = self.ids
        return [Reading(r.time, r.channel, r.lower[ids], r.upper[ids], r.risk, r.line)
                for r in readings]

    def clip(self, i: int, lower: np.ndarray, upper: np.ndarray) -> tuple[Any, Any, bool]:
        """ScalarBounds.clip on arrays (the same comparisons, so the same floats)."""
        if not (lower <= upper).all():
            raise BoundingError(
                f"state '{self.engine.layout.states[i]}': inverted interval at "
                f"t={self.engine.time!r} (a bug in the predictor or the correction)"
            )
        layout = self.engine.layout
        d_lo, d_hi = layout.domain_lo[i], layout.domain_hi[i]
        if math.isinf(d_lo) and math.isinf(d_hi):
            return lower, upper, False
        lower = np.where(d_lo > lower, d_lo, lower)
        lower = np.where(d_hi < lower, d_hi, lower)
        upper = np.where(d_hi < upper, d_hi, upper)
        upper = np.where(d_lo > upper, d_lo, upper)
        return lower, upper, True

    def wrap(self, lower, upper, period, around: Piece):
        lo, hi, found = nearest_copies(lower, upper, period, around.lower, around.upper)
        if not found.any():  # every run drops the reading, as one run does
            return None
        self._mark(~found, "a wrapped reading without a usable copy")
        return lo, hi

    def within(self, lower, upper, d_lo, d_hi):
        lo = np.where(d_lo > lower, d_lo, lower)
        hi = np.where(d_hi < upper, d_hi, upper)
        dropped = lo > hi
        if dropped.any():  # one run drops this reading there
            self._mark(dropped, "a reading outside the state domain")
            hi = np.where(dropped, lo, hi)
        return lo, hi

    def hull_input(self, old: HeldInput, lower, upper) -> tuple[Any, Any]:
        return np.minimum(old.lower, lower), np.maximum(old.upper, upper)

    def intersection(self, time: float, name: str, pieces: Sequence[Piece]):
        lo, hi = pieces[0].lower, pieces[0].upper
        for p in pieces[1:]:
            lo = np.maximum(lo, p.lower)
            hi = np.minimum(hi, p.upper)
        empty = lo > hi
        if empty.any():
            self._mark(empty, "an empty intersection")
            hi = np.where(empty, lo, hi)
        return lo, hi

    def union(self, pieces: Sequence[Piece], risks: tuple[float, ...]):
        lo, hi = pieces[0].lower, pieces[0].upper
        for p in pieces[1:]:
            lo = np.minimum(lo, p.lower)
            hi = np.maximum(hi, p.upper)
        return lo, hi, reduce(or_risk, risks)

    def search(self, plan: SearchPlan, pieces: Sequence[Piece], rule: str):
        """ScalarBounds.search per run, vectorized; the reported risk shared.

        Rows where every member is empty (one run falls back to the union)
        and, under the paper's rule, rows whose member reports another risk
        than the most common one are detached.
        """
        low = np.stack([p.lower for p in pieces])  # (n, N)
        up = np.stack([p.upper for p in pieces])
        lo, hi, empty = plan.table.bounds_numpy(low, up)  # every candidate, every run
        members = plan.order_array
        lo, hi, empty = lo[members], hi[members], empty[members]
        nonempty = ~empty
        if rule == "paper":
            pos = np.argmin(np.where(empty, np.inf, hi - lo), axis=0)
        else:
            pos = consensus_choice_arrays(lo, hi, empty, low, up)
        none = ~nonempty.any(axis=0)
        self._mark(none, "every member of the correction search empty")
        reported = np.asarray(plan.reported)[pos]
        risk = plan.reported[0]
        if rule == "paper":
            alive = reported[~self.bad]
            if alive.size:
                risk = Counter(alive.tolist()).most_common(1)[0][0]
            self._mark(reported != risk, "the paper's rule reports another risk")
        columns = np.arange(pos.size)
        texts = list(plan.texts)
        chosen_lo, chosen_hi = lo[pos, columns], hi[pos, columns]
        if none.any():
            chosen_hi = np.where(none, chosen_lo, chosen_hi)
        return chosen_lo, chosen_hi, risk, self._compose(texts, pieces, pos)

    def pair(self, base: Piece, other: Piece, better: Piece):
        lo = np.maximum(base.lower, other.lower)
        hi = np.minimum(base.upper, other.upper)
        meet = lo <= hi
        # run k's label: "(b &dep o)" where they meet, better's label where not
        label = self._compose(["(x1 &dep x2)", "x3"], [base, other, better],
                              (~meet).astype(np.intp))
        return np.where(meet, lo, better.lower), np.where(meet, hi, better.upper), label

    def propagate(self, t0: float, t1: float, pieces: Sequence[Piece], inputs: list):
        """The N boxes propagated (``BoxRunner.propagate_rows``: one C call, each row
        bit for bit the one run's ``propagate``), the rows that fail detached."""
        layout = self.engine.layout
        runner = layout.runner
        size, n = self.ids.size, len(pieces)
        columns = [p.lower for p in pieces] + [p.upper for p in pieces] + inputs
        boxes = np.empty((size, len(columns)))
        for j, column in enumerate(columns):
            boxes[:, j] = column
        y = runner.propagate_rows(t0, t1, boxes, domain=layout.invariant)
        failed = ~np.isfinite(y).all(axis=1)
        if failed.any():
            self._mark(failed, "diverged or bounding failed")
            keep = self.settle(t1)
            y = y[keep]
            if not keep.any():
                return None
        return [y[:, i] for i in range(n)], [y[:, n + i] for i in range(n)]

    def invert(self, name: str, columns: list, y_lo, y_hi, target: int):
        layout = self.engine.layout
        boxes = np.empty((self.ids.size, len(columns)))
        for j, column in enumerate(columns):
            boxes[:, j] = column
        # one C call for the N boxes, each row the one run's derived call
        lo, hi, failed = layout.runner.derived_batch(name, boxes, y_lo, y_hi)
        failed |= ~(np.isfinite(lo) & np.isfinite(hi) & (lo <= hi))
        d_lo, d_hi = layout.domain_lo[target], layout.domain_hi[target]
        lo = np.maximum(lo, d_lo)
        hi = np.minimum(hi, d_hi)
        failed |= ~(lo <= hi)
        if failed.any():  # one run notes "not invertible" there
            self._mark(failed, "a derived reading not invertible")
            lo = np.where(failed, d_lo, lo)
            hi = np.where(failed, lo, hi)
            lo = np.where(np.isfinite(lo), lo, 0.0)
            hi = np.where(np.isfinite(hi), hi, lo)
        return lo, hi

    def settle(self, time: float) -> np.ndarray | None:
        """Detach the rows marked at this instant; the mask of rows kept (None: all)."""
        if not self.bad.any():
            return None
        why = "; ".join(dict.fromkeys(self.why))
        for run in self.ids[self.bad].tolist():
            self.detached.setdefault(int(run), (time, why))
        keep = ~self.bad
        self.ids = self.ids[keep]
        self.bad = np.zeros(self.ids.size, dtype=bool)
        self.why = []
        self.engine.take(keep)
        return keep

    @staticmethod
    def take(piece: Piece, keep: np.ndarray) -> Piece:
        label = piece.label
        if label.codes is not None:
            label = Labels(label.names, label.codes[keep])
        return Piece(
            piece.lower[keep], piece.upper[keep], piece.risk, piece.fresh, piece.support,
            label, piece.events,
        )


def _merge_codes(
    columns: Sequence[np.ndarray], sizes: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Distinct rows of integer columns (column j in [0, sizes[j])): (unique keys' rows, codes)."""
    key = np.zeros(columns[0].shape[0], dtype=np.int64)
    for column, size in zip(columns, sizes, strict=True):
        key = key * size + column
    unique, codes = np.unique(key, return_inverse=True)
    rows = np.empty((unique.size, len(columns)), dtype=np.int64)
    rest = unique.copy()
    for j in range(len(columns) - 1, -1, -1):
        rows[:, j] = rest % sizes[j]
        rest //= sizes[j]
    return rows, codes.reshape(-1)


# -- the engine --------------------------------------------------------------


@dataclass
class Corrected:
    """One instant's correction, for the front end to report."""

    pieces: list[Piece]
    """Each state's corrected piece (clipped to the domain)."""
    notes: dict[int, str]
    """State index -> why a derived reading was not used (by the one run, or by
    every run of a lockstep)."""
    derived: dict[str, Piece]
    """Each derived quantity's combined readings (risk below 1)."""
    horizon: list | None
    """Horizon fusion's choice per state (None: the rule's result), or None without it."""
    outside: dict[int, str] = field(default_factory=dict)
    """State index -> a reading of it wholly outside its domain and certain
    bounds: either the reading failed or the bounds do not hold, which the
    readings cannot tell, so the state's estimate claims nothing there
    (risk 1; docs/correction.md §6c)."""

    def reported(self, layout: Layout) -> tuple[list, list, list, list, list]:
        """What the estimate says of the states, as columns (state order): lower,
        upper (floats, or arrays of the runs), risk, expression (a str, or
        :class:`Labels`) and whether the risk meets the objective (None: none).

        Horizon fusion's choice where it made one, else the rule's piece (its
        expression with the note of a derived reading not used); a state
        read outside its domain and certain bounds (:attr:`outside`) at
        risk 1, the note in its expression.
        """
        notes, horizon, limits = self.notes, self.horizon, layout.limits
        lower, upper, risk, label, met = [], [], [], [], []
        for i, piece in enumerate(self.pieces):
            choice = horizon[i] if horizon else None
            if choice is None:
                limit = limits[i]
                lower.append(piece.lower)
                upper.append(piece.upper)
                risk.append(piece.risk)
                label.append(_noted(piece.label, notes[i]) if i in notes else piece.label)
                met.append(None if limit is None else piece.risk <= limit)
            else:
                lower.append(choice.lower)
                upper.append(choice.upper)
                risk.append(choice.risk)
                label.append(choice.label)
                met.append(choice.objective_met)
        for i, note in self.outside.items():
            risk[i] = 1.0
            label[i] = _noted(label[i], note)
            met[i] = None if met[i] is None else False
        return lower, upper, risk, label, met


def _noted(label: Any, note: str) -> Any:
    """An expression with a note: a str (one run), or each name of a :class:`Labels`."""
    if isinstance(label, Labels):
        return Labels(tuple(f"{name} [{note}]" for name in label.names), label.codes)
    return f"{label} [{note}]"


def dependent_pair(ops: Any, base: Piece, other: Piece, objective: float) -> Piece:
    """Combine two intervals that may be dependent (eqs. 11, 12).

    The choice looks at risks only, never at the bounds, so the reported
    risk needs no allowance for selection. When the summed risks (eq. 11)
    reach the objective: the intersection, or should it be empty (one
    of them has failed) the one of lower risk, reported with the sum.
    Otherwise the one of lower risk alone (their union, eq. 12, would be
    as risky and wider); equal risks go to ``base``, a fixed order. Either
    fails only if ``base`` or ``other`` does, so the result's fresh risk is
    at most the sum of theirs (LEANS_ON_PAST when either leans on the past).
    """
    better = base if base.risk <= other.risk else other
    both = min(1.0, base.risk + other.risk)
    if both <= objective_threshold(objective):
        fresh = min(1.0, base.fresh + other.fresh)
        events = merge_events([base.events, other.events])
        lo, hi, label = ops.pair(base, other, better)
        return Piece(lo, hi, both, fresh, base.support | other.support, label, events)
    return better


class Engine:
    """The prediction-correction steps over one bounds backend (see the module docstring).

    Parameters
    ----------
    layout : Layout
    ops : ScalarBounds or ArrayBounds
    source : str
        The log's name, for error messages.
    """

    def __init__(self, layout: Layout, ops: Any, source: str) -> None:
        self.layout = layout
        self.ops = ops
        ops.bind(self)
        self.source = source
        m = len(layout.inputs)
        self.held: list[HeldInput] = [_NOT_HELD] * m
        """Each input as held from its last row on."""
        self.inputs: list[Any] = box_tail(self.held, layout.theta)
        """The box's tail for the predictor (:func:`box_tail`), kept with :attr:`held`."""
        self._inputs_held = False
        # The failure events of the input rows held and of the parameters,
        # risk > 0 (updated with the inputs).
        self._risky_items = list(layout.parameter_events)
        self.time: float | None = None
        self.pieces: list[Piece] = []
        self.instant = 0
        self.condition: Condition | None = None
        self.restarts: list[tuple[Condition, float]] = []
        """Each divergence the one run recovered from (docs/observer.md, "Faults"):
        the condition and the time of the instant it restarted at."""
        self.lost: Condition | None = None
        """The divergence that lost the box, until a restart (None: the box is held)."""
        self._labels = {channel: ops.name(channel) for channel in layout.channels}
        """Each channel's label (as the backend writes it)."""
        self._outside: dict[int, str] = {}
        """State index -> the first of this instant's readings of it wholly
        outside its domain and certain bounds (one run only: the lockstep
        detaches such a run)."""
        self._prediction_label = ops.name(PREDICTION)
        self.horizon = (
            HorizonFusion(layout.scenario.horizon, layout, ops)
            if layout.scenario.horizon is not None else None
        )

    # -- one instant ------------------------------------------------------

    def instant_update(self, time: float, readings: Sequence[Reading]) -> Corrected | None:
        """Predict to ``time``, apply its input rows, correct with its sensor rows.

        ``readings`` are one instant's rows (their bounds floats, or arrays
        of every run of the log). None when it has no sensor reading, or
        after a condition (``self.condition``) or when no row is left.
        """
        channels = self.layout.channels
        inputs: list[Reading] = []
        sensors: list[Reading] = []
        first_derived = None
        for r in readings:
            kind = channels[r.channel][0]
            if kind == "input":
                inputs.append(r)
            else:
                sensors.append(r)
                if first_derived is None and kind == "derived":
                    first_derived = r
        if self.time is None:
            self._start()
        elif time > self.time and self.lost is None:
            if not self._inputs_held:
                self._check_inputs(sensors[0] if sensors else inputs[0])
            if not self._predict(self.time, time) and not self._lose():
                return None
        self.time = time
        held = self._apply_inputs(self.ops.rows(inputs))
        self.instant += 1
        if not sensors:
            return None
        if first_derived is not None and not self._inputs_held:
            self._check_inputs(first_derived)
        if self.lost is not None:
            return self._restart(time, sensors)
        return self._correct(time, self.ops.rows(sensors), held)

    # -- a lost box: restart from the readings alone ----------------------

    def _lose(self) -> bool:
        """After a failed prediction: True when the run goes on without a box (a
        divergence of one run, without horizon fusion, whose every state a
        restart can bound), to restart at the first instant reading every state
        (:meth:`_restart`); False when the condition stops the estimate. (Only
        :class:`ScalarBounds` states a condition: a batch detaches its rows.)"""
        condition = self.condition
        if (
            condition is None
            or condition.kind != "diverged"
            or self.horizon is not None
            or not self._restartable()
        ):
            return False
        self.lost, self.condition = condition, None
        return True

    def _restartable(self) -> bool:
        """Whether every state is read directly by a sensor or has a finite domain."""
        layout = self.layout
        read = {key for kind, key in layout.channels.values() if kind == "state"}
        return all(
            i in read or (math.isfinite(layout.domain_lo[i]) and math.isfinite(layout.domain_hi[i]))
            for i in range(len(layout.states))
        )

    def _restart(self, time: float, readings: list[Reading]) -> Corrected | None:
        """The box from this instant's readings alone, if they read every state
        without a finite domain (else None: no estimate, still lost).

        A state's interval is its readings' combination under the rule, a
        state no reading reads its finite domain (and certain bounds, risk 0).
        Sound whatever made the box diverge: the readings' errors are fresh,
        independent of everything before, so the box fails only inside the
        events of the readings it is made of (docs/observer.md, "Faults").
        Derived readings, which need a box to invert, wait for the next instant.
        """
        layout = self.layout
        by_state: dict[int, list[Reading]] = {}
        for r in readings:
            kind, key = layout.channels[r.channel]
            if kind == "state":
                by_state.setdefault(key, []).append(r)
        self._outside = {}
        pieces: list[Piece] = []
        for i, state in enumerate(layout.states):
            rows = by_state.get(i)
            if rows is None:
                lo, hi = layout.domain_lo[i], layout.domain_hi[i]
                if not (math.isfinite(lo) and math.isfinite(hi)):
                    return None
                pieces.append(Piece(lo, hi, 0.0, 0.0, frozenset(), self.ops.name("domain"), ()))
                continue
            result = self._measured(time, state, i, rows, layout.objective[state])
            if result is None:
                return None
            lo, hi, _ = self.ops.clip(i, result.lower, result.upper)
            pieces.append(Piece(lo, hi, result.risk, result.fresh, result.support,
                                result.label, result.events))
        lost, self.lost = self.lost, None
        self.restarts.append((lost, time))
        self.pieces = pieces
        note = f"restarted: the box diverged at t={lost.time!r}"
        notes = dict.fromkeys(range(len(pieces)), note)
        return Corrected(pieces, notes, {}, None, self._outside)

    def _measured(
        self, time: float, name: str, state: int | None, rows: list[Reading], objective: float
    ) -> Piece | None:
        """A quantity's readings combined without a box (a restart; a derived quantity's,
        before the inverse). None after a condition or when no reading is left (each
        outside the domain, or without a usable copy). ``state``: the state read (its
        domain clips the readings), or None.

        Wrapped readings of one or two channels are each moved to their copy
        nearest the first (with two, a failed first reading moves the other
        to a copy of its own angle: any union, and an intersection that needs
        both to hold, stay sound). Of three channels or more, each channel's
        first reading is in turn the anchor: moved next to a failed anchor,
        two correct readings may land on different copies, and a rule's
        interval whose event holds (only the anchor failed) miss the truth.
        Next to a correct anchor every correct reading keeps the truth's copy
        (it meets the anchor there; when two copies meet it the reading is
        dropped). So: when no anchor drops a reading, the hull of each
        anchor's combination, at the largest of their risks (the rule's, the
        same plan for each): the rule's event needs a correct reading, so it
        holds the truth whenever that event does; else the union of the
        readings as read (any copy holds the angle when the reading does), at
        the union's risk (docs/observer.md, "Angles").
        """
        periods = self.layout.periods
        if not (periods and any(r.channel in periods for r in rows)
                and len({r.channel for r in rows}) > 2):
            pieces = self._reading_pieces(rows, state, objective, rows[0])
            return self._combine(time, name, pieces, objective) if pieces else None
        ops = self.ops
        plain = self._reading_pieces(rows, state, objective)  # as read: only the domain's drops
        if not plain:
            return None
        anchors = {r.channel: r for r in reversed(rows)}  # each channel's first reading
        results = []
        for anchor in anchors.values():
            moved = self._reading_pieces(rows, state, objective, anchor)
            if len(moved) < len(plain):  # a reading without a usable copy
                results = []
                break
            result = self._combine(time, name, moved, objective)
            if result is None:
                return None
            results.append(result)
        if results:
            lo, hi, _ = ops.union(results, tuple([float(r.risk) for r in results]))
            risk = max(r.risk for r in results)
            fresh = max(r.fresh for r in results)
            label = ops.compose(
                "hull(" + "; ".join(f"x{j + 1}" for j in range(len(results))) + ")", results
            )
        else:
            risks = tuple([float(p.risk) for p in plain])
            lo, hi, risk = ops.union(plain, risks)
            _, fresh = footprint("union", risks, objective, tuple([p.fresh for p in plain]))
            label = ops.compose(_joined("|", len(plain)), plain)
        support = frozenset().union(*[p.support for p in plain])
        events = (Event(("correction", name, self.instant), risk, support),)
        return Piece(lo, hi, risk, fresh, support, label, events)

    def take(self, keep: np.ndarray) -> None:
        """Keep only the rows ``keep`` of a batch (the backend detached the others)."""
        take = self.ops.take
        self.pieces = [take(p, keep) for p in self.pieces]
        self.held = [
            h if h.lower is None else HeldInput(h.lower[keep], h.upper[keep], h.risk, h.events)
            for h in self.held
        ]
        self.inputs = box_tail(self.held, self.layout.theta)
        if self.horizon is not None:
            self.horizon.take(keep)

    def _start(self) -> None:
        layout, ops = self.layout, self.ops
        self.pieces = []
        for i, state in enumerate(layout.states):
            prior = layout.scenario.initial[state]
            support = frozenset({layout.prior_tag(state)})
            event = Event(("initial", state), prior.risk, support)
            d_lo, d_hi = layout.domain_lo[i], layout.domain_hi[i]
            lo = min(max(prior.lower, d_lo), d_hi)
            hi = max(min(prior.upper, d_hi), d_lo)
            period = layout.angle_periods.get(i)
            if period is not None and hi - lo >= period and d_lo == -math.inf \
                    and d_hi == math.inf:
                # an angle's interval a period wide holds every angle, as does
                # one two periods wide: on it every reading has a copy wholly
                # inside the prediction (docs/observer.md, "Angles"), where a
                # period and a little would leave the first one dropped
                mid = lo / 2 + hi / 2
                lo, hi = min(lo, mid - period), max(hi, mid + period)
            self.pieces.append(Piece(
                ops.full(lo), ops.full(hi), prior.risk, LEANS_ON_PAST, support,
                ops.name("initial"), (event,),
            ))

    def _check_inputs(self, reading: Reading) -> None:
        """Every input has a row before ``reading`` (checked until it first holds)."""
        for h, name in zip(self.held, self.layout.inputs, strict=True):
            if h.lower is None:
                raise InputFileError(
                    self.source,
                    f"input '{name}' is needed at t={reading.time!r} but has no row before",
                    line=reading.line or None,
                    field="time",
                )
        self._inputs_held = True  # an input row is finite: every input stays held

    def _predict(self, t0: float, t1: float) -> bool:
        """Propagate the box from t0 to t1; False when a condition stopped the estimate."""
        pieces = self.pieces
        moved = self.ops.propagate(t0, t1, pieces, self.inputs)
        if moved is None:
            return False
        lo, hi = moved
        # Müller: the box holds when the corrected box, the inputs held and
        # the parameters do, so it fails inside the union of their events
        # (each distinct one counted once), one event all its components share.
        layout = self.layout
        extra = self._risky_items
        events = merge_events([*[p.events for p in pieces], extra])
        risk = union_risk(events)
        past = {PAST}
        prior_tags = layout.prior_tags
        for event in events:
            if event.risk > 0.0:
                past |= event.support & prior_tags
        support = frozenset(past)
        # It contains the events it was built from; of those, the parameters'
        # and the held input rows' may come again (the same events) beside it.
        covers = frozenset([e.key for e in extra])
        event = Event(("predicted box", self.instant), risk, support, covers)
        label, events = self._prediction_label, (event,)
        clip = self.ops.clip
        predicted = []
        for i in range(len(pieces)):
            a, b, _ = clip(i, lo[i], hi[i])
            predicted.append(Piece(a, b, risk, LEANS_ON_PAST, support, label, events))
        self.pieces = predicted
        if self.horizon is not None:
            self.horizon.propagate(t0, t1, self.inputs, extra)
            keep = self.ops.settle(t1)
            if keep is not None and not keep.any():
                return False
        return True

    def _apply_inputs(self, rows: list[Reading]) -> list[HeldInput]:
        """Set the inputs from this instant on; return each input's interval *at* it.

        At an instant where an input changes, its value there may be the old
        or the new one: the hull, holding when both rows do (the events of
        both). Each row is its own failure event, the same while it is held.
        """
        held = list(self.held)
        if not rows:
            return held
        layout, ops = self.layout, self.ops
        for index, row in enumerate(rows):
            j = layout.channels[row.channel][1]
            lower, upper = row.lower, row.upper
            event = Event(("input", row.channel, self.instant, index), row.risk,
                          layout.input_supports[j])
            row_events = (event,) if row.risk > 0.0 else ()
            old = held[j]
            if old.lower is None:
                held[j] = HeldInput(lower, upper, row.risk, row_events)
            else:
                held[j] = HeldInput(
                    *ops.hull_input(old, lower, upper), min(1.0, old.risk + row.risk),
                    old.events + row_events,
                )
            self.held[j] = HeldInput(lower, upper, row.risk, row_events)
        self._risky_items = [
            event for h in self.held for event in h.events
        ] + layout.parameter_events
        self.inputs = box_tail(self.held, layout.theta)
        return held

    # -- correction -------------------------------------------------------

    def _reading_pieces(
        self,
        readings: list[Reading],
        state: int | None,
        objective: float,
        prediction: Piece | None = None,
    ) -> list[Piece]:
        """The instant's readings as pieces, one per channel, pairwise independent.

        Readings of different channels are independent (fresh noise). Several
        readings of one channel at one instant (a duplicated row, say) are
        not known to be: they share the channel's support tag and are
        combined by the dependent rules (:func:`dependent_pair`), in log
        order, so they never count as independent evidence. A reading of a
        wrapped sensor (``Sensor(period=...)``) is first moved to its copy
        nearest ``prediction``, the state's interval before the correction
        (:func:`nearest_representative`), or dropped when no copy is usable.
        """
        layout, ops = self.layout, self.ops
        by_channel: dict[str, Piece] = {}
        bounded = False  # a state's domain with a finite end (else clipping changes nothing)
        if state is not None:
            domain_lo, domain_hi = layout.domain_lo[state], layout.domain_hi[state]
            bounded = domain_lo > -math.inf or domain_hi < math.inf
        instant = self.instant
        at = f"@{instant}"
        periods = layout.periods
        within, labels = ops.within, self._labels
        for index, r in enumerate(readings):
            channel = r.channel
            lo, hi = r.lower, r.upper
            if periods and channel in periods and prediction is not None:
                copy_ = ops.wrap(lo, hi, periods[channel], prediction)
                if copy_ is None:
                    continue
                lo, hi = copy_
            if bounded:
                kept = within(lo, hi, domain_lo, domain_hi)
                if kept is None:  # the reading failed, or the bounds do not hold
                    self._outside.setdefault(state, self._outside_note(state, channel, lo, hi))
                    continue
                lo, hi = kept
            support = frozenset({channel + at})
            event = Event((channel, instant, index), r.risk, support)
            piece = Piece(lo, hi, r.risk, r.risk, support, labels[channel], (event,))
            earlier = by_channel.get(channel)
            by_channel[channel] = (
                piece if earlier is None else dependent_pair(ops, earlier, piece, objective)
            )
        return list(by_channel.values())

    def _combine(
        self, time: float, name: str, pieces: list[Piece], objective: float
    ) -> Piece | None:
        """Correct one quantity from independent pieces; None after a condition.

        A single piece is its own correction (its failure event unchanged).
        Under a search rule, a piece whose risk bound has reached 1
        guarantees nothing and is left out (unless it is the only one); the
        ``"intersection"`` rule intersects every piece, risks and all, its
        risk the joint risk of the pieces (they all must hold).
        """
        layout, ops = self.layout, self.ops
        rule = layout.rule
        # As floats: what a CI of each piece holds, and what joint_risk (given
        # no events) and footprint take of each risk anyway.
        risks = tuple([float(p.risk) for p in pieces])
        if rule != "intersection" and max(risks) >= 1.0:
            pieces = [p for p in pieces if p.risk < 1.0] or pieces[:1]
            risks = tuple([float(p.risk) for p in pieces])
        if len(pieces) == 1:
            return pieces[0]
        n = len(pieces)
        if rule == "intersection":
            bounds = ops.intersection(time, name, pieces)
            if bounds is None:
                return None
            lo, hi = bounds
            # it fails when one of the pieces does: the union of their events
            events = merge_events([p.events for p in pieces])
            risk = union_risk(events)
            label = ops.compose(_joined("&", n), pieces)
            kind = "intersection"
        else:
            try:
                plan = search_plan(n, "paper", rule, risks, layout.threshold[name])
            except ConfidenceError:  # more intervals than the search takes
                raise ConfidenceError(
                    f"'{name}' at t={time!r}: {n} intervals to combine ("
                    + ", ".join(str(p.label) for p in pieces)
                    + f"), but the correction search takes at most {PAPER_MAX_N}; "
                    "correction='intersection' takes any number"
                ) from None
            found = ops.search(plan, pieces, rule) if isinstance(plan, SearchPlan) else None
            if found is not None:
                lo, hi, risk, label = found
                kind = rule
            else:
                lo, hi, risk = ops.union(pieces, risks)
                label = ops.compose(_joined("|", n), pieces)
                kind = "union"
        essential, fresh = footprint(kind, risks, objective, tuple([p.fresh for p in pieces]))
        if len(essential) == 2:
            support = pieces[essential[0]].support | pieces[essential[1]].support
        else:
            support = frozenset().union(*[pieces[j].support for j in essential])
        if kind != "intersection":  # a failure event of its own
            events = (Event(("correction", name, self.instant), risk, support),)
        return Piece(lo, hi, risk, fresh, support, label, events)

    def _outside_note(self, state: int, channel: str, lower: float, upper: float) -> str:
        layout = self.layout
        what = ("the certain bounds" if layout.states[state] in layout.scenario.bounds
                else "the model's domain")
        return (f"{channel} [{lower!r}, {upper!r}] outside {what} "
                f"[{layout.domain_lo[state]!r}, {layout.domain_hi[state]!r}]")

    def _correct(
        self, time: float, readings: list[Reading], held: list[HeldInput]
    ) -> Corrected | None:
        """Correct the predicted box with one instant's sensor readings.

        Directly measured states first; then each derived quantity (its
        readings combined, inverted through the model); then the targets of
        derived quantities, from their prediction, direct readings and
        derived intervals (see docs/observer.md, rule 4). None after a
        condition.
        """
        layout = self.layout
        by_state: dict[int, list[Reading]] = {}
        by_derived: dict[str, list[Reading]] = {}
        for r in readings:
            kind, key = layout.channels[r.channel]
            (by_state if kind == "state" else by_derived).setdefault(key, []).append(r)
        pieces = list(self.pieces)
        notes: dict[int, str] = {}
        self._outside = {}
        targets = {layout.target[d] for d in by_derived}
        for i, rows in by_state.items():
            if i in targets:
                continue
            objective = layout.objective[layout.states[i]]
            fresh = self._reading_pieces(rows, i, objective, pieces[i])
            result = self._combine(time, layout.states[i], [pieces[i], *fresh], objective)
            if result is None:
                return None
            pieces[i] = result
        derived_pieces: dict[int, list[Piece]] = {}
        combined: dict[str, Piece] = {}
        if by_derived or self.horizon is not None:  # the box's tail and the events it holds on
            tail = box_tail(held, layout.theta)
            extra = [event for h in held for event in h.events] + layout.parameter_events
        for name, rows in by_derived.items():
            target = layout.target[name]
            piece = self._derived_piece(time, name, rows, pieces, tail, extra, combined)
            if self.condition is not None:
                return None
            if piece is None:
                notes[target] = f"{name} not invertible"
                continue
            derived_pieces.setdefault(target, []).append(piece)
        for i in sorted(targets):
            objective = layout.objective[layout.states[i]]
            rows = by_state.get(i)
            placed = (
                [pieces[i], *self._reading_pieces(rows, i, objective, pieces[i])]
                if rows
                else [pieces[i]]
            )
            for piece in derived_pieces.get(i, []):
                if layout.rule == "intersection":
                    placed.append(piece)
                else:
                    placed = self._place(placed, piece, objective)
            result = self._combine(time, layout.states[i], placed, objective)
            if result is None:
                return None
            pieces[i] = result
        before = self.pieces
        clip = self.ops.clip
        for i, p in enumerate(pieces):
            lo, hi, moved = clip(i, p.lower, p.upper)
            if moved:
                pieces[i] = Piece(lo, hi, p.risk, p.fresh, p.support, p.label, p.events)
        self.pieces = pieces
        reported = {name: piece for name, piece in combined.items() if piece.risk < 1.0}
        keep = self.ops.settle(time)
        if keep is not None:  # rows left the batch
            if not keep.any():
                return None
            take = self.ops.take
            before = [take(p, keep) for p in before]
            reported = {name: take(p, keep) for name, p in reported.items()}
            if self.horizon is not None:
                tail = box_tail([h._replace(lower=h.lower[keep], upper=h.upper[keep])
                                 for h in held], layout.theta)
                by_state, by_derived = (
                    {key: [r._replace(lower=r.lower[keep], upper=r.upper[keep]) for r in rows]
                     for key, rows in group.items()}
                    for group in (by_state, by_derived)
                )
        choices = None
        if self.horizon is not None:
            choices = self.horizon.correct(time, by_state, by_derived, tail, extra, before,
                                           self.pieces)
        return Corrected(self.pieces, notes, reported, choices, self._outside)

    def _derived_piece(
        self,
        time: float,
        name: str,
        rows: list[Reading],
        pieces: list[Piece],
        tail: list[Any],
        extra: list[Event],
        combined: dict[str, Piece],
    ) -> Piece | None:
        """The target-state interval implied by this instant's readings of a derived quantity.

        ``tail``: the box's inputs and parameters (:func:`box_tail`), ``extra``
        their failure events. The readings' combination is also stored in
        ``combined[name]``.
        """
        layout = self.layout
        measured = self._measured(time, name, None, rows, layout.objective[name])
        if measured is None:
            return None
        combined[name] = measured
        target = layout.target[name]
        columns = [p.lower for p in pieces] + [p.upper for p in pieces] + tail
        bounds = self.ops.invert(name, columns, measured.lower, measured.upper, target)
        period = layout.derived_periods.get(name)
        if bounds is not None and period is not None:
            # a turn of the target turns the reading once (Derived(period=)): the
            # target lies in a copy of the inverse's interval, the one nearest its prediction
            bounds = self.ops.wrap(*bounds, period, pieces[target])
        if bounds is None:
            return None
        lo, hi = bounds
        used = [pieces[i] for i in layout.read_by[name]]
        parts = [measured, *used, *extra]  # pieces and events (risk > 0, leaning on the past)
        fresh = [p.fresh for p in (measured, *used)] + [LEANS_ON_PAST] * len(extra)
        supports = [p.support for p in parts]
        support = frozenset().union(*[p.support for p in parts if p.risk > 0])
        label = self.ops.relabel(name + "[{}]", measured.label)
        # it holds when the combined readings, the states read, the inputs and
        # the parameters hold: it fails inside the union of their events
        events = merge_events([measured.events, *[p.events for p in used], extra])
        return Piece(
            lo, hi, union_risk(events), joint_risk(fresh, supports), support, label, events
        )

    def _place(self, placed: list[Piece], piece: Piece, objective: float) -> list[Piece]:
        """Add a derived piece to the inputs of the independent search, keeping them independent.

        ``placed[0]`` is the state's prediction (or what it became); the
        others are pieces of the current readings whose failures lie in
        events of disjoint sets of readings. A piece leaning on the past is
        merged with ``placed[0]`` by the dependent rules. Otherwise it
        enters with its fresh risk (its failure lies in an event of the
        current readings it holds, of that probability), unless it shares a
        current reading with placed items: then it is merged with each of
        them by the dependent rules (eqs. 11, 12), so the inputs stay
        pairwise disjoint in the current readings they depend on, hence
        independent.
        """
        ops = self.ops
        if piece.fresh >= LEANS_ON_PAST:  # it leans on the past
            return [dependent_pair(ops, placed[0], piece, objective), *placed[1:]]
        event = Event(("fresh", ops.key(piece.label), self.instant), piece.fresh, piece.support)
        item = Piece(
            piece.lower, piece.upper, piece.fresh, piece.fresh, piece.support, piece.label,
            (event,),
        )
        # the tags of the current instant's readings in a support (no prior, no past)
        not_current = self.layout.not_current
        tags = item.support - not_current
        kept = []
        first = None
        for k, other in enumerate(placed):
            if tags & (other.support - not_current):
                item = dependent_pair(ops, other, item, objective)
                tags = item.support - not_current
                first = k if first is None else first
            else:
                kept.append(other)
        if first is None:
            return [*kept, item]
        kept.insert(first, item)
        return kept
