/* fmin and fmax as inline functions, for the driver, the CasADi-generated bounds
   and the units (cdci_gen/runtime/compiled.py, docs/architecture.md, "The compile
   contract"). gcc turns fmin/fmax into libm calls unless -ffinite-math-only
   -fno-signed-zeros; the bounds are mostly min/max, and those calls were a third
   of propagate. These give glibc's x86-64 results exactly (minsd/maxsd:
   x < y ? x : y, x > y ? x : y; the other operand where one is NaN), so the
   results stay bit for bit those of the libm calls (tests/test_compiled.py). */
#ifndef CDCI_FMIN_FMAX_H
#define CDCI_FMIN_FMAX_H
#include <math.h>
static inline double cdci_fmin(double x, double y) { return (x < y || y != y) ? x : y; }
static inline double cdci_fmax(double x, double y) { return (x > y || y != y) ? x : y; }
#define fmin(x, y) cdci_fmin(x, y)
#define fmax(x, y) cdci_fmax(x, y)
#endif
