/* The neighbouring floats, inline: cdci_dn(x) is nextafter(x, -INFINITY) and
   cdci_up(x) nextafter(x, INFINITY), bit for bit (a NaN and the infinity in the
   direction stay; 0 and -0 go to the smallest subnormal of the direction's sign;
   the other infinity to the largest finite float), without libm's call. Shared by
   the propagate driver (cdci_driver.c: the default mode's margins and outward
   rounding) and the validated mode's Taylor models (cdci_taylor.c); a libm
   nextafter call was ~2 M instructions of a 600-s railway observer run. */
#ifndef CDCI_ROUND_H
#define CDCI_ROUND_H
#include <math.h>

static inline double cdci_dn(double x) {
  union { double d; long long i; } u = {x};
  if (x != x || x == -INFINITY) return x;
  if (x == 0) return -4.9406564584124654e-324;
  u.i += x > 0 ? -1 : 1;
  return u.d;
}

static inline double cdci_up(double x) {
  union { double d; long long i; } u = {x};
  if (x != x || x == INFINITY) return x;
  if (x == 0) return 4.9406564584124654e-324;
  u.i += x > 0 ? 1 : -1;
  return u.d;
}
#endif
