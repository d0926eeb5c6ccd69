"""A large model's bounds as straight-line C in units: the tape cut into pieces.

gcc's time on one straight-line function grows faster than its length
(single_track's bounds, 61 000 instructions in one function: 163 s at -O2),
while an interpreted tape (:mod:`cdci_gen.runtime.tape`) costs ~5x the
units' time per evaluation. :func:`split` writes the tape's instructions, in
the tape's own order, as C functions of at most :data:`UNIT_SIZE`
instructions each (a *unit*), packed into files of at most
:data:`FILE_SIZE` instructions that are compiled at once; ``cdci_bounds``
calls the units in sequence. Each unit's values are C locals; a value that a
later unit reads (or an output) also goes to the tape's work slot, where the
later unit reads it: the tape's schedule and liveness-assigned slots are
kept, so nothing is recomputed (no common subexpression is lost across
units) and the results are the tape's, bit for bit: each instruction is the
C expression of :data:`cdci_gen.runtime.compiled.TAPE_OPS`, or its exact
branch-free form (c/cdci_units.h), built with ``-ffp-contract=off``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Instructions per unit and per file (gcc -O2 took ~0.4 ms of CPU per
# instruction on units of 1000 to 4000 instructions, ~2.7 ms on one function
# of 61 000; the evaluation was as fast for each of these unit sizes).
UNIT_SIZE = 2000
FILE_SIZE = 16_000
_SIGNATURE = "(const double** arg, double** res, double* restrict w)"
_HIDDEN = '__attribute__((visibility("hidden")))'

# The branch-free forms of the selections and tests, defined in c/cdci_units.h
# (which says why, and why each is exact): op name -> the form.
_BRANCH_FREE_OPS = {
    "OP_FMIN": "cdci_min(X, Y)",
    "OP_FMAX": "cdci_max(X, Y)",
    "OP_IF_ELSE_ZERO": "cdci_if_else_zero(X, Y)",
    "OP_LT": "cdci_lt(X, Y)",
    "OP_LE": "cdci_le(X, Y)",
    "OP_EQ": "cdci_eq(X, Y)",
    "OP_NE": "cdci_ne(X, Y)",
    "OP_NOT": "cdci_not(X)",
    "OP_AND": "cdci_and(X, Y)",
    "OP_OR": "cdci_or(X, Y)",
}


@dataclass(frozen=True)
class Units:
    """The C sources of a tape in units.

    Attributes
    ----------
    files : tuple of str
        The sources of the unit files (each starts with ``prelude``).
    dispatcher : str
        The definition of ``cdci_bounds`` calling every unit in order (for the
        driver's source).
    slots : int
        Work slots the units share (the tape's).
    sizes : tuple of int
        Instructions per unit.
    crossing : int
        Values stored in a work slot because a later unit reads them.
    """

    files: tuple[str, ...]
    dispatcher: str
    slots: int
    sizes: tuple[int, ...]
    crossing: int


def _literal(value: float) -> str:
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    return value.hex()


def _producers(code: np.ndarray, op_names: dict[int, str], binary: set[str]) -> np.ndarray:
    """For each instruction, the positions of the instructions whose values
    its operands read (-1: none): slots are reused, so a slot names the last
    value written to it."""
    writer = np.full(max(int(code[:, 1].max()) + 1, 1) if len(code) else 1, -1, dtype=np.int64)
    producers = np.full((len(code), 2), -1, dtype=np.int64)
    for k, (op, slot, a, b) in enumerate(code.tolist()):
        name = op_names[op]
        if name == "OP_OUTPUT":
            producers[k, 0] = writer[a]
            continue
        if name not in ("OP_CONST", "OP_INPUT"):
            producers[k, 0] = writer[a]
            if name in binary:
                producers[k, 1] = writer[b]
        writer[slot] = k
    return producers


def split(
    code: np.ndarray,
    constants: np.ndarray,
    slots: int,
    tape_ops: dict[str, str],
    op_codes: dict[str, int],
    prelude: str,
    unit_size: int | None = None,
    file_size: int | None = None,
) -> Units:
    """The C sources of a tape in units.

    Parameters
    ----------
    code, constants, slots
        The tape (see :func:`cdci_gen.runtime.compiled.tape`).
    tape_ops : dict
        Op name -> the interpreter's C statement (``*r = <expression of X, Y>;``).
    op_codes : dict
        Op name -> CasADi's op code.
    prelude : str
        C text each unit file starts with (its ``#include`` of c/cdci_units.h:
        ``fmin``/``fmax`` as the driver has them, the branch-free forms).
    unit_size, file_size : int, optional
        Instructions per unit and per file (at most; default
        :data:`UNIT_SIZE`, :data:`FILE_SIZE`).
    """
    unit_size = unit_size or UNIT_SIZE
    file_size = file_size or FILE_SIZE
    op_names = {op_codes[name]: name for name in tape_ops}
    binary = {name for name, statement in tape_ops.items() if "Y" in statement}
    producers = _producers(code, op_names, binary)
    length = len(code)
    unit_of = np.arange(length) // unit_size
    crossing = np.zeros(length, dtype=bool)
    for column in (0, 1):
        used = producers[:, column]
        reads = used >= 0
        crossing[used[reads][unit_of[used[reads]] != unit_of[reads]]] = True
    rows = code.tolist()
    emit = _Emitter(rows, producers, crossing, constants, op_names, binary, tape_ops)
    units = [
        emit.unit(start // unit_size, start, min(length, start + unit_size))
        for start in range(0, length, unit_size)
    ]
    per_file = max(1, file_size // unit_size)
    files = tuple(
        prelude + "\n".join(units[i : i + per_file])
        for i in range(0, len(units), per_file)
    )
    declarations = "".join(
        f"{_HIDDEN} void cdci_unit_{u}{_SIGNATURE};\n" for u in range(len(units))
    )
    calls = "".join(f"  cdci_unit_{u}(arg, res, w);\n" for u in range(len(units)))
    dispatcher = (
        declarations
        + "int cdci_bounds(const double** arg, double** res, cdci_int* iw, double* w, int mem) {\n"
        + "  (void)iw; (void)mem;\n"
        + calls
        + "  return 0;\n}\n"
    )
    sizes = tuple(min(unit_size, length - s) for s in range(0, length, unit_size))
    return Units(files, dispatcher, slots, sizes, int(crossing.sum()))


@dataclass(frozen=True)
class _Emitter:
    """Writes the C of one unit: ``rows`` the tape, ``producers`` and
    ``crossing`` as :func:`split` computes them."""

    rows: list[list[int]]
    producers: np.ndarray
    crossing: np.ndarray
    constants: np.ndarray
    op_names: dict[int, str]
    binary: set[str]
    tape_ops: dict[str, str]

    def unit(self, u: int, start: int, stop: int) -> str:
        """The C function ``cdci_unit_<u>`` of instructions [start, stop)."""
        rows, producers = self.rows, self.producers

        def value(position: int) -> str:  # a local of this unit, else its work slot
            return f"a{position}" if position >= start else f"w[{rows[position][1]}]"

        lines = [f"{_HIDDEN} void cdci_unit_{u}{_SIGNATURE} {{"]
        for k in range(start, stop):
            op, slot, a, b = rows[k]
            name = self.op_names[op]
            x = value(producers[k, 0]) if producers[k, 0] >= 0 else ""
            if name == "OP_OUTPUT":
                lines.append(f"  if (res[{slot}]) res[{slot}][{b}] = {x};")
                continue
            if name == "OP_CONST":
                expression = _literal(float(self.constants[a]))
            elif name == "OP_INPUT":
                expression = f"arg[{a}] ? arg[{a}][{b}] : 0"
            elif name == "OP_SQ":
                expression = f"{x} * {x}"
            else:
                y = value(producers[k, 1]) if name in self.binary else ""
                expression = _BRANCH_FREE_OPS.get(name) or self.tape_ops[name].removeprefix(
                    "*r = "
                ).removesuffix(";")
                expression = expression.replace("X", x).replace("Y", y)
            lines.append(f"  double a{k} = {expression};")
            if self.crossing[k]:
                lines.append(f"  w[{slot}] = a{k};")
        lines.append("}\n")
        return "\n".join(lines)
