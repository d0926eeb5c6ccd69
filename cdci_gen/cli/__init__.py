"""The ``cdci-gen`` command line: one module per subcommand.

Each subcommand module defines ``HELP`` (one line), ``EXAMPLES`` (command
lines, each with what it does, shown at the end of its ``--help``),
``configure(parser)`` to add its arguments (every help text states the
default) and ``run(args) -> int``; it imports its heavy machinery
inside ``run`` so that ``cdci-gen --help`` stays fast. A :class:`CdciError`
escaping a subcommand becomes exit status 2 and exactly one line on stderr
(line breaks in it escaped), with no traceback: those are the user's
mistakes, reported by name; the warnings of the commands in
:data:`HOLD_WARNINGS` are held until the command has succeeded.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from cdci_gen._version import __version__
from cdci_gen.errors import CdciError

COMMANDS = {
    "generate": "cdci_gen.cli.generate",
    "observe": "cdci_gen.cli.observe",
    "demo": "cdci_gen.cli.demo",
    "models": "cdci_gen.cli.models",
    "coverage": "cdci_gen.cli.coverage",
    "simulate": "cdci_gen.cli.simulate",
    "check": "cdci_gen.cli.check",
}


_LINE_BREAKS = {
    ord(c): repr(c)[1:-1]
    for c in "\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029"
}
"""Every character ``str.splitlines`` breaks at, and its escape (``\\n``...)."""


def one_line(text: str) -> str:
    """``text`` on one line: line breaks (in a path, a multi-line message) escaped."""
    return text.translate(_LINE_BREAKS)


HOLD_WARNINGS = frozenset({"generate", "observe", "models"})
"""Commands whose warnings (a cache entry rebuilt, no C compiler...) wait until
the command has done its work or calls :func:`release_warnings`: their bad
input may surface after a warning, and an error must stay the only line on
stderr. The long commands (``demo``, ``coverage``) warn at once."""


class _HeldWarnings(logging.Handler):
    """Keeps the ``cdci_gen`` loggers' warnings to print them later, or never on an error."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)

    def print_held(self) -> None:
        for record in self.records:
            print(one_line(record.getMessage()), file=sys.stderr)
        self.records.clear()


_held: _HeldWarnings | None = None


def release_warnings() -> None:
    """Print the warnings held so far (a subcommand calls it before its own stderr lines)."""
    if _held is not None:
        _held.print_held()


def _examples(*examples: tuple[str, str]) -> str:
    """The ``examples:`` block closing a help screen: what each does as a comment, then it."""
    lines = ["examples:"]
    for command, what in examples:
        lines += [f"  # {what}", "  " + command.replace("\n", "\n  ")]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, every subcommand configured."""
    parser = argparse.ArgumentParser(
        prog="cdci-gen",
        description="Continuous-discrete confidence interval observers: intervals that hold\n"
        "each state of a vehicle with a stated confidence, from its model and its sensors' log.",
        epilog=_examples(
            ("cdci-gen demo railway", "the paper's railway study: tables, figures in out/"),
            ("cdci-gen models", "the built-in models and the names a log for each uses"),
            ("cdci-gen COMMAND --help", "a command's options, defaults and examples"),
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"cdci-gen {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        command_parser = sub.add_parser(
            name, help=module.HELP, description=module.HELP,
            epilog=_examples(*module.EXAMPLES),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.configure(command_parser)
        command_parser.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cdci-gen`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    global _held
    logger = logging.getLogger("cdci_gen")
    held = _HeldWarnings() if args.command in HOLD_WARNINGS else None
    if held is not None:
        _held = held
        logger.addHandler(held)
    try:
        status = int(args._run(args) or 0)
    except CdciError as error:
        print(f"cdci-gen {args.command}: error: {one_line(str(error))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"cdci-gen {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        if held is not None:
            logger.removeHandler(held)
            _held = None
    if held is not None:
        held.print_held()
    return status


if __name__ == "__main__":
    sys.exit(main())
