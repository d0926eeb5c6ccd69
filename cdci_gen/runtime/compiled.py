"""The compiled fast path: a generated module's bounds and the integrator in C.

The generated module's ``bounds`` is called with :class:`CasadiOps` on SX
symbols to build a CasADi Function (``{"cse": True}``) of

    (x_lo[n], x_hi[n], u_lo[m], u_hi[m], th_lo[q], th_hi[q], tab[8 T])
        -> (dlo[n], dhi[n], undefined)

whose C code (CasADi's CodeGenerator) is compiled with a small driver of
ours, :data:`DRIVER`, by the system compiler into a shared library called
through ctypes. The driver holds the table range queries (the same two-level
sparse tables as :mod:`cdci_gen.runtime.tables`, with the same floating-point
operations) and the embedded Runge-Kutta loop of :mod:`cdci_gen.runtime.integrate`
(same coefficients, controller and failure handling), so one ``propagate``
is one C call.

A model with more than :data:`UNITS_THRESHOLD` instructions has its bounds
compiled in *units* (:mod:`cdci_gen.runtime.units`: the instruction tape
cut into C functions of a few thousand instructions, in several files
compiled at once), since gcc's time on one straight-line function grows
faster than its length; above :data:`TAPE_THRESHOLD` instructions the tape
is interpreted by the driver (:data:`TAPE_INTERPRETER`), so the build time
stays bounded whatever the model's size.

Libraries are cached under ``$CDCI_GEN_CACHE`` (default
``~/.cache/cdci-gen/``), keyed by the sha256 of the generated module's
source, of the interval kernels (:mod:`cdci_gen.runtime.interval_ops`), of
the driver and build recipe, the compiler's identity and the CasADi version;
a cached library is loaded only when its sha256 is the one recorded at
build time. The compiler is ``$CC`` or ``cc``, run with argument lists (no
shell), killed with its children past :func:`build_timeout`. The contract
is in docs/architecture.md ("The compile contract").
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import logging
import math
import os
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Iterator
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


def _c_list(values: tuple[float, ...]) -> str:
    return "{" + ", ".join(repr(float(v)) for v in values) + "}" if values else "{0.0}"


def _driver_source(tableau: rk.Tableau) -> str:
    a_rows = "\n".join(
        f"static const double RK_A{s}[] = {_c_list(row)};" for s, row in enumerate(tableau.A)
    )
    a_table = ", ".join(f"RK_A{s}" for s in range(len(tableau.A)))
    return (
        DRIVER.replace("@A_ROWS@", a_rows)
        .replace("@A_TABLE@", a_table)
        .replace("@B@", _c_list(tableau.B))
        .replace("@E5@", _c_list(tableau.E))
        .replace("@E3@", _c_list(tableau.E3 or ()))
        .replace("@COMBINED@", str(int(tableau.E3 is not None)))
        .replace("@STAGES@", str(tableau.stages))
        .replace("@EXPONENT@", repr(1.0 / (tableau.order + 1)))
        .replace("@SAFETY@", repr(rk.SAFETY))
        .replace("@MIN_FACTOR@", repr(rk.MIN_FACTOR))
        .replace("@MAX_FACTOR@", repr(rk.MAX_FACTOR))
        .replace("@FAIL_FACTOR@", repr(rk.FAIL_FACTOR))
        .replace("@MIN_STEP_FRACTION@", repr(rk.MIN_STEP_FRACTION))
        .replace("@ROUNDING@", repr(rk.ROUNDING))
        .replace("@LANDING@", repr(rk.LANDING))
        .replace("@JUMP_FRACTION@", repr(rk.JUMP_FRACTION))
        .replace("@MAX_JUMPS@", repr(rk.MAX_JUMPS))
        .replace("@JUMP_TRIES@", repr(rk.JUMP_TRIES))
        .replace("@BLOCK@", str(BLOCK))
        .replace("@SHORT_LEVELS@", str(SHORT_LEVELS))
        .replace("@REL_TABLE@", repr(REL_SLACK))
        .replace("@ABS_TABLE@", repr(ABS_SLACK))
    )


# The bounds of a large model as an instruction tape (CasADi's algorithm of
# the Function: op, result slot, two operand slots) run by this interpreter
# instead of straight-line C: gcc's time on straight-line code grows faster
# than its length (a 29-state car model: 753 s at -O2), the interpreter
# compiles in constant time. Each case is the C expression CasADi's code
# generator prints for the op (casadi_fmin is fmin, casadi_sq x*x, ...), and
# the build uses -ffp-contract=off, so a tape gives the compiled code's
# results bit for bit. The tape itself is assembled into the library
# (.incbin of the binary files written beside the driver).
TAPE_INTERPRETER = r"""
__asm__(".section .rodata\n.balign 16\n.globl cdci_tape_code\n.hidden cdci_tape_code\n"
        "cdci_tape_code:\n.incbin \"cdci_tape_code.bin\"\n"
        ".balign 16\n.globl cdci_tape_const\n.hidden cdci_tape_const\ncdci_tape_const:\n"
        ".incbin \"cdci_tape_const.bin\"\n.previous\n");
extern const int cdci_tape_code[];
extern const double cdci_tape_const[];

