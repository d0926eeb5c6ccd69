"""``cdci-gen coverage MODEL --runs N``: measure the confidence the observer delivers.

Runs a Monte Carlo campaign (docs/coverage.md): the model's truth simulated,
sensor errors drawn so that each reported interval fails at exactly its
stated risk, the observer run on every run (in lockstep under the
selection-aware rule), and per state and derived quantity a one-sided test
of the misses against the claimed risks.

Exit status: 0 when every claim is met, 1 when one is overclaimed, 2 on bad
input (one line on stderr, nothing written).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from cdci_gen.cli.arguments import add_model, add_tables, table_files

HELP = "measure by Monte Carlo whether the observer delivers the confidence it claims"

EXAMPLES = (
    ("cdci-gen coverage railway",
     "100 runs of 600 s, uniform errors at risk 1e-2: is every claimed risk delivered?"),
    ("cdci-gen coverage railway --runs 400 --law gaussian --jobs 2 --plot reliability.png",
     "Gaussian errors on 2 processes, and the reliability plot"),
)

DEFAULT_RUNS = 100
"""Runs by default: 11.6 s wall for the railway's 600 s (lockstep, one process;
``time cdci-gen coverage railway`` on 2 cores shared with other jobs, load 4.3),
enough to catch an overclaim by a factor 2 at the default risk 1e-2 with
power 0.9 (5 runs needed, docs/coverage.md "How many runs a rare risk needs")
and by 1.5 (16)."""

# The campaign's chunk sizes (coverage.campaign.LOCKSTEP_CHUNK, LOOP_CHUNK),
# spelled out for the same reason (tests/test_coverage.py checks them).
LOCKSTEP_CHUNK = 1000
LOOP_CHUNK = 50

# The library's LAWS, EXECUTORS and SIGNIFICANCE, spelled out here so that
# building the parser of every cdci-gen command does not import scipy.stats
# (tests/test_coverage.py checks that they agree).
LAWS = ("uniform", "gaussian", "student", "skew")
EXECUTORS = ("local", "dask")
SIGNIFICANCE = 1e-3


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``cdci-gen coverage``."""
    add_model(parser, "model file with a scenario whose sensors declare rate= and half_width=, "
              "or a built-in model's name (cdci-gen models lists them)")
    parser.add_argument("--runs", type=int, default=DEFAULT_RUNS, metavar="N",
                        help=f"number of runs (default: {DEFAULT_RUNS})")
    parser.add_argument("--law", choices=LAWS, default="uniform",
                        help="sensor error law (default: uniform)")
    parser.add_argument("--risk", type=float, default=1e-2, metavar="R",
                        help="stated risk of every reading (default: 1e-2)")
    parser.add_argument("--duration", type=float, default=600.0, metavar="S",
                        help="seconds per run (default: 600)")
    parser.add_argument("--correction", choices=("aware", "paper", "intersection"),
                        default="aware", help="correction rule (default: aware)")
    parser.add_argument("--narrow", type=float, default=1.0, metavar="F",
                        help="report windows F times the calibrated width: F < 1 is "
                        "overconfident on purpose (default: 1)")
    add_tables(parser, "none; the railway without it runs on the study's track")
    parser.add_argument("--objective", action="append", default=[], metavar="NAME=CONF",
                        help="replace the scaled objective of a quantity, repeatable "
                        "(default: the scenario's objectives scaled to --risk)")
    parser.add_argument("--validated", action="store_true",
                        help="the observer predicts with the validated mode (docs/reference.md "
                        "§3; default: the error-controlled integrator)")
    parser.add_argument("--seed", type=int, default=0, help="campaign seed (default: 0)")
    parser.add_argument("--significance", type=float, default=SIGNIFICANCE, metavar="A",
                        help=f"of the overclaim test (default: {SIGNIFICANCE:g})")
    parser.add_argument("--json", metavar="FILE",
                        help="write the report as JSON (default: none)")
    parser.add_argument("--plot", metavar="PNG",
                        help="write the reliability plot (default: none)")
    parser.add_argument("--executor", choices=EXECUTORS, default="local",
                        help="where the chunks run (default: local)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="a running Dask scheduler, with --executor dask (default: a "
                        "LocalCluster of --jobs workers)")
    parser.add_argument("--jobs", type=int, default=1, metavar="J",
                        help="worker processes (local) or LocalCluster workers (dask) "
                        "(default: 1)")
    parser.add_argument("--chunk", type=int, metavar="RUNS",
                        help=f"runs per chunk (default: up to {LOCKSTEP_CHUNK} in lockstep, "
                        f"{LOOP_CHUNK} one at a time, and at most runs / jobs)")
    parser.add_argument("--no-lockstep", action="store_true",
                        help="run one at a time even where lockstep is possible "
                        "(default: lockstep where the scenario allows it)")


class _Progress:
    """Progress on stderr: a bar on a terminal, else a line at every tenth of the runs.

    Updated with runs done (fractions of a chunk too: see
    :func:`~cdci_gen.coverage.campaign.run_campaign`); a log (stderr not a
    terminal) gets a first line saying what runs, then one per tenth with
    the time elapsed.
    """

    def __init__(self, campaign, jobs: int, stream=None) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.total = campaign.runs
        self.done = 0.0
        self.tenths = 0
        self.bar = None
        if self.stream.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, unit="run", file=self.stream,
                            bar_format="{l_bar}{bar}| {n:.0f}/{total} runs [{elapsed}<{remaining}]")
        else:
            import time

            self.start = time.perf_counter()
            chunks = len(campaign.chunks(jobs))
            print(f"cdci-gen coverage: {campaign.model}, {self.total} runs of "
                  f"{campaign.duration:g} s in {chunks} chunk(s) on {jobs} process(es)",
                  file=self.stream, flush=True)

    def update(self, runs: float) -> None:
        self.done += runs
        if self.bar is not None:
            self.bar.update(runs)
            return
        tenths = int(10 * self.done / self.total + 1e-9)
        if tenths > self.tenths:
            import time

            self.tenths = tenths
            print(f"cdci-gen coverage: {10 * tenths}% of the runs done "
                  f"({time.perf_counter() - self.start:.1f} s)", file=self.stream, flush=True)

    def __enter__(self) -> _Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.close()


