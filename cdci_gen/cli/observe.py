"""Placeholder for the `cdci-gen observe` subcommand (being written)."""

HELP = "observe (not yet available)"


def configure(parser):
    pass


def run(args):
    raise SystemExit("cdci-gen observe is not available yet")
