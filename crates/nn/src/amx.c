// bf16 matrix products on Intel AMX with fp32 accumulation, for coadapt-nn's gemm module.
//
// Called from Rust only after run-time detection (CPUID, then coadapt_amx_enable), so the
// whole file may use AMX and AVX-512 instructions. Operands are packed into the tile layouts:
//   A: mp x kp bf16, row-major (kp a multiple of 32, mp of 16), zero-padded;
//   B: (kp/2) x np pairs of bf16 ("VNNI": word (k', j) = B[2k'][j] | B[2k'+1][j] << 16),
//      np a multiple of 16, zero-padded.
// Every tile is 16 rows x 64 bytes: C = 16x16 fp32, A = 16x32 bf16, B = 16 pairs x 16 bf16x2.
#include <immintrin.h>
#include <stddef.h>
#include <stdint.h>
#include <sys/syscall.h>
#include <unistd.h>

#define ARCH_REQ_XCOMP_PERM 0x1023
#define XFEATURE_XTILEDATA 18

// Asks Linux for the AMX tile state of this process (once; without it TILELOADD is SIGILL).
int coadapt_amx_enable(void) {
    return syscall(SYS_arch_prctl, ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA) == 0 ? 0 : -1;
}

// Up to 16 values v[i * stride] (i < count), the rest zero.
static inline __m512 load16(const float *v, ptrdiff_t stride, int count) {
    __mmask16 mask = (__mmask16)((1u << count) - 1u);
    if (count >= 16) mask = 0xffff;
    if (stride == 1) return _mm512_maskz_loadu_ps(mask, v);
    const __m512i idx = _mm512_mullo_epi32(
        _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
        _mm512_set1_epi32((int)stride));
    return _mm512_mask_i32gather_ps(_mm512_setzero_ps(), mask, idx, v, 4);
}

// Logical A (m x k, element (i, c) at src[i * rs + c * cs]) into the A layout.
void coadapt_amx_pack_a(const float *src, ptrdiff_t rs, ptrdiff_t cs, size_t m, size_t k,
                        uint16_t *dst, size_t mp, size_t kp) {
    for (size_t i = 0; i < mp; i++) {
        uint16_t *row = dst + i * kp;
        for (size_t c = 0; c < kp; c += 16) {
            __m256bh v;
            if (i < m && c < k) {
                int count = (int)(k - c < 16 ? k - c : 16);
                v = _mm512_cvtneps_pbh(load16(src + i * rs + c * cs, cs, count));
            } else {
                v = (__m256bh)_mm256_setzero_si256();
            }
            _mm256_store_si256((__m256i *)(row + c), (__m256i)v);
        }
    }
}

// Logical B (k x n, element (r, j) at src[r * rs + j * cs]) into the VNNI layout.
void coadapt_amx_pack_b(const float *src, ptrdiff_t rs, ptrdiff_t cs, size_t k, size_t n,
                        uint32_t *dst, size_t kp, size_t np) {
    for (size_t p = 0; p < kp / 2; p++) {
        uint32_t *row = dst + p * np;
        for (size_t j = 0; j < np; j += 16) {
            __m512i lo = _mm512_setzero_si512(), hi = _mm512_setzero_si512();
            if (j < n) {
                int count = (int)(n - j < 16 ? n - j : 16);
                if (2 * p < k) {
                    __m256bh b = _mm512_cvtneps_pbh(load16(src + 2 * p * rs + j * cs, cs, count));
                    lo = _mm512_cvtepu16_epi32((__m256i)b);
                }
                if (2 * p + 1 < k) {
                    __m256bh b =
                        _mm512_cvtneps_pbh(load16(src + (2 * p + 1) * rs + j * cs, cs, count));
                    hi = _mm512_slli_epi32(_mm512_cvtepu16_epi32((__m256i)b), 16);
                }
            }
            _mm512_store_si512((__m512i *)(row + j), _mm512_or_si512(lo, hi));
        }
    }
}

struct tile_config {
    uint8_t palette;
    uint8_t start_row;
    uint8_t reserved[14];
    uint16_t colsb[16];
    uint8_t rows[16];
};

static void configure_tiles(void) {
    struct tile_config cfg = {0};
    cfg.palette = 1;
    for (int t = 0; t < 8; t++) {
        cfg.colsb[t] = 64;
        cfg.rows[t] = 16;
    }
    _tile_loadconfig(&cfg);
}

// One 16x16 result tile from its aligned buffer into C (rows < m, cols < n of the block),
// c = tile + beta * c, where beta == 0 ignores the old c (even NaN).
static inline void store_tile(const float *tile, float *c, size_t ldc, size_t m, size_t n,
                              float beta) {
    __mmask16 mask = n >= 16 ? 0xffff : (__mmask16)((1u << n) - 1u);
    size_t rows = m < 16 ? m : 16;
    for (size_t i = 0; i < rows; i++) {
        __m512 t = _mm512_load_ps(tile + 16 * i);
        float *dst = c + i * ldc;
        if (beta != 0.0f)
            t = _mm512_fmadd_ps(_mm512_set1_ps(beta), _mm512_maskz_loadu_ps(mask, dst), t);
        _mm512_mask_storeu_ps(dst, mask, t);
    }
}

// C (m x n, row stride ldc) = A · B + beta · C, both operands packed (see the top of the file).
void coadapt_amx_matmul(const uint16_t *a, const uint32_t *b, size_t m, size_t n, size_t kp,
                        size_t np, float *c, size_t ldc, float beta) {
    _Alignas(64) float tile[4][256];
    const size_t a_stride = 2 * kp, b_stride = 4 * np;
    configure_tiles();
    for (size_t i = 0; i < m; i += 32) {
        const int two_rows = i + 16 < m;
        for (size_t j = 0; j < n; j += 32) {
            const int two_cols = j + 16 < n;
            _tile_zero(0);
            _tile_zero(1);
            _tile_zero(2);
            _tile_zero(3);
            for (size_t p = 0; p < kp; p += 32) {
                const uint16_t *a0 = a + i * kp + p;
                const uint32_t *b0 = b + (p / 2) * np + j;
                _tile_loadd(4, a0, a_stride);
                _tile_loadd(6, b0, b_stride);
                _tile_dpbf16ps(0, 4, 6);
                if (two_cols) {
                    _tile_loadd(7, b0 + 16, b_stride);
                    _tile_dpbf16ps(1, 4, 7);
                }
                if (two_rows) {
                    _tile_loadd(5, a0 + 16 * kp, a_stride);
                    _tile_dpbf16ps(2, 5, 6);
                    if (two_cols) _tile_dpbf16ps(3, 5, 7);
                }
            }
            _tile_stored(0, tile[0], 64);
            _tile_stored(1, tile[1], 64);
            _tile_stored(2, tile[2], 64);
            _tile_stored(3, tile[3], 64);
            float *c0 = c + i * ldc + j;
            store_tile(tile[0], c0, ldc, m - i, n - j, beta);
            if (two_cols) store_tile(tile[1], c0 + 16, ldc, m - i, n - j - 16, beta);
            if (two_rows) {
                store_tile(tile[2], c0 + 16 * ldc, ldc, m - i - 16, n - j, beta);
                if (two_cols) store_tile(tile[3], c0 + 16 * ldc + 16, ldc, m - i - 16, n - j - 16, beta);
            }
        }
    }
    _tile_release();
}
