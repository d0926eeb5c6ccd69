/* The validated mode's compiled path: one verified Taylor-model step of a
 * bound ODE whose bounds are an instruction tape (cdci_gen/runtime/validated_tape.py
 * records it; the semantics are those of cdci_gen/runtime/validated.py, which
 * the docstrings there state and this file follows operation by operation).
 *
 * A Taylor model over a step tau in [0, h] is sum_k [lo_k, hi_k] tau^k,
 * k <= K. Every coefficient operation rounds outward (nextafter); sums of
 * several terms carry the recursive summation bound n 2u sum |x|. A slot
 * is a *point* when its value is known to be an exact float: a parameter,
 * an input, a constant, or an operation on points whose float result is
 * the exact real one (point_value: TwoSum for sums, fma for products,
 * quotients and square roots, the exact cases of the functions). Any other
 * operation on points gives a constant model holding the real result (one
 * ulp either side of a correctly rounded operation, libm's error of a
 * function). Nothing relies on the generator's paddings: every slot holds
 * the real-arithmetic value of the tape on whatever values its operands
 * hold (tests/test_validated.py: a rate that rounds to 0 in floats).
 *
 * A condition is a model whose value is 0 (false) or nonzero (true): it is
 * certain where its range excludes 0, possible unless its range is {0};
 * comparisons of models are decided on the range of the difference and give
 * [certain, possible] in {0, 1}. An if-else whose condition is undecided is
 * the coefficient-wise hull of both sides (min/max: their lower/upper
 * edges). NaN never becomes a finite bound: it propagates, and a NaN
 * comparison is undecided.
 *
 * Speed without loss: an exact result is not rounded (0 + 0, a product with a
 * factor 0, TwoSum-exact sums), so constants' zero terms stay 0 rather than
 * subnormals (whose arithmetic is ~100 times slower on x86); the whole step
 * controller runs here (cdci_tm_propagate); a step after a verified one starts
 * its Picard iterations from that step's polynomial; a step first checks a guess,
 * the Picard iterations on float polynomials (fp_guess), which usually verifies in
 * one evaluation on Taylor models.
 */
#include <math.h>
#include <float.h>
#include <string.h>
#include "cdci_round.h"

#ifndef K
#define K 4
#endif
#define NC (K + 1)
#define NP (2 * K + 2)

/* pt: the value is the exact float lo[0]; vid (set by the tape's loop only): nonzero
 * when the value is a known function of points, equal vids meaning equal reals */
typedef struct { double lo[NC], hi[NC]; int pt; long long vid; } tm;
typedef struct { double l, h; } iv;

static const double U = 1.1102230246251565e-16; /* 2^-53 */
static const double TINY = 4.9406564584124654e-324;
static const double REL_LIBM = 3.552713678800501e-15; /* 2^-48 */

/* the step's h^j rounded up and down: per thread (ctypes releases the GIL) */
static _Thread_local double hup[NP], hdn[NP];

/* nextafter(x, -+inf), inline (cdci_round.h, shared with the propagate driver) */
static inline double dn(double x) { return cdci_dn(x); }
static inline double up(double x) { return cdci_up(x); }

/* x + y rounded down / up: the float sum itself where TwoSum shows it is on the
 * right side of the exact one (an exact sum is not widened), else one float out */
static inline double add_dn(double x, double y) {
  double s = x + y, bb = s - x, e = (x - (s - bb)) + (y - bb);
  return isfinite(s) && e >= 0 ? s : dn(s);
}

static inline double add_up(double x, double y) {
  double s = x + y, bb = s - x, e = (x - (s - bb)) + (y - bb);
  return isfinite(s) && e <= 0 ? s : up(s);
}

static double mn(double a, double b) { return (a < b || a != a) ? a : b; }
static double mx(double a, double b) { return (a > b || a != a) ? a : b; }

/* 0 * inf counts as 0; a NaN operand stays NaN */
static double prod(double a, double b) {
  double p = a * b;
  if (p != p && a == a && b == b) return 0.0;
  return p;
}

/* a b rounded down / up: exact (no rounding) where a factor is 0 */
static inline double mul_dn(double a, double b) {
  double p = prod(a, b);
  return a == 0 || b == 0 ? p : dn(p);
}

static inline double mul_up(double a, double b) {
  double p = prod(a, b);
  return a == 0 || b == 0 ? p : up(p);
}

static double sum_dn(const double *v, int n) {
  double s = 0.0, e = 0.0;
  if (n == 1) return v[0] == INFINITY ? DBL_MAX : v[0]; /* no rounding */
  for (int i = 0; i < n; ++i) { s += v[i]; e += fabs(v[i]); }
  if (!isfinite(s)) return s == INFINITY ? DBL_MAX : s;
  if (e == 0) return s;  /* every term 0: exact */
  return dn(s - n * 2 * U * e);
}

static double sum_up(const double *v, int n) {
  double s = 0.0, e = 0.0;
  if (n == 1) return v[0] == -INFINITY ? -DBL_MAX : v[0];
  for (int i = 0; i < n; ++i) { s += v[i]; e += fabs(v[i]); }
  if (!isfinite(s)) return s == -INFINITY ? -DBL_MAX : s;
  if (e == 0) return s;  /* every term 0: exact */
  return up(s + n * 2 * U * e);
}

/* The step's length, and the earliest time up to which a decision this step could
 * not take over [0, h] holds (a kink: a min/max or a comparison switching, a table's
 * argument reaching a breakpoint, ...): the step controller's landing point. A
 * heuristic only: where a step ends decides nothing about its enclosure. */
static _Thread_local double step_h, kink_at;

static void set_h(double h) {
  double p = 1.0;
  step_h = h;
  kink_at = INFINITY;
  for (int j = 0; j < NP; ++j) {
    /* h^j carries at most j roundings: widened by a relative (j + 1) 2^-52 */
    hup[j] = up(p * (1.0 + (j + 1) * 2 * U));
    hdn[j] = dn(p * (1.0 - (j + 1) * 2 * U));
    p *= h;
  }
}

/* -- construction ---------------------------------------------------------- */
static void tm_const(tm *r, double lo, double hi) {
  memset(r, 0, sizeof *r);
  r->lo[0] = lo;
  r->hi[0] = hi;
  r->pt = 0;
}

static void tm_point(tm *r, double v) {
  tm_const(r, v, v);
  r->pt = 1;
}

static void tm_nan(tm *r) { tm_const(r, NAN, NAN); }

static int tm_finite(const tm *x) {
  for (int k = 0; k < NC; ++k)
    if (!isfinite(x->lo[k]) || !isfinite(x->hi[k])) return 0;
  return 1;
}

static int tm_isnan(const tm *x) {
  for (int k = 0; k < NC; ++k)
    if (x->lo[k] != x->lo[k] || x->hi[k] != x->hi[k]) return 1;
  return 0;
}

static inline int tm_is_const(const tm *x) {
  for (int k = 1; k < NC; ++k)
    if (x->lo[k] != 0.0 || x->hi[k] != 0.0) return 0;
  return 1;
}

/* -- evaluation -------------------------------------------------------------- */
static void tm_range(const tm *x, double *lo, double *hi) {
  double low[NC], high[NC];
  int a = 1, b = 1;
  if (tm_is_const(x)) {
    /* the loop below with no term: the constant's ends (one-term sums) */
    *lo = x->lo[0] == INFINITY ? DBL_MAX : x->lo[0];
    *hi = x->hi[0] == -INFINITY ? -DBL_MAX : x->hi[0];
    return;
  }
  low[0] = x->lo[0];
  high[0] = x->hi[0];
  for (int k = 1; k < NC; ++k) {
    double p = x->lo[k] * hup[k], q = x->hi[k] * hup[k];
    /* by the coefficient's sign: a product underflowing to -0 still counts */
    if (x->lo[k] < 0 || p != p) low[a++] = dn(p);
    if (x->hi[k] > 0 || q != q) high[b++] = up(q);
  }
  *lo = sum_dn(low, a);
  *hi = sum_up(high, b);
  /* and Horner's scheme over tau in [0, h]: c_0 + [0, h] (c_1 + [0, h] (...)), where
   * terms of both signs cancel (a - b at a tie: [-e, e] - tau + tau^2 / 2); the
   * intersection of the two enclosures (a NaN keeps the sum's NaN) */
  double al = x->lo[K], ah = x->hi[K];
  for (int k = K - 1; k >= 0; --k) {
    al = add_dn(x->lo[k], al < 0 ? mul_dn(al, hup[1]) : 0.0);
    ah = add_up(x->hi[k], ah > 0 ? mul_up(ah, hup[1]) : 0.0);
  }
  if (al > *lo) *lo = al;
  if (ah < *hi) *hi = ah;
}

/* whether x keeps the sign of its constant term (positive or not) over [0, t] (Horner) */
static int keeps_sign(const tm *x, double t, int positive) {
  double tu = up(t), a = positive ? x->lo[K] : x->hi[K];
  for (int k = K - 1; k >= 0; --k) {
    if (positive) a = add_dn(x->lo[k], a < 0 ? mul_dn(a, tu) : 0.0);
    else a = add_up(x->hi[k], a > 0 ? mul_up(a, tu) : 0.0);
  }
  return positive ? a > 0 : a < 0;
}

/* d, whose range over the step is [rl, rh], changes sign somewhere over it: where it reaches beyond 2^-44 (1 + scale)
 * on either side of 0 (a kink that costs width, not rounding noise about a tie) and
 * starts off 0 (by that, by 2^-20 of its swing and by its width), the time up to which it provably keeps its sign
 * (bisection over [0, h], to 2^-40 of it), the earliest such time of the step kept */
static void note_kink_in(const tm *d, double scale, double rl, double rh) {
  int positive;
  double floor_ = 0x1p-44 * (1.0 + fabs(scale));
  if (!(-rl > floor_ && rh > floor_)) return;
  /* a start within 2^-20 of the swing, or within its own width, is a tie too: there
   * the enclosure's edges, not d, cross first, and landings would not reach d's
   * switch (steps of ever less) */
  double start = mx(mx(floor_, 0x1p-20 * mx(-rl, rh)), d->hi[0] - d->lo[0]);
  if (d->lo[0] > start) positive = 1;
  else if (d->hi[0] < -start) positive = 0;
  else return;  /* a tie at the start: no landing point */
  double lo = 0.0, hi = step_h;
  if (!(hi > 0) || !(kink_at > 0) || keeps_sign(d, kink_at < hi ? kink_at : hi, positive)) return;
  for (int i = 0; i < 40; ++i) {
    double mid = 0.5 * lo + 0.5 * hi;
    if (!(mid > lo && mid < hi)) break;
    if (keeps_sign(d, mid, positive)) lo = mid; else hi = mid;
  }
  if (lo > 0 && lo < kink_at) kink_at = lo;
}

/* note_kink_in with d's range over the step computed here */
static void note_kink(const tm *d, double scale) {
  double rl, rh;
  tm_range(d, &rl, &rh);
  note_kink_in(d, scale, rl, rh);
}

static void tm_at_end(const tm *x, double *lo, double *hi) {
  double low[NC], high[NC];
  for (int k = 0; k < NC; ++k) {
    low[k] = mul_dn(x->lo[k], x->lo[k] >= 0 ? hdn[k] : hup[k]);
    high[k] = mul_up(x->hi[k], x->hi[k] >= 0 ? hup[k] : hdn[k]);
  }
  *lo = sum_dn(low, NC);
  *hi = sum_up(high, NC);
}

/* -- arithmetic ---------------------------------------------------------------- */
static void tm_add(tm *r, const tm *a, const tm *b) {
  if (tm_is_const(a) && tm_is_const(b)) {
    /* two constants: the loop below, whose other terms are 0 + 0 */
    double lo = add_dn(a->lo[0], b->lo[0]), hi = add_up(a->hi[0], b->hi[0]);
    tm_const(r, lo, hi);
    return;
  }
  if (tm_is_const(a) && a->lo[0] == a->hi[0]) { const tm *t = a; a = b; b = t; }
  if (tm_is_const(b) && b->lo[0] == b->hi[0]) {
    /* a point: only the constant term moves (the others are exact) */
    double c = b->lo[0];
    *r = *a;
    r->lo[0] = add_dn(a->lo[0], c);
    r->hi[0] = add_up(a->hi[0], c);
    r->pt = 0;
    return;
  }
  for (int k = 0; k < NC; ++k) {
    /* an exact sum (0 + 0: a constant model's zero terms) is not widened */
    r->lo[k] = add_dn(a->lo[k], b->lo[k]);
    r->hi[k] = add_up(a->hi[k], b->hi[k]);
  }
  r->pt = 0;
}

