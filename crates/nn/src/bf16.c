// bf16 matrix products with fp32 accumulation, for coadapt-nn's gemm module, on two kernels:
// Intel AMX tiles (TDPBF16PS), and AVX512-BF16 vectors (VDPBF16PS) for CPUs without AMX.
//
// Called from Rust only after run-time detection (CPUID, then coadapt_amx_enable for AMX), so
// the whole file may use these instructions. Both kernels read the same packed layouts:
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

// Up to 16 values v[i * stride] (i < count; count may be <= 0 or > 16), the rest zero.
static inline __m512 load16(const float *v, ptrdiff_t stride, ptrdiff_t count) {
    __mmask16 mask = count >= 16 ? 0xffff : count <= 0 ? 0 : (__mmask16)((1u << count) - 1u);
    if (stride == 1) return _mm512_maskz_loadu_ps(mask, v);
    const __m512i idx = _mm512_mullo_epi32(
        _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
        _mm512_set1_epi32((int)stride));
    return _mm512_mask_i32gather_ps(_mm512_setzero_ps(), mask, idx, v, 4);
}

// load16 of contiguous values, rounded to bf16 and widened into the low halves of 16 words.
static inline __m512i load16_words(const float *v, ptrdiff_t count) {
    return _mm512_cvtepu16_epi32((__m256i)_mm512_cvtneps_pbh(load16(v, 1, count)));
}

// Transposes 16 x 16 words in place: word b of r[a] becomes word a of r[b]. Within each
// 128-bit lane first (4 x 4 blocks), then the lanes across the four groups of 4 rows.
static inline void transpose16(__m512i r[16]) {
    __m512i t[16];
    for (int i = 0; i < 16; i += 2) {
        t[i] = _mm512_unpacklo_epi32(r[i], r[i + 1]);
        t[i + 1] = _mm512_unpackhi_epi32(r[i], r[i + 1]);
    }
    // Now r[g + s], lane L, holds word 4L + s of rows g..g+3 (g a multiple of 4).
    for (int g = 0; g < 16; g += 4) {
        r[g] = _mm512_unpacklo_epi64(t[g], t[g + 2]);
        r[g + 1] = _mm512_unpackhi_epi64(t[g], t[g + 2]);
        r[g + 2] = _mm512_unpacklo_epi64(t[g + 1], t[g + 3]);
        r[g + 3] = _mm512_unpackhi_epi64(t[g + 1], t[g + 3]);
    }
    for (int s = 0; s < 4; s++) {
        __m512i x = _mm512_shuffle_i32x4(r[s], r[4 + s], 0x44), y = _mm512_shuffle_i32x4(r[s], r[4 + s], 0xee);
        __m512i z = _mm512_shuffle_i32x4(r[8 + s], r[12 + s], 0x44), w = _mm512_shuffle_i32x4(r[8 + s], r[12 + s], 0xee);
        t[s] = _mm512_shuffle_i32x4(x, z, 0x88);
        t[4 + s] = _mm512_shuffle_i32x4(x, z, 0xdd);
        t[8 + s] = _mm512_shuffle_i32x4(y, w, 0x88);
        t[12 + s] = _mm512_shuffle_i32x4(y, w, 0xdd);
    }
    for (int i = 0; i < 16; i++) r[i] = t[i];
}

// A transposed in memory (rs == 1: the i of a column c are contiguous), such as the gradient
// of a layer's output in its weight gradient. A gather per row would read 16 cache lines per
// 16 values; instead 16 rows x 32 columns are read a column at a time, paired into words
// (A[i][c] | A[i][c+1] << 16), transposed in registers and stored a row at a time.
static void pack_a_columns(const float *src, ptrdiff_t cs, size_t m, size_t k, uint16_t *dst,
                           size_t mp, size_t kp) {
    for (size_t i = 0; i < mp; i += 16) {
        ptrdiff_t rows = (ptrdiff_t)m - (ptrdiff_t)i;
        for (size_t c = 0; c < kp; c += 32) {
            __m512i w[16];
            for (int q = 0; q < 16; q++) {
                size_t c0 = c + 2 * q;
                __m512i lo = c0 < k ? load16_words(src + i + c0 * cs, rows) : _mm512_setzero_si512();
                __m512i hi = c0 + 1 < k ? load16_words(src + i + (c0 + 1) * cs, rows) : _mm512_setzero_si512();
                w[q] = _mm512_or_si512(lo, _mm512_slli_epi32(hi, 16));
            }
            transpose16(w);
            for (int t = 0; t < 16; t++) _mm512_store_si512((__m512i *)(dst + (i + t) * kp + c), w[t]);
        }
    }
}

