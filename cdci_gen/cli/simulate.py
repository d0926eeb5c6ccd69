"""``cdci-gen simulate MODEL --duration S --out log.csv --truth truth.csv``: a simulated log.

Simulates one run of a model with a scenario from its own right-hand side
(docs/simulation.md): parameters and initial state drawn inside the
scenario's intervals, inputs from the model file's ``truth_inputs``, every
sensor at its ``rate`` with its ``half_width`` and the chosen error law.
Writes the log in the observer's CSV format and the truth (``time``, then
one column per state, every period of the fastest sensor), each atomically.

Exit status: 0 on success; 2 on bad input (one line on stderr, nothing
written).
"""

from __future__ import annotations

import argparse

from cdci_gen.cli.arguments import add_model, add_tables, table_files

HELP = "simulate a log and its truth for a model with a scenario (rates and windows declared)"

LAWS = ("uniform", "gaussian", "student", "skew")  # cdci_gen.coverage.laws.LAWS, without scipy

EXAMPLES = (
    ("cdci-gen simulate vessel --duration 60 --out log.csv --truth truth.csv",
     "60 s of the vessel: log.csv for cdci-gen observe vessel, and the true states"),
    ("cdci-gen simulate railway --duration 120 --table r=out/railway_track.csv --law gaussian",
     "the railway on the track cdci-gen demo railway wrote, Gaussian errors"),
)


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``cdci-gen simulate``."""
    add_model(parser)
    parser.add_argument("--duration", type=float, required=True, metavar="S",
                        help="seconds to simulate (required)")
    parser.add_argument("--seed", type=int, default=0, metavar="N",
                        help="random seed: parameters, initial state, errors (default: 0)")
    parser.add_argument("--law", choices=LAWS, default="uniform",
                        help="sensor error law (default: uniform, inside a window 1/(1-R) wide)")
    parser.add_argument("--risk", type=float, default=1e-4, metavar="R",
                        help="stated risk of every reading: P(window misses) = R (default: 1e-4)")
    add_tables(parser, "none; a model with tables needs each")
    parser.add_argument("--input-rate", type=float, metavar="HZ",
                        help="truth_inputs calls per second (default: 10, or the fastest "
                        "sensor's rate if slower)")
    parser.add_argument("--out", default="log.csv", metavar="CSV",
                        help="the log (default: log.csv)")
    parser.add_argument("--truth", default="truth.csv", metavar="CSV",
                        help="the true states (default: truth.csv)")


def run(args: argparse.Namespace) -> int:
    """Simulate, then write the log and the truth; 0 on success."""
    from cdci_gen.errors import InputFileError
    from cdci_gen.files import check_output
    from cdci_gen.logs import read_table_arrays
    from cdci_gen.simulation import simulate

    tables = {name: read_table_arrays(file) for name, file in table_files(args.table).items()}
    out, truth = check_output(args.out), check_output(args.truth)
    if out.resolve() == truth.resolve():
        raise InputFileError(str(out), "--out and --truth name the same file")
    result = simulate(args.model, duration=args.duration, seed=args.seed, law=args.law,
                      risk=args.risk, tables=tables, input_rate=args.input_rate)
    result.write_log(out)
    result.write_truth(truth)
    readings = sum(1 for row in result.rows if row[1] not in result.inputs)
    print(f"{result.model}: {args.duration:g} s, {readings} readings ({args.law} errors at "
          f"risk {args.risk:g}): wrote {out} and {truth}")
    return 0