static void tm_neg(tm *r, const tm *a) {
  for (int k = 0; k < NC; ++k) {
    double l = a->lo[k];
    r->lo[k] = -a->hi[k];
    r->hi[k] = -l;
  }
  r->pt = a->pt;
}

static void tm_sub(tm *r, const tm *a, const tm *b) {
  tm nb;
  tm_neg(&nb, b);
  tm_add(r, a, &nb);
}

static void tm_addc(tm *r, const tm *a, double c) {
  *r = *a;
  r->lo[0] = add_dn(a->lo[0], c);
  r->hi[0] = add_up(a->hi[0], c);
  r->pt = 0;
}


static inline void iprod(double al, double ah, double bl, double bh, double *lo, double *hi);

static void tm_scale(tm *r, const tm *a, double cl, double ch) {
  for (int k = 0; k < NC; ++k) {
    double l, h;
    if (a->lo[k] == 0.0 && a->hi[k] == 0.0 && cl == cl && ch == ch) {
      r->lo[k] = r->hi[k] = 0.0;  /* 0 times a number, inf included, is 0: exact */
      continue;
    }
    iprod(a->lo[k], a->hi[k], cl, ch, &l, &h);
    r->lo[k] = l;
    r->hi[k] = h;
  }
  r->pt = 0;
}

/* degrees above K folded into K: c tau^d in (c [0, h^(d-K)]) tau^K */
static void fold(tm *r, const double *slo, const double *shi, int size) {
  double el[NP], eh[NP];
  int n = 1;
  for (int k = 0; k < NC; ++k) {
    r->lo[k] = slo[k];
    r->hi[k] = shi[k];
  }
  el[0] = slo[K];
  eh[0] = shi[K];
  for (int d = K + 1; d < size; ++d, ++n) {
    el[n] = mn(0.0, mul_dn(slo[d], hup[d - K]));
    eh[n] = mx(0.0, mul_up(shi[d], hup[d - K]));
  }
  if (n > 1) {
    r->lo[K] = sum_dn(el, n);
    r->hi[K] = sum_up(eh, n);
  }
  r->pt = 0;
}

/* the highest degree with a nonzero coefficient (0 for a constant) */
static int top(const tm *x) {
  for (int k = K; k > 0; --k)
    if (x->lo[k] != 0.0 || x->hi[k] != 0.0) return k;
  return 0;
}


/* [al, ah] [bl, bh] rounded outward: the ends of the products of the ends, each
 * rounded (a product with a factor 0 is exact, so constants' zero terms stay 0) */
static inline void iprod(double al, double ah, double bl, double bh, double *lo, double *hi) {
  /* by the signs: the two products that are the ends */
  if (al >= 0 && bl >= 0) { *lo = mul_dn(al, bl); *hi = mul_up(ah, bh); return; }
  if (ah <= 0 && bh <= 0) { *lo = mul_dn(ah, bh); *hi = mul_up(al, bl); return; }
  if (al >= 0 && bh <= 0) { *lo = mul_dn(ah, bl); *hi = mul_up(al, bh); return; }
  if (ah <= 0 && bl >= 0) { *lo = mul_dn(al, bh); *hi = mul_up(ah, bl); return; }
  *lo = mn(mn(mul_dn(al, bl), mul_dn(al, bh)), mn(mul_dn(ah, bl), mul_dn(ah, bh)));
  *hi = mx(mx(mul_up(al, bl), mul_up(al, bh)), mx(mul_up(ah, bl), mul_up(ah, bh)));
}

static void tm_mul(tm *r, const tm *a, const tm *b) {
  int da = top(a), db = top(b);
  if (db == 0) { tm_scale(r, a, b->lo[0], b->hi[0]); return; }
  if (da == 0) { tm_scale(r, b, a->lo[0], a->hi[0]); return; }
  double slo[2 * K + 1] = {0}, shi[2 * K + 1] = {0}, elo[2 * K + 1] = {0},
         ehi[2 * K + 1] = {0}, cnt[2 * K + 1] = {0};
  for (int i = 0; i <= da; ++i)
    for (int j = 0; j <= db; ++j) {
      double l, h;
      iprod(a->lo[i], a->hi[i], b->lo[j], b->hi[j], &l, &h);
      slo[i + j] += l;
      shi[i + j] += h;
      elo[i + j] += fabs(l);
      ehi[i + j] += fabs(h);
      cnt[i + j] += 1.0;
    }
  int size = da + db + 1;
  for (int d = 0; d < size; ++d) {
    /* several terms: the summation bound (none where every term is 0: exact) */
    if (cnt[d] > 1 && elo[d] != 0) slo[d] = dn(slo[d] - cnt[d] * 2 * U * elo[d]);
    if (cnt[d] > 1 && ehi[d] != 0) shi[d] = up(shi[d] + cnt[d] * 2 * U * ehi[d]);
  }
  fold(r, slo, shi, size > NC ? size : NC);
}

static void tm_hull(tm *r, const tm *a, const tm *b) {
  for (int k = 0; k < NC; ++k) {
    r->lo[k] = mn(a->lo[k], b->lo[k]);
    r->hi[k] = mx(a->hi[k], b->hi[k]);
  }
  r->pt = 0;
}

/* a measure of a model's width over the step (to choose between two enclosures) */
static double spread(const tm *x) {
  double w = 0.0;
  for (int k = 0; k < NC; ++k) w += (x->hi[k] - x->lo[k]) * hup[k];
  return w;
}

/* min(a, b) undecided over the step, d = a - b in [lo, hi] (lo < 0 < hi), two ways:
 * the edges (the lower edges' minimum, the upper edge of the one whose constant term is
 * lower), or smooth: min(a, b) = a - max(0, d) in a - [0, hi], = b - max(0, -d) in
 * b - [0, -lo], the one of a tie (a and b equal at the start, d small) keeping the
 * order of the model; the narrower of the two (both enclose). */
static void tm_min(tm *r, const tm *a, const tm *b) {
  tm d;
  double lo, hi;
  tm_sub(&d, a, b);
  tm_range(&d, &lo, &hi);
  if (hi <= 0) { *r = *a; r->pt = 0; return; }
  if (lo >= 0) { *r = *b; r->pt = 0; return; }
  if (tm_isnan(a) || tm_isnan(b)) { tm_nan(r); return; }
  const tm *upper = a->hi[0] <= b->hi[0] ? a : b;
  tm out, smooth;
  for (int k = 0; k < NC; ++k) {
    out.lo[k] = mn(a->lo[k], b->lo[k]);
    out.hi[k] = upper->hi[k];
  }
  out.pt = 0;
  smooth = hi <= -lo ? *a : *b;
  smooth.lo[0] = add_dn(smooth.lo[0], hi <= -lo ? -hi : lo);
  smooth.pt = 0;
  /* either way a kink where d starts off 0: the controller's landing point */
  note_kink_in(&d, mx(fabs(a->lo[0]), fabs(b->lo[0])), lo, hi);
  *r = isfinite(smooth.lo[0]) && spread(&smooth) < spread(&out) ? smooth : out;
}

/* max(a, b) likewise: = a + max(0, -d) in a + [0, -lo], = b + max(0, d) in b + [0, hi] */
static void tm_max(tm *r, const tm *a, const tm *b) {
  tm d;
  double lo, hi;
  tm_sub(&d, a, b);
  tm_range(&d, &lo, &hi);
  if (lo >= 0) { *r = *a; r->pt = 0; return; }
  if (hi <= 0) { *r = *b; r->pt = 0; return; }
  if (tm_isnan(a) || tm_isnan(b)) { tm_nan(r); return; }
  const tm *lower = a->lo[0] >= b->lo[0] ? a : b;
  tm out, smooth;
  for (int k = 0; k < NC; ++k) {
    out.lo[k] = lower->lo[k];
    out.hi[k] = mx(a->hi[k], b->hi[k]);
  }
  out.pt = 0;
  smooth = -lo <= hi ? *a : *b;
  smooth.hi[0] = add_up(smooth.hi[0], -lo <= hi ? -lo : hi);
  smooth.pt = 0;
  /* either way a kink where d starts off 0: the controller's landing point */
  note_kink_in(&d, mx(fabs(a->lo[0]), fabs(b->lo[0])), lo, hi);
  *r = isfinite(smooth.hi[0]) && spread(&smooth) < spread(&out) ? smooth : out;
}

/* -- intervals (outward rounded) ------------------------------------------------ */
static iv ivp(double l, double h) { iv r = {l, h}; return r; }
static iv i_add(iv a, iv b) { return ivp(dn(a.l + b.l), up(a.h + b.h)); }
static iv i_neg(iv a) { return ivp(-a.h, -a.l); }
static iv i_mul(iv a, iv b) {
  double p0 = prod(a.l, b.l), p1 = prod(a.l, b.h), p2 = prod(a.h, b.l), p3 = prod(a.h, b.h);
  return ivp(dn(mn(mn(p0, p1), mn(p2, p3))), up(mx(mx(p0, p1), mx(p2, p3))));
}
static iv i_sq(iv a) {
  iv r = i_mul(a, a);
  if (a.l <= 0 && a.h >= 0) r.l = 0.0;
  else if (r.l < 0) r.l = 0.0;
  return r;
}
static iv i_div(iv a, iv b) {
  if (!(b.l > 0 || b.h < 0)) return ivp(NAN, NAN);
  double p0 = a.l / b.l, p1 = a.l / b.h, p2 = a.h / b.l, p3 = a.h / b.h;
  return ivp(dn(mn(mn(p0, p1), mn(p2, p3))), up(mx(mx(p0, p1), mx(p2, p3))));
}
static iv i_c(double c) { return ivp(c, c); }
static int i_ok(iv a) { return isfinite(a.l) && isfinite(a.h) && a.l <= a.h; }

/* a libm value widened by libm's error: relative 2^-48 and a subnormal */
static double wl(double v) { return dn(v - fabs(v) * REL_LIBM - TINY); }
static double wh(double v) { return up(v + fabs(v) * REL_LIBM + TINY); }

/* sin / cos over r: 1-Lipschitz about the midpoint, clamped to [-1, 1] */
static iv i_trig(iv r, int cosine) {
  if (!(isfinite(r.l) && isfinite(r.h)) || !(r.h - r.l < 6.0)) return ivp(-1.0, 1.0);
  double m = 0.5 * r.l + 0.5 * r.h;
  double d = up(mx(up(m - r.l), up(r.h - m)));
  double v = cosine ? cos(m) : sin(m);
  return ivp(mx(-1.0, dn(wl(v) - d)), mn(1.0, up(wh(v) + d)));
}

static iv i_exp(iv r) { return ivp(mx(0.0, wl(exp(r.l))), wh(exp(r.h))); }
static iv i_log(iv r) {
  if (!(r.l > 0)) return ivp(NAN, NAN);
  return ivp(wl(log(r.l)), wh(log(r.h)));
}
static iv i_sqrt(iv r) {
  if (!(r.l >= 0)) return ivp(NAN, NAN);
  return ivp(mx(0.0, wl(sqrt(r.l))), wh(sqrt(r.h)));
}
static iv i_atan(iv r) { return ivp(wl(atan(r.l)), wh(atan(r.h))); }
/* tan on the principal branch only (elsewhere NaN: the step fails) */
static iv i_tan(iv r) {
  if (!(r.l > -1.5707963267 && r.h < 1.5707963267)) return ivp(NAN, NAN);
  return ivp(wl(tan(r.l)), wh(tan(r.h)));
}
/* x^p for x > 0 (x >= 0 when p > 0): monotone */
static iv i_pow(iv r, double p) {
  if (!(r.l > 0 || (r.l >= 0 && p > 0))) return ivp(NAN, NAN);
  if (p >= 0) return ivp(mx(0.0, wl(pow(r.l, p))), wh(pow(r.h, p)));
  return ivp(mx(0.0, wl(pow(r.h, p))), wh(pow(r.l, p)));
}

