"""``cdci-gen observe MODEL.py --measurements data.csv``: run the observer on a log.

docs/reference.md §5. Loads the model file (or the built-in model of that name)
and its ``scenario``, finds the generated predictor (the committed one when
its header's sha256 matches the model file: a built-in model's, or
``generated/<name>.py`` beside the model's ``models/`` folder; otherwise it is
generated into the cache, ``$CDCI_GEN_CACHE`` or ``~/.cache/cdci-gen``, and
stderr says so), reads the tables and the log, runs the observer and writes
estimates.csv atomically (and the ``--plot`` figure).

Warnings (docs/reference.md §5, "Warnings"): a line on stderr for each
divergence the observer recovered from (it restarted from the readings of a
later instant), for each declared sensor without a reading in the log, and
for each state that misses its objective at more than :data:`MISS_SHARE` of
the instants where a sensor reads it; ``--strict`` turns them into exit status 1 (the
estimates still written).

Exit status: 0 on success; 2 on bad input (one line on stderr naming the
file, line and field; no output written); 1 when a result condition stopped
the estimate (diverged bounds, an empty intersection under the
``intersection`` rule): the estimates up to it are written and the condition
is the last line on stderr; 1 too under ``--strict`` when a warning was
printed.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cdci_gen.cli.arguments import add_model, add_tables, table_files

if TYPE_CHECKING:
    from cdci_gen.logs import Reading
    from cdci_gen.observer import Scenario
    from cdci_gen.observer.observer import Estimate

HELP = "run the confidence interval observer of a model file on a measurement log"

EXAMPLES = (
    ("cdci-gen observe railway --measurements out/railway_log.csv \\\n"
     "    --table r=out/railway_track.csv --plot estimates.png",
     "the log that cdci-gen demo railway wrote: estimates.csv and a figure of them"),
    ("cdci-gen observe vessel --measurements out/vessel_log.csv --strict",
     "exit 1 when a sensor never reads or a state misses its objective where measured"),
    ("cdci-gen observe car --measurements log.csv --objective psi=0.99 --objective beta=0.99",
     "other integrity objectives for the heading and the slip angle than the scenario's"),
)

MISS_SHARE = 0.1
"""A state missing its objective at more than this share of the instants
where a sensor reads it is warned about. Between readings a prediction's
risk grows past the objective by design (the vessel's x at the 10-Hz
instants between 1-Hz GNSS fixes), so only measured instants count; there
the correction meets the objective unless the readings cannot (0 misses in
the railway and vessel studies' logs)."""


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``cdci-gen observe``."""
    add_model(parser)
    parser.add_argument(
        "--measurements", required=True, metavar="CSV",
        help="log: time,channel,lower,upper,confidence (sensor readings and input rows)",
    )
    add_tables(parser, "none; a model with tables needs each: cdci-gen models lists them")
    parser.add_argument(
        "--out", default="estimates.csv", metavar="CSV",
        help="estimates file (default: estimates.csv)",
    )
    parser.add_argument("--plot", metavar="PNG",
                        help="also draw each state's interval over time (default: none)")
    parser.add_argument(
        "--correction", choices=("aware", "paper", "intersection"),
        help="override the scenario's correction rule (default: the scenario's, aware for "
        "the built-in models)",
    )
    parser.add_argument(
        "--horizon", metavar="N[,N...]",
        help="horizon fusion over the last N instants (docs/correction.md): each state the "
        "narrowest of the rule's result and the horizon estimates meeting its objective "
        "(default: off)",
    )
    parser.add_argument(
        "--faults", default="1", metavar="Q[,Q...]",
        help="with --horizon: readings allowed to fail in a horizon (default: 1)",
    )
    parser.add_argument(
        "--objective", action="append", default=[], metavar="NAME=CONF",
        help="the integrity objective of a state or derived measurement, a confidence in "
        "(0, 1), e.g. psi=0.999; repeated per name (default: the scenario's objectives; "
        "cdci-gen models lists the names)",
    )
    parser.add_argument(
        "--validated", action="store_true",
        help="predict with the validated mode: a rigorous enclosure of the bound dynamics, "
        "truncation and rounding included (docs/reference.md §3; default: the "
        "error-controlled integrator)",
    )
    parser.add_argument(
        "--strict", action="store_true",
        help="exit 1 after a warning: a declared sensor without readings, or a state "
        f"missing its objective at more than {MISS_SHARE:.0%}% of the instants it is "
        "measured (the estimates are still written; default: warn, exit 0)",
    )


def read_tables(specs: list[str]) -> dict[str, object]:
    """The ``--table NAME=CSV`` options read into tables by name."""
    from cdci_gen.logs import read_table

    return {name: read_table(file, name) for name, file in table_files(specs).items()}


def model_scenario(model_path: Path) -> tuple[dict[str, Any], Scenario]:
    """A model file's namespace and its ``scenario``.

    Raises
    ------
    ScenarioError
        The file defines no scenario, or something else under that name.
    """
    from cdci_gen.errors import ScenarioError
    from cdci_gen.model import load_model_file
    from cdci_gen.observer import Scenario

    namespace = load_model_file(model_path)
    scenario = namespace.get("scenario")
    if scenario is None:
        raise ScenarioError(f"model file {model_path} defines no 'scenario'")
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"'scenario' in {model_path} is a {type(scenario).__name__}, "
                            "not a cdci_gen Scenario")
    return namespace, scenario


def _objectives(scenario: Scenario, specs: list[str]) -> Scenario:
    """The scenario with each ``--objective NAME=CONF`` in place of its own (validated)."""
    from cdci_gen.errors import ScenarioError

    objectives = dict(scenario.objectives)
    given: set[str] = set()
    for spec in specs:
        name, sep, text = spec.partition("=")
        if not sep or not name:
            raise ScenarioError(f"--objective {spec!r}: give NAME=CONF, e.g. psi=0.999")
        if name in given:
            raise ScenarioError(f"--objective: '{name}' given twice")
        given.add(name)
        names = scenario.names
        if name not in names.states and name not in names.derived:
            known = ", ".join([*names.states, *names.derived])
            raise ScenarioError(
                f"--objective {spec!r}: '{name}' is not a state or derived measurement of the "
                f"model ({known})"
            )
        try:
            level = float(text)
        except ValueError:
            level = float("nan")
        if not 0.0 < level < 1.0:
            raise ScenarioError(
                f"--objective {spec!r}: the confidence {text!r} is not a number in (0, 1)"
            )
        objectives[name] = level
    return scenario.with_objectives(objectives)


def _whole_numbers(text: str, option: str) -> list[int]:
    from cdci_gen.errors import ScenarioError

    try:
        return [int(part) for part in text.split(",")]
    except ValueError:
        raise ScenarioError(f"{option} {text!r}: give whole numbers, e.g. 20 or 10,20") from None


def restart_warning(lost: Any, time: float) -> str:
    """The warning of a divergence the observer recovered from (docs/observer.md, "Faults")."""
    return (f"{lost}; restarted from the readings at t={time!r}, no estimate in between "
            '(docs/observer.md, "Faults")')


def bounds_warning(predictor: Any, scenario: Any, model: Any, tables: Any) -> str | None:
    """One line naming the scenario's certain bounds not proved invariant; None if all are.

    For ``cdci-gen observe``: the estimates' risks hold only while the truth
    stays within those bounds, which then is an assumption about the log.
    """
    from cdci_gen.invariance import check_bounds, input_limits

    if not scenario.bounds:
        return None
    faces = check_bounds(predictor, scenario, inputs=input_limits(model), tables=tables)
    left = [f for f in faces if f.origin == "bound" and not f.proved]
    if not left:
        return None
    names = ", ".join(f"{f.state} {'>=' if f.side == 'lower' else '<='} {f.bound:g}"
                      f"{' (disproved)' if f.verdict == 'disproved' else ''}" for f in left)
    return (f"certain bounds not proved invariant on the model: {names}; the estimates' risks "
            f"assume the truth stays within them (cdci-gen check {model.name} says where the "
            "model leaves them)")


def run(args: argparse.Namespace) -> int:
    """Run the observer; returns the exit status (0, or 1 on a result condition).

    The outputs are checked before any work; the log is streamed through
    the observer and the estimates into a temporary file renamed into place
    at the end, so memory stays flat in the log's length (without
    ``--plot``, which keeps what it draws) and bad input anywhere in the log
    leaves no output. Notices (a predictor generated into the cache) are
    printed once the run has succeeded, so that an error is the only line.
    """
    from cdci_gen.builtin import resolve_model_file
    from cdci_gen.cli import release_warnings
    from cdci_gen.emit.locate import find_predictor
    from cdci_gen.errors import InputFileError
    from cdci_gen.files import check_output
    from cdci_gen.logs import estimate_rows, iter_measurements
    from cdci_gen.observer import Observer, write_estimates
    from cdci_gen.runtime import load_predictor

    out = check_output(args.out)
    if args.plot is not None and check_output(args.plot).resolve() == out.resolve():
        raise InputFileError(args.plot, "is the --out file too: give the plot its own name")
    model_path = resolve_model_file(args.model)
    namespace, scenario = model_scenario(model_path)
    if args.correction:
        scenario = scenario.with_correction(args.correction)
    if args.objective:
        scenario = _objectives(scenario, args.objective)
    if args.horizon:
        scenario = scenario.with_horizon(
            _whole_numbers(args.horizon, "--horizon"), _whole_numbers(args.faults, "--faults")
        )
    if args.validated:
        scenario = scenario.with_validated()
    tables = read_tables(args.table)
    notices: list[str] = []
    predictor = load_predictor(find_predictor(model_path, namespace["model"],
                                              notify=notices.append))
    observer = Observer(predictor, scenario, tables=tables, source=args.measurements)
    watch = _Watch(scenario, observer.states)
    readings = iter_measurements(args.measurements, observer.channels)
    estimates: list = []  # kept for the plot only
    drawn: list = []

    def kept(stream: Iterable[Estimate]) -> Iterator[Estimate]:
        for estimate in stream:
            watch.estimate(estimate)
            if args.plot:
                estimates.append(estimate)
            yield estimate

    readings = watch.readings(readings, drawn if args.plot else None)
    write_estimates(args.out, estimate_rows(observer.states, kept(observer.estimates(readings))))
    if args.plot:
        from cdci_gen.cli.plot import plot_estimates
        from cdci_gen.logs import MeasurementLog
        from cdci_gen.observer import ObserverResult

        result = ObserverResult.collect(observer.states, estimates, observer.condition,
                                        observer.restarts)
        model = namespace["model"]
        plot_estimates(args.plot, result, MeasurementLog(args.measurements, tuple(drawn)),
                       scenario, units=model.units,
                       title=f"{model.name}: {watch.instants} estimate times from "
                       f"{args.measurements}")
    release_warnings()
    for notice in notices:
        print(f"cdci-gen observe: {notice}", file=sys.stderr)
    print(f"{watch.instants} estimate times, {len(observer.states)} states: wrote {args.out}"
          + (f" and {args.plot}" if args.plot else ""))
    warnings = [restart_warning(lost, time) for lost, time in observer.restarts]
    warnings += watch.warnings(args.measurements)
    bounds = bounds_warning(predictor, scenario, namespace["model"], tables)
    if bounds is not None:
        warnings.append(bounds)
    for warning in warnings:
        print(f"cdci-gen observe: warning: {warning}", file=sys.stderr)
    if observer.condition is not None:
        print(f"cdci-gen observe: the estimate stopped: {observer.condition}", file=sys.stderr)
        return 1
    if warnings and args.strict:
        print(f"cdci-gen observe: --strict: {len(warnings)} warning(s), exit status 1",
              file=sys.stderr)
        return 1
    return 0


class _Watch:
    """Counts what a run's output cannot show by itself: readings per sensor, misses per state.

    Fed the readings as they stream into the observer (:meth:`readings`)
    and every estimate it makes (:meth:`estimate`); :meth:`warnings` then
    says which declared sensor never read and which state missed its
    objective at more than :data:`MISS_SHARE` of the instants it was read.
    """

    def __init__(self, scenario: Scenario, states: Sequence[str]) -> None:
        self.states = tuple(states)
        self.target = {
            sensor.name: sensor.state if sensor.state is not None
            else scenario.names.derived[sensor.derived]
            for sensor in scenario.sensors
        }
        self.measures = {
            sensor.name: f"'{sensor.state}'" if sensor.state is not None
            else f"'{sensor.derived}' for '{self.target[sensor.name]}'"
            for sensor in scenario.sensors
        }
        self.objectives = dict(scenario.objectives)
        self.count = dict.fromkeys(self.target, 0)
        self.drawn = {s.name for s in scenario.sensors if s.state is not None}
        self.pending: dict[float, set[str]] = {}
        self.instants = 0
        self.measured = dict.fromkeys(self.states, 0)
        self.missed_measured = dict.fromkeys(self.states, 0)
        self.missed = dict.fromkeys(self.states, 0)
        self.outside: dict[str, list] = {}
        """State -> [instants read outside its domain and certain bounds, the first note]."""

    def readings(self, readings: Iterable[Reading], kept: list | None) -> Iterator[Reading]:
        """The readings, passed through and counted; those the plot draws appended to ``kept``."""
        for reading in readings:
            state = self.target.get(reading.channel)
            if state is not None:
                self.count[reading.channel] += 1
                self.pending.setdefault(reading.time, set()).add(state)
                if kept is not None and reading.channel in self.drawn:
                    kept.append(reading)
            yield reading

    def estimate(self, estimate: Estimate) -> None:
        """Count one estimate: for each state, measured at its instant or not, objective met."""
        self.instants += 1
        for state, note in estimate.outside.items():
            self.outside.setdefault(state, [0, f"t={estimate.time!r}: {note}"])[0] += 1
        read = self.pending.pop(estimate.time, set())
        for state, met in zip(self.states, estimate.objective_met, strict=True):
            measured = state in read
            self.measured[state] += measured
            if met is False:
                self.missed[state] += 1
                self.missed_measured[state] += measured

    def warnings(self, log: str) -> list[str]:
        """One line per sensor without readings, per state missing its objective too
        often and per state read outside its domain and certain bounds."""
        out = []
        for channel, state in self.target.items():
            if self.count[channel] == 0:
                note = ""
                if self.measured[state] == 0 and self.missed[state]:
                    note = (f"; '{state}' is only predicted: its objective is missed at "
                            f"{self.missed[state]} of {self.instants} instants")
                out.append(f"sensor '{channel}' (measures {self.measures[channel]}) has no "
                           f"readings in {log}{note}")
        for state in self.states:
            measured, missed = self.measured[state], self.missed_measured[state]
            if measured and missed > MISS_SHARE * measured:
                out.append(
                    f"'{state}' misses its objective {self.objectives[state]:g} at {missed} of "
                    f"the {measured} instants a sensor reads it ({missed / measured:.1%}; "
                    f"warned above {MISS_SHARE:.0%})"
                )
        for state, (count, first) in self.outside.items():
            out.append(f"'{state}' read outside its domain and certain bounds at {count} "
                       f"instant(s), which claim nothing for it (first {first})")
        return out
