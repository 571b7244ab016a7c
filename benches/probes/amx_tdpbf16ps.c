// Does AMX's TDPBF16PS add like any simple model of f32 arithmetic? (docs/speed.md, issue 15)
//
//     gcc -O1 -frounding-math -mamx-tile -mamx-bf16 amx_tdpbf16ps.c -o amx -lm -lquadmath && ./amx
//
// 2000 random 16x16x32 tile products, for two ranges of values; each output compared bit for bit
// with four models of its accumulation. Needs a CPU with AMX-BF16 and a kernel that grants the tile
// state (prints "no AMX" otherwise).
#include <fenv.h>
#include <math.h>
#include <quadmath.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <immintrin.h>
#include <sys/syscall.h>
#include <unistd.h>

typedef struct { uint8_t palette, start; uint8_t res[14]; uint16_t colsb[16]; uint8_t rows[16]; } cfg_t;
static float bf(uint16_t b) { uint32_t u = (uint32_t)b << 16; float f; memcpy(&f, &u, 4); return f; }
static uint16_t to_bf(float f) { uint32_t u; memcpy(&u, &f, 4); return (u + 0x7fff + ((u >> 16) & 1)) >> 16; }
static float ftz(float f) { return fpclassify(f) == FP_SUBNORMAL ? copysignf(0.f, f) : f; }
static float rnd(int spread) { return ((rand() / (float)RAND_MAX) - 0.5f) * powf(2, (rand() % (2 * spread)) - spread); }

int main(void) {
  if (syscall(SYS_arch_prctl, 0x1023 /* ARCH_REQ_XCOMP_PERM */, 18 /* XTILEDATA */)) { puts("no AMX"); return 1; }
  cfg_t c; memset(&c, 0, sizeof c); c.palette = 1;
  for (int t = 0; t < 3; t++) { c.rows[t] = 16; c.colsb[t] = 64; }
  _tile_loadconfig(&c);
  static uint16_t A[16 * 32], B[16 * 32]; static float C[256], C0[256];
  const char *names[4] = {"in order, nearest, denormals flushed", "each pair with one rounding",
                          "the whole row exact, then rounded", "in order, toward zero"};
  for (int spread = 3; spread <= 20; spread += 17) {
    long miss[4] = {0}, total = 0;
    srand(1);
    for (int trial = 0; trial < 2000; trial++) {
      for (int i = 0; i < 512; i++) { A[i] = to_bf(rnd(spread)); B[i] = to_bf(rnd(spread)); }
      for (int i = 0; i < 256; i++) C0[i] = rnd(spread < 15 ? spread : 15);
      memcpy(C, C0, sizeof C);
      _tile_loadd(0, C, 64); _tile_loadd(1, A, 64); _tile_loadd(2, B, 64);
      _tile_dpbf16ps(0, 1, 2); _tile_stored(0, C, 64);
      for (int m = 0; m < 16; m++) for (int n = 0; n < 16; n++) {
        volatile float s[4]; for (int k = 0; k < 4; k++) s[k] = C0[m * 16 + n];
        __float128 q = C0[m * 16 + n];
        for (int k = 0; k < 16; k++) {
          float p0 = bf(A[m * 32 + 2 * k]) * bf(B[k * 32 + 2 * n]);  // exact: 8 x 8 bits
          float p1 = bf(A[m * 32 + 2 * k + 1]) * bf(B[k * 32 + 2 * n + 1]);
          s[0] = ftz(ftz(s[0] + ftz(p0)) + ftz(p1));
          s[1] = (float)((double)s[1] + (double)p0 + (double)p1);
          q += (__float128)p0; q += (__float128)p1;
          fesetround(FE_TOWARDZERO); s[3] = s[3] + p0; s[3] = s[3] + p1; fesetround(FE_TONEAREST);
        }
        s[2] = (float)q;
        total++;
        for (int k = 0; k < 4; k++) { float v = s[k]; if (memcmp(&v, &C[m * 16 + n], 4)) miss[k]++; }
      }
    }
    printf("values within 2^+-%d: %ld outputs\n", spread, total);
    for (int k = 0; k < 4; k++) printf("  %-40s differs in %5.1f %%\n", names[k], 100.0 * miss[k] / total);
  }
  _tile_release();
  return 0;
}