static double fact(int j) { double f = 1.0; for (int i = 2; i <= j; ++i) f *= i; return f; }

/* -- series: out[j] encloses f^(j)(x)/j! over x, j <= k; 0 when not finite ------ */
enum { F_SIN, F_COS, F_EXP, F_LOG, F_SQRT, F_POW, F_ATAN, F_TAN, F_RECIP };

static int series(int f, iv x, int k, double p, iv *out) {
  switch (f) {
    case F_SIN:
    case F_COS: {
      iv s = i_trig(x, 0), c = i_trig(x, 1);
      iv cyc[4];
      if (f == F_COS) { cyc[0] = c; cyc[1] = i_neg(s); cyc[2] = i_neg(c); cyc[3] = s; }
      else { cyc[0] = s; cyc[1] = c; cyc[2] = i_neg(s); cyc[3] = i_neg(c); }
      for (int j = 0; j <= k; ++j) out[j] = i_div(cyc[j % 4], i_c(fact(j)));
      break;
    }
    case F_EXP: {
      iv e = i_exp(x);
      for (int j = 0; j <= k; ++j) out[j] = i_div(e, i_c(fact(j)));
      break;
    }
    case F_LOG: {
      if (!(x.l > 0)) return 0;
      out[0] = i_log(x);
      iv pw = i_c(1.0);
      for (int j = 1; j <= k; ++j) {
        pw = i_mul(pw, x);
        out[j] = i_div(i_c(j % 2 ? 1.0 : -1.0), i_mul(i_c(j), pw));
      }
      break;
    }
    case F_SQRT:
    case F_POW: {
      if (!(x.l > 0)) return 0;
      double q = f == F_SQRT ? 0.5 : p;
      iv value = f == F_SQRT ? i_sqrt(x) : i_pow(x, q);
      iv binom = i_c(1.0), power = value;
      out[0] = value;
      for (int j = 1; j <= k; ++j) {
        /* binom(q, j) = binom(q, j - 1) (q - j + 1) / j */
        iv factor = ivp(dn(q - (j - 1)), up(q - (j - 1)));
        binom = i_div(i_mul(binom, factor), i_c(j));
        power = i_div(power, x);
        out[j] = i_mul(binom, power);
      }
      break;
    }
    case F_RECIP: {
      if (!(x.l > 0 || x.h < 0)) return 0;
      out[0] = i_div(i_c(1.0), x);
      for (int j = 1; j <= k; ++j) out[j] = i_div(i_neg(out[j - 1]), x);
      break;
    }
    case F_ATAN: {
      /* atan' = w = 1/q, q(s) = (1 + x^2) + 2x s + s^2: q0 w_n = -(q1 w_{n-1} + q2 w_{n-2}) */
      iv q0 = i_add(i_c(1.0), i_sq(x)), q1 = i_mul(i_c(2.0), x);
      iv w[NC + 1];
      w[0] = i_div(i_c(1.0), q0);
      for (int n = 1; n < k; ++n) {
        iv acc = i_mul(q1, w[n - 1]);
        if (n >= 2) acc = i_add(acc, w[n - 2]);
        w[n] = i_div(i_neg(acc), q0);
      }
      out[0] = i_atan(x);
      for (int j = 1; j <= k; ++j) out[j] = i_div(w[j - 1], i_c(j));
      break;
    }
    case F_TAN: {
      out[0] = i_tan(x);
      if (!i_ok(out[0])) return 0;
      for (int n = 0; n < k; ++n) {
        iv acc = i_c(n == 0 ? 1.0 : 0.0);
        for (int i = 0; i <= n; ++i)
          acc = i_add(acc, i == n - i ? i_sq(out[i]) : i_mul(out[i], out[n - i]));
        out[n + 1] = i_div(acc, i_c(n + 1));
      }
      break;
    }
    default:
      return 0;
  }
  for (int j = 0; j <= k; ++j)
    if (!i_ok(out[j])) return 0;
  return 1;
}

/* f over the interval r (the order-0 model where the expansion is unavailable) */
static iv range_of(int f, iv r, double p) {
  switch (f) {
    case F_SIN: return i_trig(r, 0);
    case F_COS: return i_trig(r, 1);
    case F_EXP: return i_exp(r);
    case F_LOG: return i_log(r);
    case F_SQRT: return i_sqrt(r);
    case F_POW: return i_pow(r, p);
    case F_ATAN: return i_atan(r);
    case F_TAN: return i_tan(r);
    case F_RECIP: return i_div(i_c(1.0), r);
  }
  return ivp(NAN, NAN);
}

/* f(g): sum_{j<K} f^(j)(a)/j! (g - a)^j + f^(K)(R)/K! (g - a)^K, R the range of g */
static void compose(tm *r, const tm *g, int f, double p) {
  double rl, rh;
  iv at[NC + 1], over[NC + 1];
  tm_range(g, &rl, &rh);
  if (rl != rl || rh != rh) { tm_nan(r); return; }
  if (!(isfinite(rl) && isfinite(rh))) {
    iv c = range_of(f, ivp(rl, rh), p);
    if (c.l != c.l || c.h != c.h) tm_nan(r); else tm_const(r, c.l, c.h);
    return;
  }
  if (top(g) == 0) {
    /* a constant: the function's range over it */
    iv c = range_of(f, ivp(rl, rh), p);
    if (c.l != c.l || c.h != c.h) tm_nan(r); else tm_const(r, c.l, c.h);
    return;
  }
  double a = 0.5 * g->lo[0] + 0.5 * g->hi[0];
  a = mn(mx(a, g->lo[0]), g->hi[0]);
  if (!series(f, ivp(a, a), K - 1, p, at) || !series(f, ivp(rl, rh), K, p, over)) {
    iv c = range_of(f, ivp(rl, rh), p);
    if (c.l != c.l || c.h != c.h) tm_nan(r); else tm_const(r, c.l, c.h);
    return;
  }
  tm delta, acc, t;
  tm_addc(&delta, g, -a);
  tm_const(&acc, over[K].l, over[K].h);
  for (int j = K - 1; j >= 0; --j) {
    tm_mul(&t, &delta, &acc);
    t.lo[0] = dn(t.lo[0] + at[j].l);
    t.hi[0] = up(t.hi[0] + at[j].h);
    acc = t;
  }
  *r = acc;
  r->pt = 0;
}

static void tm_div(tm *r, const tm *a, const tm *b) {
  double lo, hi;
  tm rec;
  tm_range(b, &lo, &hi);
  if (!(lo > 0 || hi < 0)) { tm_nan(r); return; }
  if (top(a) == 0 && top(b) == 0) {
    iv c = i_div(ivp(a->lo[0], a->hi[0]), ivp(b->lo[0], b->hi[0]));
    tm_const(r, c.l, c.h);
    return;
  }
  compose(&rec, b, F_RECIP, 0.0);
  tm_mul(r, a, &rec);
}

static void tm_abs(tm *r, const tm *g) {
  double lo, hi;
  tm_range(g, &lo, &hi);
  if (lo >= 0) { *r = *g; r->pt = 0; return; }
  if (hi <= 0) { tm_neg(r, g); r->pt = 0; return; }
  note_kink_in(g, 0.0, lo, hi);
  tm out;
  for (int k = 0; k < NC; ++k) {
    out.lo[k] = 0.0;
    out.hi[k] = mx(g->hi[k], -g->lo[k]);
  }
  out.pt = 0;
  *r = out;
}

static void tm_floor(tm *r, const tm *g, int ceiling) {
  double lo, hi;
  tm_range(g, &lo, &hi);
  if (ceiling) tm_const(r, isfinite(lo) ? ceil(lo) : lo, isfinite(hi) ? ceil(hi) : hi);
  else tm_const(r, isfinite(lo) ? floor(lo) : lo, isfinite(hi) ? floor(hi) : hi);
  if (r->lo[0] == r->hi[0] && isfinite(r->lo[0])) r->pt = 1;  /* one integer: exact */
}

/* -- conditions ---------------------------------------------------------------------- */
static void truth(const tm *c, int *certain, int *possible) {
  double lo, hi;
  if (c->pt) {
    *certain = *possible = c->lo[0] != 0.0;
    return;
  }
  tm_range(c, &lo, &hi);
  if (lo != lo || hi != hi) { *certain = 0; *possible = 1; return; }
  *certain = lo > 0 || hi < 0;
  *possible = !(lo == 0 && hi == 0);
}

static void tri(tm *r, int certain, int possible) {
  if (certain == possible) tm_point(r, certain ? 1.0 : 0.0);
  else tm_const(r, 0.0, 1.0);
}

enum { C_LT, C_LE, C_EQ, C_NE };

static void compare(tm *r, const tm *a, const tm *b, int kind) {
  tm d;
  double lo, hi;
  tm_sub(&d, a, b);
  tm_range(&d, &lo, &hi);
  if (lo != lo || hi != hi) { tri(r, 0, 1); return; }
  if (lo < 0 && hi > 0) note_kink_in(&d, mx(fabs(a->lo[0]), fabs(b->lo[0])), lo, hi);
  switch (kind) {
    case C_LT: tri(r, hi < 0, lo < 0); break;
    case C_LE: tri(r, hi <= 0, lo <= 0); break;
    case C_EQ: tri(r, lo == 0 && hi == 0, lo <= 0 && 0 <= hi); break;
    default: tri(r, !(lo <= 0 && 0 <= hi), !(lo == 0 && hi == 0)); break;
  }
}

/* -- the tape ------------------------------------------------------------------------ */
/* op codes, in this order, as the caller maps them (validated_tape.py CODES) */
enum {
  T_CONST, T_INPUT, T_OUTPUT, T_ADD, T_SUB, T_MUL, T_DIV, T_NEG, T_SQ, T_TWICE,
  T_FABS, T_FLOOR, T_CEIL, T_LT, T_LE, T_EQ, T_NE, T_NOT, T_AND, T_OR,
  T_IF_ELSE_ZERO, T_FMIN, T_FMAX, T_SIN, T_COS, T_TAN, T_ATAN, T_ATAN2, T_EXP,
  T_LOG, T_SQRT, T_CONSTPOW, T_POW, T_SELECT, T_ELSE, T_KEEP, T_COUNT
};

static double point_op(int op, double x, double y) {
  switch (op) {
    case T_ADD: return x + y;
    case T_SUB: return x - y;
    case T_MUL: return x * y;
    case T_DIV: return x / y;
    case T_NEG: return -x;
    case T_SQ: return x * x;
    case T_TWICE: return 2. * x;
    case T_FABS: return fabs(x);
    case T_FLOOR: return floor(x);
    case T_CEIL: return ceil(x);
    case T_LT: return x < y;
    case T_LE: return x <= y;
    case T_EQ: return x == y;
    case T_NE: return x != y;
    case T_NOT: return !x;
    case T_AND: return x && y;
    case T_OR: return x || y;
    case T_IF_ELSE_ZERO: return x ? y : 0;
    case T_FMIN: return fmin(x, y);
    case T_FMAX: return fmax(x, y);
    case T_SIN: return sin(x);
    case T_COS: return cos(x);
    case T_TAN: return tan(x);
    case T_ATAN: return atan(x);
    case T_ATAN2: return atan2(x, y);
    case T_EXP: return exp(x);
    case T_LOG: return log(x);
    case T_SQRT: return sqrt(x);
    case T_CONSTPOW:
    case T_POW:
      /* the powers rounding_side takes as exact or correctly rounded are computed by
       * IEEE's correctly rounded operations: C promises no accuracy of pow */
      if (y == 1) return x;
      if (y == 2) return x * x;
      if (y == 0.5 && x > 0 && isfinite(x)) return sqrt(x);
      return pow(x, y);
  }
  return NAN;
}

/* where v = fl(x op y) lies from the exact real result: 0 equal, 1 above, -1 below,
 * 2 not known (operands finite, v finite). fma gives a product's, a quotient's and a
 * square root's residual exactly when no value is below 2^-960 (an exact product of
 * normal floats of magnitude >= 2^-960 has no bit below 2^-1066, so fma's one
 * rounding cannot lose it); TwoSum (Knuth) a sum's. */