static double cdci_sign(double x) { return x < 0 ? -1 : x > 0 ? 1 : x; }

int cdci_bounds(const double** arg, double** res, cdci_int* iw, double* w, int mem) {
  const int* p = cdci_tape_code;
  const int* end = cdci_tape_code + 4 * (cdci_int)TAPE_LENGTH;
  (void)iw; (void)mem;
  for (; p < end; p += 4) {
    double* r = w + p[1];
    switch (p[0]) {
@TAPE_CASES@
      default: return 1;
    }
  }
  return 0;
}
"""

# op name -> the C statement of the interpreter (x, y: operand slots)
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

# gcc turns fmin/fmax into libm calls unless -ffinite-math-only
# -fno-signed-zeros; the bounds are mostly min/max, and those calls were a
# third of propagate. These inline functions give glibc's x86-64 results
# exactly (minsd/maxsd: x < y ? x : y, x > y ? x : y; the other operand where
# one is NaN), so the results stay bit for bit those of the libm calls. Both
# the driver and the CasADi-generated bounds start with it.
FMIN_FMAX = r"""#include <math.h>
static inline double cdci_fmin(double x, double y) { return (x < y || y != y) ? x : y; }
static inline double cdci_fmax(double x, double y) { return (x > y || y != y) ? x : y; }
#define fmin(x, y) cdci_fmin(x, y)
#define fmax(x, y) cdci_fmax(x, y)
"""

# What each unit file starts with (runtime/units.py): the driver's fmin and
# fmax, and the interpreter's sign (OP_SIGN).
UNITS_PRELUDE = FMIN_FMAX + (
    "static inline double cdci_sign(double x) { return x < 0 ? -1 : x > 0 ? 1 : x; }\n"
)

DRIVER = FMIN_FMAX + r"""
/* cdci-gen propagate driver: table range queries and an embedded Runge-Kutta pair.
   Mirrors cdci_gen/runtime/tables.py and cdci_gen/runtime/integrate.py. */
#include <string.h>

typedef long long int cdci_int;
int cdci_bounds(const double** arg, double** res, cdci_int* iw, double* w, int mem);
@TAPE@
#define BLOCK @BLOCK@
#define SHORT_LEVELS @SHORT_LEVELS@
#define REL_TABLE @REL_TABLE@
#define ABS_TABLE @ABS_TABLE@
#define N1(k) ((k) > 0 ? (k) : 1)

typedef struct {
  cdci_int n; const double* x; const double* y;
  const double* short_min; const double* short_max;
  cdci_int n_blocks; const double* block_min; const double* block_max;
  cdci_int kind; cdci_int index;
} cdci_table;

@A_ROWS@
static const double* RK_A[] = {@A_TABLE@};
static const double RK_B[] = @B@;
static const double RK_E5[] = @E5@;
static const double RK_E3[] = @E3@;
#define COMBINED_ESTIMATE @COMBINED@
#define STAGES @STAGES@
#define EXPONENT @EXPONENT@
#define LANDING @LANDING@

static cdci_int upper_bound(const double* x, cdci_int n, double v) {
  cdci_int lo = 0, hi = n;
  while (lo < hi) {
    cdci_int mid = lo + (hi - lo) / 2;
    if (x[mid] > v) hi = mid; else lo = mid + 1;
  }
  return lo;
}

static cdci_int lower_bound(const double* x, cdci_int n, double v) {
  cdci_int lo = 0, hi = n;
  while (lo < hi) {
    cdci_int mid = lo + (hi - lo) / 2;
    if (x[mid] >= v) hi = mid; else lo = mid + 1;
  }
  return lo;
}

static int log2_floor(cdci_int m) { int k = 0; while (m >>= 1) k++; return k; }

static cdci_int clip_index(cdci_int k, cdci_int hi) { return k < 0 ? 0 : (k > hi ? hi : k); }

static void enclose(const cdci_table* t, double v, cdci_int k, double* at, double* lo, double* hi) {
  double x0 = t->x[k], x1 = t->x[k + 1], y0 = t->y[k], y1 = t->y[k + 1];
  double val = y0 + (y1 - y0) * ((v - x0) / (x1 - x0));
  double slack = REL_TABLE * (fabs(y0) + fabs(y1)) + ABS_TABLE;
  *at = val;
  *lo = fmax(val - slack, fmin(y0, y1));
  *hi = fmin(val + slack, fmax(y0, y1));
}

static void short_run(const cdci_table* t, cdci_int i, cdci_int j, double* mn, double* mx) {
  int k = log2_floor(j - i + 1);
  if (k > SHORT_LEVELS - 1) k = SHORT_LEVELS - 1;
  cdci_int jj = j - ((cdci_int)1 << k) + 1, row = (cdci_int)k * t->n;
  *mn = fmin(t->short_min[row + i], t->short_min[row + jj]);
  *mx = fmax(t->short_max[row + i], t->short_max[row + jj]);
}