// Logical A (m x k, element (i, c) at src[i * rs + c * cs]) into the A layout.
void coadapt_amx_pack_a(const float *src, ptrdiff_t rs, ptrdiff_t cs, size_t m, size_t k,
                        uint16_t *dst, size_t mp, size_t kp) {
    if (rs == 1 && cs != 1) {
        pack_a_columns(src, cs, m, k, dst, mp, kp);
        return;
    }
    for (size_t i = 0; i < mp; i++) {
        uint16_t *row = dst + i * kp;
        for (size_t c = 0; c < kp; c += 16) {
            __m256bh v;
            if (i < m && c < k) {
                v = _mm512_cvtneps_pbh(load16(src + i * rs + c * cs, cs, (ptrdiff_t)(k - c)));
            } else {
                v = (__m256bh)_mm256_setzero_si256();
            }
            _mm256_store_si256((__m256i *)(row + c), (__m256i)v);
        }
    }
}

// B transposed in memory (rs == 1: a column j is contiguous), such as a layer's weights in its
// forward product. A run of 32 values of a column rounds, in order, to the 16 words of pairs
// that column holds in the VNNI layout; 16 columns of them are transposed in registers and
// stored a row of the layout at a time.
static void pack_b_columns(const float *src, ptrdiff_t cs, size_t k, size_t n, uint32_t *dst,
                           size_t kp, size_t np) {
    for (size_t j = 0; j < np; j += 16) {
        for (size_t r = 0; r < kp; r += 32) {
            ptrdiff_t left = (ptrdiff_t)k - (ptrdiff_t)r;
            __m512i w[16];
            for (int q = 0; q < 16; q++) {
                const float *col = src + (j + q) * cs + r;
                w[q] = j + q < n ? (__m512i)_mm512_cvtne2ps_pbh(load16(col + 16, 1, left - 16), load16(col, 1, left))
                                 : _mm512_setzero_si512();
            }
            transpose16(w);
            for (int t = 0; t < 16; t++) _mm512_store_si512((__m512i *)(dst + (r / 2 + t) * np + j), w[t]);
        }
    }
}