static const double EXACT_MIN = 0x1p-960;

static int sign_of(double e) { return e > 0 ? 1 : e < 0 ? -1 : 0; }

static int large(double a, double b, double c) {
  return fabs(a) >= EXACT_MIN && fabs(b) >= EXACT_MIN && fabs(c) >= EXACT_MIN;
}

/* p against x y */
static int product_side(double x, double y, double p) {
  if (x == 0 || y == 0) return 0;
  return large(x, y, p) ? sign_of(-fma(x, y, -p)) : 2;
}

static int rounding_side(int op, double x, double y, double v) {
  switch (op) {
    case T_ADD:
    case T_SUB: {
      double b = op == T_SUB ? -y : y, bb = v - x;
      return sign_of(-((x - (v - bb)) + (b - bb)));  /* exact = v + error */
    }
    case T_MUL: return product_side(x, y, v);
    case T_SQ: return product_side(x, x, v);
    case T_DIV:
      /* v - x / y has the sign of (v y - x) / y */
      if (x == 0) return 0;
      return large(x, y, v) ? sign_of(fma(v, y, -x)) * (y > 0 ? 1 : -1) : 2;
    case T_SQRT:
      if (x == 0) return 0;
      return large(x, v, v) ? sign_of(fma(v, v, -x)) : 2;
    case T_SIN: case T_TAN: case T_ATAN: case T_COS: case T_EXP:
      return x == 0 ? 0 : 2;
    case T_LOG: return x == 1 ? 0 : 2;
    case T_ATAN2: return x == 0 && y > 0 ? 0 : 2;
    case T_CONSTPOW:
    case T_POW:
      if (y == 0 || y == 1) return 0;
      if (y == 2) return product_side(x, x, v);
      if (y == 0.5) return x == 0 ? 0 : large(x, v, v) ? sign_of(fma(v, v, -x)) : 2;
      return 2;
    case T_TWICE: case T_NEG: case T_FABS: case T_FLOOR: case T_CEIL: case T_LT: case T_LE:
    case T_EQ: case T_NE: case T_NOT: case T_AND: case T_OR: case T_IF_ELSE_ZERO: case T_FMIN:
    case T_FMAX:
      return 0;
  }
  return 2;
}

/* An operation on points (exact floats): a point where the float result is the exact
 * real one, else a constant model holding the real result (the float and its
 * neighbour on the exact side of a correctly rounded operation, libm's error of a
 * function). Non-finite operands (the kernels' +-inf) give IEEE's result as a
 * point; an overflow [DBL_MAX, inf]. */
static void point_value(tm *r, int op, double x, double y) {
  double v = point_op(op, x, y);
  int libm = op >= T_SIN && op <= T_POW && op != T_SQRT;
  if (v != v || !isfinite(x) || ((op == T_ADD || op == T_SUB || op == T_MUL || op == T_DIV ||
      op == T_LT || op == T_LE || op == T_EQ || op == T_NE || op == T_AND || op == T_OR ||
      op == T_IF_ELSE_ZERO || op == T_FMIN || op == T_FMAX || op == T_ATAN2 ||
      op == T_CONSTPOW || op == T_POW) && !isfinite(y))) {
    tm_point(r, v);
    return;
  }
  if (!isfinite(v)) {
    /* finite operands: an overflow (or a pole, which the kernels flag) */
    if (v > 0) tm_const(r, DBL_MAX, INFINITY); else tm_const(r, -INFINITY, -DBL_MAX);
    return;
  }
  int side = rounding_side(op, x, y, v);
  if (side == 0) { tm_point(r, v); return; }
  if (!libm || side != 2) {
    tm_const(r, side == -1 ? v : dn(v), side == 1 ? v : up(v));
    return;
  }
  double lo = wl(v), hi = wh(v);
  if (op == T_SIN || op == T_COS) { lo = mx(-1.0, lo); hi = mn(1.0, hi); }
  if (op == T_EXP || ((op == T_POW || op == T_CONSTPOW) && x >= 0)) lo = mx(0.0, lo);
  if (op == T_ATAN2) { lo = mx(-up(M_PI), lo); hi = mn(up(M_PI), hi); }
  tm_const(r, lo, hi);
}

/* one instruction on models; sel[] holds the SELECT decisions (0 else, 1 then, 2 both) */
static void tm_op(int op, tm *r, const tm *x, const tm *y, int *sel) {
  tm t;
  int c1, p1, c2, p2;
  switch (op) {
    case T_ADD: tm_add(r, x, y); break;
    case T_SUB: tm_sub(r, x, y); break;
    case T_MUL: tm_mul(r, x, y); break;
    case T_DIV: tm_div(r, x, y); break;
    case T_NEG: tm_neg(r, x); r->pt = 0; break;
    case T_SQ: tm_mul(r, x, x); break;
    case T_TWICE: tm_scale(r, x, 2.0, 2.0); break;
    case T_FABS: tm_abs(r, x); break;
    case T_FLOOR: tm_floor(r, x, 0); break;
    case T_CEIL: tm_floor(r, x, 1); break;
    case T_LT: compare(r, x, y, C_LT); break;
    case T_LE: compare(r, x, y, C_LE); break;
    case T_EQ: compare(r, x, y, C_EQ); break;
    case T_NE: compare(r, x, y, C_NE); break;
    case T_NOT: truth(x, &c1, &p1); tri(r, !p1, !c1); break;
    case T_AND: truth(x, &c1, &p1); truth(y, &c2, &p2); tri(r, c1 && c2, p1 && p2); break;
    case T_OR: truth(x, &c1, &p1); truth(y, &c2, &p2); tri(r, c1 || c2, p1 || p2); break;
    case T_IF_ELSE_ZERO:
      truth(x, &c1, &p1);
      if (c1) { *r = *y; r->pt = 0; }
      else if (!p1) tm_point(r, 0.0);
      else { tm_point(&t, 0.0); tm_hull(r, y, &t); }
      break;
    case T_SELECT:
      /* the "then" side with the decision; T_ELSE completes it */
      truth(x, &c1, &p1);
      *r = *y;
      r->pt = y->pt;
      *sel = c1 ? 1 : (p1 ? 2 : 0);
      break;
    case T_ELSE:
      if (*sel == 1) *r = *x;
      else if (*sel == 0) *r = *y;
      else tm_hull(r, x, y);
      break;
    case T_FMIN: tm_min(r, x, y); break;
    case T_FMAX: tm_max(r, x, y); break;
    case T_SIN: compose(r, x, F_SIN, 0.0); break;
    case T_COS: compose(r, x, F_COS, 0.0); break;
    case T_TAN: compose(r, x, F_TAN, 0.0); break;
    case T_ATAN: compose(r, x, F_ATAN, 0.0); break;
    case T_EXP: compose(r, x, F_EXP, 0.0); break;
    case T_LOG: {
      double lo, hi;
      tm_range(x, &lo, &hi);
      if (!(lo > 0)) tm_nan(r); else compose(r, x, F_LOG, 0.0);
      break;
    }
    case T_SQRT: {
      double lo, hi;
      tm_range(x, &lo, &hi);
      if (lo > 0) compose(r, x, F_SQRT, 0.0);
      else {
        iv c = i_sqrt(ivp(lo, hi));
        if (c.l != c.l) tm_nan(r); else tm_const(r, c.l, c.h);
      }
      break;
    }
    case T_ATAN2: {
      /* atan2(x, y) on the branch its operands' signs decide over the step:
       * atan(x / y) (y > 0), +-pi/2 - atan(y / x) (x > 0, x < 0), atan(x / y) + pi
       * (y < 0 <= x); else (x crosses 0 with y <= 0, the branch cut) [-pi, pi].
       * pi is in [M_PI, up(M_PI)], pi/2 in [M_PI / 2, up(M_PI) / 2]. */
      double xl, xh, yl, yh;
      tm_range(x, &xl, &xh);
      tm_range(y, &yl, &yh);
      if (tm_isnan(x) || tm_isnan(y)) tm_nan(r);
      else if (yl > 0) { tm_div(&t, x, y); compose(r, &t, F_ATAN, 0.0); }
      else if (xl > 0 || xh < 0) {
        tm a;
        tm_div(&t, y, x);
        compose(&a, &t, F_ATAN, 0.0);
        tm_neg(r, &a);
        double cl = xl > 0 ? M_PI / 2 : -(up(M_PI) / 2), ch = xl > 0 ? up(M_PI) / 2 : -(M_PI / 2);
        r->lo[0] = add_dn(r->lo[0], cl);
        r->hi[0] = add_up(r->hi[0], ch);
        r->pt = 0;
      } else if (yh < 0 && xl >= 0) {
        tm_div(&t, x, y);
        compose(r, &t, F_ATAN, 0.0);
        r->lo[0] = add_dn(r->lo[0], M_PI);
        r->hi[0] = add_up(r->hi[0], up(M_PI));
        r->pt = 0;
      } else tm_const(r, -up(M_PI), up(M_PI));
      break;
    }
    case T_CONSTPOW:
    case T_POW: {
      double lo, hi;
      if (!y->pt) { tm_nan(r); break; }
      double p = y->lo[0];
      tm_range(x, &lo, &hi);
      if (lo > 0) compose(r, x, F_POW, p);
      else {
        iv c = i_pow(ivp(lo, hi), p);
        if (c.l != c.l) tm_nan(r); else tm_const(r, c.l, c.h);
      }
      break;
    }
    default: tm_nan(r); break;
  }
}

/* -- tables of a state ---------------------------------------------------------------- */
typedef struct {
  long long n;
  const double *x, *y;
  long long kind;  /* 0 a state's, 1 an input's */
  long long index;
  const double *fixed;  /* an input's: its 8 query values */
} tm_table;

static const double REL_SLACK = 7.105427357601002e-15; /* 2^-47 */
static const double ABS_SLACK = 16 * 4.9406564584124654e-324;

/* the interpolated value at v on segment k, enclosed (tables.py _enclose) */
static iv enclose_at(const tm_table *t, double v, long long k) {
  double y0 = t->y[k], y1 = t->y[k + 1];
  double val = y0 + (y1 - y0) * ((v - t->x[k]) / (t->x[k + 1] - t->x[k]));
  double slack = REL_SLACK * (fabs(y0) + fabs(y1)) + ABS_SLACK;
  return ivp(fmax(val - slack, fmin(y0, y1)), fmin(val + slack, fmax(y0, y1)));
}

static long long first_above(const tm_table *t, double v) {
  /* searchsorted(x, v, side="right") */
  long long lo = 0, hi = t->n;
  while (lo < hi) {
    long long mid = (lo + hi) / 2;
    if (t->x[mid] <= v) lo = mid + 1; else hi = mid;
  }
  return lo;
}

static long long segment(const tm_table *t, double v) {
  long long k = first_above(t, v) - 1;
  if (k < 0) k = 0;
  if (k > t->n - 2) k = t->n - 2;
  return k;
}

/* the range of the table over [a, b] (a <= b inside the breakpoints) */
static iv table_range(const tm_table *t, double a, double b) {
  long long ka = segment(t, a), kb = segment(t, b);
  if (b == t->x[kb] && kb > 0) kb -= 1;
  iv ea = enclose_at(t, a, ka), eb = enclose_at(t, b, kb);
  iv r = ivp(fmin(ea.l, eb.l), fmax(ea.h, eb.h));
  for (long long i = ka + 1; i <= kb; ++i)
    if (t->x[i] > a && t->x[i] < b) {
      r.l = fmin(r.l, t->y[i]);
      r.h = fmax(r.h, t->y[i]);
    }
  return r;
}

/* segment k's slope, enclosed */
static iv slope_of(const tm_table *t, long long k) {
  return i_div(i_add(i_c(t->y[k + 1]), i_c(-t->y[k])), i_add(i_c(t->x[k + 1]), i_c(-t->x[k])));
}

/* segment k's line y_k + s_k (p - x_k) on the model p */
static void line_of(tm *r, const tm_table *t, const tm *p, long long k, iv slope) {
  tm s;
  tm_addc(&s, p, -t->x[k]);
  tm_scale(&s, &s, slope.l, slope.h);
  tm_addc(r, &s, t->y[k]);
}

