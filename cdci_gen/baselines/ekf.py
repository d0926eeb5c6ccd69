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

This filter makes no integrity claim: its intervals are only as right as
its Gaussian assumptions. The study measures how often they miss.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable, Mapping, Sequence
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


@dataclass(frozen=True)
class CompiledModel:
    """A model's numeric functions for the EKF, lambdified once.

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
    _f: object
    _jacobian: object
    _measures: dict
    _gradients: dict

    def rhs(
        self, x: Vector, u: Vector, theta: Vector, table_values: Vector, table_slopes: Vector
    ) -> list[float]:
        """f(x, u, theta) (n,) with the tables' values and slopes at their arguments."""
        return self._f(*x, *u, *theta, *table_values, *table_slopes)

    def jacobian(
        self, x: Vector, u: Vector, theta: Vector, table_values: Vector, table_slopes: Vector
    ) -> np.ndarray:
        """df/dx (n, n) with the tables' values and segment slopes at their arguments."""
        return np.array(self._jacobian(*x, *u, *theta, *table_values, *table_slopes), dtype=float)

    def measure(
        self,
        name: str,
        x: Vector,
        u: Vector,
        theta: Vector,
        table_values: Vector,
        table_slopes: Vector,
    ) -> float:
        """The value the derived sensor ``name`` measures."""
        return float(self._measures[name](*x, *u, *theta, *table_values, *table_slopes))

    def measure_gradient(
        self,
        name: str,
        x: Vector,
        u: Vector,
        theta: Vector,
        table_values: Vector,
        table_slopes: Vector,
    ) -> np.ndarray:
        """Gradient (n,) of the derived measurement ``name`` with respect to the states."""
        args = (*x, *u, *theta, *table_values, *table_slopes)
        return np.array(self._gradients[name](*args), dtype=float).reshape(-1)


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

    rhs = sp.Matrix(list(model.rhs))
    args = [*states, *model.inputs, *model.parameters, *values, *slopes]
    jac = rhs.jacobian(states)
    f = sp.lambdify(args, [numeric(e) for e in rhs], modules="math")
    jacobian = sp.lambdify(args, numeric(jac).tolist(), modules="math")
    measures = {}
    gradients = {}
    for item in model.derived:
        measures[item.name] = sp.lambdify(args, numeric(item.measures), modules="math")
        grad = sp.Matrix([item.measures]).jacobian(states)
        gradients[item.name] = sp.lambdify(args, numeric(grad).tolist(), modules="math")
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
    """A table's value and segment slope at one point; no extrapolation."""

    def __init__(self, name: str, breakpoints: Sequence[float], values: Sequence[float]) -> None:
        self.name = name
        self.x = [float(b) for b in breakpoints]
        self.y = [float(v) for v in values]
        if len(self.x) < 2 or len(self.x) != len(self.y):
            raise TableError(f"table {name}: need >= 2 breakpoints and one value each")
        self._first, self._last = self.x[0], self.x[-1]
        self._last_segment = len(self.x) - 2

    def __call__(self, q: float) -> tuple[float, float]:
        x, y = self.x, self.y
        if not self._first <= q <= self._last:
            raise TableError(f"table {self.name}: argument {q} outside [{x[0]}, {x[-1]}]")
        k = min(bisect.bisect_right(x, q) - 1, self._last_segment)
        slope = (y[k + 1] - y[k]) / (x[k + 1] - x[k])
        return y[k] + slope * (q - x[k]), slope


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

    Notes
    -----
    Between readings the mean and the transition matrix F are propagated
    together by RK4 (steps <= :data:`MAX_STEP`, split where an input
    changes), Q is the discretised white noise over the interval, and
    filterpy's ``predict`` then applies ``P = F P F' + Q``. The update uses
    filterpy's Joseph-form ``update`` with the readings of that instant.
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

    def _tables_at(self, x, u) -> tuple[list[float], list[float]]:
        values, slopes = [], []
        for table, on_state, index in self._lookups:
            value, slope = table(x[index] if on_state else u[index])
            values.append(value)
            slopes.append(slope)
        return values, slopes

    def _flow(self, x: list[float], u) -> tuple[list[float], np.ndarray]:
        """f (n,) as floats and df/dx (n, n) at ``x``, the tables looked up once."""
        tv, ts = self._tables_at(x, u)
        args = (*x, *u, *self.theta, *tv, *ts)
        return self.model._f(*args), np.array(self.model._jacobian(*args), dtype=float)

    def _propagate(self, x, pieces) -> tuple[np.ndarray, np.ndarray]:
        """RK4 of the mean and of dF/dt = J F over pieces ``(dt, u)``.

        The mean's arithmetic is done on Python floats, element by element
        in the order numpy would use on the (n,) arrays, so the result is
        the same to the bit; F stays a numpy array (its products are matrix
        products).
        """
        F = np.eye(x.size)
        x = [float(value) for value in x]
        flow = self._flow
        for dt, u in pieces:
            steps = max(1, math.ceil(dt / MAX_STEP - 1e-12))
            h = dt / steps
            half = 0.5 * h
            sixth = h / 6.0
            for _ in range(steps):
                f1, J1 = flow(x, u)
                f2, J2 = flow([a + half * b for a, b in zip(x, f1, strict=True)], u)
                f3, J3 = flow([a + half * b for a, b in zip(x, f2, strict=True)], u)
                f4, J4 = flow([a + h * b for a, b in zip(x, f3, strict=True)], u)
                F1 = J1 @ F
                F2 = J2 @ (F + half * F1)
                F3 = J3 @ (F + half * F2)
                F4 = J4 @ (F + h * F3)
                x = [
                    a + sixth * (b1 + 2 * b2 + 2 * b3 + b4)
                    for a, b1, b2, b3, b4 in zip(x, f1, f2, f3, f4, strict=True)
                ]
                F = F + sixth * (F1 + 2 * F2 + 2 * F3 + F4)
        return np.array(x), F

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
        """Filter a log.

        Parameters
        ----------
        rows : iterable of (time, channel, lower, upper, ...)
            The log, sorted by time, e.g. the readings of a
            :class:`cdci_gen.observer.logs.MeasurementLog` (fields after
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
        model = self.model
        u = [math.nan] * len(model.inputs)
        ekf = _FlowEKF(dim_x=len(model.states), dim_z=len(self.sensors))
        ekf.x = self.x0.copy()
        ekf.P = self.P0.copy()
        times: list[float] = []
        means: list[np.ndarray] = []
        stds: list[np.ndarray] = []
        derived_mean: dict[str, list[float]] = {name: [] for name in model.derived}
        derived_std: dict[str, list[float]] = {name: [] for name in model.derived}
        clock: float | None = None
        piece_start = 0.0
        pieces: list[tuple[float, list[float]]] = []
        for t, inputs, readings in self._grouped(rows):
            if clock is not None and t > piece_start:
                pieces.append((t - piece_start, list(u)))
                piece_start = t
            for index, value in inputs:
                u[index] = value
            if not readings:
                continue
            if clock is not None:
                x, F = self._propagate(ekf.x, pieces)
                ekf.predict_to(x, F, self._process_noise(t - clock))
            clock = piece_start = t
            pieces = []
            z = np.array([value for _, value in readings])
            R = np.diag([self.sigma[channel] ** 2 for channel, _ in readings])
            ekf.update(z, self._h_jacobian, self._h, R=R, args=(u, readings), hx_args=(u, readings))
            times.append(t)
            means.append(ekf.x.copy())
            stds.append(np.sqrt(np.diag(ekf.P)))
            tv, ts = self._tables_at(ekf.x, u)
            for name in model.derived:
                g = model.measure_gradient(name, ekf.x, u, self.theta, tv, ts)
                derived_mean[name].append(model.measure(name, ekf.x, u, self.theta, tv, ts))
                derived_std[name].append(math.sqrt(max(float(g @ ekf.P @ g), 0.0)))
        return EKFResult(
            times=np.array(times),
            states=model.states,
            mean=np.array(means).reshape(-1, len(model.states)),
            std=np.array(stds).reshape(-1, len(model.states)),
            derived_mean={k: np.array(v) for k, v in derived_mean.items()},
            derived_std={k: np.array(v) for k, v in derived_std.items()},
        )

    def _grouped(self, rows):
        """Yield ``(time, [(input index, value)], [(channel, value)])`` per distinct time."""
        inputs = self.model.inputs
        current: float | None = None
        set_inputs: list[tuple[int, float]] = []
        readings: list[tuple[str, float]] = []
        for t, channel, lower, upper, *_ in rows:
            t = float(t)
            if current is not None and t != current:
                if t < current:
                    raise ScenarioError(f"EKF: log time goes back from {current} to {t}")
                yield current, set_inputs, readings
                set_inputs, readings = [], []
            current = t
            value = 0.5 * (float(lower) + float(upper))
            if channel in inputs:
                set_inputs.append((inputs.index(channel), value))
            elif channel in self.sensors:
                readings.append((channel, value))
            else:
                raise ScenarioError(
                    f"EKF: log channel '{channel}' is neither a sensor nor an input"
                )
        if current is not None:
            yield current, set_inputs, readings

    def _h(self, x, u, readings) -> np.ndarray:
        tv, ts = self._tables_at(x, u)
        out = []
        for channel, _ in readings:
            quantity = self.sensors[channel]
            if quantity in self.model.states:
                out.append(x[self.model.states.index(quantity)])
            else:
                out.append(self.model.measure(quantity, x, u, self.theta, tv, ts))
        return np.array(out)

    def _h_jacobian(self, x, u, readings) -> np.ndarray:
        tv, ts = self._tables_at(x, u)
        rows = []
        for channel, _ in readings:
            quantity = self.sensors[channel]
            if quantity in self.model.states:
                row = np.zeros(len(self.model.states))
                row[self.model.states.index(quantity)] = 1.0
            else:
                row = self.model.measure_gradient(quantity, x, u, self.theta, tv, ts)
            rows.append(row)
        return np.array(rows)
