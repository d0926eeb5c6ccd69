"""The observer's files: the measurement log, track tables and estimates.csv.

The observer (:mod:`cdci_gen.observer`) takes :class:`Reading` rows and
gives estimates; this module reads and writes them as files. It imports
nothing of the observer.

Formats are docs/reference.md §6:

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
Logs and tables are read as streams, a row at a time, from regular files
only (:func:`cdci_gen.files.open_input`). Estimates are written to a
temporary file in the target folder and renamed, so a failed run never
leaves a half-written file; the file gets the mode the umask gives.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation, localcontext
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cdci_gen.errors import InputFileError
from cdci_gen.files import open_input, temporary_beside
from cdci_gen.suggest import as_fraction, valid_names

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


MAX_LINE_CHARS = 1 << 20
"""A physical line longer than this (1 MiB of text) is refused, unread: a
log's line is a few dozen characters, and reading stays bounded on any file."""


class _CsvRows:
    """The data rows of a CSV file, read one at a time as the file is read.

    The header is read and checked when constructed (:attr:`index`); then
    iterating yields ``(line, fields)`` per non-blank data row, checked for
    its field count, and raises at the end when there was none. Lines are
    numbered as the csv module and editors count them (a line ends at
    ``\\n``, ``\\r\\n`` or ``\\r`` only: a form feed or U+2028 inside a
    field starts no line); the line of a row is its last physical line.
    """

    def __init__(self, path: Path, expected: Sequence[str]) -> None:
        self.path = path
        self._expected = expected
        self._file = open_input(path)
        try:
            self._reader = csv.reader(self._lines())
            self.index, self.header_line = self._header()
        except BaseException:
            self._file.close()
            raise

    def _lines(self) -> Iterator[str]:
        read = self._file.readline
        while True:
            line = self._read(read)
            if not line:
                return
            if len(line) == MAX_LINE_CHARS and not line.endswith(("\n", "\r")):
                raise InputFileError(
                    str(self.path), f"a line longer than {MAX_LINE_CHARS} characters",
                    line=self._reader.line_num + 1,
                )
            yield line

    def _read(self, read: Callable[[int], str]) -> str:
        try:
            return read(MAX_LINE_CHARS)
        except UnicodeDecodeError:
            raise InputFileError(str(self.path), "not a UTF-8 text file",
                                 line=self._reader.line_num + 1) from None
        except OSError as error:
            raise InputFileError(str(self.path), f"cannot be read: {error.strerror}") from None

    def _records(self) -> Iterator[tuple[int, list[str]]]:
        while True:
            try:
                fields = next(self._reader)
            except StopIteration:
                return
            except csv.Error as error:
                message = f"not CSV: {error}"
                if "field larger than field limit" in str(error):
                    message = f"a field longer than {csv.field_size_limit()} characters"
                raise InputFileError(str(self.path), message,
                                     line=self._reader.line_num) from None
            if fields and any(f.strip() for f in fields):
                yield self._reader.line_num, fields

    def _header(self) -> tuple[dict[str, int], int]:
        expected = ",".join(self._expected)
        self._rows = self._records()
        first = next(self._rows, None)
        if first is None:
            raise InputFileError(str(self.path), "empty file: expected a header " + expected)
        line, fields = first
        index: dict[str, int] = {}
        for position, name in enumerate(f.strip() for f in fields):
            if name in index:
                raise InputFileError(
                    str(self.path), "duplicate column in the header", line=line, field=name
                )
            index[name] = position
        for name in self._expected:
            if name not in index:
                raise InputFileError(
                    str(self.path), f"missing column (header must hold {expected})",
                    line=line, field=name,
                )
        self._width = len(fields)
        return index, line

    def __iter__(self) -> Iterator[tuple[int, list[str]]]:
        with self._file:
            count = 0
            for line, fields in self._rows:
                if len(fields) != self._width:
                    raise InputFileError(
                        str(self.path), f"expected {self._width} fields, found {len(fields)}",
                        line=line,
                    )
                count += 1
                yield line, fields
            if not count:
                raise InputFileError(
                    str(self.path), "no data rows after the header", line=self.header_line
                )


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
        raise ValueError(f"confidence {text.strip()} is not in (0, 1]{as_fraction(text)}")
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
        The CSV file (docs/reference.md §6).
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
    return MeasurementLog(str(path), tuple(iter_measurements(path, channels)))