static void run(const cdci_table* t, cdci_int i, cdci_int j, double* mn, double* mx) {
  if (j - i + 1 <= BLOCK) { short_run(t, i, j, mn, mx); return; }
  cdci_int bi = i / BLOCK, bj = j / BLOCK;
  double a, b;
  short_run(t, i, (bi + 1) * BLOCK - 1, mn, mx);
  short_run(t, bj * BLOCK, j, &a, &b);
  *mn = fmin(*mn, a); *mx = fmax(*mx, b);
  if (bj - bi >= 2) {
    cdci_int lb = bi + 1, rb = bj - 1;
    int k = log2_floor(rb - lb + 1);
    cdci_int rr = rb - ((cdci_int)1 << k) + 1, row = (cdci_int)k * t->n_blocks;
    *mn = fmin(*mn, fmin(t->block_min[row + lb], t->block_min[row + rr]));
    *mx = fmax(*mx, fmax(t->block_max[row + lb], t->block_max[row + rr]));
  }
}

/* hint: the indices of the table's previous query (-1: none), tried before the
   binary searches (the same indices: a rate evaluation's box moves little) */
static int query(const cdci_table* t, double lo, double hi, double* out, cdci_int* hint) {
  cdci_int n = t->n;
  if (!(lo >= t->x[0] && hi <= t->x[n - 1] && lo <= hi)) return 1;
  const double* x = t->x;
  cdci_int i = hint[0], j = hint[1];
  if (!(i >= 0 && i <= n && (i == 0 || x[i - 1] <= lo) && (i == n || x[i] > lo)))
    i = hint[0] = upper_bound(x, n, lo);
  if (!(j >= 0 && j <= n && (j == 0 || x[j - 1] < hi) && (j == n || x[j] >= hi)))
    j = hint[1] = lower_bound(x, n, hi);
  j -= 1;
  double at_lo, lo_lo, lo_hi, at_hi, hi_lo, hi_hi;
  enclose(t, lo, clip_index(i - 1, n - 2), &at_lo, &lo_lo, &lo_hi);
  enclose(t, hi, clip_index(j, n - 2), &at_hi, &hi_lo, &hi_hi);
  double rlo = fmin(lo_lo, hi_lo), rhi = fmax(lo_hi, hi_hi);
  if (i <= j) {
    double mn, mx;
    run(t, i, j, &mn, &mx);
    rlo = fmin(rlo, mn); rhi = fmax(rhi, mx);
  }
  out[0] = rlo; out[1] = rhi; out[2] = at_lo; out[3] = at_hi;
  out[4] = lo_lo; out[5] = lo_hi; out[6] = hi_lo; out[7] = hi_hi;
  return 0;
}

typedef struct {
  const double *u_lo, *u_hi, *th_lo, *th_hi, *dom_lo, *dom_hi;
  const cdci_table* tabs;
  double* info;
  double* fail_box;
  double t;
  cdci_int hint[N1(2 * N_TAB)];
} ctx_t;

/* 0 ok, 1 undefined, 2 table out of range, 3 not finite */
static int rhs(ctx_t* c, const double* y, double* dy) {
  double e_lo[N1(N_X)], e_hi[N1(N_X)], tab[N1(8 * N_TAB)], bad = 0.0;
  const double* arg[N1(SZ_ARG)];
  double* res[N1(SZ_RES)];
  cdci_int iw[N1(SZ_IW)];
  double w[N1(SZ_W)];
  int i;
  for (i = 0; i < N_X; ++i) {
    e_lo[i] = fmin(fmax(y[i], c->dom_lo[i]), c->dom_hi[i]);
    e_hi[i] = fmin(fmax(y[N_X + i], c->dom_lo[i]), c->dom_hi[i]);
  }
  for (i = 0; i < N_TAB; ++i) {
    const cdci_table* t = &c->tabs[i];
    double lo = t->kind == 0 ? e_lo[t->index] : c->u_lo[t->index];
    double hi = t->kind == 0 ? e_hi[t->index] : c->u_hi[t->index];
    if (query(t, lo, hi, &tab[8 * i], &c->hint[2 * i])) {
      c->info[3] = c->t; c->info[4] = i; c->info[5] = lo; c->info[6] = hi;
      return 2;
    }
  }
  arg[0] = e_lo; arg[1] = e_hi; arg[2] = c->u_lo; arg[3] = c->u_hi;
  arg[4] = c->th_lo; arg[5] = c->th_hi; arg[6] = tab;
  res[0] = dy; res[1] = dy + N_X; res[2] = &bad;
  cdci_bounds(arg, res, iw, w, 0);
  if (bad != 0.0) {
    c->info[3] = c->t;
    for (i = 0; i < N_X; ++i) { c->fail_box[i] = e_lo[i]; c->fail_box[N_X + i] = e_hi[i]; }
    return 1;
  }
  for (i = 0; i < 2 * N_X; ++i) if (!isfinite(dy[i])) { c->info[3] = c->t; return 3; }
  return 0;
}

/* rhs at a stage state; an overflowed stage state is a divergence (3) */
static int stage(ctx_t* c, const double* y, double* dy) {
  for (int i = 0; i < 2 * N_X; ++i) if (!isfinite(y[i])) { c->info[3] = c->t; return 3; }
  return rhs(c, y, dy);
}