/* the table's value at the argument p: linear on one segment; across one breakpoint
 * the max (a convex kink, the next slope above) or the min (concave) of the two
 * segments' lines, which is the interpolant on both; else the range */
static int table_end(tm *r, const tm_table *t, const tm *p) {
  double a, b;
  tm_range(p, &a, &b);
  if (!(a >= t->x[0] && b <= t->x[t->n - 1] && a <= b)) return 0;
  long long k = segment(t, a);
  if (b <= t->x[k + 1]) {
    line_of(r, t, p, k, slope_of(t, k));
    return 1;
  }
  if (k + 2 <= t->n - 1 && b <= t->x[k + 2]) {
    iv s0 = slope_of(t, k), s1 = slope_of(t, k + 1);
    if (s1.l >= s0.h || s1.h <= s0.l) {
      tm l0, l1;
      line_of(&l0, t, p, k, s0);
      line_of(&l1, t, p, k + 1, s1);
      if (s1.l >= s0.h) tm_max(r, &l0, &l1); else tm_min(r, &l0, &l1);
      r->pt = 0;
      return 1;
    }
  }
  /* the argument reaches a breakpoint: where its start is off them, when */
  long long k0 = segment(t, p->lo[0]);
  tm d;
  tm_addc(&d, p, -t->x[k0]);
  note_kink(&d, t->x[k0]);
  tm_addc(&d, p, -t->x[k0 + 1]);
  note_kink(&d, t->x[k0 + 1]);
  iv c = table_range(t, a, b);
  tm_const(r, c.l, c.h);
  return 1;
}

/* The range over [plo, phi]: the ends' values and those at the breakpoints inside;
 * one possibly but not certainly inside over the step (an end crossing it) enters as
 * the value at the box's point nearest it, table(max(plo, min(x_i, phi))), which is
 * y_i where x_i is inside and an end's value where not (a breakpoint's value held over
 * the whole step would loosen the rates where it is outside) */
static int table_query(tm *out, const tm_table *t, const tm *plo, const tm *phi) {
  tm at_lo, at_hi, rlo, rhi, v;
  double a, b, a2, b2;
  if (!table_end(&at_lo, t, plo) || !table_end(&at_hi, t, phi)) return 0;
  tm_min(&rlo, &at_lo, &at_hi);
  tm_max(&rhi, &at_lo, &at_hi);
  tm_range(plo, &a, &a2);
  tm_range(phi, &b2, &b);
  if (a < b) {
    long long k0 = first_above(t, a);
    int any = 0;
    double ymin = INFINITY, ymax = -INFINITY;
    for (long long i = k0; i < t->n && t->x[i] < b; ++i) {
      if (!(t->x[i] > a)) continue;
      if (t->x[i] > a2 && t->x[i] < b2) {
        any = 1;
        ymin = fmin(ymin, t->y[i]);
        ymax = fmax(ymax, t->y[i]);
        continue;
      }
      tm xi, m, arg, g;
      tm_point(&xi, t->x[i]);
      tm_min(&m, &xi, phi);
      tm_max(&arg, plo, &m);
      if (!table_end(&g, t, &arg)) return 0;
      tm_min(&rlo, &rlo, &g);
      tm_max(&rhi, &rhi, &g);
    }
    if (any) {
      tm_point(&v, ymin);
      tm_min(&rlo, &rlo, &v);
      tm_point(&v, ymax);
      tm_max(&rhi, &rhi, &v);
    }
  }
  out[0] = rlo; out[1] = rhi; out[2] = at_lo; out[3] = at_hi;
  out[4] = at_lo; out[5] = at_lo; out[6] = at_hi; out[7] = at_hi;
  return 1;
}

/* -- one evaluation of the bounds on models -------------------------------------------- */
typedef struct {
  const int *code;     /* (L, 4): op (T_*), slot, a, b */
  long long length;
  const double *constants;
  tm *w;               /* work slots */
  int *sel;            /* per slot: SELECT decisions */
  long long n, m, q;   /* states, inputs, parameters */
  const double *held;  /* u_lo[m], u_hi[m], th_lo[q], th_hi[q] */
  const double *dom_lo, *dom_hi;
  const tm_table *tables;
  long long n_tables;
  tm *tab;             /* 8 per table */
  tm *e;               /* 2n clipped states */
  tm *rates;           /* 2n outputs */
  long long evaluations;
  tm *models, *image, *cand;  /* 2n each: the step's models */
  double *rr, *need;          /* 2n each: remainders */
  void *vn;                   /* value numbering: 2 vn_cap entries (vn_cap a power of 2) */
  long long vn_cap;
  long long gen;              /* the evaluation the main half's entries belong to */
  long long prologue;         /* code[0, prologue): the held values' instructions */
  long long ready;            /* 0: the prologue has not run for the bound box */
  long long pgen;             /* the prologue run the first half's entries belong to */
  double kink;                /* the last step's landing point (kink_at), or inf */
  void *fw;                   /* the guess's slots (fp), one per work slot */
  int *fsel;                  /* the guess's SELECT decisions, one per work slot */
  long long guess_cold;       /* float Picard iterations of a cold start's guess (0: none) */
  long long guess_warm;       /* ... of a warm start's (from the last step's polynomial) */
  long long guesses;          /* float evaluations of the tape (the guesses') */
  long long fready;           /* 0: the guess's prologue has not run for the bound box */
  const int *reads;           /* (L, 2): the rows whose values each row reads (-1: none, or
                                 a prologue row's), by the tape's order */
  unsigned char *live;        /* (L): the rows the last evaluation's decisions need */
  unsigned char *dec;         /* (L): each SELECT row's last decision (0 else, 1 then, 2 both) */
  long long planned;          /* 1: live[] is a plan; 0: none yet; -1: never (every row runs) */
  long long executed;         /* rows run, for the benchmarks */
  unsigned char *flive, *fdec;  /* the guess's plan: its live rows and SELECT decisions */
  long long fplanned;         /* the guess's plan: 1 one, 0 none (every row runs) */
  long long fexecuted;        /* the guess's rows run, for the benchmarks */
} tm_tape;

/* -- value numbering -------------------------------------------------------------------
 * A slot computed from points only holds a function of their exact values; two such
 * slots of one instruction on the same values hold the same real (tan(u_lo) and
 * tan(u_hi) of a point box), which their enclosures alone cannot show. Each such
 * value gets a number from the key (op, operands' identities): a point's identity is
 * its float, another value's its number. The prologue's values (functions of the held
 * inputs, parameters and constants, computed once per box) are numbered in the first
 * half of the table, 1..vn_cap, kept while the box is bound; an evaluation's in the
 * second half, vn_cap + 1..2 vn_cap, renewed each evaluation: two numbers are equal
 * only for one key, whose real value is a function of the key alone. */
typedef struct { unsigned long long a, b; long long gen; long long op; } vn_entry;

static unsigned long long identity(const tm *x, int *known) {
  union { double d; unsigned long long u; } c = {x->lo[0]};
  if (x->pt) { *known = 1; return c.u; }
  *known = x->vid != 0;
  return (unsigned long long)x->vid;
}

typedef struct { unsigned long long a, b; long long key; int known; } vn_key;

/* the key of op on x (and y): known when every operand's identity is */
static vn_key value_key(int op, const tm *x, const tm *y, int unary) {
  vn_key k;
  int kx, ky = 1;
  k.a = identity(x, &kx);
  k.b = 0;
  if (!unary) k.b = identity(y, &ky);
  k.known = kx && ky;
  /* the tags: which operands are points (a float and a number may share bits) */
  k.key = op * 8 + (x->pt ? 1 : 0) + (!unary && y->pt ? 2 : 0) + (unary ? 4 : 0);
  return k;
}

static long long value_number(tm_tape *T, vn_key k, int main_half) {
  unsigned long long a = k.a, b = k.b;
  long long key = k.key;
  if (!k.known || !T->vn_cap) return 0;
  unsigned long long h = a * 0x9E3779B97F4A7C15ULL ^ (b + 0x632BE59BD9B4E019ULL) * 0xC2B2AE3D27D4EB4FULL;
  h ^= (unsigned long long)key * 0x165667B19E3779F9ULL;
  h ^= h >> 29;
  long long base = main_half ? T->vn_cap : 0, gen = main_half ? T->gen : T->pgen;
  vn_entry *e = (vn_entry *)T->vn + base;
  long long mask = T->vn_cap - 1;
  for (long long i = 0, j = (long long)(h & mask); i < T->vn_cap; ++i, j = (j + 1) & mask) {
    if (e[j].gen != gen) {
      e[j].gen = gen; e[j].a = a; e[j].b = b; e[j].op = key;
      return base + j + 1;
    }
    if (e[j].a == a && e[j].b == b && e[j].op == key) return base + j + 1;
  }
  return 0;  /* full: unknown, which is always safe */
}

enum { S_OK = 0, S_FAIL = 1, S_TABLE = 2 };

static int run(tm_tape *T, long long from, long long to, tm *flag, int main_half);

/* Dead branches: an if-else decided over the step needs only its condition and the side
 * taken. From the outputs backwards, the rows the last evaluation's decisions need
 * (live[]); the next evaluation runs only those. Where one of its SELECTs decides
 * otherwise than the plan (a side it skipped is needed), run() stops and the whole tape
 * runs again: every value an evaluation uses is the one the whole tape computes. */
static void plan_rows(const tm_tape *T, unsigned char *live, const unsigned char *dec) {
  long long from = T->prologue, L = T->length;
  memset(live + from, 0, (size_t)(L - from));
  for (long long k = L - 1; k >= from; --k) {
    const int *p = T->code + 4 * k, *rd = T->reads + 2 * k;
    int op = p[0];
    if (op == T_OUTPUT) live[k] = 1;
    if (!live[k]) continue;
    int a = rd[0], b = rd[1];
    if (op == T_SELECT && dec[k] == 0) b = -1;   /* the "then" side not taken */
    if (op == T_ELSE && a >= 0 && dec[a] == 1) b = -1;  /* the "else" side not taken */
    if (a >= from) live[a] = 1;
    if (b >= from) live[b] = 1;
  }
}

static void plan(tm_tape *T) {
  if (!T->reads || T->planned < 0) return;
  plan_rows(T, T->live, T->dec);
  T->planned = 1;
}

static int rates(tm_tape *T, const tm *y) {
  long long n = T->n;
  T->evaluations++;
  for (long long i = 0; i < 2 * n; ++i) {
    long long d = i % n;
    tm v = y[i], c;
    if (isfinite(T->dom_lo[d])) { tm_point(&c, T->dom_lo[d]); tm_max(&v, &v, &c); }
    if (isfinite(T->dom_hi[d])) { tm_point(&c, T->dom_hi[d]); tm_min(&v, &v, &c); }
    v.pt = 0;
    T->e[i] = v;
  }
  for (long long k = 0; k < T->n_tables; ++k) {
    const tm_table *t = &T->tables[k];
    tm *out = T->tab + 8 * k;
    if (t->kind == 0) {
      if (!table_query(out, t, &T->e[t->index], &T->e[n + t->index])) return S_TABLE;
    } else {
      const double *v = t->fixed;
      tm_point(&out[0], v[0]);
      tm_point(&out[1], v[1]);
      tm_const(&out[2], v[4], v[5]);
      tm_const(&out[3], v[6], v[7]);
      for (int j = 4; j < 8; ++j) tm_point(&out[j], v[j]);
    }
  }
  tm flag;
  tm_point(&flag, 0.0);
  if (!T->ready) {
    /* the held values' instructions, once per box (their values are constant
     * models, the same at every evaluation and every step) */
    T->pgen++;
    run(T, 0, T->prologue, &flag, 0);
    T->ready = 1;
  }
  T->gen++;
  if (!run(T, T->prologue, T->length, &flag, 1)) {
    /* a decision the plan had taken went otherwise: every row, then a new plan */
    T->planned = 0;  /* (only a plan stops a run) */
    T->gen++;
    tm_point(&flag, 0.0);
    run(T, T->prologue, T->length, &flag, 1);
  }
  plan(T);
  int c, pz;
  truth(&flag, &c, &pz);
  if (pz) return S_FAIL;
  for (long long i = 0; i < 2 * n; ++i)
    if (tm_isnan(&T->rates[i])) return S_FAIL;
  return S_OK;
}

