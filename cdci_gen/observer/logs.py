"""The observer's files: the measurement log, track tables and estimates.csv.

Formats are INTERFACE.md §5:

- measurement log: header ``time,channel,lower,upper,confidence`` (more
  columns are ignored), one reading per row, times non-decreasing, ties
  allowed;
- table: header ``x,y``, breakpoints strictly ascending, piecewise linear;
- estimates: header ``time,state,lower,upper,confidence`` followed by
  ``risk,expression,objective_met``.

Every defect of an input file raises :class:`~cdci_gen.errors.InputFileError`
naming the file, the line and the field. Confidences are read exactly: the
risk ``1 - confidence`` is computed in decimal from the text, so
``0.99999999999999999999`` keeps its risk of 1e-20 instead of rounding to 0.
Estimates are written to a temporary file in the target folder and renamed,
so a failed run never leaves a half-written file.
"""

from __future__ import annotations

import csv
import math
import os
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation, localcontext
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cdci_gen.errors import InputFileError

MEASUREMENT_COLUMNS = ("time", "channel", "lower", "upper", "confidence")
TABLE_COLUMNS = ("x", "y")
ESTIMATE_COLUMNS = (
    "time", "state", "lower", "upper", "confidence", "risk", "expression", "objective_met",
)


class Reading(NamedTuple):
    """One row of a measurement log.

    Attributes
    ----------
    time : float
        Seconds.
    channel : str
        A sensor or an input of the scenario.
    lower, upper : float
        The interval, in the channel's unit; finite, ``lower <= upper``.
    risk : float
        ``1 - confidence``, in [0, 1), exact from the file's decimal text.
    line : int
        1-based line in the file (0 for readings not read from a file).
    """

    time: float
    channel: str
    lower: float
    upper: float
    risk: float
    line: int = 0


@dataclass(frozen=True)
class MeasurementLog:
    """A parsed measurement log, rows in file order (times non-decreasing).

    Attributes
    ----------
    path : str
        The file it was read from.
    readings : tuple of Reading
        The rows.
    """

    path: str
    readings: tuple[Reading, ...]

    def __len__(self) -> int:
        return len(self.readings)

    def __iter__(self) -> Iterator[Reading]:
        return iter(self.readings)


