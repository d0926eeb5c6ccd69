"""``cdci-gen generate MODEL.py [--out DIR] [--methods a,b,c] [--profile]``: write a predictor.

Loads the model file, derives the Müller bound dynamics, writes
``DIR/<model name>.py`` and prints the derivation report (per state and
side: the method and the proved sign of each partial derivative).
``--methods`` chooses the bound-derivation strategies by registry name, in
order of preference (default: the registry's order). ``--profile`` prints,
after the report, where the generation's CPU time went: per pass (model
file, each strategy, sign proofs, derivatives, rewrites, collection,
emission; self time, so the passes add up to the whole) and per rate.
"""

from __future__ import annotations

import argparse

HELP = "generate the Müller predictor of a model file"

EXAMPLES = (
    ("cdci-gen generate railway --out gen",
     "write gen/railway.py and print how each bound was derived"),
    ("cdci-gen generate my_vehicle.py --methods monotone,extension,enclosure",
     "generated/<name>.py from your model file, with these strategies only, in this order"),
)

DEFAULT_METHODS = ("monotone", "extension", "piecewise", "analytic", "centered", "abs",
                   "enclosure")
METHODS = (*DEFAULT_METHODS, "collect", "optimize")
"""The registry's strategy names, its default order first, then ``collect`` and
``optimize`` (left out of the default), spelled out so that ``cdci-gen --help``
does not import the analysis (tests/test_cli_help.py checks them against the
registry)."""


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``cdci-gen generate``."""
    parser.add_argument(
        "model", help="model file (Python, defines `model`), or a built-in model's name"
    )
    parser.add_argument("--out", default="generated", metavar="DIR",
                        help="output folder (default: generated)")
    parser.add_argument(
        "--methods",
        type=_names,
        default=None,
        metavar="A,B,...",
        help=f"bound-derivation strategies, comma-separated, in order of preference, from: "
        f"{', '.join(METHODS)} (default: all but collect and optimize, in this order; "
        "docs/architecture.md, \"Choosing the derivation strategies\")",
    )
    parser.add_argument(
        "--profile",
        action="store_true",
        help="after the report, print the CPU time of each pass and of each rate (default: off)",
    )


def _names(text: str) -> tuple[str, ...]:
    """``a,b,c`` -> ``("a", "b", "c")`` (validated by the analysis)."""
    return tuple(part.strip() for part in text.split(","))


def run(args: argparse.Namespace) -> int:
    """Generate the predictor and print the derivation report; returns 0."""
    from pathlib import Path

    from cdci_gen.analysis import analyze
    from cdci_gen.builtin import resolve_model_file
    from cdci_gen.emit import render, write_atomic
    from cdci_gen.errors import InputFileError
    from cdci_gen.model import load_model_file
    from cdci_gen.profiling import Profile, profiled, timed

    with profiled(Profile()) as profile:
        model_path = resolve_model_file(args.model)
        with timed("model file"):
            model = load_model_file(model_path)["model"]
        with timed("analysis (checks, faces, derived sensors)"):
            analysis = analyze(model, args.methods)
        with timed("emit"):
            filename, contents = render(analysis, model_path)
        path = Path(args.out) / filename
        if path.resolve() == model_path.resolve():
            raise InputFileError(str(path), "is the model file itself: give --out another folder")
        write_atomic(path, contents)
    print(f"wrote {path}")
    for line in analysis.report():
        print(line)
    if args.profile:
        print("profile: CPU seconds per pass")
        for line in profile.table():
            print(f"    {line}")
    return 0
