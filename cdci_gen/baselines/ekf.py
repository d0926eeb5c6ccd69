"""The extended Kalman filter baseline (paper section 5).

filterpy's :class:`~filterpy.kalman.ExtendedKalmanFilter` run on the same
interval log as the confidence interval observer: each reading interval is
turned into a point reading (its mid-point) with a Gaussian error of a
chosen standard deviation, and the filter's 99.99 % intervals are
mean +- z sigma with z = 3.8906 (two-sided).

The filter's maths come from the same sympy model as the observer's
predictor: the right-hand side f(x, u, theta), its Jacobian df/dx, and the
expression a derived sensor ``measures`` (the railway's accelerometers,
dv/dt) with its gradient, all lambdified once by :func:`compile_model`.
Tables (the railway's slope rate r(p)) enter as piecewise-linear functions:
their value and their segment slope (the Jacobian needs dr/dp).

Names follow filterpy: ``x`` the state mean (n,), ``P`` its covariance
(n, n), ``F`` the state transition over one prediction, ``Q`` the process
noise over it, ``R`` the measurement noise (m, m), ``H`` the measurement
Jacobian (m, n).

A Monte Carlo filters hundreds of logs that differ only in their noise:
:meth:`EKFBaseline.run_batch` runs them together, the same model functions
and filterpy's predict and update equations on numpy's stacked (N, n, n)
matrices, 15 to 20 times cheaper per log than a filterpy run and equal to it
to rounding (1e-9 relative, checked in tests/test_ekf.py).

This filter makes no integrity claim: its intervals are only as right as
its Gaussian assumptions. The study measures how often they miss.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp
from filterpy.kalman import ExtendedKalmanFilter
from scipy.stats import norm

from cdci_gen.errors import ScenarioError, TableError
from cdci_gen.model import Model

Vector = Sequence[float] | np.ndarray
"""A 1-D sequence of numbers (a state, input, parameter or table-value vector)."""

Z_9999 = float(norm.isf(0.5e-4))
"""Two-sided z of a 99.99 % Gaussian interval: 3.8906."""

PAPER_SIGMA = {"gps": 0.65, "radar": 0.13, "acc1": 0.013, "acc2": 0.013, "acc3": 0.013}
"""The paper's measurement standard deviations (m, m/s, m/s^2), section 5.1."""

MAX_STEP = 0.5
"""Longest RK4 step of the mean and transition-matrix propagation (s)."""

PROCESS_NOISE_DENSITY = {"v": 1e-4, "alpha": 1e-8}
"""Default white process-noise densities per state (unit^2 / s): see :class:`EKFBaseline`."""


def _floats(values: Vector) -> list[float]:
    return values.tolist() if isinstance(values, np.ndarray) else list(values)


@dataclass(frozen=True)
class _Lambdified:
    """One list of expressions, lambdified twice: on floats (math) and on arrays (numpy)."""

    point: Callable[..., list]
    batch: Callable[..., list]