static double err_norm(const double* err, const double* y, const double* y_new,
                       double rtol, double atol) {
  double m = 0.0;
  for (int i = 0; i < 2 * N_X; ++i) {
    double s = atol + rtol * fmax(fabs(y[i]), fabs(y_new[i]));
    double r = fabs(err[i]) / s;
    if (r > m || isnan(r)) m = r;
  }
  return m;
}

static double max_scaled(const double* v, const double* scale) {
  double m = 0.0;
  for (int i = 0; i < 2 * N_X; ++i) { double r = fabs(v[i]) / scale[i]; if (r > m) m = r; }
  return m;
}

/* 1 when every interval of the box in (x_lo, x_hi, u_lo, u_hi, th_lo, th_hi) has
   lo <= hi (so none is NaN), as the Python path checks */
static int box_ok(const double* in) {
  const double *u = in + 2 * N_X, *th = u + 2 * N_U;
  int i;
  for (i = 0; i < N_X; ++i) if (!(in[i] <= in[N_X + i])) return 0;
  for (i = 0; i < N_U; ++i) if (!(u[i] <= u[N_U + i])) return 0;
  for (i = 0; i < N_TH; ++i) if (!(th[i] <= th[N_TH + i])) return 0;
  return 1;
}

/* as integrate.first_crossing: the fraction of the way from a to a_new of the first
   breakpoint strictly between them within [LANDING, 1 - LANDING], else 1 */
static double first_crossing(const double* x, cdci_int n, double a, double a_new) {
  if (!(a_new != a)) return 1.0;
  int up = a_new > a;
  cdci_int k = up ? upper_bound(x, n, a) : lower_bound(x, n, a) - 1;
  while (up ? (k < n && x[k] < a_new) : (k >= 0 && x[k] > a_new)) {
    double fraction = (x[k] - a) / (a_new - a);
    if (fraction > 1.0 - LANDING) return 1.0;
    if (fraction >= LANDING) return fraction;
    k += up ? 1 : -1;
  }
  return 1.0;
}

/* as Predictor._crossing: the first breakpoint of a state's table crossed by either
   end of its argument */
static double crossing(const ctx_t* c, const double* y, const double* y_new) {
  double m = 1.0;
  for (int i = 0; i < N_TAB; ++i) {
    const cdci_table* t = &c->tabs[i];
    if (t->kind != 0) continue;
    double a = first_crossing(t->x, t->n, y[t->index], y_new[t->index]);
    double b = first_crossing(t->x, t->n, y[N_X + t->index], y_new[N_X + t->index]);
    if (a < m) m = a;
    if (b < m) m = b;
  }
  return m;
}

/* as integrate.jump_step: a first-order step of size h from y (rates f) across a
   jump of the bound dynamics, over an a-priori box; writes y_new and what the step
   adds to the margin; 0 ok, else the code of a failed evaluation, or 5 (no a-priori
   box: a blow-up) */
static int jump_step(ctx_t* c, const double* y, const double* f, double h, double* y_new,
                     double* add, cdci_int* evaluations) {
  enum { D = 2 * N_X };
  double d[D], wide[D], g[D];
  int i, tries, code, fits = 0;
  for (i = 0; i < D; ++i) d[i] = h * fabs(f[i]);
  for (tries = 0; tries < @JUMP_TRIES@ && !fits; ++tries) {
    for (i = 0; i < N_X; ++i) {
      wide[i] = y[i] - 2.0 * d[i];
      wide[N_X + i] = y[N_X + i] + 2.0 * d[N_X + i];
    }
    code = stage(c, wide, g);
    *evaluations += 1;
    if (code) return code;
    fits = 1;
    for (i = 0; i < D; ++i) {
      double reach = h * fmax(fabs(f[i]), fabs(g[i]));
      if (!(reach <= 2.0 * d[i])) fits = 0;
    }
    if (!fits)
      for (i = 0; i < D; ++i) d[i] = fmax(2.0 * d[i], h * fmax(fabs(f[i]), fabs(g[i])));
  }
  if (!fits) { c->info[3] = c->t; return 5; }
  for (i = 0; i < D; ++i) {
    double rate = i < N_X ? fmin(f[i], g[i]) : fmax(f[i], g[i]);
    y_new[i] = y[i] + h * rate;
    add[i] = h * fabs(g[i] - f[i]) + @ROUNDING@ * (fabs(y_new[i]) + h * fabs(rate));
  }
  return 0;
}

/* in: x_lo, x_hi, u_lo, u_hi, th_lo, th_hi, dom_lo, dom_hi
   out: y (2n; on success the widened, clipped result), margin (2n), info (8),
   fail_box (2n) */
