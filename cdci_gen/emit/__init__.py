"""Stage 3 of the data flow: the generated predictor module.

:func:`generate` analyses a model, renders the module (pure,
:func:`~cdci_gen.emit.render.render`) and writes it atomically. The runtime
never imports this package; the generated module imports no sympy.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from cdci_gen.analysis import analyze
from cdci_gen.emit.render import render
from cdci_gen.errors import InputFileError
from cdci_gen.files import temporary_beside
from cdci_gen.model import Model

__all__ = ["generate", "render", "write_atomic"]


def write_atomic(path: Path, contents: str) -> None:
    """Write ``contents`` to ``path`` through a temporary file and a rename.

    The folder is created if missing; the file gets the mode the umask
    gives (:func:`cdci_gen.files.temporary_beside`).

    Raises
    ------
    InputFileError
        The folder cannot be created or written (it is a file, or read-only),
        or ``path`` is a folder.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise InputFileError(str(path.parent), "is a file, not a folder to write into") from None
    except OSError as error:
        raise InputFileError(
            str(path.parent), f"cannot create the folder: {error.strerror}"
        ) from None
    if path.is_dir():
        raise InputFileError(str(path), "is a folder: cannot write a file there")
    try:
        handle, temporary = temporary_beside(path)
    except OSError as error:
        raise InputFileError(str(path), f"cannot be written: {error.strerror}") from None
    try:
        with os.fdopen(handle, "w", encoding="utf-8", newline="\n") as stream:
            stream.write(contents)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def generate(
    model: Model | str | Path,
    out_dir: str | Path = "generated",
    *,
    model_path: str | Path | None = None,
    methods: Sequence[str] | None = None,
) -> Path:
    """Derive the Müller bounds of ``model`` and write ``<out_dir>/<model.name>.py``.

    Parameters
    ----------
    model : Model, str or pathlib.Path
        The model; or a model file, or a built-in model's name (``"railway"``,
        as the command line takes it), whose ``model`` is generated.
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
    if isinstance(model, str | Path):
        from cdci_gen.builtin import resolve_model_file
        from cdci_gen.model import load_model_file

        file = resolve_model_file(model)
        model = load_model_file(file)["model"]
        model_path = file if model_path is None else model_path
    if model_path is None:
        model_path = model.source_file
    filename, contents = render(analyze(model, methods), model_path)
    path = Path(out_dir) / filename
    write_atomic(path, contents)
    return path
