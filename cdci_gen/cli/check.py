"""``cdci-gen check MODEL``: are the scenario's certain bounds facts of the model?

The observer clips every box to the box of the scenario's certain bounds
(``Scenario(bounds=)``) met with the model's domain, at risk 0, and
finite-memory horizons start from it (docs/correction.md §6c). This
command checks that box for forward invariance, face by face
(:func:`cdci_gen.invariance.check_bounds`: Nagumo's condition,
bounded soundly by the generated predictor): one line per face, "proved
invariant", "disproved" with a point of the face where the model leaves it,
or "not proved" with the largest outward rate it could not exclude. The
inputs range over their domain in the model, else over every real value;
the parameters over the scenario's intervals.
"""

from __future__ import annotations

import argparse
import sys

from cdci_gen.cli.arguments import add_model, add_tables

HELP = "check the scenario's certain bounds (and domain) for invariance under the model"

EXAMPLES = (
    ("cdci-gen check car", "each face of the car's certain bounds: proved, or where it is left"),
    ("cdci-gen check models/mycar.py --pieces 100000", "a larger budget per face"),
)


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``cdci-gen check``."""
    from cdci_gen.invariance import PIECES

    add_model(parser)
    add_tables(parser, "none; a face whose bound needs a missing table is not proved")
    parser.add_argument(
        "--pieces", type=int, default=PIECES, metavar="N",
        help=f"most pieces of one face bounded before giving up on it (default: {PIECES})",
    )


def run(args: argparse.Namespace) -> int:
    """Print one verdict per face; 0 when every face is proved, 1 otherwise."""
    from cdci_gen.builtin import resolve_model_file
    from cdci_gen.cli import release_warnings
    from cdci_gen.cli.observe import model_scenario, read_tables
    from cdci_gen.emit.locate import find_predictor
    from cdci_gen.errors import InputFileError
    from cdci_gen.invariance import check_bounds, input_limits
    from cdci_gen.runtime import load_predictor

    if args.pieces < 1:
        raise InputFileError("--pieces", f"{args.pieces} is not a positive number of pieces")
    model_path = resolve_model_file(args.model)
    namespace, scenario = model_scenario(model_path)
    tables = read_tables(args.table)
    notices: list[str] = []
    predictor = load_predictor(find_predictor(model_path, namespace["model"],
                                              notify=notices.append))
    faces = check_bounds(predictor, scenario, inputs=input_limits(namespace["model"]),
                         tables=tables, pieces=args.pieces)
    release_warnings()
    for notice in notices:
        print(f"cdci-gen check: {notice}", file=sys.stderr)
    for face in faces:
        print(face)
    left = [face for face in faces if not face.proved]
    if not faces:
        print("no finite bound to check: the certain box is unbounded")
    elif left:
        print(f"{len(left)} of {len(faces)} faces not proved invariant: the observer's "
              "risk 0 for them is an assumption about the log, not a fact of the model")
    else:
        print(f"all {len(faces)} faces proved invariant")
    return 1 if left else 0