int cdci_propagate(double t0, double t1, const double* in, double* out, const cdci_table* tabs,
                   double rtol, double atol, cdci_int max_steps) {
  enum { D = 2 * N_X };
  double y[D], y_new[D], f[D], k[STAGES + 1][D], tmp[D], err[D], scale[D];
  double* res_y = out;
  double* margin = out + D;
  ctx_t c;
  int i, s, r, code;
  c.u_lo = in + D; c.u_hi = c.u_lo + N_U; c.th_lo = c.u_hi + N_U; c.th_hi = c.th_lo + N_TH;
  c.dom_lo = c.th_hi + N_TH; c.dom_hi = c.dom_lo + N_X;
  for (i = 0; i < 2 * N_TAB; ++i) c.hint[i] = -1;
  c.tabs = tabs; c.info = out + 2 * D; c.fail_box = out + 2 * D + 8; c.t = t0;
  for (i = 0; i < 8; ++i) c.info[i] = 0.0;
  if (!box_ok(in)) return 6;
  for (i = 0; i < D; ++i) { y[i] = in[i]; margin[i] = 0.0; res_y[i] = y[i]; }
  double span = t1 - t0;
  if (span <= 0) return 0;
  for (i = 0; i < D; ++i) if (!isfinite(y[i])) { c.info[3] = t0; return 3; }
  code = rhs(&c, y, f);
  if (code) return code;
  cdci_int evaluations = 2, accepted = 0, rejected = 0;
  /* initial step (Hairer, Norsett & Wanner), as integrate.initial_step */
  double h;
  {
    for (i = 0; i < D; ++i) scale[i] = atol + rtol * fabs(y[i]);
    double d0 = max_scaled(y, scale), d1 = max_scaled(f, scale);
    double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    if (h0 > span) h0 = span;
    for (i = 0; i < D; ++i) tmp[i] = y[i] + h0 * f[i];
    if (rhs(&c, tmp, k[1])) {
      h = h0;
    } else {
      for (i = 0; i < D; ++i) err[i] = k[1][i] - f[i];
      double d2 = max_scaled(err, scale) / h0, dm = d1 > d2 ? d1 : d2, h1;
      if (dm <= 1e-15) h1 = (1e-6 > h0 * 1e-3) ? 1e-6 : h0 * 1e-3;
      else h1 = pow(0.01 / dm, EXPONENT);
      h = 100 * h0;
      if (h1 < h) h = h1;
      if (span < h) h = span;
    }
  }
  double t = t0, min_step = @MIN_STEP_FRACTION@ * span;
  int after_reject = 0, stage_code = 0, have_free = 0, jumps = 0;
  double h_free = 0.0, h_rejected = h, h_good = h, jump_below = @JUMP_FRACTION@ * span;
  while (t < t1) {
    if (accepted + rejected >= max_steps) { c.info[3] = t; code = 4; goto done; }
    int last = (t + h >= t1) || (t1 - (t + h) < min_step);
    if (last) h = t1 - t;
    c.t = t;
    memcpy(k[0], f, sizeof f);
    int failed = 0;
    for (s = 1; s < STAGES && !failed; ++s) {
      for (i = 0; i < D; ++i) {
        double acc = 0.0;
        for (r = 0; r < s; ++r) acc += RK_A[s][r] * k[r][i];
        tmp[i] = y[i] + h * acc;
      }
      code = stage(&c, tmp, k[s]);
      if (code) failed = 1;
    }
    if (!failed) {
      for (i = 0; i < D; ++i) {
        double acc = 0.0;
        for (r = 0; r < STAGES; ++r) acc += RK_B[r] * k[r][i];
        y_new[i] = y[i] + h * acc;
      }
      code = stage(&c, y_new, k[STAGES]);
      if (code) failed = 1;
    }
    if (failed) {
      evaluations += STAGES + 1;
      stage_code = code;
      if (h <= min_step) goto done;
      rejected += 1;
      h *= @FAIL_FACTOR@;
      after_reject = 1;
      continue;
    }
    evaluations += STAGES;
    /* as integrate.local_error: |e5|, or e5^2 / hypot(e5, e3 / 10), per component */
    for (i = 0; i < D; ++i) {
      double acc5 = 0.0, acc3 = 0.0;
      for (r = 0; r <= STAGES; ++r) acc5 += RK_E5[r] * k[r][i];
      double e5 = h * acc5;
      if (!COMBINED_ESTIMATE) { err[i] = fabs(e5); continue; }
      for (r = 0; r <= STAGES; ++r) acc3 += RK_E3[r] * k[r][i];
      double e3 = h * acc3, scale_e = hypot(e5, 0.1 * e3);
      err[i] = scale_e > 0.0 ? fabs(e5) * (fabs(e5) / scale_e) : 0.0;
    }
    double norm = err_norm(err, y, y_new, rtol, atol);
    if (norm <= 1.0 && N_TAB > 0) {
      double fraction = crossing(&c, y, y_new);
      if (fraction < 1.0) {
        /* land just past the kink: a retry, counted as a rejected step */
        rejected += 1;
        if (!have_free) { h_free = h; have_free = 1; }
        h *= fraction * (1.0 + 0.5 * LANDING);
        continue;
      }
    }
    if (norm <= 1.0) {
      t = last ? t1 : t + h;
      /* as integrate.step_margin: the local tolerance plus the update's rounding,
         summed rounding upward */
      for (i = 0; i < D; ++i) {
        double size = 0.0;
        for (r = 0; r < STAGES; ++r) size += fabs(RK_B[r]) * fabs(k[r][i]);
        double tol = atol + rtol * fmax(fabs(y[i]), fabs(y_new[i]));
        double step = tol + @ROUNDING@ * (fabs(y_new[i]) + STAGES * h * size);
        margin[i] = nextafter(margin[i] + step, INFINITY);
        y[i] = y_new[i]; f[i] = k[STAGES][i];
      }
      accepted += 1;
      h_good = h;
      double factor = norm == 0.0 ? @MAX_FACTOR@ : @SAFETY@ * pow(norm, -EXPONENT);
      if (factor < @MIN_FACTOR@) factor = @MIN_FACTOR@;
      if (factor > @MAX_FACTOR@) factor = @MAX_FACTOR@;
      if (after_reject && factor > 1.0) factor = 1.0;
      after_reject = 0;
      if (factor > 1.0) stage_code = 0;
      h *= factor;
      if (have_free) {
        /* after a landing, resume the step the controller had reached */
        if (!(h >= h_free)) h = h_free;
        have_free = 0;
      }
    } else {
      rejected += 1;
      h_rejected = h;
      double factor = @SAFETY@ * pow(norm, -EXPONENT);
      h *= factor > @MIN_FACTOR@ ? factor : @MIN_FACTOR@;
      after_reject = 1;
      if (h < jump_below && stage_code == 0 && jumps < @MAX_JUMPS@) {
        /* as integrate.integrate: straddling a jump of the bound dynamics */
        double h_jump = h_rejected < t1 - t ? h_rejected : t1 - t;
        code = jump_step(&c, y, f, h_jump, y_new, err, &evaluations);
        if (code) goto done;
        jumps += 1;
        accepted += 1;
        t = h_jump >= t1 - t ? t1 : t + h_jump;
        for (i = 0; i < D; ++i) {
          margin[i] = nextafter(margin[i] + err[i], INFINITY);
          y[i] = y_new[i];
        }
        if (t < t1) {
          c.t = t;
          code = stage(&c, y, f);
          evaluations += 1;
          if (code) goto done;
        }
        h = h_good > h_jump ? h_good : h_jump;
        have_free = 0;
        after_reject = 0;
        continue;
      }
    }
    if (t < t1 && h < min_step) {
      /* driven to a negligible step: by failing stages (report why) or a blow-up */
      if (stage_code) { code = stage_code; goto done; }
      c.info[3] = t; code = 5; goto done;
    }
  }
  code = 0;
done:
  for (i = 0; i < D; ++i) res_y[i] = y[i];
  if (code == 0) {
    /* the result: widened by the error margin, rounded outward (integrate.outward),
       clipped to the domain */
    for (i = 0; i < N_X; ++i) {
      double lo = margin[i] == 0.0 ? y[i] : nextafter(y[i] - margin[i], -INFINITY);
      double hi = margin[N_X + i] == 0.0 ? y[N_X + i]
                                         : nextafter(y[N_X + i] + margin[N_X + i], INFINITY);
      res_y[i] = fmin(fmax(lo, c.dom_lo[i]), c.dom_hi[i]);
      res_y[N_X + i] = fmin(fmax(hi, c.dom_lo[i]), c.dom_hi[i]);
    }
  }
  c.info[0] = (double)accepted; c.info[1] = (double)rejected; c.info[2] = (double)evaluations;
  return code;
}

