"""Placeholder for the `cdci-gen generate` subcommand (being written)."""

HELP = "generate (not yet available)"


def configure(parser):
    pass


def run(args):
    raise SystemExit("cdci-gen generate is not available yet")