// Logical B (k x n, element (r, j) at src[r * rs + j * cs]) into the VNNI layout.
void coadapt_amx_pack_b(const float *src, ptrdiff_t rs, ptrdiff_t cs, size_t k, size_t n,
                        uint32_t *dst, size_t kp, size_t np) {
    if (rs == 1 && cs != 1) {
        pack_b_columns(src, cs, k, n, dst, kp, np);
        return;
    }
    for (size_t p = 0; p < kp / 2; p++) {
        uint32_t *row = dst + p * np;
        for (size_t j = 0; j < np; j += 16) {
            __m512i lo = _mm512_setzero_si512(), hi = _mm512_setzero_si512();
            if (j < n) {
                ptrdiff_t count = (ptrdiff_t)(n - j);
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

// One row of accumulated results into C: c = acc + beta * c, the columns in mask.
static inline void store_row(__m512 acc, float *dst, __mmask16 mask, float beta) {
    if (beta != 0.0f)
        acc = _mm512_fmadd_ps(_mm512_set1_ps(beta), _mm512_maskz_loadu_ps(mask, dst), acc);
    _mm512_mask_storeu_ps(dst, mask, acc);
}

// One 16x16 result tile from its aligned buffer into C (rows < m, cols < n of the block),
// c = tile + beta * c, where beta == 0 ignores the old c (even NaN).
static inline void store_tile(const float *tile, float *c, size_t ldc, size_t m, size_t n,
                              float beta) {
    __mmask16 mask = n >= 16 ? 0xffff : (__mmask16)((1u << n) - 1u);
    size_t rows = m < 16 ? m : 16;
    for (size_t i = 0; i < rows; i++) store_row(_mm512_load_ps(tile + 16 * i), c + i * ldc, mask, beta);
}

// C (m x n, row stride ldc) = A · B + beta · C, both operands packed (see the top of the file).
static void amx_matmul(const uint16_t *a, const uint32_t *b, size_t m, size_t n, size_t kp,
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

// --- AVX512-BF16 (VDPBF16PS): one 512-bit register of C is 16 fp32 results, and one
// instruction adds a pair of products to each, so a B word of the VNNI layout times the
// broadcast pair A[i][2k'], A[i][2k'+1] is exactly the step the layout was made for.

// Rows of C per register block; packed A has a multiple of 16 rows, so blocks never run out.
#define AVX_ROWS 8

// C rows i..i+AVX_ROWS (those < m) and columns j..j+16*vecs (those < n) over the whole inner
// width; vecs is 1 or 2, a constant at each call, so the accumulators stay in registers.
static inline __attribute__((always_inline)) void avx512_block(
    const uint16_t *a, const uint32_t *b, size_t i, size_t j, int vecs, size_t m, size_t n,
    size_t kp, size_t np, float *c, size_t ldc, float beta) {
    __m512 acc[AVX_ROWS][2];
    for (int r = 0; r < AVX_ROWS; r++)
        for (int v = 0; v < vecs; v++) acc[r][v] = _mm512_setzero_ps();
    const uint32_t *a0 = (const uint32_t *)(a + i * kp);
    for (size_t p = 0; p < kp / 2; p++) {
        __m512bh bv[2];
        for (int v = 0; v < vecs; v++)
            bv[v] = (__m512bh)_mm512_load_si512((const __m512i *)(b + p * np + j + 16 * v));
        for (int r = 0; r < AVX_ROWS; r++) {
            __m512bh ar = (__m512bh)_mm512_set1_epi32((int)a0[r * (kp / 2) + p]);
            for (int v = 0; v < vecs; v++) acc[r][v] = _mm512_dpbf16_ps(acc[r][v], ar, bv[v]);
        }
    }
    size_t rows = m - i < AVX_ROWS ? m - i : AVX_ROWS;
    for (int v = 0; v < vecs; v++) {
        size_t cols = n - j - 16 * v;
        __mmask16 mask = cols >= 16 ? 0xffff : (__mmask16)((1u << cols) - 1u);
        for (size_t r = 0; r < rows; r++)
            store_row(acc[r][v], c + (i + r) * ldc + j + 16 * v, mask, beta);
    }
}

// C (m x n, row stride ldc) = A · B + beta · C on AVX512-BF16, operands packed as for AMX.
// Column panels of 32 outer, row blocks inner: a panel of B (kp/2 x 32 words, 13 KB for
// kp = 208) stays in L1 while every row block of A streams past it.
static void avx512_matmul(const uint16_t *a, const uint32_t *b, size_t m, size_t n, size_t kp,
                          size_t np, float *c, size_t ldc, float beta) {
    size_t j = 0;
    for (; j + 16 < n; j += 32)
        for (size_t i = 0; i < m; i += AVX_ROWS)
            avx512_block(a, b, i, j, 2, m, n, kp, np, c, ldc, beta);
    if (j < n)
        for (size_t i = 0; i < m; i += AVX_ROWS)
            avx512_block(a, b, i, j, 1, m, n, kp, np, c, ldc, beta);
}

// C (m x n, row stride ldc) = A · B + beta · C on kernel 0 (AMX) or 1 (AVX512-BF16).
void coadapt_bf16_matmul(int kernel, const uint16_t *a, const uint32_t *b, size_t m, size_t n,
                         size_t kp, size_t np, float *c, size_t ldc, float beta) {
    if (kernel == 0)
        amx_matmul(a, b, m, n, kp, np, c, ldc, beta);
    else
        avx512_matmul(a, b, m, n, kp, np, c, ldc, beta);
}