/* cdci_propagate on `rows` boxes: row k reads in + k * in_stride (the layout of
   cdci_propagate's `in`), writes out + k * out_stride and its code to codes[k].
   Each row is exactly one cdci_propagate call (its own steps), so its result is
   bit for bit the single-row result. Returns the number of rows with a nonzero code. */
cdci_int cdci_propagate_batch(cdci_int rows, const double* t0, const double* t1, const double* in,
                              cdci_int in_stride, double* out, cdci_int out_stride,
                              const cdci_table* tabs, double rtol, double atol,
                              cdci_int max_steps, int* codes) {
  cdci_int failed = 0;
  for (cdci_int k = 0; k < rows; ++k) {
    codes[k] = cdci_propagate(t0[k], t1[k], in + k * in_stride, out + k * out_stride, tabs,
                              rtol, atol, max_steps);
    if (codes[k]) failed++;
  }
  return failed;
}

/* the derived readings' inverses, by index (DERIVED order of the module) */
typedef int (*cdci_fn)(const double** arg, double** res, cdci_int* iw, double* w, int mem);
@DERIVED_DECLS@
static const cdci_fn DERIVED_FNS[N1(N_DER)] = {@DERIVED_FNS@};

/* in: x_lo, x_hi, u_lo, u_hi, th_lo, th_hi, y_lo, y_hi; out: lo, hi, undefined flag.
   0 ok, 1 undefined, 2 table out of range, 3 not finite, 4 no such function,
   6 empty or NaN interval in the box */
