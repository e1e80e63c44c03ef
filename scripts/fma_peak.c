// The fp32 FMA peak of one core, the reference of docs/results/perf.md: 12 independent FMA
// chains held in registers (enough to cover 2 pipes x 4-5 cycles of latency), at AVX-512
// (16 lanes) and at AVX2 (8 lanes), the best of 3 runs. Run one per core at once for the
// machine's peak:
//   cc -O2 -o /tmp/fma_peak scripts/fma_peak.c && /tmp/fma_peak & /tmp/fma_peak; wait
// Keep the accumulators as named variables: an array of them compiles to a load and a store
// per FMA, which measures store forwarding (a quarter of the peak here), not the FMA pipes.
#include <immintrin.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + t.tv_nsec * 1e-9; }
#define CHAINS(T, SET, FMA, ADD) \
  T x = SET(0.999999f), y = SET(1e-7f); \
  T a0 = SET(0), a1 = SET(1), a2 = SET(2), a3 = SET(3), a4 = SET(4), a5 = SET(5), a6 = SET(6), a7 = SET(7), a8 = SET(8), a9 = SET(9), a10 = SET(10), a11 = SET(11); \
  double t0 = now(); \
  for (long k = 0; k < iters; k++) { \
    a0 = FMA(a0, x, y); a1 = FMA(a1, x, y); a2 = FMA(a2, x, y); a3 = FMA(a3, x, y); a4 = FMA(a4, x, y); a5 = FMA(a5, x, y); \
    a6 = FMA(a6, x, y); a7 = FMA(a7, x, y); a8 = FMA(a8, x, y); a9 = FMA(a9, x, y); a10 = FMA(a10, x, y); a11 = FMA(a11, x, y); \
  } \
  double t = now() - t0; \
  T s = ADD(ADD(ADD(a0, a1), ADD(a2, a3)), ADD(ADD(ADD(a4, a5), ADD(a6, a7)), ADD(ADD(a8, a9), ADD(a10, a11)))); \
  float out[16]; memcpy(out, &s, sizeof s); if (out[0] == 42.0f) printf("!");
__attribute__((target("avx512f"))) static double run512(long iters) { CHAINS(__m512, _mm512_set1_ps, _mm512_fmadd_ps, _mm512_add_ps) return iters * 12.0 * 16 * 2 / t; }
__attribute__((target("avx2,fma"))) static double run256(long iters) { CHAINS(__m256, _mm256_set1_ps, _mm256_fmadd_ps, _mm256_add_ps) return iters * 12.0 * 8 * 2 / t; }
int main(void) {
  long iters = 400000000;
  double b512 = 0, b256 = 0;
  for (int r = 0; r < 3; r++) {
    double g = run256(iters / 2); if (g > b256) b256 = g;
    if (__builtin_cpu_supports("avx512f")) { g = run512(iters / 4); if (g > b512) b512 = g; }
  }
  printf("avx2-fma %.1f GFLOP/s  avx512f %.1f GFLOP/s\n", b256 / 1e9, b512 / 1e9);
  return 0;
}