/* code[from, to) on the work slots (main_half: the value numbers' half; there, with a
 * plan, only its live rows). Returns 0 where a SELECT decides otherwise than the plan
 * took it (the evaluation is then incomplete), else 1. */
static int run(tm_tape *T, long long from, long long to, tm *flag_out, int main_half) {
  long long n = T->n;
  tm flag = *flag_out;
  int pruned = main_half && T->planned > 0 && T->reads;
  for (long long k = from; k < to; ++k) {
    const int *p = T->code + 4 * k;
    int op = p[0];
    if (pruned && !T->live[k]) continue;
    T->executed++;
    tm *r = &T->w[p[1]];
    if (op == T_KEEP) {
      /* a prologue value the evaluations read: into a slot of its own */
      *r = T->w[p[2]];
      T->sel[p[1]] = T->sel[p[2]];
      continue;
    }
    if (op == T_CONST) { tm_point(r, T->constants[p[2]]); continue; }
    if (op == T_INPUT) {
      int arg = p[2], nz = p[3];
      if (arg == 0) { *r = T->e[nz]; r->vid = 0; }
      else if (arg == 1) { *r = T->e[n + nz]; r->vid = 0; }
      else if (arg == 6) { *r = T->tab[nz]; r->vid = 0; }
      else {
        long long off = arg == 2 ? 0 : arg == 3 ? T->m : arg == 4 ? 2 * T->m : 2 * T->m + T->q;
        tm_point(r, T->held[off + nz]);
      }
      continue;
    }
    if (op == T_OUTPUT) {
      const tm *v = &T->w[p[2]];
      if (p[1] == 2) flag = *v;
      else T->rates[p[1] * n + p[3]] = *v;
      continue;
    }
    const tm *x = &T->w[p[2]], *yy = &T->w[p[3]];
    int unary = op == T_NEG || op == T_SQ || op == T_TWICE || op == T_FABS || op == T_FLOOR ||
                op == T_CEIL || op == T_NOT || op == T_SIN || op == T_COS || op == T_TAN ||
                op == T_ATAN || op == T_EXP || op == T_LOG || op == T_SQRT;
    if ((op == T_SUB || (op >= T_LT && op <= T_NE)) && tm_finite(x) &&
        (p[2] == p[3] || (x->vid != 0 && x->vid == yy->vid))) {
      /* one value against itself: x - x = 0 exactly (an interval would not know) */
      tm_point(r, op == T_SUB || op == T_LT || op == T_NE ? 0.0 : 1.0);
      continue;
    }
    if ((op == T_LT || op == T_LE) &&
        ((yy->pt && yy->lo[0] == INFINITY && tm_finite(x)) ||
         (x->pt && x->lo[0] == -INFINITY && tm_finite(yy)))) {
      /* a model of finite coefficients (finite at every tau) against an infinite
       * point: true (the kernels' e < inf); the difference's range says so too */
      tm_point(r, 1.0);
      continue;
    }
    if (op == T_ELSE) {
      tm res;
      tm_op(op, &res, x, yy, &T->sel[p[2]]);
      res.pt = (T->sel[p[2]] == 1 && x->pt) || (T->sel[p[2]] == 0 && yy->pt);
      *r = res;
      r->vid = 0;
      continue;
    }
    if (op == T_SELECT) {
      int s;
      tm res;
      tm_op(op, &res, x, yy, &s);
      if (pruned && ((T->dec[k] == 0 && s != 0) || (T->dec[k] == 1 && s != 1))) return 0;
      if (main_half && T->reads) T->dec[k] = (unsigned char)s;
      *r = res;
      r->vid = 0;
      T->sel[p[1]] = s;
      continue;
    }
    {
      tm res;  /* r may be an operand's slot: the result is written after */
      int s = 0;
      if (x->pt && (unary || yy->pt)) point_value(&res, op, x->lo[0], yy->lo[0]);
      else tm_op(op, &res, x, yy, &s);
      /* a point is known by its value; another result of known operands is numbered */
      res.vid = res.pt ? 0 : value_number(T, value_key(op, x, yy, unary), main_half);
      *r = res;
    }
  }
  *flag_out = flag;
  return 1;
}

/* y0 + integral_0^tau of each rate model (degree K+1 folded into K) */
static void picard(const tm_tape *T, const double *y0, const tm *rt, tm *out) {
  for (long long i = 0; i < 2 * T->n; ++i) {
    const tm *r = &rt[i];
    tm *o = &out[i];
    o->lo[0] = o->hi[0] = y0[i];
    for (int k = 1; k <= K; ++k) {
      /* 0 / k is exact */
      o->lo[k] = r->lo[k - 1] == 0 ? 0.0 : dn(r->lo[k - 1] / k);
      o->hi[k] = r->hi[k - 1] == 0 ? 0.0 : up(r->hi[k - 1] / k);
    }
    double tl = r->lo[K] == 0 ? 0.0 : mn(0.0, dn(dn(r->lo[K] * hup[1]) / (K + 1)));
    double th = r->hi[K] == 0 ? 0.0 : mx(0.0, up(up(r->hi[K] * hup[1]) / (K + 1)));
    double a[2] = {o->lo[K], tl}, b[2] = {o->hi[K], th};
    o->lo[K] = sum_dn(a, 2);
    o->hi[K] = sum_up(b, 2);
    o->pt = 0;
  }
}

/* the remainder each candidate needs to hold the image at every tau (NaN: none) */
static double needed(const tm *a, const tm *b) {
  double below[NC], above[NC];
  int nan = 0;
  for (int k = 1; k < NC; ++k) {
    below[k - 1] = mn(0.0, mul_dn(add_dn(a->lo[k], -b->lo[k]), hup[k]));
    above[k - 1] = mx(0.0, mul_up(add_up(a->hi[k], -b->hi[k]), hup[k]));
    if (below[k - 1] != below[k - 1] || above[k - 1] != above[k - 1]) nan = 1;
  }
  if (nan) return NAN;
  return mx(-sum_dn(below, K), sum_up(above, K));
}

/* -- the guess: the Picard iterations in plain floating point ------------------------
 * A guess only (the inclusion check of tm_step is the proof): the polynomial parts
 * tm_step checks first, the Picard operator iterated on float
 * polynomials (degree K, higher terms dropped) with each decision taken as the exact
 * polynomials' would be just after tau = 0: by the sign of the first nonzero
 * coefficient of a difference (min, max, comparisons, abs, a table's segment), a
 * condition by its value at 0, functions by their expansion about the value at 0.
 * validated.py's _Guess is the same interpreter, operation for operation. */
typedef struct { double c[NC]; } fp;

/* set where a decision taken just after 0 is not the one at the step's end (the
 * guess then straddles a kink: tm_step does not check it) */
static _Thread_local int fp_switch;

static void fp_const(fp *r, double v) { memset(r, 0, sizeof *r); r->c[0] = v; }

static double fp_at(const fp *x, double tau) {
  double v = x->c[K];
  for (int k = K - 1; k >= 0; --k) v = v * tau + x->c[k];
  return v;
}

/* the sign of x just after 0: of its first nonzero coefficient (0: all are); a
 * sign at the step's end that differs sets fp_switch */
static int fp_sign(const fp *x) {
  int s = 0;
  for (int k = 0; k < NC && !s; ++k)
    if (x->c[k] != 0.0) s = x->c[k] > 0 ? 1 : (x->c[k] < 0 ? -1 : 0);
  double end = fp_at(x, step_h);
  if ((end > 0 && s < 0) || (end < 0 && s > 0)) fp_switch = 1;
  return s;
}

static int fp_cmp(const fp *a, const fp *b) {
  fp d;
  for (int k = 0; k < NC; ++k) d.c[k] = a->c[k] - b->c[k];
  return fp_sign(&d);
}

static void fp_mul(fp *r, const fp *a, const fp *b) {
  fp o;
  for (int k = 0; k < NC; ++k) {
    double s = 0.0;
    for (int i = 0; i <= k; ++i) s += a->c[i] * b->c[k - i];
    o.c[k] = s;
  }
  *r = o;
}

static void fp_div(fp *r, const fp *a, const fp *b) {
  fp o;
  for (int k = 0; k < NC; ++k) {
    double s = a->c[k];
    for (int i = 0; i < k; ++i) s -= o.c[i] * b->c[k - i];
    o.c[k] = s / b->c[0];
  }
  *r = o;
}

/* sum_j f[j] (g - g_0)^j */
static void fp_compose(fp *r, const fp *g, const double *f) {
  fp d = *g, acc;
  d.c[0] = 0.0;
  fp_const(&acc, f[K]);
  for (int j = K - 1; j >= 0; --j) {
    fp_mul(&acc, &acc, &d);
    acc.c[0] += f[j];
  }
  *r = acc;
}

/* r with r' = q (the series q of degree K - 1 used), r_0 = v */
static void fp_integral(fp *r, const fp *q, double v) {
  fp o;
  o.c[0] = v;
  for (int k = 1; k < NC; ++k) o.c[k] = q->c[k - 1] / k;
  *r = o;
}

static void fp_deriv(fp *r, const fp *x) {
  fp o;
  for (int k = 0; k < K; ++k) o.c[k] = (k + 1) * x->c[k + 1];
  o.c[K] = 0.0;
  *r = o;
}

static void fp_function(fp *r, int op, const fp *x, double p) {
  double a = x->c[0], f[NC];
  switch (op) {
    case T_SIN: case T_COS: {
      double s = sin(a), c = cos(a), cyc[4], fac = 1.0;
      if (op == T_COS) { cyc[0] = c; cyc[1] = -s; cyc[2] = -c; cyc[3] = s; }
      else { cyc[0] = s; cyc[1] = c; cyc[2] = -s; cyc[3] = -c; }
      for (int j = 0; j < NC; ++j) { if (j) fac *= j; f[j] = cyc[j % 4] / fac; }
      break;
    }
    case T_EXP: {
      double e = exp(a), fac = 1.0;
      for (int j = 0; j < NC; ++j) { if (j) fac *= j; f[j] = e / fac; }
      break;
    }
    case T_LOG: {
      double pw = 1.0;
      f[0] = log(a);
      for (int j = 1; j < NC; ++j) { pw *= a; f[j] = (j % 2 ? 1.0 : -1.0) / (j * pw); }
      break;
    }
    case T_SQRT: case T_POW: case T_CONSTPOW: {
      double q = op == T_SQRT ? 0.5 : p, binom = 1.0;
      f[0] = op == T_SQRT ? sqrt(a) : pow(a, q);
      for (int j = 1; j < NC; ++j) {
        binom = binom * (q - (j - 1)) / j;
        f[j] = binom * pow(a, q - j);
      }
      break;
    }
    case T_ATAN: {
      /* atan(x)' = x' / (1 + x^2) */
      fp d, q, one;
      fp_deriv(&d, x);
      fp_mul(&q, x, x);
      q.c[0] += 1.0;
      fp_div(&one, &d, &q);
      fp_integral(r, &one, atan(a));
      return;
    }
    case T_TAN: {
      /* tan(x)' = x' (1 + tan(x)^2), coefficient by coefficient */
      fp d, t, q;
      fp_deriv(&d, x);
      fp_const(&t, tan(a));
      for (int k = 1; k < NC; ++k) {
        fp_mul(&q, &t, &t);
        q.c[0] += 1.0;
        fp_mul(&q, &q, &d);
        t.c[k] = q.c[k - 1] / k;
      }
      *r = t;
      return;
    }
    default:
      for (int j = 0; j < NC; ++j) f[j] = NAN;
  }
  fp_compose(r, x, f);
}