int cdci_derived(cdci_int which, const double* in, double* out, const cdci_table* tabs) {
  double tab[N1(8 * N_TAB)];
  const double* arg[N1(DER_SZ_ARG)];
  double* res[N1(DER_SZ_RES)];
  cdci_int iw[N1(DER_SZ_IW)];
  double w[N1(DER_SZ_W)];
  const double *x_lo = in, *x_hi = in + N_X, *u_lo = in + 2 * N_X, *u_hi = u_lo + N_U;
  const double *th_lo = u_hi + N_U, *th_hi = th_lo + N_TH, *y = th_hi + N_TH;
  int i;
  if (which < 0 || which >= N_DER || DERIVED_FNS[which] == 0) return 4;
  if (!box_ok(in)) return 6;
  for (i = 0; i < N_TAB; ++i) {
    const cdci_table* t = &tabs[i];
    double lo = t->kind == 0 ? x_lo[t->index] : u_lo[t->index];
    double hi = t->kind == 0 ? x_hi[t->index] : u_hi[t->index];
    cdci_int hint[2] = {-1, -1};
    if (query(t, lo, hi, &tab[8 * i], hint)) return 2;
  }
  arg[0] = x_lo; arg[1] = x_hi; arg[2] = u_lo; arg[3] = u_hi; arg[4] = th_lo; arg[5] = th_hi;
  arg[6] = y; arg[7] = y + 1; arg[8] = tab;
  res[0] = out; res[1] = out + 1; res[2] = out + 2;
  DERIVED_FNS[which](arg, res, iw, w, 0);
  if (out[2] != 0.0) return 1;
  if (!isfinite(out[0]) || !isfinite(out[1])) return 3;
  return 0;
}

/* cdci_derived on `rows` inputs: row k reads in + k * in_stride (the layout of
   cdci_derived's `in`), writes out + 3 k and its code to codes[k] (each row
   exactly one cdci_derived call). Returns the number of rows with a nonzero code. */
cdci_int cdci_derived_batch(cdci_int which, cdci_int rows, const double* in, cdci_int in_stride,
                            double* out, const cdci_table* tabs, int* codes) {
  cdci_int failed = 0;
  for (cdci_int k = 0; k < rows; ++k) {
    codes[k] = cdci_derived(which, in + k * in_stride, out + 3 * k, tabs);
    if (codes[k]) failed++;
  }
  return failed;
}
"""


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
        with self._domain_set(domain):
            code = self._fn(
                t0, t1, self._in_address, self._out_address, tables_address, rtol, atol, max_steps
            )
        return code, self._out[: 2 * self.n].copy()

    @contextlib.contextmanager
    def _domain_set(self, domain: np.ndarray | None) -> Iterator[None]:
        """The driver's domain (2n: lo, hi) is ``domain`` inside the block (None: the model's)."""
        if domain is None:
            yield
            return
        tail = self._in[self._in.size - 2 * self.n :]
        tail[:] = domain
        try:
            yield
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
        with self._domain_set(domain):
            code = self._fn(
                t0, t1, self._in_address, self._out_address, tables_address, rtol, atol, max_steps
            )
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
    ``(op, slot, a, b)`` per instruction (see :data:`TAPE_INTERPRETER`),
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


def _tape_source() -> str:
    """The interpreter's C source, its cases from :data:`TAPE_OPS`."""
    import casadi as ca

    cases = []
    for name, statement in TAPE_OPS.items():
        body = statement.replace("X", "w[p[2]]").replace("Y", "w[p[3]]")
        cases.append(f"      case {getattr(ca, name)}: {body} break;")
    return TAPE_INTERPRETER.replace("@TAPE_CASES@", "\n".join(cases))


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


def _publish(tmp_lib: Path, lib_path: Path) -> None:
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
    import casadi as ca

    if not getattr(module, "COMPILABLE", False):
        return None
    cc = compiler()
    if cc is None:
        _say_no_compiler()
        return None
    n, m, q = len(module.STATES), len(module.INPUTS), len(module.PARAMETERS)
    driver = _driver_source(rk.tableau_for(module.TABLES))
    key = hashlib.sha256()
    kernels = Path(interval_ops.__file__).read_bytes()  # CasadiOps shapes the Function
    from cdci_gen.runtime import tape as recorder  # shapes a recorded tape

    recipe = f"{_CFLAGS} {_UNIT_CFLAGS} units>{UNITS_THRESHOLD} tape>{TAPE_THRESHOLD} "
    recipe += f"unit {units_module.UNIT_SIZE} file {units_module.FILE_SIZE} "
    recipe += _tape_source()
    recipe += Path(recorder.__file__).read_text(encoding="utf-8")
    recipe += Path(units_module.__file__).read_text(encoding="utf-8")  # the units' C
    for part in (source, kernels, driver.encode(), recipe.encode(), cc[1].encode(),
                 ca.__version__.encode()):
        key.update(hashlib.sha256(part).digest())
    digest = key.hexdigest()
    directory = cache_dir()
    lib_path = directory / f"{module.MODEL}-{digest[:32]}.so"
    library = load_verified(lib_path)
    if library is None:
        try:
            bounds = _bounds_to_build(module)
        except GenerationError as err:
            log.info("bounds are not compilable (%s): propagate runs the Python integrator", err)
            return None
        directory.mkdir(parents=True, exist_ok=True)
        clean_stale_builds(directory)
        prefix = f"{_BUILD_PREFIX}{os.getpid()}-"
        with tempfile.TemporaryDirectory(dir=directory, prefix=prefix) as tmp:
            work = Path(tmp)
            _write_sources(module, bounds, driver, work)
            run_compiler(
                _stages(cc[0], _unit_files(bounds)), work, build_timeout(),
                f"compiling the bounds of model '{module.MODEL}'",
            )
            _publish(work / "lib.so", lib_path)
        library = ctypes.CDLL(str(lib_path))
    domain = np.array(module.STATE_DOMAIN, dtype=np.float64).reshape(n, 2)
    return CompiledPropagator(
        library, n, m, q, (domain[:, 0], domain[:, 1]), len(getattr(module, "DERIVED", {}))
    )


