"""Loading and running a generated predictor (docs/reference.md §3).

A generated module (``generated/<name>.py``, contract in
docs/architecture.md) defines the Müller bound dynamics ``bounds``; a
:class:`Predictor` evaluates it on batches of boxes (``bounds_rhs``, numpy
backend) and integrates it (``propagate``: one C call on the compiled path,
the same Runge-Kutta loop in Python otherwise); ``derived`` inverts a
derived reading (one C call for an unbatched box on the compiled path).
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import logging
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from cdci_gen.errors import (
    BoundingError,
    DivergenceError,
    GenerationError,
    InputFileError,
    TableError,
)
from cdci_gen.runtime import compiled as cpath
from cdci_gen.runtime.integrate import (
    first_crossing,
    integrate,
    outward,
    recovery_for,
    tableau_for,
)
from cdci_gen.runtime.interval_ops import NumpyOps
from cdci_gen.runtime.tables import Table
from cdci_gen.runtime.validated import validated_flat, validated_propagate

log = logging.getLogger(__name__)

REQUIRED = (
    "MODEL",
    "STATES",
    "INPUTS",
    "PARAMETERS",
    "TABLES",
    "STATE_DOMAIN",
    "REPORT",
    "COMPILABLE",
    "bounds",
)
# A (breakpoints, values) pair is recognised again by identity plus this many
# sampled entries, so a long track is preprocessed once, not per call.
_FINGERPRINT_SAMPLES = 32
_FLOAT = np.dtype(np.float64)
# bounds_rhs evaluates a batch in blocks of this many rows: temporaries of
# 128 KiB are reused from the allocator and the cache instead of fresh pages
# (10^5 railway boxes: ~0.7x the time of one block; measured 8192-50000).
_CHUNK_ROWS = 16384


def _builtin_predictor(spec: str | Path) -> Path:
    """The path a user means: a built-in model's committed predictor for its bare name."""
    from cdci_gen.builtin import model_names, predictor_file
    from cdci_gen.suggest import valid_names

    text = str(spec)
    path = Path(text)
    if path.exists() or path.suffix or "/" in text or "\\" in text:
        return path
    found = predictor_file(text) if text in model_names() else None
    if found is None:
        raise InputFileError(
            text, "no such generated predictor file, nor a built-in model "
            f"({valid_names(text, model_names(), 'built-in')}; see cdci-gen models)"
        )
    return found


def load_predictor(path: str | Path, *, compile: bool | None = None) -> Predictor:
    """Load a generated predictor: a built-in model's, by name, or a module by file path.

    Parameters
    ----------
    path : str or Path
        A built-in model's name (``"railway"``: its committed predictor, as
        the command line takes it; ``cdci-gen models`` lists them), or the
        generated module's path (``generated/<name>.py``). A name that is
        also an existing file or folder is taken as that path.
    compile : bool or None
        None (default): use the compiled C path of ``propagate`` where the
        module is compilable and a C compiler exists; False: always the
        Python integrator; True: require the C path.

    Returns
    -------
    Predictor

    Raises
    ------
    InputFileError
        If the file is missing (for a bare name: nor a built-in model, the
        message lists them), does not import, or lacks a name of the
        generated-module contract.
    """
    path = _builtin_predictor(path)
    if not path.is_file():
        raise InputFileError(str(path), "no such generated predictor file")
    source = path.read_bytes()
    digest = hashlib.sha256(source).hexdigest()[:16]
    spec = importlib.util.spec_from_file_location(f"cdci_gen_generated_{path.stem}_{digest}", path)
    if spec is None or spec.loader is None:
        raise InputFileError(str(path), "cannot be loaded as a Python module")
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except SyntaxError as err:
        raise InputFileError(str(path), f"invalid Python: {err.msg}", line=err.lineno) from err
    except Exception as err:
        raise InputFileError(str(path), f"failed to import: {type(err).__name__}: {err}") from err
    missing = [name for name in REQUIRED if not hasattr(module, name)]
    if missing:
        raise InputFileError(str(path), f"not a generated predictor: missing {', '.join(missing)}")
    return Predictor(module, source=source, path=str(path), compile=compile)