@dataclass(frozen=True)
class CompiledModel:
    """A model's numeric functions for the EKF, lambdified once (numpy).

    Every method takes one state ``x`` of shape (n,) or a batch of shape
    (N, n), with inputs ``u`` (m,) or (N, m) and table values and slopes
    (t,) or (N, t) to match; ``theta`` (q,) is shared. Results carry the
    same leading batch axis, or none.

    Attributes
    ----------
    states, inputs, parameters, tables : tuple of str
        Names in the model's declaration order.
    table_arguments : tuple of (str, int)
        Per table: ``"state"`` or ``"input"`` and the index of its argument.
    derived : tuple of str
        Names of the derived measurements.
    """

    states: tuple[str, ...]
    inputs: tuple[str, ...]
    parameters: tuple[str, ...]
    tables: tuple[str, ...]
    table_arguments: tuple[tuple[str, int], ...]
    derived: tuple[str, ...]
    _f: _Lambdified
    _jacobian: _Lambdified
    _measures: dict[str, _Lambdified]
    _gradients: dict[str, _Lambdified]

    @staticmethod
    def _stacked(entries: Sequence, like: np.ndarray) -> np.ndarray:
        """The entries (scalars, or arrays of the batch shape) as one array, shape like + (k,)."""
        if np.ndim(like) == 0:
            return np.array(entries, dtype=float)
        out = np.empty((*np.shape(like), len(entries)))
        for j, entry in enumerate(entries):
            out[..., j] = entry
        return out

    def _evaluate(self, functions, x, u, theta, values, slopes) -> list[np.ndarray]:
        """Each function's entries at one state (floats in, math module) or a batch (numpy)."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 1:
            args = [*x.tolist(), *_floats(u), *theta, *_floats(values), *_floats(slopes)]
            return [np.array(function.point(*args), dtype=float) for function in functions]
        columns = (list(np.asarray(b, dtype=float).T) for b in (u, values, slopes))
        u_columns, value_columns, slope_columns = columns
        args = [*x.T, *u_columns, *theta, *value_columns, *slope_columns]
        try:
            with np.errstate(divide="raise", invalid="raise"):
                return [self._stacked(function.batch(*args), x[..., 0]) for function in functions]
        except FloatingPointError:
            pass
        # A function undefined at some state (numpy would give NaN or inf):
        # state by state on floats, which raises the math module's error as
        # run does, or gives its values.
        lead = x.shape[:-1]
        u, values, slopes = (
            np.broadcast_to(np.asarray(b, dtype=float), (*lead, np.shape(b)[-1]))
            for b in (u, values, slopes)
        )
        rows = [
            self._evaluate(functions, x[k], u[k], theta, values[k], slopes[k])
            for k in np.ndindex(lead)
        ]
        return [
            np.stack([row[j] for row in rows]).reshape(*lead, -1)
            for j in range(len(functions))
        ]

    def flow(
        self, x: Vector, u: Vector, theta: Vector, table_values: Vector, table_slopes: Vector
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`rhs` and :meth:`jacobian` together (the arguments prepared once)."""
        f, flat = self._evaluate((self._f, self._jacobian), x, u, theta, table_values, table_slopes)
        n = len(self.states)
        return f, flat.reshape(*flat.shape[:-1], n, n)

    def rhs(
        self, x: Vector, u: Vector, theta: Vector, table_values: Vector, table_slopes: Vector
    ) -> np.ndarray:
        """f(x, u, theta), shape (n,) or (N, n), with the tables' values and slopes."""
        return self._evaluate((self._f,), x, u, theta, table_values, table_slopes)[0]

    def jacobian(
        self, x: Vector, u: Vector, theta: Vector, table_values: Vector, table_slopes: Vector
    ) -> np.ndarray:
        """df/dx, shape (n, n) or (N, n, n), with the tables' values and segment slopes."""
        (flat,) = self._evaluate((self._jacobian,), x, u, theta, table_values, table_slopes)
        n = len(self.states)
        return flat.reshape(*flat.shape[:-1], n, n)

    def measure(
        self,
        name: str,
        x: Vector,
        u: Vector,
        theta: Vector,
        table_values: Vector,
        table_slopes: Vector,
    ) -> float | np.ndarray:
        """The value the derived sensor ``name`` measures: a float, or shape (N,)."""
        (value,) = self._evaluate((self._measures[name],), x, u, theta, table_values, table_slopes)
        return float(value[0]) if value.ndim == 1 else value[..., 0]

    def measure_gradient(
        self,
        name: str,
        x: Vector,
        u: Vector,
        theta: Vector,
        table_values: Vector,
        table_slopes: Vector,
    ) -> np.ndarray:
        """Gradient of the derived measurement ``name`` in the states: (n,) or (N, n)."""
        function = self._gradients[name]
        return self._evaluate((function,), x, u, theta, table_values, table_slopes)[0]