def _objectives(specs: list[str]) -> tuple[tuple[str, float], ...]:
    from cdci_gen.errors import ScenarioError

    out = {}
    for spec in specs:
        name, sep, value = spec.partition("=")
        try:
            level = float(value)
        except ValueError:
            level = math.nan
        if not sep or not name.isidentifier() or not 0.0 < level < 1.0:
            raise ScenarioError(f"--objective {spec!r}: expected NAME=CONFIDENCE, e.g. "
                                "acceleration=0.9999")
        out[name] = level
    return tuple(sorted(out.items()))


def run(args: argparse.Namespace) -> int:
    """Run ``cdci-gen coverage``; return the exit status."""
    from cdci_gen.coverage.campaign import Campaign, run_campaign
    from cdci_gen.errors import ScenarioError

    if args.chunk is not None and args.chunk < 1:
        raise ScenarioError(f"--chunk {args.chunk} is below 1")
    campaign = Campaign(
        model=args.model, runs=args.runs, law=args.law, risk=args.risk,
        duration=args.duration, correction=args.correction, narrow=args.narrow,
        seed=args.seed, lockstep=not args.no_lockstep, chunk=args.chunk,
        objectives=_objectives(args.objective),
        tables=tuple(sorted(table_files(args.table).items())),
        validated=args.validated,
    )
    with _Progress(campaign, args.jobs) as progress:
        report = run_campaign(
            campaign, executor=args.executor, jobs=args.jobs, scheduler=args.scheduler,
            significance=args.significance, progress=progress.update,
        )
    mode = "lockstep" if campaign.lockstep else "one run at a time"
    print(
        f"{campaign.model}: {campaign.runs} runs of {campaign.duration:g} s, {campaign.law} "
        f"errors at risk {campaign.risk:g}, {campaign.correction} rule, {mode}"
        f"{', validated' if campaign.validated else ''}; "
        f"{report.wall_time:.1f} s ({report.runs_per_second:.1f} runs/s)"
    )
    print(report.table())
    if report.tally.detached:
        print(f"{report.tally.detached} run(s) left the lockstep and were rerun alone")
    if report.tally.restarts:
        restarted = len({run for run, *_ in report.tally.restarts})
        print(f"{restarted} run(s) restarted from their readings after their box diverged "
              f"({len(report.tally.restarts)} restarts; the instants in between not scored)")
    if report.tally.conditions:
        print(f"{len(report.tally.conditions)} run(s) stopped by a condition "
              f"(first: run {report.tally.conditions[0][0]}, {report.tally.conditions[0][1]})")
    if args.json:
        from pathlib import Path

        from cdci_gen.emit import write_atomic

        text = json.dumps(report.as_dict(), indent=2, sort_keys=True, allow_nan=False)
        write_atomic(Path(args.json), text)
    if args.plot:
        from cdci_gen.coverage.plot import plot_reliability

        plot_reliability(args.plot, report)
    stopped = {run for run, *_ in report.tally.conditions}
    if len(stopped) >= campaign.runs:
        # every run stopped (diverged, ...): too little was scored to vouch for a claim
        print("claims NOT AUDITED: every run stopped by a condition")
        return 1
    if stopped:
        print(f"warning: {len(stopped)} of {campaign.runs} runs stopped by a condition; "
              "their instants after it are not scored", file=sys.stderr)
    print("claims met" if report.met else "claims OVERCLAIMED")
    return 0 if report.met else 1
