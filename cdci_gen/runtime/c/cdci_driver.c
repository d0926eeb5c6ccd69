/* cdci-gen propagate driver: table range queries and an embedded Runge-Kutta pair.
   Mirrors cdci_gen/runtime/tables.py and cdci_gen/runtime/integrate.py.

   Compiled as it is, with two headers written for each build by
   cdci_gen/runtime/compiled.py (docs/architecture.md, "The compile contract"):
   cdci_build.h, the model's sizes (N_X, N_U, N_TH, N_TAB, N_DER, the work sizes
   SZ_* and DER_SZ_*), the tables' and the integrator's constants (BLOCK,
   SHORT_LEVELS, REL_TABLE, ABS_TABLE, SAFETY, ...) and the Runge-Kutta tableau
   (RK_A, RK_B, RK_E5, RK_E3, STAGES, EXPONENT, COMBINED_ESTIMATE); and
   cdci_bounds.h, the build recipe's part: the definition of cdci_bounds where
   the recipe has it here (units, tape), the derived inverses' declarations and
   their table CDCI_DERIVED_FNS. */
#include "cdci_build.h"
#include "cdci_fmin_fmax.h"
#include "cdci_round.h"
#include <string.h>

typedef long long int cdci_int;
int cdci_bounds(const double** arg, double** res, cdci_int* iw, double* w, int mem);
#include "cdci_bounds.h"
#define N1(k) ((k) > 0 ? (k) : 1)

typedef struct {
  cdci_int n; const double* x; const double* y;
  const double* short_min; const double* short_max;
  cdci_int n_blocks; const double* block_min; const double* block_max;
  cdci_int kind; cdci_int index;
} cdci_table;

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
   breakpoint strictly between them within [STARTED, 1 - LANDING], else 1 */