def compile_model(model: Model) -> CompiledModel:
    """Lambdify a :class:`cdci_gen.Model`'s rhs, Jacobian and derived measurements.

    Each table call ``T(arg)`` becomes a value argument and each
    ``Derivative(T(arg), arg)`` a slope argument, so a piecewise-linear
    table can be passed as numbers.

    Parameters
    ----------
    model : cdci_gen.Model
        The symbolic model (states, rhs, inputs, parameters, tables, derived).

    Returns
    -------
    CompiledModel
    """
    states = list(model.states)
    values = [sp.Symbol(f"_table_{t.__name__}") for t in model.tables]
    slopes = [sp.Symbol(f"_table_slope_{t.__name__}") for t in model.tables]
    arguments = [model.table_arguments[t.__name__] for t in model.tables]

    def numeric(expr: sp.Expr) -> sp.Expr:
        for table, arg, value, slope in zip(model.tables, arguments, values, slopes, strict=True):
            expr = expr.subs(sp.Derivative(table(arg), arg), slope).subs(table(arg), value)
        return expr

    def lambdified(exprs: list[sp.Expr]) -> _Lambdified:
        return _Lambdified(
            sp.lambdify(args, exprs, modules="math"), sp.lambdify(args, exprs, modules="numpy")
        )

    rhs = sp.Matrix(list(model.rhs))
    args = [*states, *model.inputs, *model.parameters, *values, *slopes]
    f = lambdified([numeric(e) for e in rhs])
    jacobian = lambdified([numeric(e) for e in rhs.jacobian(states)])
    measures = {}
    gradients = {}
    for item in model.derived:
        measures[item.name] = lambdified([numeric(item.measures)])
        grad = sp.Matrix([item.measures]).jacobian(states)
        gradients[item.name] = lambdified([numeric(e) for e in grad])
    kinds = []
    for arg in arguments:
        if arg in model.states:
            kinds.append(("state", list(model.states).index(arg)))
        else:
            kinds.append(("input", list(model.inputs).index(arg)))
    return CompiledModel(
        states=tuple(s.name for s in states),
        inputs=tuple(s.name for s in model.inputs),
        parameters=tuple(s.name for s in model.parameters),
        tables=tuple(t.__name__ for t in model.tables),
        table_arguments=tuple(kinds),
        derived=tuple(item.name for item in model.derived),
        _f=f,
        _jacobian=jacobian,
        _measures=measures,
        _gradients=gradients,
    )


class _FlowEKF(ExtendedKalmanFilter):
    """filterpy's EKF whose prediction of x is the mean already integrated by RK4."""

    def predict_to(self, x: np.ndarray, F: np.ndarray, Q: np.ndarray) -> None:
        self._x_next = x
        self.F = F
        self.Q = Q
        self.predict()

    def predict_x(self, u=0) -> None:
        self.x = self._x_next