def _open_rows(
    path: Path, expected: Sequence[str]
) -> tuple[dict[str, int], list[tuple[int, list[str]]]]:
    """Header index and the data rows (line number, fields) of a CSV file."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputFileError(str(path), "no such file") from None
    except IsADirectoryError:
        raise InputFileError(str(path), "is a directory, not a file") from None
    except UnicodeDecodeError:
        raise InputFileError(str(path), "not a UTF-8 text file") from None
    except OSError as error:
        raise InputFileError(str(path), f"cannot be read: {error.strerror}") from None
    if not text.strip():
        raise InputFileError(str(path), "empty file: expected a header " + ",".join(expected))
    reader = csv.reader(text.splitlines())
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, list[str]]] = []
    for fields in reader:
        line = reader.line_num
        if not fields or all(not f.strip() for f in fields):
            continue
        if header is None:
            header = [f.strip() for f in fields]
            header_line = line
            continue
        rows.append((line, fields))
    if header is None:
        raise InputFileError(str(path), "empty file: expected a header " + ",".join(expected))
    index: dict[str, int] = {}
    for position, name in enumerate(header):
        if name in index:
            raise InputFileError(
                str(path), "duplicate column in the header", line=header_line, field=name
            )
        index[name] = position
    for name in expected:
        if name not in index:
            raise InputFileError(
                str(path),
                f"missing column (header must hold {','.join(expected)})",
                line=header_line,
                field=name,
            )
    if not rows:
        raise InputFileError(str(path), "no data rows after the header", line=header_line)
    for line, fields in rows:
        if len(fields) != len(header):
            raise InputFileError(
                str(path), f"expected {len(header)} fields, found {len(fields)}", line=line
            )
    return index, rows


def _number(path: Path, text: str, line: int, name: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputFileError(str(path), f"{text.strip()!r} is not a number", line=line,
                             field=name) from None
    if not math.isfinite(value):
        raise InputFileError(str(path), f"{text.strip()!r} is not finite", line=line, field=name)
    return value


def parse_risk(text: str) -> float:
    """The risk ``1 - confidence`` of a confidence written in decimal, computed exactly.

    Parameters
    ----------
    text : str
        A confidence in (0, 1], such as ``"0.9999"``.

    Returns
    -------
    float
        The risk, rounded to the nearest float (never to 0 unless the
        confidence is exactly 1).

    Raises
    ------
    ValueError
        If the text is not a number in (0, 1].
    """
    try:
        confidence = Decimal(text.strip())
    except InvalidOperation:
        raise ValueError(f"{text.strip()!r} is not a number") from None
    if not confidence.is_finite():
        raise ValueError(f"{text.strip()!r} is not finite")
    if not Decimal(0) < confidence <= Decimal(1):
        raise ValueError(f"confidence {text.strip()} is not in (0, 1]")
    risk = float(Decimal(1) - confidence)
    if risk == 0.0 and confidence != Decimal(1):
        risk = math.ulp(0.0)
    return risk


def check_reading(reading: Reading, source: str) -> None:
    """Check the values of one reading, as the log reader and the streaming API both do.

    Parameters
    ----------
    reading : Reading
        The reading.
    source : str
        The file (or stream) it came from, for the message.

    Raises
    ------
    InputFileError
        Naming the source, the reading's line (when it has one) and the
        field: a time or bound that is not a finite number, lower > upper, a
        risk outside [0, 1) (a confidence outside (0, 1]).
    """
    try:
        if (
            -math.inf < reading.time < math.inf
            and -math.inf < reading.lower <= reading.upper < math.inf
            and 0.0 <= reading.risk < 1.0
        ):
            return
    except TypeError:
        pass
    line = reading.line or None
    for name in ("time", "lower", "upper"):
        value = getattr(reading, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            raise InputFileError(source, f"{name} {value!r} is not a finite number",
                                 line=line, field=name)
    if reading.lower > reading.upper:
        raise InputFileError(
            source, f"lower {reading.lower!r} > upper {reading.upper!r}", line=line, field="lower"
        )
    risk = reading.risk
    if not (isinstance(risk, (int, float)) and 0.0 <= risk < 1.0):
        raise InputFileError(
            source, f"risk {risk!r} is not in [0, 1) (a confidence in (0, 1])",
            line=line, field="confidence",
        )


def read_measurements(path: str | os.PathLike[str],
                      channels: Sequence[str] | None = None) -> MeasurementLog:
    """Read and validate a measurement log.

    Parameters
    ----------
    path : path-like
        The CSV file (INTERFACE.md §5).
    channels : sequence of str, optional
        The known channels (sensors and inputs); a row naming another is an
        error. Unchecked when None.

    Returns
    -------
    MeasurementLog

    Raises
    ------
    InputFileError
        Naming file, line and field: missing file, empty file, missing or
        duplicate column, a field that is not a number, a bound that is NaN
        or infinite, lower > upper, a confidence outside (0, 1], an unknown
        channel, a time earlier than the row before.
    """
    path = Path(path)
    index, rows = _open_rows(path, MEASUREMENT_COLUMNS)
    known = None if channels is None else set(channels)
    readings = []
    previous = -math.inf
    for line, fields in rows:
        time = _number(path, fields[index["time"]], line, "time")
        channel = fields[index["channel"]].strip()
        if not channel:
            raise InputFileError(str(path), "empty channel name", line=line, field="channel")
        if known is not None and channel not in known:
            raise InputFileError(
                str(path),
                f"unknown channel {channel!r} (known: {', '.join(sorted(known))})",
                line=line,
                field="channel",
            )
        lower = _number(path, fields[index["lower"]], line, "lower")
        upper = _number(path, fields[index["upper"]], line, "upper")
        try:
            risk = parse_risk(fields[index["confidence"]])
        except ValueError as error:
            raise InputFileError(str(path), str(error), line=line, field="confidence") from None
        check_reading(Reading(time, channel, lower, upper, risk, line), str(path))
        if time < previous:
            raise InputFileError(
                str(path), f"time {time!r} is before the previous row's {previous!r}",
                line=line, field="time",
            )
        previous = time
        readings.append(Reading(time, channel, lower, upper, risk, line))
    return MeasurementLog(str(path), tuple(readings))


def read_table_arrays(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read a table file: breakpoints ``x`` (strictly ascending) and values ``y``.

    Returns
    -------
    x, y : ndarray, shape (m,)
        ``m >= 2`` finite breakpoints and values.

    Raises
    ------
    InputFileError
        Naming file, line and field.
    """
    path = Path(path)
    index, rows = _open_rows(path, TABLE_COLUMNS)
    xs: list[float] = []
    ys: list[float] = []
    for line, fields in rows:
        x = _number(path, fields[index["x"]], line, "x")
        y = _number(path, fields[index["y"]], line, "y")
        if xs and x <= xs[-1]:
            raise InputFileError(
                str(path), f"breakpoint {x!r} is not above the previous {xs[-1]!r}",
                line=line, field="x",
            )
        xs.append(x)
        ys.append(y)
    if len(xs) < 2:
        raise InputFileError(str(path), "a table needs at least 2 breakpoints")
    return np.array(xs), np.array(ys)


