"""Running a model file: plain Python that defines ``model``."""

from __future__ import annotations

import runpy
import traceback
from pathlib import Path
from typing import Any

from cdci_gen.builtin import resolve_model_file
from cdci_gen.errors import CdciError, InputFileError, ModelError
from cdci_gen.model.model import Model


def load_model_file(path: str | Path) -> dict[str, Any]:
    """Run a model file and return its namespace.

    Parameters
    ----------
    path : str or pathlib.Path
        A Python file defining ``model`` (a :class:`Model`) and, optionally,
        ``scenario``; or the name of a built-in model (``railway``, see
        :func:`cdci_gen.builtin.resolve_model_file`).

    Returns
    -------
    dict
        The file's global namespace; ``namespace["model"]`` is a ``Model``.

    Raises
    ------
    InputFileError
        If the file is missing, has a syntax error, fails while running or
        calls ``sys.exit`` (the message names the file and the line).
    CdciError
        Any other cdci-gen error the file raises while running (a
        ``ScenarioError`` of its ``Scenario``...), of the same class, its
        message prefixed with the file and the line (the line writing the
        misspelt name, where the error names one).
    ModelError
        If the file defines no ``model`` or ``model`` is not a ``Model``, or
        the model is ill-formed (the message names the file, the line and
        the symbol).
    """
    path = resolve_model_file(path)
    if not path.is_file():
        raise InputFileError(str(path), "no such model file")
    try:
        namespace = runpy.run_path(str(path), run_name=f"cdci_gen_model_{path.stem}")
    except SyntaxError as error:
        raise InputFileError(str(path), f"syntax error: {error.msg}", line=error.lineno) from error
    except ModelError as error:
        line = _line_in(path, error)
        where = f"{path}, line {line}" if line is not None else str(path)
        raise ModelError(f"{where}: {error}") from error
    except InputFileError:
        raise
    except CdciError as error:
        line = _line_in(path, error, getattr(error, "name", None))
        where = f"{path}, line {line}" if line is not None else str(path)
        raised = type(error)(f"{where}: {error}")
        raised.__dict__.update(error.__dict__)
        raise raised from error
    except SystemExit as error:
        raise InputFileError(
            str(path), f"exits while being run (sys.exit({error.code!r})): a model file "
            "only defines `model` (and `scenario`)", line=_line_in(path, error),
        ) from None
    except Exception as error:
        line = _line_in(path, error)
        raise InputFileError(str(path), f"{type(error).__name__}: {error}", line=line) from error
    model = namespace.get("model")
    if model is None:
        raise ModelError(f"model file {path} defines no 'model'")
    if not isinstance(model, Model):
        raise ModelError(f"'model' in {path} is a {type(model).__name__}, not a cdci_gen Model")
    return namespace


def _line_in(path: Path, error: BaseException, name: str | None = None) -> int | None:
    """The line of ``path`` in the error's traceback (its last frame there), if any.

    With ``name`` (the misspelt name an error reports), the line of the
    failing statement that writes it as a string (``"omga"``), where the
    statement spans several lines: a ``Scenario(...)`` call of twenty lines
    fails at its first, while the mistake sits in one ``Sensor`` of it.
    """
    frame = None
    for candidate in traceback.extract_tb(error.__traceback__):
        if Path(candidate.filename).resolve() == path.resolve():
            frame = candidate
    if frame is None:
        return None
    if name is not None and frame.end_lineno is not None and frame.lineno is not None:
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError):
            return frame.lineno
        quoted = (f'"{name}"', f"'{name}'")
        for number in range(frame.lineno, frame.end_lineno + 1):
            if number <= len(lines) and any(q in lines[number - 1] for q in quoted):
                return number
    return frame.lineno
