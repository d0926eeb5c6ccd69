"""Arguments shared by several subcommands: the model and its ``--table`` files."""

from __future__ import annotations

import argparse

MODEL_HELP = (
    "model file (Python, defines `model` and `scenario`), or a built-in model's name "
    "(cdci-gen models lists them)"
)


def add_model(parser: argparse.ArgumentParser, help: str = MODEL_HELP) -> None:
    """The positional ``model``: a model file or a built-in model's name."""
    parser.add_argument("model", help=help)


def add_tables(parser: argparse.ArgumentParser, default: str) -> None:
    """``--table NAME=CSV``, repeatable; ``default`` says what happens without it."""
    parser.add_argument(
        "--table", action="append", default=[], metavar="NAME=CSV",
        help=f"data of a model table, header x,y, repeated per table (default: {default})",
    )


def table_files(specs: list[str]) -> dict[str, str]:
    """The ``--table NAME=CSV`` options as files by table name.

    Raises
    ------
    InputFileError
        An option is not ``NAME=FILE`` with NAME an identifier, or a table is given twice.
    """
    from cdci_gen.errors import InputFileError

    files: dict[str, str] = {}
    for spec in specs:
        name, sep, file = spec.partition("=")
        if not sep or not name.isidentifier() or not file:
            raise InputFileError(spec, "--table expects NAME=FILE, e.g. r=track.csv")
        if name in files:
            raise InputFileError(file, f"table '{name}' given twice")
        files[name] = file
    return files
