// OpenCV's BORDER_REFLECT_101 index reflection, shared by the blur kernels.
#ifndef JAGUAR_REFLECT_GLSL
#define JAGUAR_REFLECT_GLSL

// BORDER_REFLECT_101 for any line length (periodic with period 2 (n - 1)). The remainder comes
// from a float division: CPU drivers run both sides of the border test for every invocation,
// and an integer % becomes one scalar division per lane there (it was most of a pass's time).
// Exact for |i| < 2^22; the two corrections absorb the quotient's rounding.
int reflect101(int i, int n) {
  const int period = max(2 * (n - 1), 1);  // n == 1: every index maps to 0
  int m = i - int(floor(float(i) / float(period))) * period;
  m += m < 0 ? period : 0;
  m -= m >= period ? period : 0;
  return min(m, period - m);
}

#endif
