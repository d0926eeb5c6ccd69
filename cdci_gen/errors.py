"""The exception hierarchy for user mistakes and unmet guarantees.

Every error a user can cause (a bad model, a bad log, an objective no
combination reaches) is a :class:`CdciError`; its message names the file,
line, field or symbol at fault. The command line turns any of them into exit
status 2 and one line on stderr. Anything else escaping is a bug.
"""

from __future__ import annotations


class CdciError(Exception):
    """Base class of every error cdci-gen raises for a user's mistake."""


class ModelError(CdciError):
    """A symbolic model is ill-formed (undeclared symbol, missing rhs, ...)."""


class GenerationError(CdciError):
    """The generator cannot derive sound bounds for a model."""


class BoundingError(CdciError):
    """A bound cannot be evaluated on a given box.

    Raised at run time where a function is undefined on part of the box
    (log or sqrt of an interval reaching below 0, a division by an interval
    holding 0) or a table is asked for values beyond its breakpoints.
    """


class TableError(BoundingError):
    """A table is malformed, or queried outside its breakpoints."""


class ObjectiveUnreachable(CdciError):
    """No combination of confidence intervals reaches the integrity objective."""


class ConfidenceError(CdciError):
    """A confidence interval or an objective is ill-formed.

    A bound that is not finite, a lower bound above the upper one, a
    confidence outside (0, 1] or an objective outside (0, 1); the message
    names the value and the field.
    """


class ScenarioError(CdciError):
    """An observer scenario is ill-formed (unknown state, bad objective, ...).

    Parameters
    ----------
    message : str
        What is wrong, naming the symbol.
    name : str, optional
        The name at fault as the user wrote it (``'omga'``), so that the
        loader of a model file can point at the line that writes it.
    """

    def __init__(self, message: str, *, name: str | None = None) -> None:
        super().__init__(message)
        self.name = name


class SimulationError(CdciError):
    """A simulated truth cannot go on: it left the model's domain or a table's breakpoints,
    became undefined, or the model file's ``truth_inputs`` returned a bad interval."""


class InputFileError(CdciError):
    """A user-supplied file (log, table, model file) is missing or malformed.

    Parameters
    ----------
    path : str
        The file at fault.
    message : str
        What is wrong.
    line : int, optional
        1-based line number in the file, where there is one.
    field : str, optional
        The column or field at fault.
    """

    def __init__(
        self, path: str, message: str, *, line: int | None = None, field: str | None = None
    ) -> None:
        self.path = str(path)
        self.line = line
        self.field = field
        self.detail = message
        where = self.path
        if line is not None:
            where += f", line {line}"
        if field is not None:
            where += f", field '{field}'"
        super().__init__(f"{where}: {message}")


class DivergenceError(CdciError):
    """The observer's bounds diverged (infinite or NaN); the estimate is lost."""
