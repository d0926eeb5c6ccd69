"""The compiled fast path: a generated module's bounds and the integrator in C.

The generated module's ``bounds`` is called with :class:`CasadiOps` on SX
symbols to build a CasADi Function (``{"cse": True}``) of

    (x_lo[n], x_hi[n], u_lo[m], u_hi[m], th_lo[q], th_hi[q], tab[8 T])
        -> (dlo[n], dhi[n], undefined)

whose C code (CasADi's CodeGenerator) is compiled with a small driver of
ours, ``c/cdci_driver.c``, by the system compiler into a shared library called
through ctypes. The driver holds the table range queries (the same two-level
sparse tables as :mod:`cdci_gen.runtime.tables`, with the same floating-point
operations) and the embedded Runge-Kutta loop of :mod:`cdci_gen.runtime.integrate`
(same coefficients, controller and failure handling), so one ``propagate``
is one C call.

The C is package data (``cdci_gen/runtime/c/``, :data:`C_FILES`), compiled
as it is: a build configures it only through two headers of ``#define``s and
declarations that it writes (:func:`write_sources`: ``cdci_build.h``, the
model's sizes and the integrator's constants; ``cdci_bounds.h``, the build
recipe's part). How the bounds become C is one of three recipes
(:func:`recipe_for`): :class:`StraightLine` (CasADi's generated C), and for a
model with more than :data:`UNITS_THRESHOLD` instructions :class:`InUnits`
(:mod:`cdci_gen.runtime.units`: the instruction tape cut into C functions of
a few thousand instructions, in several files compiled at once), since gcc's
time on one straight-line function grows faster than its length; above
:data:`TAPE_THRESHOLD` instructions :class:`Taped`, the tape interpreted by
the driver (``c/cdci_tape.h``), so the build time stays bounded whatever the
model's size.

Libraries are cached under ``$CDCI_GEN_CACHE`` (default
``~/.cache/cdci-gen/``), keyed by the sha256 of the generated module's
source, of the interval kernels (:mod:`cdci_gen.runtime.interval_ops`), of
the C files and build recipe, the compiler's identity and the CasADi version;
a cached library is loaded only when its sha256 is the one recorded at
build time. The compiler is ``$CC`` or ``cc``, run with argument lists (no
shell), killed with its children past :func:`build_timeout`. The contract
is in docs/architecture.md ("The compile contract").
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.resources
import logging
import math
import os
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from cdci_gen.errors import GenerationError
from cdci_gen.runtime import integrate as rk
from cdci_gen.runtime import interval_ops
from cdci_gen.runtime import units as units_module
from cdci_gen.runtime.interval_ops import CasadiOps
from cdci_gen.runtime.tables import ABS_SLACK, BLOCK, REL_SLACK, SHORT_LEVELS, Table

log = logging.getLogger(__name__)

CODE_OK, CODE_UNDEFINED, CODE_TABLE, CODE_NONFINITE, CODE_STEPS, CODE_UNDERFLOW = range(6)
CODE_EMPTY_BOX = 6  # an interval of the given box is empty or NaN (checked before anything)
DERIVED_NOT_COMPILED = 4  # cdci_derived: no compiled inverse of that index
INFO_SIZE = 8  # accepted, rejected, evaluations, t at failure, table index, lo, hi, spare


# op name -> the C statement of the tape interpreter's case for it (X, Y: the
# operands; c/cdci_tape.h), which the units also write (runtime/units.py)
TAPE_OPS = {
    "OP_CONST": "w[p[1]] = cdci_tape_const[p[2]];",
    "OP_INPUT": "w[p[1]] = arg[p[2]] ? arg[p[2]][p[3]] : 0;",
    "OP_OUTPUT": "if (res[p[1]] != 0) res[p[1]][p[3]] = w[p[2]];",
    "OP_ASSIGN": "*r = X;",
    "OP_ADD": "*r = (X + Y);",
    "OP_SUB": "*r = (X - Y);",
    "OP_MUL": "*r = (X * Y);",
    "OP_DIV": "*r = (X / Y);",
    "OP_NEG": "*r = (-X);",
    "OP_EXP": "*r = exp(X);",
    "OP_LOG": "*r = log(X);",
    "OP_POW": "*r = pow(X, Y);",
    "OP_CONSTPOW": "*r = pow(X, Y);",
    "OP_SQRT": "*r = sqrt(X);",
    "OP_SQ": "{ double x = X; *r = x * x; }",
    "OP_TWICE": "*r = (2. * X);",
    "OP_SIN": "*r = sin(X);",
    "OP_COS": "*r = cos(X);",
    "OP_TAN": "*r = tan(X);",
    "OP_ASIN": "*r = asin(X);",
    "OP_ACOS": "*r = acos(X);",
    "OP_ATAN": "*r = atan(X);",
    "OP_ATAN2": "*r = atan2(X, Y);",
    "OP_LT": "*r = (X < Y);",
    "OP_LE": "*r = (X <= Y);",
    "OP_EQ": "*r = (X == Y);",
    "OP_NE": "*r = (X != Y);",
    "OP_NOT": "*r = (!X);",
    "OP_AND": "*r = (X && Y);",
    "OP_OR": "*r = (X || Y);",
    "OP_FLOOR": "*r = floor(X);",
    "OP_CEIL": "*r = ceil(X);",
    "OP_FMOD": "*r = fmod(X, Y);",
    "OP_FABS": "*r = fabs(X);",
    "OP_SIGN": "*r = cdci_sign(X);",
    "OP_COPYSIGN": "*r = copysign(X, Y);",
    "OP_IF_ELSE_ZERO": "*r = (X ? Y : 0);",
    "OP_FMIN": "*r = fmin(X, Y);",
    "OP_FMAX": "*r = fmax(X, Y);",
    "OP_INV": "*r = (1. / X);",
    "OP_SINH": "*r = sinh(X);",
    "OP_COSH": "*r = cosh(X);",
    "OP_TANH": "*r = tanh(X);",
    "OP_ERF": "*r = erf(X);",
}

class CTable(ctypes.Structure):
    """ctypes mirror of the driver's ``cdci_table``."""

    _fields_ = [
        ("n", ctypes.c_longlong),
        ("x", ctypes.c_void_p),
        ("y", ctypes.c_void_p),
        ("short_min", ctypes.c_void_p),
        ("short_max", ctypes.c_void_p),
        ("n_blocks", ctypes.c_longlong),
        ("block_min", ctypes.c_void_p),
        ("block_max", ctypes.c_void_p),
        ("kind", ctypes.c_longlong),
        ("index", ctypes.c_longlong),
    ]


