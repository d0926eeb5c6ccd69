"""Placeholder for the `cdci-gen demo` subcommand (being written)."""

HELP = "demo (not yet available)"


def configure(parser):
    pass


def run(args):
    raise SystemExit("cdci-gen demo is not available yet")
