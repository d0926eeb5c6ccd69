"""Stage 3 of the data flow: the generated predictor module.

:func:`generate` analyses a model, renders the module (pure,
:func:`~cdci_gen.emit.render.render`) and writes it atomically. The runtime
never imports this package; the generated module imports no sympy.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

from cdci_gen.analysis import analyze
from cdci_gen.emit.render import render
from cdci_gen.model import Model

__all__ = ["generate", "render", "write_atomic"]


def write_atomic(path: Path, contents: str) -> None:
    """Write ``contents`` to ``path`` through a temporary file and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "w", encoding="utf-8", newline="\n") as stream:
            stream.write(contents)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def generate(
    model: Model,
    out_dir: str | Path = "generated",
    *,
    model_path: str | Path | None = None,
    methods: Sequence[str] | None = None,
) -> Path:
    """Derive the Müller bounds of ``model`` and write ``<out_dir>/<model.name>.py``.

    Parameters
    ----------
    model : Model
        The model.
    out_dir : str or pathlib.Path, optional
        Where to write the module (created if missing).
    model_path : str or pathlib.Path, optional
        The model file named in the header; defaults to the file in which
        the model was built, if any.
    methods : sequence of str, optional
        Bound-derivation strategies by registry name
        (``cdci_gen.analysis.METHODS``), in order of preference; None is the
        default order (``cdci_gen.analysis.ORDER``). A non-default choice is
        written into the header's regenerate command and the report.

    Returns
    -------
    pathlib.Path
        The written module. Regenerating an unchanged model with the same
        tool versions reproduces it byte for byte.

    Raises
    ------
    GenerationError
        If some bound cannot be derived (the function is named), or
        ``methods`` is invalid (the message lists the valid names).
    """
    if model_path is None:
        model_path = model.source_file
    filename, contents = render(analyze(model, methods), model_path)
    path = Path(out_dir) / filename
    write_atomic(path, contents)
    return path