def c_tables(tables: list[Table], args: list[tuple[str, int]]) -> Any:
    """A ctypes array of ``cdci_table`` for prepared tables and their arguments.

    The arrays it points into belong to the :class:`Table` objects, which
    the caller keeps alive as long as the result.
    """
    array = (CTable * max(1, len(tables)))()
    for slot, (table, (kind, index)) in zip(array, zip(tables, args, strict=True), strict=False):
        slot.n = table.n
        slot.x = table.x.ctypes.data
        slot.y = table.y.ctypes.data
        slot.short_min = table.short_min.ctypes.data
        slot.short_max = table.short_max.ctypes.data
        slot.n_blocks = table.n_blocks
        slot.block_min = table.block_min.ctypes.data
        slot.block_max = table.block_max.ctypes.data
        slot.kind = 0 if kind == "state" else 1
        slot.index = index
    return array


def cache_dir() -> Path:
    """Where compiled libraries are cached: ``$CDCI_GEN_CACHE`` or ``~/.cache/cdci-gen``."""
    env = os.environ.get("CDCI_GEN_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "cdci-gen"


@cache
def compiler() -> tuple[str, str] | None:
    """The system C compiler (path, identity), or None when there is none."""
    path = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if path is None:
        return None
    try:
        done = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    if done.returncode != 0:
        return None
    return path, done.stdout.strip()


_BOX = ("x_lo", "x_hi", "u_lo", "u_hi", "th_lo", "th_hi")


def _symbols(module: ModuleType) -> tuple[dict[str, Any], Any, dict[str, tuple[Any, ...]]]:
    """SX vectors of the box, the packed table queries and the ``tab`` mapping over them."""
    import casadi as ca

    sizes = dict.fromkeys(_BOX[:2], len(module.STATES))
    sizes.update(dict.fromkeys(_BOX[2:4], len(module.INPUTS)))
    sizes.update(dict.fromkeys(_BOX[4:], len(module.PARAMETERS)))
    sym = {k: ca.SX.sym(k, size) for k, size in sizes.items()}
    names = list(module.TABLES)
    tab_sx = ca.SX.sym("tab", 8 * len(names))
    tab = {}
    for k, name in enumerate(names):
        tab[name] = tuple(tab_sx[8 * k + j] for j in range(4))
        tab[f"{name}.at"] = tuple(tab_sx[8 * k + j] for j in range(4, 8))
    return sym, tab_sx, tab


def _parts(v: Any) -> list[Any]:
    return [v[i] for i in range(v.shape[0])]


def bounds_function(module: ModuleType, short_circuit: bool = True) -> Any:
    """The CasADi Function of a generated module's ``bounds`` (see the module docstring).

    Where the bounds choose a form per box (``iv.switch``), the Function
    runs only the chosen variant (``short_circuit``): an MX Function of three
    stages, an SX Function of what the switches read, the switches (CasADi
    conditionals of SX Functions) and an SX Function of the rest, given
    their results. Without ``short_circuit`` (or where a switch reads
    another's result) it is one SX Function that builds every variant and
    selects the value, the same bits.
    """
    import casadi as ca

    for staged in (True, False) if short_circuit else (False,):
        iv = CasadiOps(short_circuit=staged)
        sym, tab_sx, tab = _symbols(module)
        dlo, dhi = module.bounds(iv, *(_parts(sym[k]) for k in _BOX), tab)
        outs = [ca.vertcat(*[ca.SX(d) for d in dlo]), ca.vertcat(*[ca.SX(d) for d in dhi])]
        outs.append(iv.undefined_flag())
        ins = [sym[k] for k in _BOX] + [tab_sx]
        if not iv.switches:
            return ca.Function("cdci_bounds", ins, outs, {"cse": True})
        staged = _switched(ins, outs, iv.switches)
        if staged is not None:
            return staged
    raise AssertionError("unreachable: the inline build records no switch")


def _switched(ins: list, outs: list, switches: list) -> Any:
    """``ins -> outs`` with each switch's result computed by its conditional
    (only the taken variant runs); None where a switch reads another's result
    (the caller then builds every variant inline)."""
    import casadi as ca

    results = ca.vertcat(*(s.result for s in switches))
    reads = [ca.vertcat(s.index, s.arguments) for s in switches]
    if ca.depends_on(ca.vertcat(*reads), results):
        return None
    before = ca.Function("cdci_bounds_reads", ins, [ca.vertcat(*reads)], {"cse": True})
    after = ca.Function("cdci_bounds_rest", [*ins, results], outs, {"cse": True})
    x = [ca.MX.sym(f"x{k}", v.sparsity()) for k, v in enumerate(ins)]
    read = before(*x)
    values, start = [], 0
    for switch, part in zip(switches, reads, strict=True):
        size = part.numel()
        values.append(switch.conditional(read[start], read[start + 1 : start + size]))
        start += size
    return ca.Function("cdci_bounds", x, after(*x, ca.vertcat(*values)))


def derived_function(module: ModuleType, name: str, index: int) -> Any:
    """The CasADi Function ``cdci_derived_<index>`` of ``derived_<name>``.

    ``(x_lo[n], x_hi[n], u_lo[m], u_hi[m], th_lo[q], th_hi[q], y_lo, y_hi, tab[8 T])
    -> (lo, hi, undefined)``, built like :func:`bounds_function`.

    Raises
    ------
    GenerationError
        If the inverse uses an operation that cannot be compiled.
    """
    import casadi as ca

    iv = CasadiOps()
    sym, tab_sx, tab = _symbols(module)
    y_lo, y_hi = ca.SX.sym("y_lo"), ca.SX.sym("y_hi")
    fn = getattr(module, f"derived_{name}")
    lo, hi = fn(iv, *(_parts(sym[k]) for k in _BOX), y_lo, y_hi, tab)
    ins = [sym[k] for k in _BOX] + [y_lo, y_hi, tab_sx]
    outs = [ca.SX(lo), ca.SX(hi), iv.undefined_flag()]
    return ca.Function(f"cdci_derived_{index}", ins, outs, {"cse": True})


class CompiledPropagator:
    """A loaded shared library running one ``propagate`` (or ``derived``) per C call.

    Not thread-safe: calls share one pair of input/output buffers.

    Parameters
    ----------
    library : ctypes.CDLL
        The loaded library.
    n_states, n_inputs, n_parameters : int
        Dimensions of the model.
    n_derived : int
        Number of derived readings (``DERIVED`` entries) of the model.
    """

    def __init__(
        self,
        library: Any,
        n_states: int,
        n_inputs: int,
        n_parameters: int,
        state_domain: tuple[np.ndarray, np.ndarray],
        n_derived: int = 0,
    ) -> None:
        self.library = library
        self.n, self.m, self.q = n_states, n_inputs, n_parameters
        self.n_derived = n_derived
        fn = library.cdci_propagate
        fn.restype = ctypes.c_int
        fn.argtypes = [
            ctypes.c_double,
            ctypes.c_double,
            ctypes.c_void_p,
            ctypes.c_void_p,
            ctypes.c_void_p,
            ctypes.c_double,
            ctypes.c_double,
            ctypes.c_longlong,
        ]
        self._fn = fn
        derived = library.cdci_derived
        derived.restype = ctypes.c_int
        derived.argtypes = [ctypes.c_longlong, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        self._derived = derived
        batch = library.cdci_propagate_batch
        batch.restype = ctypes.c_longlong
        batch.argtypes = [
            ctypes.c_longlong,
            ctypes.c_void_p,
            ctypes.c_void_p,
            ctypes.c_void_p,
            ctypes.c_longlong,
            ctypes.c_void_p,
            ctypes.c_longlong,
            ctypes.c_void_p,
            ctypes.c_double,
            ctypes.c_double,
            ctypes.c_longlong,
            ctypes.c_void_p,
        ]
        self._batch = batch
        derived_batch = library.cdci_derived_batch
        derived_batch.restype = ctypes.c_longlong
        derived_batch.argtypes = [
            ctypes.c_longlong,
            ctypes.c_longlong,
            ctypes.c_void_p,
            ctypes.c_longlong,
            ctypes.c_void_p,
            ctypes.c_void_p,
            ctypes.c_void_p,
        ]
        self._derived_batch = derived_batch
        self._domain = np.concatenate(state_domain)
        box = 2 * (self.n + self.m + self.q)
        # Inputs [box | dom_lo, dom_hi] and [box | y_lo, y_hi]: the domain is written once.
        self._in = np.zeros(box + 2 * self.n)
        self._in[box:] = np.concatenate(state_domain)
        self._box = self._in[:box]
        self._out = np.zeros(6 * self.n + INFO_SIZE)
        self._din = np.zeros(box + 2)
        self._dbox = self._din[:box]
        self._dout = np.zeros(3)
        self._in_address = self._in.ctypes.data
        self._out_address = self._out.ctypes.data
        self._din_address = self._din.ctypes.data
        self._dout_address = self._dout.ctypes.data

    def run(
        self,
        t0: float,
        t1: float,
        box: Any,
        tables_address: int,
        rtol: float,
        atol: float,
        max_steps: int,
        domain: np.ndarray | None = None,
    ) -> tuple[int, np.ndarray]:
        """Run the driver on the box (the concatenation of ``box``: x_lo,
        x_hi, u_lo, u_hi, th_lo, th_hi, each of its (k,) shape) and the
        address of the ``cdci_table`` array; ``domain`` (2n: lo then hi), if
        given, in place of the model's state domain.

        Returns (code, y), y a copy of shape (2n,): on success the result,
        already widened by the margin and clipped to the domain. After a
        failure :meth:`failure` tells where.
        """
        np.concatenate(box, out=self._box)
        code = self._call(t0, t1, tables_address, rtol, atol, max_steps, domain)
        return code, self._out[: 2 * self.n].copy()

    def _call(self, t0: float, t1: float, tables_address: int, rtol: float, atol: float,
              max_steps: int, domain: np.ndarray | None) -> int:
        """One driver call on the box in the input buffer; ``domain`` (2n: lo, hi), if
        given, in place of the model's for this call only (the per-instant call of
        the observer, without one, is the bare C call)."""
        if domain is None:
            return self._fn(
                t0, t1, self._in_address, self._out_address, tables_address, rtol, atol, max_steps
            )
        tail = self._in[self._in.size - 2 * self.n :]
        tail[:] = domain
        try:
            return self._fn(
                t0, t1, self._in_address, self._out_address, tables_address, rtol, atol, max_steps
            )
        finally:
            tail[:] = self._domain

    def run_batch(
        self,
        t0: np.ndarray,
        t1: np.ndarray,
        boxes: np.ndarray,
        tables_address: int,
        rtol: float,
        atol: float,
        max_steps: int,
        domain: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`run` on each row of ``boxes`` in one C call (``domain`` as for :meth:`run`).

        Parameters
        ----------
        t0, t1 : ndarray, shape (N,)
            Start and end time of each row (s).
        boxes : ndarray, shape (N, 2 (n + m + q))
            One box per row, in the order of :meth:`run_values`.

        Returns
        -------
        codes : ndarray of int32, shape (N,)
            Each row's code, as :meth:`run` returns it.
        out : ndarray, shape (N, 6 n + 8 + ...)
            Each row's output block: ``out[k, :2n]`` its result where its code
            is ``CODE_OK``; :meth:`failure_of` reads the rest.

        Each row is one ``cdci_propagate`` (its own adaptive steps), so its
        result is bit for bit :meth:`run`'s.
        """
        rows, width = boxes.shape
        d = 2 * self.n
        inputs = np.empty((rows, width + d))
        inputs[:, :width] = boxes
        inputs[:, width:] = self._domain if domain is None else domain
        t0 = np.ascontiguousarray(t0, dtype=np.float64)
        t1 = np.ascontiguousarray(t1, dtype=np.float64)
        out = np.empty((rows, self._out.size))
        codes = np.zeros(rows, dtype=np.int32)
        if rows:
            self._batch(
                rows, t0.ctypes.data, t1.ctypes.data, inputs.ctypes.data, width + d,
                out.ctypes.data, out.shape[1], tables_address, rtol, atol, max_steps,
                codes.ctypes.data,
            )
        return codes, out

    def run_values(
        self,
        t0: float,
        t1: float,
        values: list[float],
        tables_address: int,
        rtol: float,
        atol: float,
        max_steps: int,
        domain: np.ndarray | None = None,
    ) -> tuple[int, list[float]]:
        """:meth:`run` on a box given as one flat list of its ``2 (n + m + q)``
        numbers in the order of ``box``; y as a list of floats (the same
        values, without the per-call array handling)."""
        self._box[:] = values
        if domain is None:  # the observer's call on each step: the C call alone
            code = self._fn(
                t0, t1, self._in_address, self._out_address, tables_address, rtol, atol, max_steps
            )
        else:
            code = self._call(t0, t1, tables_address, rtol, atol, max_steps, domain)
        return code, self._out[: 2 * self.n].tolist()

    def failure(self) -> tuple[np.ndarray, np.ndarray]:
        """(info, fail_box) of the last :meth:`run`, copies: info holds the
        accepted, rejected and evaluation counts, the time of the failure, a
        failing table's index and interval; fail_box the box [x_lo, x_hi]
        (2n) on which the bounds were undefined."""
        d = 2 * self.n
        return self._out[2 * d : 2 * d + INFO_SIZE].copy(), self._out[2 * d + INFO_SIZE :].copy()

    def derived(
        self, index: int, box: Any, y_lo: float, y_hi: float, tables_address: int
    ) -> tuple[int, float, float]:
        """Evaluate derived reading ``index`` on the box (as for :meth:`run`)
        and the reading interval ``[y_lo, y_hi]``.

        Returns (code, lo, hi): ``CODE_OK`` with the bounds; otherwise
        ``CODE_UNDEFINED``, ``CODE_TABLE`` (a table queried beyond its
        breakpoints), ``CODE_NONFINITE``, ``DERIVED_NOT_COMPILED`` (the
        inverse was not compilable) or ``CODE_EMPTY_BOX``, and the caller
        re-evaluates with numpy.
        """
        np.concatenate(box, out=self._dbox)
        self._din[-2] = y_lo
        self._din[-1] = y_hi
        code = self._derived(index, self._din_address, self._dout_address, tables_address)
        lo, hi, _ = self._dout.tolist()
        return code, lo, hi


    def derived_values(
        self, index: int, values: list[float], tables_address: int
    ) -> tuple[int, float, float]:
        """:meth:`derived` on one flat list: the box as for :meth:`run_values`,
        then ``y_lo``, ``y_hi``."""
        self._din[:] = values
        code = self._derived(index, self._din_address, self._dout_address, tables_address)
        lo, hi, _ = self._dout.tolist()
        return code, lo, hi

    def derived_batch(
        self, index: int, inputs: np.ndarray, tables_address: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`derived_values` on each row of ``inputs`` in one C call.

        Parameters
        ----------
        inputs : ndarray of float64, shape (N, 2 (n + m + q) + 2)
            Per row the box as for :meth:`run_values`, then ``y_lo``, ``y_hi``.

        Returns
        -------
        codes : ndarray of int32, shape (N,)
            Each row's code, as :meth:`derived` returns it.
        out : ndarray, shape (N, 3)
            ``out[k, :2]`` row k's (lo, hi) where its code is ``CODE_OK``,
            bit for bit :meth:`derived_values`'.
        """
        inputs = np.ascontiguousarray(inputs, dtype=np.float64)
        rows, width = inputs.shape
        out = np.empty((rows, 3))
        codes = np.zeros(rows, dtype=np.int32)
        if rows:
            self._derived_batch(
                index, rows, inputs.ctypes.data, width, out.ctypes.data, tables_address,
                codes.ctypes.data,
            )
        return codes, out


def _derived_functions(module: ModuleType) -> list[Any]:
    """The CasADi Function of each derived reading (DERIVED order), None where not compilable."""
    functions = []
    for index, name in enumerate(getattr(module, "DERIVED", {})):
        try:
            functions.append(derived_function(module, name, index))
        except GenerationError as err:
            log.info("derived reading '%s' is not compilable (%s): numpy path", name, err)
            functions.append(None)
    return functions


def tape(function: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """The instruction tape of a CasADi SX Function, or None if it uses an op
    :data:`TAPE_OPS` does not cover.

    Returns (code, constants): code an int32 array of shape (L, 4), one row
    ``(op, slot, a, b)`` per instruction (run by ``c/cdci_tape.h``),
    constants the float64 values of its ``OP_CONST`` rows.
    """
    import casadi as ca

    codes = {getattr(ca, name): name for name in TAPE_OPS}
    const, inp, outp = ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT
    length = function.n_instructions()
    code = np.zeros((length, 4), dtype=np.int32)
    constants: list[float] = []
    for k in range(length):
        op = function.instruction_id(k)
        if op not in codes:
            return None
        if op == const:
            row = (op, function.instruction_output(k)[0], len(constants), 0)
            constants.append(function.instruction_constant(k))
        elif op == inp:
            row = (op, function.instruction_output(k)[0], *function.instruction_input(k))
        elif op == outp:
            index, nz = function.instruction_output(k)
            row = (op, index, function.instruction_input(k)[0], nz)
        else:
            operands = [*function.instruction_input(k), 0][:2]
            row = (op, function.instruction_output(k)[0], *operands)
        code[k] = row
    return code, np.array(constants or [0.0], dtype=np.float64)


def _tape_cases() -> str:
    """``cdci_tape_cases.h``: the interpreter's cases (c/cdci_tape.h), from :data:`TAPE_OPS`."""
    import casadi as ca

    cases = []
    for name, statement in TAPE_OPS.items():
        body = statement.replace("X", "w[p[2]]").replace("Y", "w[p[3]]")
        cases.append(f"      case {getattr(ca, name)}: {body} break;\n")
    return "".join(cases)


# -- the C sources: package data, configured by generated headers ------------

#: The C files of the build, package data in ``cdci_gen/runtime/c/``: compiled
#: as they are, configured by the headers each build writes (:func:`defines`).
C_FILES = ("cdci_driver.c", "cdci_fmin_fmax.h", "cdci_round.h", "cdci_tape.h", "cdci_units.h")


def c_source(name: str) -> str:
    """The text of one of :data:`C_FILES`, read through :mod:`importlib.resources`
    (so from a wheel as from a checkout)."""
    return (importlib.resources.files("cdci_gen.runtime.c") / name).read_text(encoding="utf-8")


def defines(values: dict[str, Any]) -> str:
    """C ``#define`` lines, one per item: how a build configures the package's C
    (the one templating mechanism: the C files are never edited as text)."""
    return "".join(f"#define {name} {value}\n" for name, value in values.items())


def _c_list(values: tuple[float, ...]) -> str:
    return "{" + ", ".join(repr(float(v)) for v in values) + "}" if values else "{0.0}"


def integrator_header(tableau: rk.Tableau) -> str:
    """The driver's constants: the tables' (:mod:`~cdci_gen.runtime.tables`), the
    integrator's (:mod:`~cdci_gen.runtime.integrate`), the Runge-Kutta tableau and
    its recovery pair (``integrate.recovery_for``; LO_*, RECOVERY 0 for none)."""
    low = rk.recovery_for(tableau)
    constants = defines({
        "BLOCK": BLOCK, "SHORT_LEVELS": SHORT_LEVELS,
        "REL_TABLE": repr(REL_SLACK), "ABS_TABLE": repr(ABS_SLACK),
        "SAFETY": repr(rk.SAFETY), "MIN_FACTOR": repr(rk.MIN_FACTOR),
        "MAX_FACTOR": repr(rk.MAX_FACTOR), "FAIL_FACTOR": repr(rk.FAIL_FACTOR),
        "MIN_STEP_FRACTION": repr(rk.MIN_STEP_FRACTION), "ROUNDING": repr(rk.ROUNDING),
        "LANDING": repr(rk.LANDING), "STARTED": repr(rk.STARTED),
        "JUMP_FRACTION": repr(rk.JUMP_FRACTION),
        "MAX_JUMPS": repr(rk.MAX_JUMPS), "JUMP_TRIES": repr(rk.JUMP_TRIES),
        "COMBINED_ESTIMATE": int(tableau.E3 is not None), "STAGES": tableau.stages,
        "EXPONENT": repr(1.0 / (tableau.order + 1)),
        "RECOVERY": int(low is not None), "RECOVERY_STEPS": rk.RECOVERY_STEPS,
        "RECOVERY_MAX": rk.RECOVERY_MAX,
        "LO_STAGES": (low or tableau).stages,
        "LO_EXPONENT": repr(1.0 / ((low or tableau).order + 1)),
    })
    return constants + _tableau_arrays("RK", tableau) + _tableau_arrays("LO", low or tableau)


def _tableau_arrays(prefix: str, tableau: rk.Tableau) -> str:
    """C arrays ``<prefix>_A`` (rows), ``_B``, ``_E5``, ``_E3`` of a tableau."""
    rows = "".join(
        f"static const double {prefix}_A{s}[] = {_c_list(row)};\n"
        for s, row in enumerate(tableau.A)
    )
    table = ", ".join(f"{prefix}_A{s}" for s in range(len(tableau.A)))
    return (
        rows + f"static const double* const {prefix}_A[] = {{{table}}};\n"
        f"static const double {prefix}_B[] = {_c_list(tableau.B)};\n"
        f"static const double {prefix}_E5[] = {_c_list(tableau.E)};\n"
        f"static const double {prefix}_E3[] = {_c_list(tableau.E3 or ())};\n"
    )


# Above UNITS_THRESHOLD instructions a model's bounds are compiled in units,
# above TAPE_THRESHOLD they run as a tape (bench/bench_compile.py, part 4:
# one straight-line function of 30 000 instructions takes gcc ~15 s of CPU
# at -O2, units at -O1 ~0.35 ms an instruction, so 100 000 instructions
# stay well within a minute; a tape of any length ~1 s, but ~5x slower to
# evaluate: single_track's propagate 1666 ms of CPU per simulated second
# as a tape, 341 in units).
UNITS_THRESHOLD = 30_000
TAPE_THRESHOLD = 100_000
# Seconds a build may take before its compiler processes are killed
# (``$CDCI_GEN_CC_TIMEOUT`` overrides).
BUILD_TIMEOUT = 300.0
# -fno-semantic-interposition: CasADi's helpers (casadi_fmin, casadi_fabs, ...)
# are global functions, which -fPIC alone keeps as calls.
_CFLAGS = ("-O2", "-fPIC", "-ffp-contract=off", "-fno-semantic-interposition")
# The units at -O1: as fast as at -O2 (bench/bench_compile.py part 4: 57
# against 65 us an evaluation of single_track), in 60 % of the compiler's time.
_UNIT_CFLAGS = ("-O1", *_CFLAGS[1:])


def build_timeout() -> float:
    """The build time limit (s): ``$CDCI_GEN_CC_TIMEOUT`` or :data:`BUILD_TIMEOUT`."""
    value = os.environ.get("CDCI_GEN_CC_TIMEOUT")
    if value is None:
        return BUILD_TIMEOUT
    try:
        timeout = float(value)
    except ValueError:
        timeout = math.nan
    if not timeout > 0:
        raise GenerationError(
            f"CDCI_GEN_CC_TIMEOUT must be a positive number of seconds, got {value!r}"
        )
    return timeout


def _kill(process: subprocess.Popen) -> None:
    """Kill a compiler and the processes it started (its own process group)."""
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    process.wait()


def run_compiler(stages: list[list[list[str]]], cwd: Path, timeout: float, what: str) -> None:
    """Run compiler commands in ``cwd`` within ``timeout`` seconds in all:
    stage after stage, the commands of a stage at once (in parallel).

    Each runs in its own session, so that on failure or timeout it is killed
    with every process it started (``cc`` runs ``cc1`` and ``as``).

    Raises
    ------
    GenerationError
        A command failed, could not start, or the time ran out; no process
        of the build survives.
    """
    deadline = time.monotonic() + timeout
    for commands in stages:
        _run_stage(commands, cwd, deadline, timeout, what)


def _run_stage(commands: list[list[str]], cwd: Path, deadline: float, timeout: float,
               what: str) -> None:
    processes: list[tuple[subprocess.Popen, Any]] = []
    try:
        for command in commands:
            log_file = tempfile.TemporaryFile(dir=cwd)
            try:
                process = subprocess.Popen(
                    command, cwd=cwd, stdin=subprocess.DEVNULL, stdout=log_file,
                    stderr=subprocess.STDOUT, start_new_session=True,
                )
            except OSError as err:
                log_file.close()
                raise GenerationError(f"{what}: cannot run the C compiler: {err}") from err
            processes.append((process, log_file))
        for process, log_file in processes:
            try:
                process.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                raise GenerationError(
                    f"{what}: the C compiler ran past the build time limit of {timeout:g} s "
                    "(CDCI_GEN_CC_TIMEOUT) and was stopped"
                ) from None
            if process.returncode != 0:
                log_file.seek(0)
                output = log_file.read().decode(errors="replace")[-2000:]
                raise GenerationError(f"{what} failed: {output}")
    finally:
        for process, log_file in processes:
            if process.poll() is None:
                _kill(process)
            log_file.close()


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def load_verified(lib_path: Path) -> Any | None:
    """The cached library ``lib_path`` loaded, if it is the one built.

    Its sha256, recorded at build time in ``<lib>.sha256``, is checked
    before ``dlopen``: a missing, truncated or altered library (or record)
    returns None, with one warning line when a library was there.
    """
    record = lib_path.with_name(lib_path.name + ".sha256")
    if not lib_path.exists():
        return None
    try:
        expected = record.read_text(encoding="ascii").strip()
        actual = _sha256(lib_path)
    except (OSError, UnicodeDecodeError):
        expected, actual = "", "unreadable"
    if expected != actual:
        log.warning(
            "cdci-gen: the cached library %s does not match its build record "
            "(truncated or altered); rebuilding it",
            lib_path,
        )
        return None
    return ctypes.CDLL(str(lib_path))


def publish(tmp_lib: Path, lib_path: Path) -> None:
    """Move a built library into the cache: its record first, then the library.

    Both are renames (atomic); a reader between the two sees a mismatch
    and rebuilds, never an unverified library.
    """
    record = tmp_lib.with_name(tmp_lib.name + ".sha256")
    record.write_text(_sha256(tmp_lib) + "\n", encoding="ascii")
    os.replace(record, lib_path.with_name(lib_path.name + ".sha256"))
    os.replace(tmp_lib, lib_path)


_BUILD_PREFIX = "tmp-build-"


def clean_stale_builds(directory: Path) -> None:
    """Remove the ``tmp*`` folders builds killed before their cleanup left.

    A folder ``tmp-build-<pid>-…`` is stale when that process is gone;
    any other ``tmp*`` folder when it is older than an hour (a live build
    of an older version could still be using it).
    """
    try:
        entries = list(directory.glob("tmp*"))
    except OSError:
        return
    now = time.time()
    for entry in entries:
        if not entry.is_dir():
            continue
        stale = False
        if entry.name.startswith(_BUILD_PREFIX):
            pid = entry.name[len(_BUILD_PREFIX) :].split("-", 1)[0]
            if pid.isdigit():
                stale = int(pid) != os.getpid() and not _alive(int(pid))
        else:
            try:
                stale = now - entry.stat().st_mtime > 3600
            except OSError:
                continue
        if stale:
            shutil.rmtree(entry, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


_NO_COMPILER_SAID = False


def _say_no_compiler() -> None:
    """One warning line per process: no compiler, the slower Python path."""
    global _NO_COMPILER_SAID
    if not _NO_COMPILER_SAID:
        _NO_COMPILER_SAID = True
        log.warning(
            "cdci-gen: no C compiler found ($CC, cc or gcc on PATH): propagate runs the "
            "Python integrator, several times slower"
        )


def build(module: ModuleType, source: bytes) -> CompiledPropagator | None:
    """Compile (or load from the cache) the C path of a generated module.

    Returns None, logging why, when there is no compiler or the module is
    not compilable. A library found in the cache is loaded only when its
    sha256 is the one recorded when it was built (else it is rebuilt).

    Raises
    ------
    GenerationError
        The build failed or ran past :func:`build_timeout` (its compiler
        processes killed).
    OSError
        The cache cannot be written.
    """
    if not getattr(module, "COMPILABLE", False):
        return None
    cc = compiler()
    if cc is None:
        _say_no_compiler()
        return None
    n, m, q = len(module.STATES), len(module.INPUTS), len(module.PARAMETERS)
    digest = _cache_key(module, source, cc[1])
    directory = cache_dir()
    lib_path = directory / f"{module.MODEL}-{digest[:32]}.so"
    library = load_verified(lib_path)
    if library is None:
        try:
            recipe = recipe_for(module)
        except GenerationError as err:
            log.info("bounds are not compilable (%s): propagate runs the Python integrator", err)
            return None
        directory.mkdir(parents=True, exist_ok=True)
        clean_stale_builds(directory)
        prefix = f"{_BUILD_PREFIX}{os.getpid()}-"
        with tempfile.TemporaryDirectory(dir=directory, prefix=prefix) as tmp:
            work = Path(tmp)
            write_sources(module, recipe, work)
            run_compiler(
                _stages(cc[0], recipe.unit_stems), work, build_timeout(),
                f"compiling the bounds of model '{module.MODEL}'",
            )
            publish(work / "lib.so", lib_path)
        library = ctypes.CDLL(str(lib_path))
    domain = np.array(module.STATE_DOMAIN, dtype=np.float64).reshape(n, 2)
    return CompiledPropagator(
        library, n, m, q, (domain[:, 0], domain[:, 1]), len(getattr(module, "DERIVED", {}))
    )


def _cache_key(module: ModuleType, source: bytes, cc_identity: str) -> str:
    """The sha256 a library is cached under: the generated module's source, what
    shapes its C (the interval kernels, the tape recorder, the units' writer, this
    build recipe, the package's C files, the integrator's constants), the
    compiler's identity and the CasADi version."""
    import casadi as ca

    from cdci_gen.runtime import tape as recorder

    recipe = f"{_CFLAGS} {_UNIT_CFLAGS} units>{UNITS_THRESHOLD} tape>{TAPE_THRESHOLD} "
    recipe += f"unit {units_module.UNIT_SIZE} file {units_module.FILE_SIZE} "
    recipe += integrator_header(rk.tableau_for(module.TABLES)) + _tape_cases()
    parts = [source, recipe.encode(), cc_identity.encode(), ca.__version__.encode()]
    parts += [Path(m.__file__).read_bytes() for m in (interval_ops, recorder, units_module)]
    parts += [Path(__file__).read_bytes()]  # the recipes and the headers they write
    parts += [c_source(name).encode() for name in C_FILES]
    key = hashlib.sha256()
    for part in parts:
        key.update(hashlib.sha256(part).digest())
    return key.hexdigest()


# -- the build recipes: how the bounds become C --------------------------------


@dataclass(frozen=True)
class StraightLine:
    """The bounds as straight-line C: CasADi's code generator writes ``cdci_bounds``
    (up to :data:`UNITS_THRESHOLD` instructions)."""

    function: Any  # the CasADi Function of bounds_function

    unit_stems: tuple[str, ...] = ()

    def generated(self) -> list[Any]:
        """The CasADi Functions of the recipe written by CasADi's code generator."""
        return [self.function]

    def sizes(self) -> dict[str, int]:
        """The work sizes of ``cdci_bounds`` (``SZ_*``) and any other size the driver needs."""
        f = self.function
        return {"SZ_ARG": f.sz_arg(), "SZ_RES": f.sz_res(), "SZ_IW": f.sz_iw(), "SZ_W": f.sz_w()}

    def write(self, work: Path) -> str:
        """Write the recipe's own files into ``work``; return its part of
        ``cdci_bounds.h`` (C the driver includes)."""
        return ""


@dataclass(frozen=True)
class InUnits:
    """The bounds as C in units (:mod:`cdci_gen.runtime.units`), between
    :data:`UNITS_THRESHOLD` and :data:`TAPE_THRESHOLD` instructions: the unit files
    compiled at -O1 beside the driver, which holds the dispatcher."""

    units: units_module.Units

    @property
    def unit_stems(self) -> tuple[str, ...]:
        return tuple(f"cdci_units_{j}" for j in range(len(self.units.files)))

    def generated(self) -> list[Any]:
        return []

    def sizes(self) -> dict[str, int]:
        return {"SZ_ARG": 7, "SZ_RES": 3, "SZ_IW": 0, "SZ_W": self.units.slots}

    def write(self, work: Path) -> str:
        for stem, text in zip(self.unit_stems, self.units.files, strict=True):
            (work / f"{stem}.c").write_text(text)
        return self.units.dispatcher


@dataclass(frozen=True)
class Taped:
    """The bounds as an instruction tape run by the driver's interpreter
    (c/cdci_tape.h), above :data:`TAPE_THRESHOLD` instructions."""

    code: np.ndarray  # int32 (L, 4), see :func:`tape`
    constants: np.ndarray  # float64
    slots: int  # work slots

    unit_stems: tuple[str, ...] = ()

    def generated(self) -> list[Any]:
        return []

    def sizes(self) -> dict[str, int]:
        return {"SZ_ARG": 7, "SZ_RES": 3, "SZ_IW": 0, "SZ_W": self.slots,
                "TAPE_LENGTH": self.code.shape[0]}

    def write(self, work: Path) -> str:
        self.code.tofile(work / "cdci_tape_code.bin")
        self.constants.tofile(work / "cdci_tape_const.bin")
        (work / "cdci_tape_cases.h").write_text(_tape_cases())
        return '#include "cdci_tape.h"\n'


Recipe = StraightLine | InUnits | Taped


def recipe_for(module: ModuleType) -> Recipe:
    """How the bounds are built: straight-line C (a CasADi Function, code generated)
    up to :data:`UNITS_THRESHOLD` instructions, else in units up to
    :data:`TAPE_THRESHOLD`, else as a tape.

    The tape (which the units are written from) is recorded without CasADi
    (:mod:`cdci_gen.runtime.tape`, fast for large models); where the
    recorder cannot follow the kernels, the CasADi Function is built and its
    algorithm taped.

    Raises
    ------
    GenerationError
        If the bounds use an operation that cannot be compiled.
    """
    from cdci_gen.runtime.tape import record_bounds

    try:
        recorded = record_bounds(module)
    except (AttributeError, TypeError) as err:
        log.info("model '%s': bounds not recordable (%s): built with CasADi", module.MODEL, err)
        recorded = None
    if recorded is not None and recorded[0].shape[0] > UNITS_THRESHOLD:
        return _large_bounds(module, recorded)
    function = bounds_function(module)
    if recorded is None:
        # a tape runs every variant of a switch (no jumps): the inline build's algorithm
        inline = bounds_function(module, short_circuit=False)
        if inline.n_instructions() > UNITS_THRESHOLD:
            taped = tape(inline)
            if taped is not None:
                return _large_bounds(module, (*taped, inline.sz_w()))
    return StraightLine(function)


def _large_bounds(module: ModuleType, recorded: tuple[np.ndarray, np.ndarray, int]) -> Recipe:
    """A tape above :data:`UNITS_THRESHOLD` instructions as built: its units,
    or itself above :data:`TAPE_THRESHOLD`."""
    import casadi as ca

    code, constants, slots = recorded
    length = code.shape[0]
    if length > TAPE_THRESHOLD:
        log.info(
            "model '%s': %d instructions, above %d: the bounds run as a tape",
            module.MODEL, length, TAPE_THRESHOLD,
        )
        return Taped(code, constants, slots)
    codes = {name: getattr(ca, name) for name in TAPE_OPS}
    split = units_module.split(code, constants, slots, TAPE_OPS, codes, UNITS_PRELUDE)
    log.info(
        "model '%s': %d instructions, above %d: compiled in %d units (%d files)",
        module.MODEL, length, UNITS_THRESHOLD, len(split.sizes), len(split.files),
    )
    return InUnits(split)


#: What each unit file starts with (c/cdci_units.h: the driver's fmin and fmax,
#: the interpreter's sign, the branch-free forms).
UNITS_PRELUDE = '#include "cdci_units.h"\n'


def write_sources(module: ModuleType, recipe: Recipe, work: Path) -> None:
    """Write the C sources of a build into ``work``: the package's C files, the
    CasADi-generated functions (the derived inverses, and the bounds where the
    recipe is straight-line C), the recipe's own files, and the two headers
    that configure the driver (``cdci_build.h``, ``cdci_bounds.h``)."""
    import casadi as ca

    for name in C_FILES:
        (work / name).write_text(c_source(name))
    derived = _derived_functions(module)
    compiled = [f for f in derived if f is not None]
    generator = ca.CodeGenerator("cdci_bounds_gen.c", {"with_header": False})
    for f in [*recipe.generated(), *compiled]:
        generator.add(f)
    generator.generate(str(work) + os.sep)
    generated = work / "cdci_bounds_gen.c"
    generated.write_text('#include "cdci_fmin_fmax.h"\n' + generated.read_text())
    sizes = {
        "N_X": len(module.STATES),
        "N_U": len(module.INPUTS),
        "N_TH": len(module.PARAMETERS),
        "N_TAB": len(module.TABLES),
        "N_DER": len(derived),
        **recipe.sizes(),
    }
    for size in ("sz_arg", "sz_res", "sz_iw", "sz_w"):
        largest = max((getattr(f, size)() for f in compiled), default=0)
        sizes[f"DER_{size.upper()}"] = largest
    (work / "cdci_build.h").write_text(
        defines(sizes) + integrator_header(rk.tableau_for(module.TABLES))
    )
    declarations = "".join(
        f"int {f.name()}(const double** arg, double** res, cdci_int* iw, double* w, int mem);\n"
        for f in compiled
    )
    table = ", ".join("0" if f is None else f.name() for f in derived) or "0"
    (work / "cdci_bounds.h").write_text(
        recipe.write(work) + declarations + defines({"CDCI_DERIVED_FNS": table})
    )


def _stages(cc: str, unit_stems: tuple[str, ...]) -> list[list[list[str]]]:
    """The build: every source (the CasADi-generated one, the driver, the
    unit files) compiled to objects at once, then linked. Paths are relative
    to the build folder (odd cache paths stay out of the commands and of
    ``.incbin``)."""
    sources = ("cdci_bounds_gen", "cdci_driver", *unit_stems)
    objects = [
        [cc, *(_UNIT_CFLAGS if stem in unit_stems else _CFLAGS), "-c", "-o", f"{stem}.o",
         f"{stem}.c"]
        for stem in sources
    ]
    link = [cc, "-shared", "-o", "lib.so", *(f"{stem}.o" for stem in sources), "-lm"]
    return [objects, [link]]