def read_table(path: str | os.PathLike[str], name: str) -> Any:
    """Read a table file into a prepared ``cdci_gen.runtime.tables.Table`` named `name`."""
    from cdci_gen.errors import TableError
    from cdci_gen.runtime.tables import Table

    x, y = read_table_arrays(path)
    try:
        return Table(x, y, name=name)
    except TableError as error:
        raise InputFileError(str(path), str(error)) from None


def risk_text(risk: float) -> str:
    """The shortest decimal text of a risk that is not below it (never rounds a risk down)."""
    risk = float(risk)
    text = repr(risk)
    if Decimal(text) < Decimal(risk):
        text = repr(math.nextafter(risk, math.inf))
    return text


def confidence_text(risk: float) -> str:
    """``1 - risk`` in plain decimal, exact from :func:`risk_text`.

    A risk of 1e-20 gives ``0.99999999999999999999``, never ``1``.
    """
    if risk == 0.0:
        return "1"
    with localcontext() as exact:
        exact.prec = 400
        value = Decimal(1) - Decimal(risk_text(risk))
    return format(value, "f")


def write_estimates(path: str | os.PathLike[str], rows: Sequence[Sequence[Any]]) -> None:
    """Write estimates.csv atomically (temporary file in the same folder, then rename).

    Parameters
    ----------
    path : path-like
        Target file; replaced only once the whole file is written.
    rows : sequence of (time, state, lower, upper, risk, expression, objective_met)
        One row per state and estimate time. Numbers are written with
        ``repr`` (full precision); the confidence column is ``1 - risk`` in
        exact decimal and the risk column keeps the risk itself;
        ``objective_met`` is written 1, 0, or empty for a state without
        objective.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    try:
        handle = tempfile.NamedTemporaryFile(
            "w", dir=folder, prefix=f".{path.name}.", suffix=".tmp", delete=False,
            newline="", encoding="utf-8",
        )
    except OSError as error:
        raise InputFileError(str(path), f"cannot be written: {error.strerror}") from None
    try:
        with handle:
            writer = csv.writer(handle, lineterminator="\n")
            writer.writerow(ESTIMATE_COLUMNS)
            for time, state, lower, upper, risk, expression, met in rows:
                writer.writerow([
                    repr(float(time)), state, repr(float(lower)), repr(float(upper)),
                    confidence_text(risk), risk_text(risk), expression,
                    "" if met is None else int(bool(met)),
                ])
        os.replace(handle.name, path)
    except BaseException:
        Path(handle.name).unlink(missing_ok=True)
        raise