static void fp_table_end(fp *r, const tm_table *t, const fp *p) {
  long long k = segment(t, p->c[0]);
  if (p->c[0] == t->x[k] && k > 0) {
    /* on a breakpoint: the segment the argument moves into */
    fp d = *p;
    d.c[0] = 0.0;
    if (fp_sign(&d) < 0) k -= 1;
  }
  double end = fp_at(p, step_h);
  if (end < t->x[k] || end > t->x[k + 1]) fp_switch = 1;  /* it leaves the segment */
  double slope = (t->y[k + 1] - t->y[k]) / (t->x[k + 1] - t->x[k]);
  *r = *p;
  r->c[0] -= t->x[k];
  for (int j = 0; j < NC; ++j) r->c[j] *= slope;
  r->c[0] += t->y[k];
}

static void fp_table_query(fp *out, const tm_table *t, const fp *plo, const fp *phi) {
  fp at_lo, at_hi, lo, hi;
  fp_table_end(&at_lo, t, plo);
  fp_table_end(&at_hi, t, phi);
  lo = fp_cmp(&at_lo, &at_hi) <= 0 ? at_lo : at_hi;
  hi = fp_cmp(&at_lo, &at_hi) >= 0 ? at_lo : at_hi;
  double a = plo->c[0], b = phi->c[0];
  for (long long i = first_above(t, a); i < t->n && t->x[i] < b; ++i) {
    if (!(t->x[i] > a)) continue;
    fp v;
    fp_const(&v, t->y[i]);
    if (fp_cmp(&v, &lo) < 0) lo = v;
    if (fp_cmp(&v, &hi) > 0) hi = v;
  }
  out[0] = lo; out[1] = hi; out[2] = at_lo; out[3] = at_hi;
  out[4] = at_lo; out[5] = at_lo; out[6] = at_hi; out[7] = at_hi;
}

/* code[from, to) on the guess's slots; rates (2n) written; 0 where an OUTPUT of the
 * undefined flag is true (the guess is then not taken). With rates (the rows after the
 * prologue) and a plan (fplanned, the guess's own: its decisions are those of floats),
 * only the plan's live rows; -1 where a SELECT decides otherwise than the plan took it
 * (the run is then incomplete: the caller runs every row). */
static int fp_run(tm_tape *T, long long from, long long to, const fp *e, const fp *tab, fp *rates) {
  long long n = T->n;
  fp *w = (fp *)T->fw;
  int *sel = T->fsel;
  int main_rows = rates != NULL && T->reads && T->flive;
  int pruned = main_rows && T->fplanned > 0;
  for (long long k = from; k < to; ++k) {
    const int *p = T->code + 4 * k;
    int op = p[0];
    if (pruned && !T->flive[k]) continue;
    T->fexecuted++;
    fp *r = &w[p[1]], res;
    const fp *x = &w[p[2]], *y = &w[p[3]];
    switch (op) {
      case T_KEEP: *r = *x; continue;
      case T_CONST: fp_const(r, T->constants[p[2]]); continue;
      case T_INPUT: {
        int arg = p[2], nz = p[3];
        if (arg == 0) *r = e[nz];
        else if (arg == 1) *r = e[n + nz];
        else if (arg == 6) *r = tab[nz];
        else {
          long long off = arg == 2 ? 0 : arg == 3 ? T->m : arg == 4 ? 2 * T->m : 2 * T->m + T->q;
          fp_const(r, T->held[off + nz]);
        }
        continue;
      }
      case T_OUTPUT:
        if (p[1] == 2) { if (w[p[2]].c[0] != 0.0) return 0; }
        else if (rates) rates[p[1] * n + p[3]] = w[p[2]];
        continue;
      case T_ADD: for (int j = 0; j < NC; ++j) res.c[j] = x->c[j] + y->c[j]; break;
      case T_SUB: for (int j = 0; j < NC; ++j) res.c[j] = x->c[j] - y->c[j]; break;
      case T_NEG: for (int j = 0; j < NC; ++j) res.c[j] = -x->c[j]; break;
      case T_TWICE: for (int j = 0; j < NC; ++j) res.c[j] = 2.0 * x->c[j]; break;
      case T_MUL: fp_mul(&res, x, y); break;
      case T_SQ: fp_mul(&res, x, x); break;
      case T_DIV: fp_div(&res, x, y); break;
      case T_FABS:
        if (fp_sign(x) < 0) for (int j = 0; j < NC; ++j) res.c[j] = -x->c[j];
        else res = *x;
        break;
      case T_FLOOR: fp_const(&res, floor(x->c[0])); break;
      case T_CEIL: fp_const(&res, ceil(x->c[0])); break;
      case T_LT: fp_const(&res, fp_cmp(x, y) < 0); break;
      case T_LE: fp_const(&res, fp_cmp(x, y) <= 0); break;
      case T_EQ: fp_const(&res, fp_cmp(x, y) == 0); break;
      case T_NE: fp_const(&res, fp_cmp(x, y) != 0); break;
      case T_NOT: fp_const(&res, x->c[0] == 0.0); break;
      case T_AND: fp_const(&res, x->c[0] != 0.0 && y->c[0] != 0.0); break;
      case T_OR: fp_const(&res, x->c[0] != 0.0 || y->c[0] != 0.0); break;
      case T_IF_ELSE_ZERO: if (x->c[0] != 0.0) res = *y; else fp_const(&res, 0.0); break;
      case T_SELECT: {
        unsigned char d = x->c[0] != 0.0;
        if (pruned && T->fdec[k] != d) return -1;
        if (main_rows) T->fdec[k] = d;
        res = *y;
        sel[p[1]] = d;
        break;
      }
      case T_ELSE: res = sel[p[2]] ? *x : *y; break;
      case T_FMIN: res = fp_cmp(x, y) <= 0 ? *x : *y; break;
      case T_FMAX: res = fp_cmp(x, y) >= 0 ? *x : *y; break;
      case T_ATAN2: {
        /* atan2(x, y)' = (y x' - x y') / (x^2 + y^2) */
        fp dx, dy, a, b, q;
        fp_deriv(&dx, x);
        fp_deriv(&dy, y);
        fp_mul(&a, y, &dx);
        fp_mul(&b, x, &dy);
        for (int j = 0; j < NC; ++j) a.c[j] -= b.c[j];
        fp_mul(&b, x, x);
        fp_mul(&q, y, y);
        for (int j = 0; j < NC; ++j) b.c[j] += q.c[j];
        fp_div(&q, &a, &b);
        fp_integral(&res, &q, atan2(x->c[0], y->c[0]));
        break;
      }
      case T_CONSTPOW: case T_POW: {
        int constant = 1;
        for (int j = 1; j < NC; ++j) if (y->c[j] != 0.0) constant = 0;
        if (!constant) { for (int j = 0; j < NC; ++j) res.c[j] = NAN; break; }
        fp_function(&res, op, x, y->c[0]);
        break;
      }
      default: fp_function(&res, op, x, 0.0); break;
    }
    *r = res;
  }
  return 1;
}

/* the bounds on the float polynomials y (2n): rates (2n); 0 where not finite */
static int fp_rates(tm_tape *T, const fp *y, fp *rates) {
  long long n = T->n;
  fp e[2 * n], tab[8 * (T->n_tables > 0 ? T->n_tables : 1)];
  T->guesses++;
  for (long long i = 0; i < 2 * n; ++i) {
    long long d = i % n;
    fp v = y[i], c;
    if (isfinite(T->dom_lo[d])) { fp_const(&c, T->dom_lo[d]); if (fp_cmp(&v, &c) < 0) v = c; }
    if (isfinite(T->dom_hi[d])) { fp_const(&c, T->dom_hi[d]); if (fp_cmp(&v, &c) > 0) v = c; }
    e[i] = v;
  }
  for (long long k = 0; k < T->n_tables; ++k) {
    const tm_table *t = &T->tables[k];
    fp *out = tab + 8 * k;
    if (t->kind == 0) fp_table_query(out, t, &e[t->index], &e[n + t->index]);
    else {
      const double *v = t->fixed;
      fp_const(&out[0], v[0]);
      fp_const(&out[1], v[1]);
      fp_const(&out[2], 0.5 * v[4] + 0.5 * v[5]);
      fp_const(&out[3], 0.5 * v[6] + 0.5 * v[7]);
      for (int j = 4; j < 8; ++j) fp_const(&out[j], v[j]);
    }
  }
  if (!T->fready) {
    if (!fp_run(T, 0, T->prologue, e, tab, NULL)) return 0;
    T->fready = 1;
  }
  int ran = fp_run(T, T->prologue, T->length, e, tab, rates);
  if (ran < 0) {
    T->fplanned = 0;  /* a decision the plan had taken went otherwise: every row */
    ran = fp_run(T, T->prologue, T->length, e, tab, rates);
  }
  if (!ran) {
    T->fplanned = 0;  /* stopped at the flag: its decisions are partly this run's */
    return 0;
  }
  if (T->reads && T->flive && T->planned >= 0) {
    plan_rows(T, T->flive, T->fdec);
    T->fplanned = 1;
  }
  for (long long i = 0; i < 2 * n; ++i)
    for (int j = 0; j < NC; ++j)
      if (!isfinite(rates[i].c[j])) return 0;
  return 1;
}

/* The guess (2n x NC, its constant terms y0's): `iterations` float Picard iterations
 * from `start` (2n x NC; NULL: the constant y0), set_h's step. Returns 0 where it is
 * not finite, an iteration fails or the last one's decisions switch over the step
 * (fp_switch): no guess then. */
static int fp_guess(tm_tape *T, const double *y0, const double *start, int iterations,
                    double *guess, double *top) {
  long long n2 = 2 * T->n;
  fp g[n2], rt[n2];
  for (long long i = 0; i < n2; ++i) {
    fp_const(&g[i], y0[i]);
    if (start)
      for (int k = 1; k < NC; ++k) g[i].c[k] = start[i * NC + k];
  }
  for (int it = 0; it < iterations; ++it) {
    fp_switch = 0;
    if (!fp_rates(T, g, rt)) return 0;
    for (long long i = 0; i < n2; ++i) fp_integral(&g[i], &rt[i], y0[i]);
  }
  if (fp_switch) return 0;  /* the last iteration's decisions switch over the step */
  for (long long i = 0; i < n2; ++i) {
    for (int k = 0; k < NC; ++k) {
      if (!isfinite(g[i].c[k])) return 0;
      guess[i * NC + k] = g[i].c[k];
    }
    top[i] = iterations > 0 ? rt[i].c[K] : 0.0;
  }
  return 1;
}

#define VERIFY_TRIES 6

/* A warm start: p (2n x NC, a polynomial in tau from the last start) re-expanded
 * about tau = h: q_j = sum_k p_k binom(k, j) h^(k - j), in validated.py's order.
 * Returns 0 where a coefficient is not finite (no warm start then). */
static int shift_poly(const double *p, double h, double *q, long long n2) {
  double binom[NC][NC];
  for (int k = 0; k < NC; ++k) {
    binom[k][0] = 1.0;
    for (int j = 1; j < NC; ++j) binom[k][j] = j > k ? 0.0 : binom[k][j - 1] * (k - j + 1) / j;
  }
  for (long long i = 0; i < n2; ++i)
    for (int j = 0; j < NC; ++j) {
      double sum = 0.0, power = 1.0;
      for (int k = j; k < NC; ++k) {
        sum += p[i * NC + k] * binom[k][j] * power;
        power *= h;
      }
      if (!isfinite(sum)) return 0;
      q[i * NC + j] = sum;
    }
  return 1;
}

/* One verified step of length h from the point y0 (2n): the ends at h (2n x 2).
 * guess (2n x NC) or NULL: the polynomial parts to start the Picard iterations from
 * (warm_iterations of them), else the constant y0 (K + 2 of them); any start is
 * sound, the inclusion check below decides. poly (or NULL): the verified image's
 * midpoint coefficients (2n x NC), the next step's guess.
 * Returns S_OK, S_FAIL (not verified, NaN, undefined) or S_TABLE (a table left). */
static int tm_step(tm_tape *T, const double *y0, double h, double *ends, const double *guess,
                   int warm_iterations, double *poly);

int cdci_tm_step(tm_tape *T, const double *y0, double h, double *ends, const double *guess,
                 int warm_iterations, double *poly) {
  int status = tm_step(T, y0, h, ends, guess, warm_iterations, poly);
  T->kink = kink_at;
  return status;
}