static double first_crossing(const double* x, cdci_int n, double a, double a_new) {
  if (!(a_new != a)) return 1.0;
  int up = a_new > a;
  cdci_int k = up ? upper_bound(x, n, a) : lower_bound(x, n, a) - 1;
  while (up ? (k < n && x[k] < a_new) : (k >= 0 && x[k] > a_new)) {
    double fraction = (x[k] - a) / (a_new - a);
    if (fraction > 1.0 - LANDING) return 1.0;
    if (fraction >= STARTED) return fraction;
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
  for (tries = 0; tries < JUMP_TRIES && !fits; ++tries) {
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
    add[i] = h * fabs(g[i] - f[i]) + ROUNDING * (fabs(y_new[i]) + h * fabs(rate));
  }
  return 0;
}

/* as integrate.reject_factor: what a step the error control rejects (norm > 1) is
   multiplied by */
static double reject_factor(double norm, double exponent) {
  double factor = SAFETY * pow(norm, -exponent);
  return factor > MIN_FACTOR ? factor : MIN_FACTOR;
}

/* in: x_lo, x_hi, u_lo, u_hi, th_lo, th_hi, dom_lo, dom_hi
   out: y (2n; on success the widened, clipped result), margin (2n), info (8),
   fail_box (2n) */
int cdci_propagate(double t0, double t1, const double* in, double* out, const cdci_table* tabs,
                   double rtol, double atol, cdci_int max_steps) {
  enum { D = 2 * N_X, MAX_STAGES = STAGES > LO_STAGES ? STAGES : LO_STAGES };
  double y[D], y_new[D], f[D], k[MAX_STAGES + 1][D], tmp[D], err[D], scale[D];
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
  double t = t0, min_step = MIN_STEP_FRACTION * span;
  int after_reject = 0, stage_code = 0, have_free = 0, jumps = 0, recovering = 0;
  /* as integrate.integrate: the next recovery's length, and whether the next step is
     the main pair's first after a recovery (its probe) */
  int recovery_length = RECOVERY_STEPS, probing = 0;
  double h_free = 0.0, h_rejected = h, h_good = h, jump_below = JUMP_FRACTION * span;
  while (t < t1) {
    if (accepted + rejected >= max_steps) { c.info[3] = t; code = 4; goto done; }
    int last = (t + h >= t1) || (t1 - (t + h) < min_step);
    if (last) h = t1 - t;
    c.t = t;
    /* as integrate.integrate: the recovery pair after a rejection (RECOVERY) */
    int low = RECOVERY && (after_reject || recovering);
    const double* const* A = low ? LO_A : RK_A;
    const double *B = low ? LO_B : RK_B, *E5 = low ? LO_E5 : RK_E5;
    int stages = low ? LO_STAGES : STAGES, combined = low ? 0 : COMBINED_ESTIMATE;
    double exponent = low ? LO_EXPONENT : EXPONENT;
    memcpy(k[0], f, sizeof f);
    int failed = 0;
    for (s = 1; s < stages && !failed; ++s) {
      for (i = 0; i < D; ++i) {
        double acc = 0.0;
        for (r = 0; r < s; ++r) acc += A[s][r] * k[r][i];
        tmp[i] = y[i] + h * acc;
      }
      code = stage(&c, tmp, k[s]);
      if (code) failed = 1;
    }
    if (!failed) {
      for (i = 0; i < D; ++i) {
        double acc = 0.0;
        for (r = 0; r < stages; ++r) acc += B[r] * k[r][i];
        y_new[i] = y[i] + h * acc;
      }
      code = stage(&c, y_new, k[stages]);
      if (code) failed = 1;
    }
    if (failed) {
      evaluations += stages + 1;
      stage_code = code;
      if (h <= min_step) goto done;
      rejected += 1;
      h *= FAIL_FACTOR;
      after_reject = 1;
      continue;
    }
    evaluations += stages;
    /* as integrate.local_error: |e5|, or e5^2 / hypot(e5, e3 / 10), per component */
    for (i = 0; i < D; ++i) {
      double acc5 = 0.0, acc3 = 0.0;
      for (r = 0; r <= stages; ++r) acc5 += E5[r] * k[r][i];
      double e5 = h * acc5;
      if (!combined) { err[i] = fabs(e5); continue; }
      for (r = 0; r <= stages; ++r) acc3 += RK_E3[r] * k[r][i];
      double e3 = h * acc3, scale_e = hypot(e5, 0.1 * e3);
      err[i] = scale_e > 0.0 ? fabs(e5) * (fabs(e5) / scale_e) : 0.0;
    }
    double norm = err_norm(err, y, y_new, rtol, atol);
    if (norm <= 1.0 && N_TAB > 0) {
      double fraction = crossing(&c, y, y_new);
      if (fraction < 1.0) {
        /* a step that passed the error control lands just past the kink
           (integrate.integrate): a retry, counted as a rejected step */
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
        for (r = 0; r < stages; ++r) size += fabs(B[r]) * fabs(k[r][i]);
        double tol = atol + rtol * fmax(fabs(y[i]), fabs(y_new[i]));
        double step = tol + ROUNDING * (fabs(y_new[i]) + stages * h * size);
        margin[i] = cdci_up(margin[i] + step);
        y[i] = y_new[i]; f[i] = k[stages][i];
      }
      accepted += 1;
      if (recovering > 0) recovering -= 1;
      if (probing && !low) recovery_length = RECOVERY_STEPS;
      probing = low && recovering == 0;
      h_good = h;
      double factor = norm == 0.0 ? MAX_FACTOR : SAFETY * pow(norm, -exponent);
      if (factor < MIN_FACTOR) factor = MIN_FACTOR;
      if (factor > MAX_FACTOR) factor = MAX_FACTOR;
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
      h *= reject_factor(norm, exponent);
      after_reject = 1;
      if (probing && !low)
        recovery_length = 2 * recovery_length < RECOVERY_MAX ? 2 * recovery_length : RECOVERY_MAX;
      probing = 0;
      recovering = recovery_length;
      if (h < jump_below && stage_code == 0 && jumps < MAX_JUMPS) {
        /* as integrate.integrate: straddling a jump of the bound dynamics */
        double h_jump = h_rejected < t1 - t ? h_rejected : t1 - t;
        code = jump_step(&c, y, f, h_jump, y_new, err, &evaluations);
        if (code) goto done;
        jumps += 1;
        accepted += 1;
        t = h_jump >= t1 - t ? t1 : t + h_jump;
        for (i = 0; i < D; ++i) {
          margin[i] = cdci_up(margin[i] + err[i]);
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
      double lo = margin[i] == 0.0 ? y[i] : cdci_dn(y[i] - margin[i]);
      double hi = margin[N_X + i] == 0.0 ? y[N_X + i]
                                         : cdci_up(y[N_X + i] + margin[N_X + i]);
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
static const cdci_fn DERIVED_FNS[N1(N_DER)] = {CDCI_DERIVED_FNS};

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
