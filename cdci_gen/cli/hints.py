"""The closing hints of the demos: the next command to run, as it runs from any install."""

from __future__ import annotations

import shlex
from pathlib import Path


def observe_hint(model: str, log: Path, tables: dict[str, Path] | None = None) -> str:
    """The closing hint: the command running the observer on a demo's log, as it runs anywhere.

    The model by its built-in name (an installed wheel has no ``models/``
    folder to point at), every table it needs, paths quoted for a shell.
    """
    words = ["cdci-gen", "observe", model, "--measurements", str(log)]
    for name, path in (tables or {}).items():
        words += ["--table", f"{name}={path}"]
    return "the observer on this log: " + shlex.join(words)