/* The inclusion check from image (2n) and the remainders rr: at most `tries` times
 * the candidate image + [-rr, rr] (constant terms), its Picard image, and rr raised
 * where the image needs more. S_OK: verified (ends, poly written); S_FAIL: not within
 * the tries (or not finite); another status: the bounds' own. */
static int verify(tm_tape *T, const double *y0, int tries_max, double *ends, double *poly) {
  long long n2 = 2 * T->n;
  tm *image = T->image, *cand = T->cand;
  double *rr = T->rr, *need = T->need;
  int status;
  for (int tries = 0; tries < tries_max; ++tries) {
    int ok = 1;
    for (long long i = 0; i < n2; ++i) {
      if (!isfinite(rr[i])) return S_FAIL;
      cand[i] = image[i];
      cand[i].lo[0] = dn(cand[i].lo[0] - rr[i]);
      cand[i].hi[0] = up(cand[i].hi[0] + rr[i]);
    }
    if ((status = rates(T, cand)) != S_OK) return status;
    picard(T, y0, T->rates, image);
    for (long long i = 0; i < n2; ++i) {
      if (tm_isnan(&image[i])) return S_FAIL;
      need[i] = needed(&image[i], &cand[i]);
      if (!(need[i] <= rr[i])) ok = 0;
    }
    if (ok) {
      for (long long i = 0; i < n2; ++i) tm_at_end(&image[i], &ends[2 * i], &ends[2 * i + 1]);
      if (poly)
        for (long long i = 0; i < n2; ++i)
          for (int k = 0; k < NC; ++k) poly[i * NC + k] = 0.5 * image[i].lo[k] + 0.5 * image[i].hi[k];
      return S_OK;
    }
    for (long long i = 0; i < n2; ++i) rr[i] = mx(2.0 * need[i], rr[i]);
  }
  return S_FAIL;
}

static int tm_step(tm_tape *T, const double *y0, double h, double *ends, const double *guess,
                   int warm_iterations, double *poly) {
  long long n2 = 2 * T->n;
  tm *models = T->models, *image = T->image;
  double *rr = T->rr;
  int status, iterations = guess ? warm_iterations : K + 2;
  long long guessing = guess ? T->guess_warm : T->guess_cold;
  double refined[n2 * NC], top[n2];
  set_h(h);
  if (guessing > 0 && warm_iterations > 0 && T->fw &&
      fp_guess(T, y0, guess, (int)guessing, refined, top)) {
    /* the float iterations' polynomial as the image, each remainder twice its next
     * term's estimate (the last float rates' top coefficient h^(K+1) / (K+1)) and
     * 2^-46 (1 + |y0|): one inclusion check; where it fails (a decision the float
     * iterations took one way that the models leave open: a tie, a crossing; a
     * remainder estimated short) the iterations without the guess */
    for (long long i = 0; i < n2; ++i) {
      tm_const(&image[i], y0[i], y0[i]);
      for (int k = 1; k < NC; ++k) image[i].lo[k] = image[i].hi[k] = refined[i * NC + k];
      rr[i] = 2.0 * fabs(top[i]) * hup[K + 1] / (K + 1) + 0x1p-50 * (1.0 + fabs(y0[i]));
    }
    if (verify(T, y0, 1, ends, poly) == S_OK) return S_OK;
    kink_at = INFINITY;  /* the landing point as without the guess */
  }
  for (long long i = 0; i < n2; ++i) {
    tm_const(&models[i], y0[i], y0[i]);
    if (guess)
      for (int k = 1; k < NC; ++k) models[i].lo[k] = models[i].hi[k] = guess[i * NC + k];
  }
  for (int it = 0; it < iterations; ++it) {
    if ((status = rates(T, models)) != S_OK) return status;
    picard(T, y0, T->rates, it == iterations - 1 ? image : models);
  }
  for (long long i = 0; i < n2; ++i) {
    double nd = needed(&image[i], &models[i]);
    rr[i] = 2.0 * nd + 8.881784197001252e-16 * fabs(y0[i]) + 1e-300;
  }
  return verify(T, y0, VERIFY_TRIES, ends, poly);
}

long long cdci_tm_evaluations(const tm_tape *T) { return T->evaluations; }
int cdci_tm_order(void) { return K; }
int cdci_tm_slot_size(void) { return (int)sizeof(tm); }
int cdci_tm_tape_size(void) { return (int)sizeof(tm_tape); }
int cdci_tm_table_size(void) { return (int)sizeof(tm_table); }
int cdci_tm_vn_entry_size(void) { return (int)sizeof(vn_entry); }
int cdci_tm_fp_size(void) { return (int)sizeof(fp); }

/* a polynomial's value at tau from its start p0 (its other coefficients q[1..K]) */
static double poly_at(double p0, const double *q, double tau) {
  double v = q[K];
  for (int k = K - 1; k >= 1; --k) v = v * tau + q[k];
  return p0 + v * tau;
}

/* The first time in (0, h) just past which an end of a state table's argument, as
 * the warm start's polynomials predict it from y (2n), reaches a breakpoint other
 * than the one it starts on (bisection of the polynomial); h where none. A step
 * ending there crosses the breakpoint by a hair (a tie the two lines' max or min
 * takes at full order) rather than being rejected for the width of the crossing. */
static double predict_crossing(const tm_tape *T, const double *y, const double *g, double h) {
  double first = h;
  for (long long k = 0; k < T->n_tables; ++k) {
    const tm_table *t = &T->tables[k];
    if (t->kind != 0) continue;
    for (int side = 0; side < 2; ++side) {
      long long c = t->index + side * T->n;
      const double *q = g + c * NC;
      double p0 = y[c], b;
      long long seg = segment(t, p0);
      double ph = poly_at(p0, q, first);
      if (ph > t->x[seg + 1]) b = t->x[seg + 1];
      else if (ph < t->x[seg] && p0 > t->x[seg]) b = t->x[seg];
      else continue;
      double a = 0.0, e = first;
      for (int i = 0; i < 60; ++i) {
        double m = 0.5 * a + 0.5 * e;
        if (!(m > a && m < e)) break;
        if ((poly_at(p0, q, m) - b) * (p0 - b) > 0) a = m; else e = m;
      }
      if (e < first) first = e;
    }
  }
  return first;
}

/* The step controller of validated.py's validated_propagate, the same decisions in
 * the same float arithmetic (its loop, line for line), with every step in C: y (2n)
 * from t0 to t1, in place (min_fraction, width_retries: its MIN_STEP_FRACTION and
 * WIDTH_RETRIES; VERIFY_TRIES is this file's). counts: accepted, rejected (in and
 * out). Returns 0 at t1; else 1 and y, counts as they were: validated.py then reruns
 * the propagation step by step and raises the error it meets (or takes a step the C
 * could not). */
int cdci_tm_propagate(tm_tape *T, double t0, double t1, double *y, double rtol, double atol,
                      long long max_steps, double min_fraction, int width_retries,
                      int warm_iterations, long long *counts) {
  long long n = T->n, n2 = 2 * n;
  double span = t1 - t0, t = t0, h = span < 0.05 ? span : 0.05;
  double min_step = min_fraction * span;
  double ends[4 * n], z[n2], lo[n], hi[n], width[n2], p_lo[n], p_hi[n];
  double p_h = 0, p_ratio = 0, p_rate = 0, guess[n2 * NC], poly[n2 * NC], p_poly[n2 * NC];
  int pending = 0, widths = 0, order = K, warm = 0;
  double resume = 0.0;  /* after a landing on a kink: the rest of the step that found it */
  int landing = 0, landed = 0;  /* the step is a landing; landings in a row */
  long long accepted = counts[0], rejected = counts[1];
  memcpy(z, y, sizeof(double) * n2);
  while (t < t1) {
    if (accepted + rejected >= max_steps) return 1;
    int last = t + h >= t1 || t1 - (t + h) < min_step;
    if (last) h = t1 - t;
    if (warm) {
      double hk = predict_crossing(T, z, guess, h);
      /* not within 2^-10 of the start (an end a hair behind a breakpoint: the verified
       * steps' landings take it) */
      if (hk < h && hk >= 0x1p-10 * h && hk > min_step && t1 - (t + hk) >= min_step) {
        resume = h - hk;  /* past the breakpoint, the step goes on */
        h = hk;
        last = 0;
      }
    }
    int status = cdci_tm_step(T, z, h, ends, warm ? guess : NULL, warm_iterations, poly);
    if (status != S_OK) {
      if (h <= min_step) return 1;
      rejected++;
      warm = 0;
      h = mx(0.25 * h, min_step);
      resume = 0.0;
      continue;
    }
    double ratio = -INFINITY;
    int finite = 1, nan_ratio = 0;
    for (long long i = 0; i < n; ++i) {
      lo[i] = ends[2 * i];
      hi[i] = ends[2 * (n + i) + 1];
      if (!isfinite(lo[i]) || !isfinite(hi[i])) finite = 0;
    }
    for (long long i = 0; i < n2; ++i) {
      width[i] = ends[2 * i + 1] - ends[2 * i];
      double q = width[i] / (atol + rtol * fabs(z[i]));
      if (q != q) nan_ratio = 1;
      else if (q > ratio) ratio = q;
    }
    if (nan_ratio) ratio = NAN;
    if (!finite) {
      rejected++;
      if (h <= min_step) return 1;
      warm = 0;
      h *= 0.25;
      resume = 0.0;
      continue;
    }
    if (ratio > 1.0 && pending && ratio / h >= 0.5 * p_rate) {
      h = p_h;
      ratio = p_ratio;
      memcpy(lo, p_lo, sizeof(double) * n);
      memcpy(hi, p_hi, sizeof(double) * n);
      last = t + h >= t1 || t1 - (t + h) < min_step;
      ratio = pow(0.9, order + 1);
      memcpy(poly, p_poly, sizeof(double) * n2 * NC);  /* the longer step's polynomial */
      resume = 0.0;
    } else if (ratio > 1.0 && widths < width_retries && h > min_step) {
      rejected++;
      widths++;
      pending = 1;
      p_h = h; p_ratio = ratio; p_rate = ratio / h;
      memcpy(p_lo, lo, sizeof(double) * n);
      memcpy(p_hi, hi, sizeof(double) * n);
      memcpy(p_poly, poly, sizeof(double) * n2 * NC);
      double f = 0.9 * pow(ratio, -1.0 / (order + 1)), kink = T->kink;
      /* land on a kink; not a third time in a row (a kink that slides ahead) */
      if (kink > min_step && kink < h && landed < 2) {
        resume = h - kink;
        h = kink;
        landing = 1;
        landed++;
      } else {
        resume = 0.0;
        landing = 0;
        h *= f > 0.1 ? f : 0.1;
      }
      /* the same start: the same polynomial in tau */
      memcpy(guess, poly, sizeof(double) * n2 * NC);
      warm = warm_iterations > 0;
      continue;
    }
    widths = 0;
    pending = 0;
    accepted++;
    t = last ? t1 : t + h;
    warm = warm_iterations > 0 && shift_poly(poly, h, guess, n2);
    const double *dl = T->dom_lo, *dh = T->dom_hi;
    for (long long i = 0; i < n; ++i) {
      /* np.minimum(np.maximum(v, lo), hi): NaN-free here */
      double a = lo[i] > dl[i] ? lo[i] : dl[i], b = hi[i] > dl[i] ? hi[i] : dl[i];
      z[i] = a < dh[i] ? a : dh[i];
      z[n + i] = b < dh[i] ? b : dh[i];
    }
    for (long long i = 0; i < n; ++i)
      if (!(z[i] <= z[n + i])) return 1;
    double grow;
    if (ratio == 0.0) grow = 4.0;
    else {
      double f = 0.9 * pow(ratio, -1.0 / (order + 1));
      double g = 0.2 >= f || f != f ? 0.2 : f;  /* Python's max(0.2, f) */
      grow = 4.0 <= g ? 4.0 : g;                /* min(4.0, g) */
    }
    h *= grow;
    if (resume > h) h = resume;  /* past the kink, the step that found it goes on */
    resume = 0.0;
    if (!landing) landed = 0;
    landing = 0;
  }
  memcpy(y, z, sizeof(double) * n2);
  counts[0] = accepted;
  counts[1] = rejected;
  return 0;
}