class _PiecewiseLinear:
    """A table's value and segment slope at points of any shape; no extrapolation."""

    def __init__(self, name: str, breakpoints: Sequence[float], values: Sequence[float]) -> None:
        self.name = name
        self.x = np.asarray(breakpoints, dtype=float)
        self.y = np.asarray(values, dtype=float)
        if self.x.ndim != 1 or self.x.size < 2 or self.x.shape != self.y.shape:
            raise TableError(f"table {name}: need >= 2 breakpoints and one value each")
        if not (np.all(np.isfinite(self.x)) and np.all(np.isfinite(self.y))):
            raise TableError(f"table {name}: breakpoints and values must be finite")
        if not np.all(np.diff(self.x) > 0):
            k = int(np.flatnonzero(np.diff(self.x) <= 0)[0])
            raise TableError(
                f"table {name}: breakpoints must increase, but breakpoint {k + 2} "
                f"({float(self.x[k + 1])!r}) follows {float(self.x[k])!r}"
            )
        self._slopes = np.diff(self.y) / np.diff(self.x)
        self._points = (self.x.tolist(), self.y.tolist(), self._slopes.tolist())

    def __call__(self, q: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Value and slope at ``q``: floats for a float, arrays of its shape for an array."""
        if isinstance(q, float):
            xs, ys, slopes = self._points
            if not xs[0] <= q <= xs[-1]:
                raise TableError(f"table {self.name}: argument {q} outside [{xs[0]}, {xs[-1]}]")
            k = min(bisect.bisect_right(xs, q) - 1, len(xs) - 2)
            return ys[k] + slopes[k] * (q - xs[k]), slopes[k]
        q = np.asarray(q, dtype=float)
        if not (self.x[0] <= q.min() and q.max() <= self.x[-1]):
            bad = q[~((self.x[0] <= q) & (q <= self.x[-1]))].flat[0]
            raise TableError(
                f"table {self.name}: argument {bad} outside [{self.x[0]}, {self.x[-1]}]"
            )
        k = np.minimum(np.searchsorted(self.x, q, side="right") - 1, self.x.size - 2)
        slope = self._slopes[k]
        return self.y[k] + slope * (q - self.x[k]), slope


@dataclass(frozen=True)
class EKFResult:
    """The filter's estimates after the update at each reading instant.

    Attributes
    ----------
    times : numpy.ndarray, shape (k,)
        Reading instants (s).
    states : tuple of str
        State names, the columns of ``mean`` and ``std``.
    mean, std : numpy.ndarray, shape (k, n)
        Posterior mean and standard deviation of each state.
    derived_mean, derived_std : dict of str to numpy.ndarray, shape (k,)
        Each derived quantity (e.g. ``"acceleration"``): its value at the
        posterior mean and its linearised standard deviation.
    z : float
        The interval half-width in standard deviations (:data:`Z_9999`).
    """

    times: np.ndarray
    states: tuple[str, ...]
    mean: np.ndarray
    std: np.ndarray
    derived_mean: dict[str, np.ndarray]
    derived_std: dict[str, np.ndarray]
    z: float = Z_9999

    def interval(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """The 99.99 % interval ``(lower, upper)`` of a state or derived quantity, shape (k,)."""
        if name in self.states:
            i = self.states.index(name)
            centre, spread = self.mean[:, i], self.std[:, i]
        elif name in self.derived_mean:
            centre, spread = self.derived_mean[name], self.derived_std[name]
        else:
            raise ScenarioError(f"EKF has no state or derived quantity '{name}'")
        return centre - self.z * spread, centre + self.z * spread


class EKFBaseline:
    """An EKF over a model, fed the interval log of the confidence interval observer.

    Parameters
    ----------
    compiled : CompiledModel
        The model's lambdified functions (:func:`compile_model`).
    sensors : mapping of str to str
        Channel -> what it measures: a state name or a derived name.
    sigma : mapping of str to float
        Channel -> standard deviation of its Gaussian error, in its unit
        (the paper's :data:`PAPER_SIGMA` for the railway).
    parameters : mapping of str to float
        Parameter values.
    tables : mapping of str to (breakpoints, values)
        Each table's piecewise-linear data.
    x0, P0 : array_like, shapes (n,) and (n, n)
        Initial mean and covariance.
    process_noise : mapping of str to float, optional
        White-noise density (unit^2/s) driving the rate of each named state;
        the others get none. The default, :data:`PROCESS_NOISE_DENSITY`, is
        the railway's choice. The truth follows the very model the filter
        uses, with a known force and a known track, so the process noise
        stands only for what a filter meets in service and what
        linearisation and RK4 steps lose: on v, 1e-4 m^2/s^3, a velocity
        random walk of 0.01 m/s per sqrt(s) (an 8-kN traction-force error on
        816 t held for a second, under the accelerometers' sigma of
        0.013 m/s^2); on alpha, 1e-8 rad^2/s, a drift of 1e-4 rad per sqrt(s)
        (a track table known to a few 1e-4 rad). Measured on the study's
        default seed, densities 100 times smaller or 10 times larger change
        the miss counts but leave misses in every state: the misses come from
        the uniform reading errors being wider than the sigma assumed for
        them, not from this choice.
    periods : mapping of str to float, optional
        Channel -> period, for a channel reading an angle modulo it (the
        vessel's compass, 2 pi): its innovation z - h(x) is taken as the
        representative in [-period/2, period/2), so a reading just past
        -pi and a mean just below pi differ by a small angle, not by 2 pi.

    Notes
    -----
    Between readings the mean and the transition matrix F are propagated
    together by RK4 (steps <= :data:`MAX_STEP`, split where an input
    changes), Q is the discretised white noise over the interval, and
    filterpy's ``predict`` then applies ``P = F P F' + Q``. The update uses
    filterpy's Joseph-form ``update`` with the readings of that instant.

    :meth:`run_batch` filters many logs of one layout at once (a Monte Carlo
    over noise seeds): the same model functions and RK4, and filterpy's
    predict and update equations in the same order, on numpy's stacked
    matrices. It agrees with :meth:`run` log by log to rounding
    (tests/test_ekf.py checks 1e-9 relative) at a small fraction of the cost.
    """

    def __init__(
        self,
        compiled: CompiledModel,
        *,
        sensors: Mapping[str, str],
        sigma: Mapping[str, float],
        parameters: Mapping[str, float],
        tables: Mapping[str, tuple[Sequence[float], Sequence[float]]],
        x0: Sequence[float],
        P0: np.ndarray,
        process_noise: Mapping[str, float] | None = None,
        periods: Mapping[str, float] | None = None,
    ) -> None:
        self.model = compiled
        n = len(compiled.states)
        for channel, quantity in sensors.items():
            if quantity not in compiled.states and quantity not in compiled.derived:
                raise ScenarioError(f"EKF sensor '{channel}' measures unknown '{quantity}'")
            if channel not in sigma or not sigma[channel] > 0:
                raise ScenarioError(f"EKF sensor '{channel}' needs a positive sigma")
        missing = [name for name in compiled.parameters if name not in parameters]
        if missing:
            raise ScenarioError(f"EKF parameters missing: {', '.join(missing)}")
        self.sensors = dict(sensors)
        self.sigma = dict(sigma)
        self.theta = [float(parameters[name]) for name in compiled.parameters]
        self.tables = [_PiecewiseLinear(name, *tables[name]) for name in compiled.tables]
        self._lookups = [
            (table, kind == "state", index)
            for table, (kind, index) in zip(self.tables, compiled.table_arguments, strict=True)
        ]
        self.x0 = np.asarray(x0, dtype=float).reshape(n)
        self.P0 = np.asarray(P0, dtype=float).reshape(n, n)
        noise = PROCESS_NOISE_DENSITY if process_noise is None else process_noise
        unknown = [name for name in noise if name not in compiled.states]
        if unknown:
            raise ScenarioError(f"EKF process noise on unknown state(s): {', '.join(unknown)}")
        self.density = np.array([float(noise.get(name, 0.0)) for name in compiled.states])
        self.periods = {channel: float(period) for channel, period in (periods or {}).items()}
        unknown = [channel for channel in self.periods if channel not in self.sensors]
        if unknown:
            raise ScenarioError(f"EKF period for unknown sensor '{unknown[0]}'")

    def _residual(self, z: np.ndarray, hx: np.ndarray, channels: Sequence[str]) -> np.ndarray:
        """z - h(x), each wrapped channel's component taken in [-period/2, period/2)."""
        y = np.subtract(z, hx)
        for k, channel in enumerate(channels):
            period = self.periods.get(channel)
            if period is not None:
                y[..., k] = (y[..., k] + 0.5 * period) % period - 0.5 * period
        return y

    def _tables_at(self, x: np.ndarray, u: np.ndarray) -> tuple[Vector, Vector]:
        """Each table's value and slope at its argument: lists of t floats for one
        state, arrays (N, t) for a batch."""
        values, slopes = [], []
        if x.ndim == 1:
            x_list, u_list = x.tolist(), _floats(u)
            for table, on_state, index in self._lookups:
                value, slope = table(x_list[index] if on_state else u_list[index])
                values.append(value)
                slopes.append(slope)
            return values, slopes
        for table, on_state, index in self._lookups:
            value, slope = table(x[..., index] if on_state else u[..., index])
            values.append(value)
            slopes.append(slope)
        like = x[..., 0]
        return CompiledModel._stacked(values, like), CompiledModel._stacked(slopes, like)

    def _flow(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """f and df/dx at ``x`` ((n,) or (N, n)), the tables looked up once."""
        tv, ts = self._tables_at(x, u)
        return self.model.flow(x, u, self.theta, tv, ts)

    def _propagate(self, x: np.ndarray, pieces) -> tuple[np.ndarray, np.ndarray]:
        """RK4 of the mean and of dF/dt = J F over pieces ``(dt, u)``.

        ``x`` is one state (n,) or a batch (N, n), each piece's ``u`` (m,) or
        (N, m); returns the mean and F, (n,) and (n, n) or batched.
        """
        x = np.asarray(x, dtype=float)
        n = x.shape[-1]
        F = np.broadcast_to(np.eye(n), (*x.shape[:-1], n, n))
        for dt, u in pieces:
            u = np.asarray(u, dtype=float)
            steps = max(1, math.ceil(dt / MAX_STEP - 1e-12))
            h = dt / steps
            half = 0.5 * h
            sixth = h / 6.0
            for _ in range(steps):
                f1, J1 = self._flow(x, u)
                f2, J2 = self._flow(x + half * f1, u)
                f3, J3 = self._flow(x + half * f2, u)
                f4, J4 = self._flow(x + h * f3, u)
                F1 = J1 @ F
                F2 = J2 @ (F + half * F1)
                F3 = J3 @ (F + half * F2)
                F4 = J4 @ (F + h * F3)
                x = x + sixth * (f1 + 2 * f2 + 2 * f3 + f4)
                F = F + sixth * (F1 + 2 * F2 + 2 * F3 + F4)
        return x, np.array(F)

    def _process_noise(self, dt: float) -> np.ndarray:
        """Discretised white noise over ``dt``: a state's noise also drives the
        states whose rate it is (dp/dt = v: p gets dt^3/3, p-v dt^2/2)."""
        Q = np.diag(self.density * dt)
        states = self.model.states
        if "p" in states and "v" in states:
            ip, iv = states.index("p"), states.index("v")
            q = self.density[iv]
            Q[ip, ip] += q * dt**3 / 3.0
            Q[ip, iv] = Q[iv, ip] = q * dt**2 / 2.0
        return Q

    def run(self, rows: Iterable[Sequence]) -> EKFResult:
        """Filter a log with filterpy's :class:`~filterpy.kalman.ExtendedKalmanFilter`.

        Parameters
        ----------
        rows : iterable of (time, channel, lower, upper, ...)
            The log, sorted by time, e.g. the readings of a
            :class:`cdci_gen.logs.MeasurementLog` (fields after
            ``upper`` are ignored: the filter has no use for confidences).
            An input row (a model input's name) sets that input, as its
            interval's mid-point, from its time on (at a shared time, before
            that time's readings); a sensor row is a reading, its interval's
            mid-point. ``x0, P0`` are the prior at the first reading.

        Returns
        -------
        EKFResult
            The posterior after the update at each instant that has readings.
        """
        ekf = _FlowEKF(dim_x=len(self.model.states), dim_z=len(self.sensors))
        ekf.x = self.x0.copy()
        ekf.P = self.P0.copy()
        record = _Record(self, 1)
        for t, dt, pieces, u, channels, z in self._instants([rows]):
            if dt is not None:
                x, F = self._propagate(ekf.x, [(d, values[0]) for d, values in pieces])
                ekf.predict_to(x, F, self._process_noise(dt))
            R = np.diag([self.sigma[channel] ** 2 for channel in channels])
            args = (u[0], channels)
            ekf.update(
                z[0], self._h_jacobian, self._h, R=R, args=args, hx_args=args,
                residual=lambda a, b, c=channels: self._residual(a, b, c),
            )
            record.add(t, ekf.x[None, :], ekf.P[None, :, :], u)
        return record.results()[0]

    def run_batch(self, logs: Sequence[Iterable[Sequence]]) -> list[EKFResult]:
        """Filter several logs of one layout at once; one result per log, as :meth:`run` gives.

        Parameters
        ----------
        logs : sequence of iterables of rows
            Logs as for :meth:`run` with the same layout: the same times and,
            at each time, the same input and sensor channels in the same
            order (the values may differ), e.g. one log per noise seed.

        Returns
        -------
        list of EKFResult

        Raises
        ------
        ScenarioError
            When a log's layout differs from the first's (naming the log),
            besides :meth:`run`'s errors.
        """
        N = len(logs)
        if N == 0:
            return []
        n = len(self.model.states)
        x = np.broadcast_to(self.x0, (N, n)).copy()
        P = np.broadcast_to(self.P0, (N, n, n)).copy()
        identity = np.eye(n)
        record = _Record(self, N)
        for t, dt, pieces, u, channels, z in self._instants(logs):
            if dt is not None:
                x, F = self._propagate(x, pieces)
                P = F @ P @ F.swapaxes(-1, -2) + self._process_noise(dt)
            R = np.diag([self.sigma[channel] ** 2 for channel in channels])
            H = self._h_jacobian(x, u, channels)
            PHT = P @ H.swapaxes(-1, -2)
            S = H @ PHT + R
            K = PHT @ np.linalg.inv(S)
            y = self._residual(z, self._h(x, u, channels), channels)
            x = x + (K @ y[..., None])[..., 0]
            I_KH = identity - K @ H
            P = I_KH @ P @ I_KH.swapaxes(-1, -2) + K @ R @ K.swapaxes(-1, -2)
            record.add(t, x, P, u)
        return record.results()

    def _no_inputs(self, N: int) -> np.ndarray:
        return np.full((N, len(self.model.inputs)), math.nan)

    def _instants(self, logs: Sequence[Iterable[Sequence]]):
        """Yield ``(t, dt, pieces, u, channels, z)`` per instant with readings, all logs at once.

        ``dt`` is the time since the previous such instant (None at the
        first), ``pieces`` the ``(duration, u)`` spans of constant inputs
        since then, ``u`` (N, m) the inputs in force at ``t``, ``channels``
        the sensor channels read at ``t`` and ``z`` (N, k) their values.
        The layout (times, channels) is read from the first log; every
        other log must have the same.
        """
        logs = [list(rows) for rows in logs]
        for k, rows in enumerate(logs):
            short = next((i for i, row in enumerate(rows) if len(row) < 4), None)
            if short is not None:
                where = f"log {k} row {short + 1}" if len(logs) > 1 else f"log row {short + 1}"
                raise ScenarioError(
                    f"EKF: {where} has {len(rows[short])} fields, "
                    "not (time, channel, lower, upper, ...)"
                )
        first = logs[0]
        instants = list(self._grouped(first))
        layout = [(float(row[0]), row[1]) for row in first]
        for k, rows in enumerate(logs[1:], start=1):
            if [(float(row[0]), row[1]) for row in rows] != layout:
                raise ScenarioError(
                    f"EKF batch: log {k} does not have the times and channels of log 0"
                )
        # Each row's interval mid-point, for every log: (N, rows).
        midpoints = np.array([[0.5 * (float(r[2]) + float(r[3])) for r in rows] for rows in logs])
        midpoints = midpoints.reshape(len(logs), len(first))
        u = self._no_inputs(len(logs))
        clock: float | None = None
        piece_start = 0.0
        pieces: list[tuple[float, np.ndarray]] = []
        for t, inputs, readings in instants:
            if clock is not None and t > piece_start:
                pieces.append((t - piece_start, u.copy()))
                piece_start = t
            for index, row in inputs:
                u[:, index] = midpoints[:, row]
            if not readings:
                continue
            channels = tuple(channel for channel, _ in readings)
            z = midpoints[:, [row for _, row in readings]]
            yield t, None if clock is None else t - clock, pieces, u.copy(), channels, z
            clock = piece_start = t
            pieces = []

    def _grouped(self, rows: Sequence[Sequence]):
        """Yield ``(time, [(input index, row)], [(channel, row)])`` per distinct time.

        ``row`` is the row's position in ``rows``.
        """
        inputs = self.model.inputs
        current: float | None = None
        set_inputs: list[tuple[int, int]] = []
        readings: list[tuple[str, int]] = []
        for position, (t, channel, *_) in enumerate(rows):
            t = float(t)
            if current is not None and t != current:
                if t < current:
                    raise ScenarioError(f"EKF: log time goes back from {current} to {t}")
                yield current, set_inputs, readings
                set_inputs, readings = [], []
            current = t
            if channel in inputs:
                set_inputs.append((inputs.index(channel), position))
            elif channel in self.sensors:
                readings.append((channel, position))
            else:
                raise ScenarioError(
                    f"EKF: log channel '{channel}' is neither a sensor nor an input"
                )
        if current is not None:
            yield current, set_inputs, readings

    def _h(self, x: np.ndarray, u: np.ndarray, channels: Sequence[str]) -> np.ndarray:
        """What the channels would read at ``x``: shape (k,) or (N, k)."""
        tv, ts = self._tables_at(x, u)
        out = []
        for channel in channels:
            quantity = self.sensors[channel]
            if quantity in self.model.states:
                out.append(x[..., self.model.states.index(quantity)])
            else:
                out.append(self.model.measure(quantity, x, u, self.theta, tv, ts))
        return CompiledModel._stacked(out, x[..., 0])

    def _h_jacobian(self, x: np.ndarray, u: np.ndarray, channels: Sequence[str]) -> np.ndarray:
        """The readings' Jacobian in the states: shape (k, n) or (N, k, n)."""
        tv, ts = self._tables_at(x, u)
        units = np.eye(len(self.model.states))
        H = np.empty((*x.shape[:-1], len(channels), x.shape[-1]))
        for k, channel in enumerate(channels):
            quantity = self.sensors[channel]
            if quantity in self.model.states:
                H[..., k, :] = units[self.model.states.index(quantity)]
            else:
                H[..., k, :] = self.model.measure_gradient(quantity, x, u, self.theta, tv, ts)
        return H


class _Record:
    """The posterior of N runs at each instant, collected into one EKFResult per run."""

    def __init__(self, ekf: EKFBaseline, runs: int) -> None:
        self.ekf = ekf
        self.runs = runs
        self.times: list[float] = []
        self.means: list[np.ndarray] = []
        self.stds: list[np.ndarray] = []
        self.derived_mean: dict[str, list[np.ndarray]] = {name: [] for name in ekf.model.derived}
        self.derived_std: dict[str, list[np.ndarray]] = {name: [] for name in ekf.model.derived}

    def add(self, t: float, x: np.ndarray, P: np.ndarray, u: np.ndarray) -> None:
        """The posterior x (N, n), P (N, n, n) at t, under the inputs u (N, m)."""
        ekf, model = self.ekf, self.ekf.model
        self.times.append(t)
        self.means.append(x.copy())
        self.stds.append(np.sqrt(np.diagonal(P, axis1=-2, axis2=-1)))
        tv, ts = ekf._tables_at(x, u)
        for name in model.derived:
            g = model.measure_gradient(name, x, u, ekf.theta, tv, ts)
            variance = np.einsum("ni,nij,nj->n", g, P, g)
            self.derived_mean[name].append(model.measure(name, x, u, ekf.theta, tv, ts))
            self.derived_std[name].append(np.sqrt(np.maximum(variance, 0.0)))

    def results(self) -> list[EKFResult]:
        n = len(self.ekf.model.states)
        stacked = [np.array(part).reshape(-1, self.runs, n) for part in (self.means, self.stds)]
        derived = [
            {name: np.array(values).reshape(-1, self.runs) for name, values in part.items()}
            for part in (self.derived_mean, self.derived_std)
        ]
        return [
            EKFResult(
                times=np.array(self.times),
                states=self.ekf.model.states,
                mean=stacked[0][:, k],
                std=stacked[1][:, k],
                derived_mean={name: values[:, k] for name, values in derived[0].items()},
                derived_std={name: values[:, k] for name, values in derived[1].items()},
            )
            for k in range(self.runs)
        ]
