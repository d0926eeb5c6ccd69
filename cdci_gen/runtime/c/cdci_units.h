/* What each unit file of a large model's bounds starts with
   (cdci_gen/runtime/units.py): the driver's fmin and fmax, the interpreter's sign
   (OP_SIGN), and the branch-free forms of the selections and tests. */
#ifndef CDCI_UNITS_H
#define CDCI_UNITS_H
#include "cdci_fmin_fmax.h"
static inline double cdci_sign(double x) { return x < 0 ? -1 : x > 0 ? 1 : x; }

/* Branch-free forms of the selections and tests of the bounds (on single_track: 5800
   fmin, 5900 fmax, 10 000 (c ? a : 0), 5200 comparisons, 4700 negations of 61 000
   instructions): compiled as branches (gcc turns a 0/1 test feeding a selection into a
   jump) they were mispredicted and the code lost its locality. Each gives exactly the
   value of the C expression it replaces, signed zeros and NaN included: fmin / fmax as
   the driver's cdci_fmin / cdci_fmax (minsd / maxsd, i.e. x < y ? x : y, x > y ? x :
   y, and x where y is NaN), c ? a : 0 as a mask of c != 0 (true for NaN), each
   comparison as its SSE2 mask (ordered <, <=, ==; unordered or !=) and 1.0, ! and &&
   and || as masks of != 0 and 1.0. Elsewhere, the C expressions (tests/test_units.py). */
#if defined(__SSE2__)
#include <emmintrin.h>
#define CDCI_V(x) _mm_set_sd(x)
#define CDCI_ONE(mask) _mm_cvtsd_f64(_mm_and_pd((mask), _mm_set_sd(1.0)))
#define CDCI_TRUE(x) _mm_cmpneq_sd(CDCI_V(x), _mm_setzero_pd())
static inline double cdci_pick(__m128d mask, __m128d a, __m128d b) {
  return _mm_cvtsd_f64(_mm_or_pd(_mm_and_pd(mask, a), _mm_andnot_pd(mask, b)));
}
static inline double cdci_min(double x, double y) {
  __m128d a = CDCI_V(x), b = CDCI_V(y);
  return cdci_pick(_mm_cmpunord_sd(b, b), a, _mm_min_sd(a, b));
}
static inline double cdci_max(double x, double y) {
  __m128d a = CDCI_V(x), b = CDCI_V(y);
  return cdci_pick(_mm_cmpunord_sd(b, b), a, _mm_max_sd(a, b));
}
static inline double cdci_if_else_zero(double c, double a) {
  return _mm_cvtsd_f64(_mm_and_pd(CDCI_TRUE(c), CDCI_V(a)));
}
#define CDCI_TEST(name, mask) \
  static inline double name(double x, double y) { return CDCI_ONE(mask); }
CDCI_TEST(cdci_lt, _mm_cmplt_sd(CDCI_V(x), CDCI_V(y)))
CDCI_TEST(cdci_le, _mm_cmple_sd(CDCI_V(x), CDCI_V(y)))
CDCI_TEST(cdci_eq, _mm_cmpeq_sd(CDCI_V(x), CDCI_V(y)))
CDCI_TEST(cdci_ne, _mm_cmpneq_sd(CDCI_V(x), CDCI_V(y)))
CDCI_TEST(cdci_and, _mm_and_pd(CDCI_TRUE(x), CDCI_TRUE(y)))
CDCI_TEST(cdci_or, _mm_or_pd(CDCI_TRUE(x), CDCI_TRUE(y)))
static inline double cdci_not(double x) {
  return CDCI_ONE(_mm_cmpeq_sd(CDCI_V(x), _mm_setzero_pd()));
}
#else
static inline double cdci_min(double x, double y) { return fmin(x, y); }
static inline double cdci_max(double x, double y) { return fmax(x, y); }
static inline double cdci_if_else_zero(double c, double a) { return c ? a : 0; }
static inline double cdci_lt(double x, double y) { return x < y; }
static inline double cdci_le(double x, double y) { return x <= y; }
static inline double cdci_eq(double x, double y) { return x == y; }
static inline double cdci_ne(double x, double y) { return x != y; }
static inline double cdci_not(double x) { return !x; }
static inline double cdci_and(double x, double y) { return x && y; }
static inline double cdci_or(double x, double y) { return x || y; }
#endif
#endif
