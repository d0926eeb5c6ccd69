/* The bounds of a large model as an instruction tape (CasADi's algorithm of the
   Function: op, result slot, two operand slots) run by this interpreter instead
   of straight-line C: gcc's time on straight-line code grows faster than its
   length (a 29-state car model: 753 s at -O2), the interpreter compiles in
   constant time. Included by the driver in place of a compiled cdci_bounds
   (cdci_bounds.h of a tape build). Its cases, cdci_tape_cases.h, are written for
   each build from cdci_gen/runtime/compiled.py's TAPE_OPS: each the C expression
   CasADi's code generator prints for the op (casadi_fmin is fmin, casadi_sq
   x*x, ...), and the build uses -ffp-contract=off, so a tape gives the compiled
   code's results bit for bit. The tape itself (TAPE_LENGTH instructions) is
   assembled into the library: .incbin of the binary files written beside the
   driver. */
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
#include "cdci_tape_cases.h"
      default: return 1;
    }
  }
  return 0;
}