def _bounds_to_build(module: ModuleType) -> Any:
    """The bounds as built: a CasADi Function (code generated) up to
    :data:`UNITS_THRESHOLD` instructions, else :class:`~cdci_gen.runtime.units.Units`
    up to :data:`TAPE_THRESHOLD`, else a tape ``(code, constants, slots)``.

    The tape (which the units are written from) is recorded without CasADi
    (:mod:`cdci_gen.runtime.tape`, fast for large models); where the
    recorder cannot follow the kernels, the CasADi Function is built and its
    algorithm taped.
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
    return function


def _large_bounds(module: ModuleType, recorded: tuple[np.ndarray, np.ndarray, int]) -> Any:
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
        return recorded
    codes = {name: getattr(ca, name) for name in TAPE_OPS}
    split = units_module.split(code, constants, slots, TAPE_OPS, codes, UNITS_PRELUDE)
    log.info(
        "model '%s': %d instructions, above %d: compiled in %d units (%d files)",
        module.MODEL, length, UNITS_THRESHOLD, len(split.sizes), len(split.files),
    )
    return split


def _unit_files(bounds: Any) -> list[str]:
    """The stems of the unit files of a build (none unless built in units)."""
    if isinstance(bounds, units_module.Units):
        return [f"cdci_units_{j}" for j in range(len(bounds.files))]
    return []


def _write_sources(module: ModuleType, bounds: Any, driver: str, work: Path) -> None:
    """Write the C sources of a build into ``work``: the CasADi-generated
    functions, the driver and, for a tape, its instructions."""
    import casadi as ca

    derived = _derived_functions(module)
    compiled = [f for f in derived if f is not None]
    taped = isinstance(bounds, tuple)
    in_units = isinstance(bounds, units_module.Units)
    generator = ca.CodeGenerator("cdci_bounds_gen.c", {"with_header": False})
    for f in compiled if taped or in_units else [bounds, *compiled]:
        generator.add(f)
    generator.generate(str(work) + os.sep)
    generated = work / "cdci_bounds_gen.c"
    generated.write_text(FMIN_FMAX + generated.read_text())
    sizes = {
        "N_X": len(module.STATES),
        "N_U": len(module.INPUTS),
        "N_TH": len(module.PARAMETERS),
        "N_TAB": len(module.TABLES),
        "N_DER": len(derived),
    }
    if taped:
        code, constants, slots = bounds
        code.tofile(work / "cdci_tape_code.bin")
        constants.tofile(work / "cdci_tape_const.bin")
        sizes.update(SZ_ARG=7, SZ_RES=3, SZ_IW=0, SZ_W=slots, TAPE_LENGTH=code.shape[0])
    elif in_units:
        for stem, text in zip(_unit_files(bounds), bounds.files, strict=True):
            (work / f"{stem}.c").write_text(text)
        sizes.update(SZ_ARG=7, SZ_RES=3, SZ_IW=0, SZ_W=bounds.slots)
    else:
        sizes.update(
            SZ_ARG=bounds.sz_arg(), SZ_RES=bounds.sz_res(), SZ_IW=bounds.sz_iw(),
            SZ_W=bounds.sz_w(),
        )
    for size in ("sz_arg", "sz_res", "sz_iw", "sz_w"):
        largest = max((getattr(f, size)() for f in compiled), default=0)
        sizes[f"DER_{size.upper()}"] = largest
    header = "".join(f"#define {k} {v}\n" for k, v in sizes.items())
    declarations = "".join(
        f"int {f.name()}(const double** arg, double** res, cdci_int* iw, double* w, int mem);\n"
        for f in compiled
    )
    table = ", ".join("0" if f is None else f.name() for f in derived) or "0"
    text = (
        driver.replace(
            "@TAPE@", _tape_source() if taped else bounds.dispatcher if in_units else ""
        )
        .replace("@DERIVED_DECLS@", declarations)
        .replace("@DERIVED_FNS@", table)
    )
    (work / "cdci_driver.c").write_text(header + text)


def _stages(cc: str, unit_files: list[str]) -> list[list[list[str]]]:
    """The build: every source (the CasADi-generated one, the driver, the
    unit files) compiled to objects at once, then linked. Paths are relative
    to the build folder (odd cache paths stay out of the commands and of
    ``.incbin``)."""
    sources = ("cdci_bounds_gen", "cdci_driver", *unit_files)
    objects = [
        [cc, *(_UNIT_CFLAGS if stem in unit_files else _CFLAGS), "-c", "-o", f"{stem}.o",
         f"{stem}.c"]
        for stem in sources
    ]
    link = [cc, "-shared", "-o", "lib.so", *(f"{stem}.o" for stem in sources), "-lm"]
    return [objects, [link]]