class Predictor:
    """The Müller bound dynamics of a generated module.

    Attributes
    ----------
    states, inputs, parameters : tuple of str
        Names in declaration order (n, m and q of them).
    tables : tuple of str
        Names of the tables the bounds need.
    state_domain : (ndarray, ndarray)
        Lower and upper ends of the declared state domain, shape (n,)
        (+-inf where none).
    derived_names : tuple of str
        The model's derived readings (``derived``).
    derived_periods : dict of str to float
        The period of each derived reading read modulo one (``Derived(...,
        period=)``, a course over ground: ``2*pi``).
    report : tuple of str
        The derivation report, one line per entry.
    compiled : bool
        True when ``propagate`` runs on the compiled C path.

    Notes
    -----
    Box arrays are shape (n,) or batched (N, n) (inputs (m,)/(N, m),
    parameters (q,)/(N, q); ``()`` or shape (0,) when there are none). The
    ``tables`` argument maps each table name to ``(breakpoints, values)`` or
    a prepared :class:`Table`; the preprocessed tables are cached per
    predictor (a pair is recognised by identity, so do not modify its arrays
    in place between calls; pass a ``Table`` to be safe).
    """

    def __init__(
        self, module: ModuleType, *, source: bytes, path: str, compile: bool | None = None
    ) -> None:
        self._module = module
        self.path = path
        self.states = tuple(module.STATES)
        self.inputs = tuple(module.INPUTS)
        self.parameters = tuple(module.PARAMETERS)
        self.tables = tuple(module.TABLES)
        #: The embedded Runge-Kutta pair ``propagate`` uses (``integrate.tableau_for``).
        self.tableau = tableau_for(module.TABLES)
        self._table_args = [tuple(module.TABLES[name]) for name in self.tables]
        sizes = (len(self.states), len(self.inputs), len(self.parameters))
        self._shapes = [(k,) for k in sizes for _ in range(2)]
        dom = np.array(module.STATE_DOMAIN, dtype=np.float64).reshape(len(self.states), 2)
        self.state_domain = (dom[:, 0].copy(), dom[:, 1].copy())
        self._derived = dict(getattr(module, "DERIVED", {}))
        self.derived_names = tuple(self._derived)
        self.derived_periods = {
            name: float(entry["period"])
            for name, entry in self._derived.items()
            if entry.get("period") is not None
        }
        self._derived_index = {name: k for k, name in enumerate(self.derived_names)}
        self.report = tuple(module.REPORT)
        self._iv = NumpyOps()
        self._source = source
        self._compile = compile
        self._compiled: cpath.CompiledPropagator | None = None
        self._compiled_tried = False
        self._table_cache: dict[str, tuple[Any, Table]] = {}
        self._c_tables: tuple[Any, ...] | None = None

    def __repr__(self) -> str:
        return f"Predictor({self._module.MODEL!r}, states={self.states}, path={self.path!r})"

    # -- the compiled path ---------------------------------------------
    @property
    def compiled(self) -> bool:
        """True when ``propagate`` runs on the compiled C path (built on first use)."""
        return self._propagator() is not None

    def _propagator(self) -> cpath.CompiledPropagator | None:
        if not self._compiled_tried:
            self._compiled_tried = True
            if self._compile is not False:
                try:
                    self._compiled = cpath.build(self._module, self._source)
                except (GenerationError, OSError) as err:
                    if self._compile:
                        raise
                    log.warning(
                        "model '%s': compiled path unavailable (%s); using the Python integrator",
                        self._module.MODEL,
                        err,
                    )
            if self._compile is True and self._compiled is None:
                raise GenerationError(
                    f"model '{self._module.MODEL}': the compiled path was required but is "
                    "unavailable (COMPILABLE = False or no C compiler)"
                )
        return self._compiled

    # -- argument handling ---------------------------------------------
    def _prepare_tables(self, tables: dict[str, Any] | None) -> list[Table]:
        given = dict(tables or {})
        unknown = sorted(set(given) - set(self.tables))
        if unknown:
            raise TableError(
                f"unknown table '{unknown[0]}' (model '{self._module.MODEL}' has tables: "
                f"{', '.join(self.tables) or 'none'})"
            )
        prepared = []
        for name in self.tables:
            if name not in given:
                raise TableError(
                    f"table '{name}' is needed by model '{self._module.MODEL}' but was not given"
                )
            prepared.append(self._table(name, given[name]))
        return prepared

    def _table(self, name: str, data: Any) -> Table:
        if isinstance(data, Table):
            return data
        try:
            breakpoints, values = data
        except (TypeError, ValueError) as err:
            raise TableError(
                f"table '{name}' must be a (breakpoints, values) pair or a Table"
            ) from err
        cached = self._table_cache.get(name)
        if cached is not None:
            key, table = cached
            if (
                key[0] is breakpoints
                and key[1] is values
                and key[2] == _fingerprint(breakpoints, values, key[3])
            ):
                return table
        table = Table(breakpoints, values, name=name)
        sample = np.unique(np.linspace(0, table.n - 1, _FINGERPRINT_SAMPLES).astype(np.intp))
        key = (breakpoints, values, _fingerprint(breakpoints, values, sample), sample)
        self._table_cache[name] = (key, table)
        return table

    def _arrays(
        self, x_lo: Any, x_hi: Any, u_lo: Any, u_hi: Any, th_lo: Any, th_hi: Any
    ) -> tuple[list[np.ndarray], tuple[int, ...]]:
        """Validated float arrays, broadcast to one batch shape (N,) or ()."""
        specs = (
            ("x_lo", x_lo, self.states),
            ("x_hi", x_hi, self.states),
            ("u_lo", u_lo, self.inputs),
            ("u_hi", u_hi, self.inputs),
            ("th_lo", th_lo, self.parameters),
            ("th_hi", th_hi, self.parameters),
        )
        arrays = [np.asarray(spec[1], dtype=np.float64) for spec in specs]
        if [a.shape for a in arrays] == self._shapes:
            # the common unbatched call: one comparison for all intervals
            if (np.concatenate(arrays[0::2]) <= np.concatenate(arrays[1::2])).all():
                return arrays, ()
        arrays = []
        batch: tuple[int, ...] = ()
        for label, value, names in specs:
            a = np.asarray(value, dtype=np.float64)
            if a.ndim not in (1, 2) or a.shape[-1] != len(names):
                raise BoundingError(
                    f"{label} has shape {a.shape}, expected ({len(names)},) or (N, {len(names)})"
                    f" for {', '.join(names) or 'no components'}"
                )
            if a.ndim == 2:
                if batch and a.shape[0] != batch[0]:
                    raise BoundingError(
                        f"{label} has {a.shape[0]} rows but an earlier argument has {batch[0]}"
                    )
                batch = (a.shape[0],)
            arrays.append(a)
        if batch:
            arrays = [
                a if a.ndim == 2 else np.broadcast_to(a, (*batch, a.shape[-1])) for a in arrays
            ]
        for k in (0, 2, 4):
            lo, hi = arrays[k], arrays[k + 1]
            if not (lo <= hi).all():
                label, names = specs[k][0], specs[k][2]
                idx = tuple(np.argwhere(~(lo <= hi))[0])
                raise BoundingError(
                    f"the interval of '{names[idx[-1]]}' is empty or NaN: "
                    f"[{float(lo[idx])!r}, {float(hi[idx])!r}] ({label[:-3]}_lo > {label[:-3]}_hi)"
                )
        return arrays, batch

    def _plain(self, box: tuple[Any, ...]) -> bool:
        """True for an unbatched box of float64 arrays of their (k,) shapes.

        The compiled path takes such a box as it is (it checks lo <= hi
        itself); anything else goes through :meth:`_arrays`.
        """
        for value, shape in zip(box, self._shapes, strict=True):
            if type(value) is not np.ndarray or value.shape != shape or value.dtype != _FLOAT:
                return False
        return True

    def _tab(self, tables: list[Table], x_lo, x_hi, u_lo, u_hi) -> dict[str, tuple]:
        tab = {}
        for name, table, (kind, index) in zip(self.tables, tables, self._table_args, strict=True):
            lo, hi = (x_lo, x_hi) if kind == "state" else (u_lo, u_hi)
            values = table.query_enclosed(lo[..., index], hi[..., index])
            tab[name], tab[f"{name}.at"] = values[:4], values[4:]
        return tab

    def _columns(self, a: np.ndarray) -> list[np.ndarray]:
        return [a[..., i] for i in range(a.shape[-1])]

    def _evaluate(self, tables: list[Table], arrays: list[np.ndarray]) -> tuple[np.ndarray, ...]:
        rows = arrays[0].shape[0] if arrays[0].ndim == 2 else 0
        if rows <= _CHUNK_ROWS:
            return self._evaluate_block(tables, arrays)
        n = len(self.states)
        dlo, dhi = np.empty((rows, n)), np.empty((rows, n))
        for start in range(0, rows, _CHUNK_ROWS):
            block = slice(start, start + _CHUNK_ROWS)
            dlo[block], dhi[block] = self._evaluate_block(tables, [a[block] for a in arrays])
        return dlo, dhi

    def _evaluate_block(
        self, tables: list[Table], arrays: list[np.ndarray]
    ) -> tuple[np.ndarray, ...]:
        x_lo, x_hi, u_lo, u_hi, th_lo, th_hi = arrays
        tab = self._tab(tables, x_lo, x_hi, u_lo, u_hi)
        dlo, dhi = self._module.bounds(self._iv, *(self._columns(a) for a in arrays), tab)
        shape = x_lo.shape
        return (
            np.stack([np.broadcast_to(np.asarray(d, np.float64), shape[:-1]) for d in dlo], -1),
            np.stack([np.broadcast_to(np.asarray(d, np.float64), shape[:-1]) for d in dhi], -1),
        )

    # -- public API ----------------------------------------------------
    def bounds_rhs(
        self,
        x_lo: Any,
        x_hi: Any,
        u_lo: Any,
        u_hi: Any,
        th_lo: Any,
        th_hi: Any,
        tables: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The Müller bound dynamics on a box (or a batch of boxes).

        Parameters
        ----------
        x_lo, x_hi : array_like, shape (n,) or (N, n)
            State box (units of the states).
        u_lo, u_hi : array_like, shape (m,) or (N, m)
            Input box.
        th_lo, th_hi : array_like, shape (q,) or (N, q)
            Parameter box.
        tables : dict, optional
            Table name -> (breakpoints, values) or Table.

        Returns
        -------
        dlo, dhi : ndarray, shape (n,) or (N, n)
            ``dlo[i] <= min f_i`` over the box with ``x_i = x_lo[i]`` and
            ``dhi[i] >= max f_i`` over the box with ``x_i = x_hi[i]``
            (state units per second); equal where the report says exact.
            Promised for boxes inside the model's domain.

        Raises
        ------
        BoundingError
            A function undefined on the box (naming it), or malformed arrays.
        TableError
            A missing table or one queried beyond its breakpoints.
        """
        prepared = self._prepare_tables(tables)
        arrays, _ = self._arrays(x_lo, x_hi, u_lo, u_hi, th_lo, th_hi)
        return self._evaluate(prepared, arrays)

    def _check_derived(self, name: str) -> None:
        if name not in self._derived:
            raise BoundingError(
                f"model '{self._module.MODEL}' has no derived reading '{name}' "
                f"(it has: {', '.join(self.derived_names) or 'none'})"
            )

    def derived(
        self,
        name: str,
        x_lo: Any,
        x_hi: Any,
        u_lo: Any,
        u_hi: Any,
        th_lo: Any,
        th_hi: Any,
        y_lo: Any,
        y_hi: Any,
        tables: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The target-state interval implied by a reading interval ``[y_lo, y_hi]``.

        Returns
        -------
        lo, hi : ndarray, shape () or (N,)
            An enclosure of the target state (``DERIVED[name]["target"]``)
            over every state, input and parameter in the box consistent with
            the reading.

        Raises
        ------
        BoundingError
            If ``name`` is not a derived reading of the model, or a function
            is undefined on the box.

        Notes
        -----
        On the compiled path an unbatched call (box arguments float64 arrays
        of shape (k,), real scalar readings) is one C call; any failure
        there is re-evaluated with the numpy kernels, which raise the named
        error. The two paths differ by at most a few ulps (libm's ``asin``
        against numpy's), inside the outward widening of either.
        """
        self._check_derived(name)
        prepared = self._prepare_tables(tables)
        box = (x_lo, x_hi, u_lo, u_hi, th_lo, th_hi)
        if self._plain(box) and _is_real(y_lo) and _is_real(y_hi):
            propagator = self._propagator()
            if propagator is not None:
                code, lo, hi = propagator.derived(
                    self._derived_index[name], box, y_lo, y_hi, self._c_tables_address(prepared)
                )
                if code == cpath.CODE_OK:
                    return np.array(lo), np.array(hi)
        arrays, batch = self._arrays(*box)
        x_lo_a, x_hi_a, u_lo_a, u_hi_a = arrays[:4]
        tab = self._tab(prepared, x_lo_a, x_hi_a, u_lo_a, u_hi_a)
        y_lo = np.broadcast_to(np.asarray(y_lo, np.float64), batch)
        y_hi = np.broadcast_to(np.asarray(y_hi, np.float64), batch)
        fn = getattr(self._module, f"derived_{name}")
        lo, hi = fn(self._iv, *(self._columns(a) for a in arrays), y_lo, y_hi, tab)
        return np.broadcast_to(lo, batch).astype(np.float64), np.broadcast_to(hi, batch).astype(
            np.float64
        )

    def propagate(
        self,
        t0: float,
        t1: float,
        x_lo: Any,
        x_hi: Any,
        u_lo: Any,
        u_hi: Any,
        th_lo: Any,
        th_hi: Any,
        tables: dict[str, Any] | None = None,
        *,
        rtol: float = 1e-11,
        atol: float = 1e-13,
        max_steps: int = 100_000,
        domain: tuple[Any, Any] | None = None,
        validated: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Integrate the bound dynamics from t0 to t1, inputs held constant.

        The 2n bound equations are integrated with the embedded pair
        :attr:`tableau`, Dormand-Prince 8(5,3), or 5(4) for a model with
        tables, 8(5,3) recovered by 5(4) after a rejected step (see
        :mod:`cdci_gen.runtime.integrate`); each evaluation clips the
        box to the declared state domain (the true state lies in it, so the
        clipped box still holds it on every face the truth touches), and the
        result is clipped to the domain too.

        Integration error: each accepted step's local error estimate is
        below ``atol + rtol * |y|`` per component; the global error is not
        rigorously bounded. The result is widened by the sum of the accepted
        steps' local tolerances and rounding bounds and rounded outward, a
        hedge, not a proof (a point box never comes back narrower than
        rounding allows); steps land on the breakpoints of state tables.
        With the defaults the result agrees with scipy's ``solve_ivp`` (rtol
        1e-12) on the same system to about 1e-9 relative over 1 s, across
        kinks where a min or max switches branch (see "What is and is not
        guaranteed" in :mod:`cdci_gen.runtime.integrate`).

        Parameters
        ----------
        t0, t1 : float
            Start and end times (s), ``t1 >= t0``.
        x_lo, x_hi, u_lo, u_hi, th_lo, th_hi, tables
            As for :meth:`bounds_rhs`. Each row of a batch (N, n) is
            integrated on its own (its own steps, the single-row result bit
            for bit); on the compiled path the whole batch is one C call.
        rtol, atol : float
            Local error tolerances (validated: the width a step may add per
            component, ``atol + rtol |y|``).
        max_steps : int
            Step budget per box.
        domain : (array_like, array_like), optional
            Lower and upper ends, shape (n,), of a box that holds the true
            state at every time (a scenario's certain bounds): intersected
            with the declared state domain, it takes the domain's place
            (each evaluation and the result are clipped to it). Infinite
            ends for none.
        validated : bool
            A rigorous enclosure instead (:mod:`cdci_gen.runtime.validated`):
            every true trajectory from the box lies in the result, truncation
            and rounding included (Taylor models of the bounds over each step,
            verified by a Picard inclusion; Müller's theorem). Each step in C
            where a compiler is found (:mod:`cdci_gen.runtime.validated_tape`;
            unless the predictor was loaded with ``compile=False``), on numpy
            Taylor models otherwise; rows one by one; slower than the default
            (bench/bench_validated.py).

        Returns
        -------
        x_lo, x_hi : ndarray, shape (n,) or (N, n)
            The bounds at t1.

        Raises
        ------
        DivergenceError
            If the bounds become non-finite or the integrator cannot proceed.
        BoundingError, TableError
            As for :meth:`bounds_rhs`, on a box the bounds reach.
        """
        t0, t1 = float(t0), float(t1)
        if not t1 >= t0:
            raise BoundingError(f"propagate needs t1 >= t0, got t0 = {t0!r}, t1 = {t1!r}")
        prepared = self._prepare_tables(tables)
        dom = self.invariant_domain(domain)
        box = (x_lo, x_hi, u_lo, u_hi, th_lo, th_hi)
        if validated:
            return self._propagate_validated(t0, t1, box, prepared, rtol, atol, max_steps, dom)
        if self._plain(box):
            propagator = self._propagator()
            if propagator is not None:
                code, y = propagator.run(
                    t0, t1, box, self._c_tables_address(prepared), rtol, atol, max_steps,
                    _flat(dom),
                )
                if code == cpath.CODE_OK:
                    n = len(self.states)
                    return y[:n], y[n:]
        arrays, batch = self._arrays(*box)
        if batch:
            propagator = self._propagator()
            if propagator is not None:
                return self._propagate_batch(
                    propagator, t0, t1, arrays, prepared, rtol, atol, max_steps, dom
                )
            rows = [
                self._propagate_one(
                    t0, t1, [a[k] for a in arrays], prepared, rtol, atol, max_steps, dom
                )
                for k in range(batch[0])
            ]
            return np.stack([r[0] for r in rows]), np.stack([r[1] for r in rows])
        return self._propagate_one(t0, t1, arrays, prepared, rtol, atol, max_steps, dom)

    def _propagate_validated(
        self,
        t0: float,
        t1: float,
        box: tuple[Any, ...],
        tables: list[Table],
        rtol: float,
        atol: float,
        max_steps: int,
        domain: tuple[np.ndarray, np.ndarray] | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``propagate(..., validated=True)``: each row by the validated integrator."""
        arrays, batch = self._arrays(*box)
        rows = [arrays] if not batch else [[a[k] for a in arrays] for k in range(batch[0])]
        results = [
            validated_propagate(
                self._module, t0, t1, row, tables, self._table_args,
                self.state_domain if domain is None else domain,
                rtol=rtol, atol=atol, max_steps=max_steps, compiled=self._compile is not False,
            )[:2]
            for row in rows
        ]
        if not batch:
            return results[0]
        return np.stack([r[0] for r in results]), np.stack([r[1] for r in results])

    def invariant_domain(
        self, domain: tuple[Any, Any] | None
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The declared state domain met with ``domain`` (see :meth:`propagate`); None for none.

        Raises
        ------
        BoundingError
            A ``domain`` of the wrong shape, or one that does not meet the
            state domain.
        """
        if domain is None:
            return None
        n = len(self.states)
        lo = np.asarray(domain[0], dtype=np.float64)
        hi = np.asarray(domain[1], dtype=np.float64)
        if lo.shape != (n,) or hi.shape != (n,):
            raise BoundingError(f"domain has shapes {lo.shape}, {hi.shape}, expected ({n},)")
        lo = np.maximum(lo, self.state_domain[0])
        hi = np.minimum(hi, self.state_domain[1])
        if not np.all(lo <= hi):
            raise BoundingError("the domain given to propagate does not meet the state domain")
        return lo, hi

    def box_runner(
        self, tables: dict[str, Any] | None = None, *, validated: bool = False
    ) -> BoxRunner:
        """:meth:`propagate` and :meth:`derived` for many unbatched boxes and one set of tables.

        Parameters
        ----------
        tables : dict, optional
            As for :meth:`propagate`; prepared now, once (do not modify their
            arrays while the runner is in use).
        validated : bool
            The runner's ``propagate`` default: the validated mode (see
            :meth:`propagate`).

        Returns
        -------
        BoxRunner

        Raises
        ------
        TableError
            A missing, unknown or malformed table.
        GenerationError
            ``compile=True`` and the compiled path is unavailable.
        """
        return BoxRunner(self, tables, validated=validated)

    def _propagate_one(
        self,
        t0: float,
        t1: float,
        arrays: list[np.ndarray],
        tables: list[Table],
        rtol: float,
        atol: float,
        max_steps: int,
        domain: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.states)
        dom_lo, dom_hi = self.state_domain if domain is None else domain
        propagator = self._propagator()
        if propagator is not None:
            y = self._run_compiled(
                propagator, t0, t1, arrays, tables, rtol, atol, max_steps, domain
            )
            return y[:n], y[n:]
        u_lo, u_hi, th_lo, th_hi = arrays[2:]

        def rhs(y: np.ndarray) -> np.ndarray:
            e_lo = np.minimum(np.maximum(y[:n], dom_lo), dom_hi)
            e_hi = np.minimum(np.maximum(y[n:], dom_lo), dom_hi)
            dlo, dhi = self._evaluate(tables, [e_lo, e_hi, u_lo, u_hi, th_lo, th_hi])
            return np.concatenate([dlo, dhi])

        y0 = np.concatenate([arrays[0], arrays[1]])
        y, margin, _ = integrate(
            rhs, t0, t1, y0, tableau=self.tableau, rtol=rtol, atol=atol, max_steps=max_steps,
            crossing=self._crossing(tables), recovery=recovery_for(self.tableau),
        )
        lo, hi = outward(y, margin, n)
        return (
            np.minimum(np.maximum(lo, dom_lo), dom_hi),
            np.minimum(np.maximum(hi, dom_lo), dom_hi),
        )

    def _crossing(self, tables: list[Table]) -> Callable[[np.ndarray, np.ndarray], float] | None:
        """``integrate``'s ``crossing``: the first breakpoint of a state's table
        crossed by either end of its argument (None without state tables)."""
        n = len(self.states)
        watched = [
            (table.x, index, n + index)
            for table, (kind, index) in zip(tables, self._table_args, strict=True)
            if kind == "state"
        ]
        if not watched:
            return None

        def crossing(y: np.ndarray, y_new: np.ndarray) -> float:
            return min(
                first_crossing(x, float(y[j]), float(y_new[j]))
                for x, lo, hi in watched
                for j in (lo, hi)
            )

        return crossing

    def _propagate_batch(
        self,
        propagator: cpath.CompiledPropagator,
        t0: float,
        t1: float,
        arrays: list[np.ndarray],
        tables: list[Table],
        rtol: float,
        atol: float,
        max_steps: int,
        domain: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """All rows in one C call; the first failing row is run again alone
        to raise its error (the error row-by-row integration raises)."""
        rows = arrays[0].shape[0]
        boxes = np.concatenate(arrays, axis=1)
        times = np.full(rows, t0), np.full(rows, t1)
        codes, out = propagator.run_batch(
            *times, boxes, self._c_tables_address(tables), rtol, atol, max_steps, _flat(domain)
        )
        failed = np.flatnonzero(codes)
        if failed.size:
            k = int(failed[0])
            self._run_compiled(
                propagator, t0, t1, [a[k] for a in arrays], tables, rtol, atol, max_steps, domain
            )
        n = len(self.states)
        return out[:, :n].copy(), out[:, n : 2 * n].copy()

    def _c_tables_address(self, tables: list[Table]) -> int:
        """Address of the C description of prepared tables (rebuilt when they change)."""
        key = tuple(id(t) for t in tables)
        if self._c_tables is None or self._c_tables[0] != key:
            # Keeping the tables alive keeps their ids (the key) and arrays valid.
            c_array = cpath.c_tables(tables, self._table_args)
            self._c_tables = (key, ctypes.addressof(c_array), c_array, tables)
        return self._c_tables[1]

    def _run_compiled(
        self,
        propagator: cpath.CompiledPropagator,
        t0: float,
        t1: float,
        arrays: list[np.ndarray],
        tables: list[Table],
        rtol: float,
        atol: float,
        max_steps: int,
        domain: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """One C call; the widened, clipped result [x_lo, x_hi], or the error it reports."""
        code, y = propagator.run(
            t0, t1, arrays, self._c_tables_address(tables), rtol, atol, max_steps, _flat(domain)
        )
        if code == cpath.CODE_OK:
            return y
        n = len(self.states)
        info, fail_box = propagator.failure()
        t_fail = info[3]
        if code == cpath.CODE_EMPTY_BOX:
            raise BoundingError(
                f"an interval of the box given to model '{self._module.MODEL}' is empty or NaN"
            )
        if code == cpath.CODE_UNDEFINED:
            box = [fail_box[:n], fail_box[n:], *arrays[2:]]
            self._evaluate(tables, box)
            raise BoundingError(
                f"the bounds of model '{self._module.MODEL}' are undefined on the box "
                f"[{fail_box[:n].tolist()}, {fail_box[n:].tolist()}] reached at t = {t_fail!r}"
            )
        if code == cpath.CODE_TABLE:
            k = int(info[4])
            tables[k].range(info[5], info[6])
            raise TableError(
                f"table '{self.tables[k]}' queried on [{float(info[5])!r}, {float(info[6])!r}] "
                f"at t = {float(t_fail)!r}"
            )
        if code == cpath.CODE_NONFINITE:
            raise DivergenceError(
                f"the bounds of model '{self._module.MODEL}' became non-finite near "
                f"t = {float(t_fail)!r}"
            )
        if code == cpath.CODE_STEPS:
            raise DivergenceError(
                f"the integrator used its {max_steps} steps before t1 = {float(t1)!r} "
                f"(at t = {float(t_fail)!r})"
            )
        raise DivergenceError(
            f"the step size fell below {1e-12 * float(t1 - t0):.3g} s at t = {float(t_fail)!r} "
            "(the bounds "
            "blow up, or the bound dynamics are too stiff or discontinuous)"
        )


class BoxRunner:
    """A predictor's ``propagate`` and ``derived`` on flat boxes, its tables prepared once.

    A box is one list ``x_lo + x_hi + u_lo + u_hi + th_lo + th_hi`` of
    ``2 (n + m + q)`` numbers (units of the model). For a caller that
    integrates box after box (the observer), this skips the per-call
    argument and table handling of :meth:`Predictor.propagate` and
    :meth:`Predictor.derived`; results and errors are theirs exactly: the
    compiled path gets the same numbers, and anything it does not accept
    (no compiled path, a failure code, a number that is not a Python float
    where ``derived`` needs float64 arrays) is handed to those methods with
    the box's parts as arrays (``np.array`` of each part), which compute the
    result or raise the named error.

    Parameters
    ----------
    predictor : Predictor
        The predictor.
    tables : dict, optional
        As for :meth:`Predictor.propagate`.
    validated : bool
        What :meth:`propagate` and :meth:`propagate_batch` do when not told:
        the validated mode (True) or the default.
    """

    def __init__(
        self, predictor: Predictor, tables: dict[str, Any] | None, *, validated: bool = False
    ) -> None:
        self.validated = bool(validated)
        self._predictor = predictor
        self._tables = tables
        self._prepared = predictor._prepare_tables(tables)
        self._propagator = predictor._propagator()
        # The C description points into the prepared tables, kept alive above.
        self._c_array = cpath.c_tables(self._prepared, predictor._table_args)
        self._address = ctypes.addressof(self._c_array)
        n, m, q = len(predictor.states), len(predictor.inputs), len(predictor.parameters)
        self._n = n
        self._cuts = (0, n, 2 * n, 2 * n + m, 2 * (n + m), 2 * (n + m) + q, 2 * (n + m + q))

    def _parts(self, box: list[float]) -> list[np.ndarray]:
        cuts = self._cuts
        return [np.array(box[cuts[k] : cuts[k + 1]]) for k in range(6)]

    def propagate(
        self,
        t0: float,
        t1: float,
        box: list[float],
        *,
        rtol: float = 1e-11,
        atol: float = 1e-13,
        max_steps: int = 100_000,
        domain: tuple[Any, Any] | None = None,
        validated: bool | None = None,
    ) -> list[float]:
        """:meth:`Predictor.propagate` of the box from t0 to t1 (``domain``, ``validated``
        as there; ``validated`` None: the runner's :attr:`validated`).

        Returns
        -------
        list of float
            ``x_lo + x_hi`` at t1 (2n numbers), as ``propagate`` returns them.

        Raises
        ------
        DivergenceError, BoundingError, TableError
            As for :meth:`Predictor.propagate`.
        """
        t0, t1 = float(t0), float(t1)
        validated = self.validated if validated is None else validated
        propagator = self._propagator
        if propagator is not None and t1 >= t0 and not validated:
            dom = None if domain is None else _flat(self._predictor.invariant_domain(domain))
            code, y = propagator.run_values(
                t0, t1, box, self._address, rtol, atol, max_steps, dom
            )
            if code == cpath.CODE_OK:
                return y
        if validated and self._predictor._compile is not False:
            # the C controller on the flat box (no arrays per box); where it does not
            # take the span, propagate below gives the result or the error
            predictor = self._predictor
            dom = predictor.state_domain if domain is None else predictor.invariant_domain(domain)
            y = validated_flat(
                predictor._module, t0, t1, list(box), self._prepared, predictor._table_args,
                dom, rtol=rtol, atol=atol, max_steps=max_steps,
            )
            if y is not None:
                return y
        lo, hi = self._predictor.propagate(
            t0, t1, *self._parts(box), tables=self._tables,
            rtol=rtol, atol=atol, max_steps=max_steps, domain=domain, validated=validated,
        )
        return [*np.asarray(lo, dtype=float).tolist(), *np.asarray(hi, dtype=float).tolist()]

    def propagate_batch(
        self,
        t0: Any,
        t1: Any,
        boxes: Any,
        *,
        rtol: float = 1e-11,
        atol: float = 1e-13,
        max_steps: int = 100_000,
        domain: tuple[Any, Any] | None = None,
        validated: bool | None = None,
        nan_rows: bool = False,
    ) -> np.ndarray:
        """:meth:`propagate` of N boxes at once (lockstep runs), one C call on the compiled path.

        ``domain`` and ``validated`` as for :meth:`propagate`, for every row
        (validated: row by row); ``nan_rows``: see :meth:`propagate_rows`.

        Parameters
        ----------
        t0, t1 : float or array_like, shape (N,)
            Start and end time of each box (s), shared or one per row.
        boxes : array_like, shape (N, 2 (n + m + q))
            One flat box per row, as :meth:`propagate` takes it.

        Returns
        -------
        ndarray, shape (N, 2 n)
            Row k is ``propagate(t0[k], t1[k], boxes[k])`` bit for bit
            (``x_lo + x_hi`` at ``t1[k]``).

        Raises
        ------
        DivergenceError, BoundingError, TableError
            The error :meth:`propagate` raises on the first row that fails
            (rows in order).
        """
        boxes = np.asarray(boxes, dtype=np.float64)
        width = self._cuts[-1]
        if boxes.ndim != 2 or boxes.shape[1] != width:
            raise BoundingError(f"boxes has shape {boxes.shape}, expected (N, {width})")
        rows = boxes.shape[0]
        t0 = np.broadcast_to(np.asarray(t0, dtype=np.float64), (rows,))
        t1 = np.broadcast_to(np.asarray(t1, dtype=np.float64), (rows,))
        validated = self.validated if validated is None else validated
        propagator = self._propagator
        if propagator is not None and bool((t1 >= t0).all()) and not validated:
            codes, out = propagator.run_batch(
                t0, t1, boxes, self._address, rtol, atol, max_steps,
                _flat(self._predictor.invariant_domain(domain)),
            )
            result = out[:, : 2 * self._n].copy()
            todo = np.flatnonzero(codes)
        else:
            result = np.empty((rows, 2 * self._n))
            todo = np.arange(rows)
        for k in todo.tolist():
            # the Python path, or a failed row: propagate computes it or raises its error
            try:
                result[k] = self.propagate(
                    float(t0[k]), float(t1[k]), boxes[k].tolist(),
                    rtol=rtol, atol=atol, max_steps=max_steps, domain=domain,
                    validated=validated,
                )
            except (DivergenceError, BoundingError):
                if not nan_rows:
                    raise
                result[k] = np.nan
        return result

    def propagate_rows(self, t0: Any, t1: Any, boxes: Any, **options: Any) -> np.ndarray:
        """:meth:`propagate_batch` with a row of NaN where a box fails to propagate
        (``DivergenceError``, ``BoundingError``) instead of the error; the other rows
        bit for bit their :meth:`propagate` (one C call, the failed rows rerun alone
        to learn that they fail). ``options`` as for :meth:`propagate_batch`."""
        return self.propagate_batch(t0, t1, boxes, nan_rows=True, **options)

    def derived(self, name: str, box: list[float], y_lo: float, y_hi: float) -> tuple[float, float]:
        """:meth:`Predictor.derived` of reading ``[y_lo, y_hi]`` on the box (unbatched).

        Returns
        -------
        lo, hi : float
            The enclosure of the target state.

        Raises
        ------
        BoundingError, TableError
            As for :meth:`Predictor.derived`.
        """
        propagator = self._propagator
        index = self._predictor._derived_index.get(name)
        if (
            propagator is not None
            and index is not None
            and _FLOATS.issuperset(map(type, box))
            and _is_real(y_lo)
            and _is_real(y_hi)
        ):
            code, lo, hi = propagator.derived_values(index, [*box, y_lo, y_hi], self._address)
            if code == cpath.CODE_OK:
                return lo, hi
        lo, hi = self._predictor.derived(name, *self._parts(box), y_lo, y_hi, tables=self._tables)
        return float(np.asarray(lo).reshape(-1)[0]), float(np.asarray(hi).reshape(-1)[0])

    def derived_batch(
        self, name: str, boxes: Any, y_lo: Any, y_hi: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`derived` on N boxes and readings at once (lockstep runs), one C call.

        Parameters
        ----------
        boxes : array_like, shape (N, 2 (n + m + q))
            One flat box per row, as :meth:`derived` takes it.
        y_lo, y_hi : array_like, shape (N,)
            Each row's reading interval.

        Returns
        -------
        lo, hi : ndarray, shape (N,)
            Row k is ``derived(name, boxes[k], y_lo[k], y_hi[k])`` bit for bit,
            NaN where that raises.
        failed : ndarray of bool, shape (N,)
            The rows where ``derived`` raises ``BoundingError`` (or
            ``TableError``): undefined or not invertible there.

        Raises
        ------
        BoundingError
            ``name`` is not a derived reading of the model, or ``boxes`` has
            the wrong shape.
        """
        predictor = self._predictor
        predictor._check_derived(name)
        width = self._cuts[-1]
        boxes = np.asarray(boxes, dtype=np.float64)
        if boxes.ndim != 2 or boxes.shape[1] != width:
            raise BoundingError(f"boxes has shape {boxes.shape}, expected (N, {width})")
        rows = boxes.shape[0]
        inputs = np.empty((rows, width + 2))
        inputs[:, :width] = boxes
        inputs[:, width] = y_lo
        inputs[:, width + 1] = y_hi
        lo, hi = np.full(rows, np.nan), np.full(rows, np.nan)
        failed = np.zeros(rows, dtype=bool)
        index = predictor._derived_index.get(name)
        if self._propagator is not None and index is not None:
            codes, out = self._propagator.derived_batch(index, inputs, self._address)
            lo[:], hi[:] = out[:, 0], out[:, 1]
            todo = np.flatnonzero(codes)
        else:
            todo = np.arange(rows)
        for k in todo.tolist():
            # the numpy path, or a row the C path did not accept: derived computes it or raises
            row = inputs[k].tolist()
            try:
                lo[k], hi[k] = self.derived(name, row[:width], row[width], row[width + 1])
            except BoundingError:
                lo[k] = hi[k] = np.nan
                failed[k] = True
        return lo, hi, failed


_FLOATS = frozenset({float})


def _is_real(value: Any) -> bool:
    """A plain real scalar (Python or numpy float or int, not bool)."""
    return isinstance(value, float | np.floating) or (
        isinstance(value, int | np.integer) and not isinstance(value, bool)
    )


def _fingerprint(breakpoints: Any, values: Any, sample: np.ndarray) -> tuple[Any, ...]:
    """Lengths and sampled entries of a (breakpoints, values) pair."""
    try:
        x = np.asarray(breakpoints, dtype=np.float64).ravel()
        y = np.asarray(values, dtype=np.float64).ravel()
    except (TypeError, ValueError) as err:
        raise TableError(f"table data are not numeric: {err}") from err
    if x.size <= sample[-1] or y.size <= sample[-1]:
        return (x.size, y.size)
    return (x.size, y.size, x[sample].tobytes(), y[sample].tobytes())


def _flat(domain: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray | None:
    """A domain as the driver takes it: lower ends then upper ends (None: the model's)."""
    return None if domain is None else np.concatenate(domain)