def iter_measurements(path: str | os.PathLike[str],
                      channels: Sequence[str] | None = None) -> Iterator[Reading]:
    """The readings of a measurement log, one at a time, as the file is read.

    The checks and errors of :func:`read_measurements`, each raised when
    the reader reaches the row at fault (the header's when the first reading
    is asked for, or when this is called); memory does not grow with the
    log's length.
    """
    path = Path(path)
    rows = _CsvRows(path, MEASUREMENT_COLUMNS)
    return _readings(path, rows, None if channels is None else set(channels))


def _readings(path: Path, rows: _CsvRows, known: set[str] | None) -> Iterator[Reading]:
    index = rows.index
    previous = -math.inf
    for line, fields in rows:
        time = _number(path, fields[index["time"]], line, "time")
        channel = fields[index["channel"]].strip()
        if not channel:
            raise InputFileError(str(path), "empty channel name", line=line, field="channel")
        if known is not None and channel not in known:
            raise InputFileError(
                str(path),
                f"unknown channel {channel!r} ({valid_names(channel, sorted(known), 'known')})",
                line=line,
                field="channel",
            )
        lower = _number(path, fields[index["lower"]], line, "lower")
        upper = _number(path, fields[index["upper"]], line, "upper")
        try:
            risk = parse_risk(fields[index["confidence"]])
        except ValueError as error:
            raise InputFileError(str(path), str(error), line=line, field="confidence") from None
        reading = Reading(time, channel, lower, upper, risk, line)
        check_reading(reading, str(path))
        if time < previous:
            raise InputFileError(
                str(path), f"time {time!r} is before the previous row's {previous!r}",
                line=line, field="time",
            )
        previous = time
        yield reading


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
    rows = _CsvRows(path, TABLE_COLUMNS)
    index = rows.index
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


def write_estimates(path: str | os.PathLike[str], rows: Iterable[Sequence[Any]]) -> None:
    """Write estimates.csv atomically (temporary file in the same folder, then rename).

    Parameters
    ----------
    path : path-like
        Target file; replaced only once the whole file is written.
    rows : iterable of (time, state, lower, upper, risk, expression, objective_met)
        One row per state and estimate time, written as they come (a
        generator streams them; whatever it raises removes the temporary
        file and propagates). Numbers are written with
        ``repr`` (full precision); the confidence column is ``1 - risk`` in
        exact decimal and the risk column keeps the risk itself;
        ``objective_met`` is written 1, 0, or empty for a state without
        objective.
    """
    path = Path(path)
    try:
        descriptor, temporary = temporary_beside(path)
    except OSError as error:
        raise InputFileError(str(path), f"cannot be written: {error.strerror}") from None
    try:
        with open(descriptor, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle, lineterminator="\n")
            writer.writerow(ESTIMATE_COLUMNS)
            for time, state, lower, upper, risk, expression, met in rows:
                writer.writerow([
                    repr(float(time)), state, repr(float(lower)), repr(float(upper)),
                    confidence_text(risk), risk_text(risk), expression,
                    "" if met is None else int(bool(met)),
                ])
        os.replace(temporary, path)
    except IsADirectoryError:
        Path(temporary).unlink(missing_ok=True)
        raise InputFileError(str(path), "is a folder: give a file name to write") from None
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


Row = tuple[float, str, float, float, float, str, "bool | None"]
"""An estimates.csv row: ``(time, state, lower, upper, risk, expression, objective_met)``."""


def estimate_rows(states: Sequence[str], estimates: Iterable[Any]) -> Iterator[Row]:
    """The estimates.csv rows of estimates as they come, one per state in model order.

    Parameters
    ----------
    states : sequence of str
        The state names (``observer.states``).
    estimates : iterable of Estimate
        E.g. :meth:`cdci_gen.observer.Observer.estimates` of a log streamed
        from :func:`iter_measurements`: neither the log nor the estimates are
        held whole, memory stays flat in the log's length. The rows are
        those of ``Observer.run(readings).rows()``, bit for bit.
    """
    for estimate in estimates:
        time = float(estimate.time)
        for i, state in enumerate(states):
            yield (
                time, state, float(estimate.lower[i]), float(estimate.upper[i]),
                float(estimate.risk[i]), estimate.expression[i], estimate.objective_met[i],
            )
