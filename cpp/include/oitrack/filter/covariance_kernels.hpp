#pragma once
// The two covariance kernels every estimator runs per sample, written for
// the vector units:
//
//   phi_p_phit      P ← Φ P Φᵀ for the block pattern of kalman::StructuredPhi
//                   (the prediction of §III-C, once per IMU sample),
//   rank1_update    one scalar Kalman row  P ← P − φφᵀ/s  (every correction),
//   store_upper_symmetric, all_finite   the exact mirror and the finiteness
//                   check that follow each step.
//
// Why not Eigen: a 15-row column is 7½ SSE2 packets, and Eigen's fixed-size
// 15×15 / 15×3 expressions end up mostly scalar. Here intermediate matrices
// live in a PaddedMat15 (16-row, 64-byte aligned columns; the pad row and
// column carry zeros or values never read), every inner loop is a fixed
// 16-long fused expression over whole columns, and each kernel is compiled
// twice — for the baseline ISA and for AVX2 + FMA (with 4×4 tile transposes)
// — with the version chosen once at run time from the CPU (portable binaries,
// wheels included; OITRACK_SIMD=generic forces the baseline).
#include <cmath>
#include <cstring>

#include "oitrack/filter/phi_blocks.hpp"
#include "oitrack/filter/simd_dispatch.hpp"
#include "oitrack/filter/state.hpp"

namespace oitrack {
namespace kalman {

/// A 15×15 matrix, column-major with 16-row columns, plus a pad column.
struct alignas(64) PaddedMat15 {
  double c[16][16];

  void load(const Mat15& P) { load(P.data()); }
  /// From 225 column-major doubles.
  OITRACK_KERNEL_INLINE void load(const double* p) {
    for (int j = 0; j < kErrDim; ++j) {
      for (int i = 0; i < kErrDim; ++i) c[j][i] = p[kErrDim * j + i];
      c[j][15] = 0.0;
    }
    for (int i = 0; i < 16; ++i) c[15][i] = 0.0;
  }
  void store(Mat15* P) const {
    for (int j = 0; j < kErrDim; ++j) std::memcpy(P->data() + kErrDim * j, c[j], sizeof(double) * kErrDim);
  }
  /// Writes the upper triangle of this matrix to both triangles of P (the
  /// result is exactly symmetric whatever the lower triangle holds here);
  /// returns whether every element is finite.
  bool store_upper_symmetric(Mat15* P) const;
};

namespace simd {

namespace body {

// Packets of a 16-row column: GCC/Clang vector extensions, so one body
// compiles to 2-lane SSE2/NEON or 4-lane AVX2 + FMA code (the auto-vectoriser
// picks a poor outer-loop strategy for these loops, 5–15× slower). The
// kernels are templates on the lane count L; Pk<L>::A is the aligned packet
// (PaddedMat15 columns), Pk<L>::U the unaligned one (a Mat15's columns).
template <int L>
struct Pk;
template <>
struct Pk<2> {
  typedef double A __attribute__((vector_size(16), may_alias));
  typedef double U __attribute__((vector_size(16), aligned(8), may_alias));
};
template <>
struct Pk<4> {
  typedef double A __attribute__((vector_size(32), may_alias));
  typedef double U __attribute__((vector_size(32), aligned(8), may_alias));
};

template <class V>
OITRACK_KERNEL_INLINE const V* pk(const double* p) {
  return reinterpret_cast<const V*>(p);
}
template <class V>
OITRACK_KERNEL_INLINE V* pk(double* p) {
  return reinterpret_cast<V*>(p);
}

/// Column pointers of the input of a right-multiplication: 16 readable rows
/// each (row 15 may hold anything finite or not: it only reaches row 15 of
/// the result, which is never used).
struct Columns {
  const double* k[kErrDim];
};

/// Y = X Φᵀ by columns: Y(:, j) = Σ_k X(:, k) Φ(j, k), one fused expression
/// over the at most 11 columns that row j of Φ touches, in 3 partial sums so
/// the FMA chains are short enough to keep both units busy. R_b rows are formed
/// for block column b (16 for the full product; 4, 8, 12, 12, 16 cover the
/// upper block triangle of a symmetric result).
template <int L, int Rp, int Rv, int Rq, int Ra, int Rw>
OITRACK_KERNEL_INLINE void right_multiply_phi_t(const Columns& X, const PhiBlocks& F, double (*Y)[16]) {
  typedef typename Pk<L>::A V;
  typedef typename Pk<L>::U U;
  const double t = F.t;
  const U *q0 = pk<U>(X.k[kQ]), *q1 = pk<U>(X.k[kQ + 1]), *q2 = pk<U>(X.k[kQ + 2]);
  const U *a0 = pk<U>(X.k[kBA]), *a1 = pk<U>(X.k[kBA + 1]), *a2 = pk<U>(X.k[kBA + 2]);
  const U *w0 = pk<U>(X.k[kBW]), *w1 = pk<U>(X.k[kBW + 1]), *w2 = pk<U>(X.k[kBW + 2]);
  for (int j = 0; j < 3; ++j) {
    const U *xp = pk<U>(X.k[kP + j]), *xv = pk<U>(X.k[kV + j]);
    {
      const double *m = F.pq + 3 * j, *n = F.pa + 3 * j, *o = F.pw + 3 * j;
      V* y = pk<V>(Y[kP + j]);
      for (int i = 0; i < Rp / L; ++i)
        y[i] = (xp[i] + xv[i] * t + q0[i] * m[0] + q1[i] * m[1]) + (q2[i] * m[2] + a0[i] * n[0] + a1[i] * n[1]) +
               (a2[i] * n[2] + w0[i] * o[0] + w1[i] * o[1] + w2[i] * o[2]);
    }
    {
      const double *m = F.vq + 3 * j, *n = F.va + 3 * j, *o = F.vw + 3 * j;
      V* y = pk<V>(Y[kV + j]);
      for (int i = 0; i < Rv / L; ++i)
        y[i] = (xv[i] + q0[i] * m[0] + q1[i] * m[1] + q2[i] * m[2]) + (a0[i] * n[0] + a1[i] * n[1] + a2[i] * n[2]) +
               (w0[i] * o[0] + w1[i] * o[1] + w2[i] * o[2]);
    }
    {
      const double* o = F.qw + 3 * j;
      V* y = pk<V>(Y[kQ + j]);
      if (F.qq_identity) {
        const U* xq = pk<U>(X.k[kQ + j]);
        for (int i = 0; i < Rq / L; ++i) y[i] = xq[i] + w0[i] * o[0] + w1[i] * o[1] + w2[i] * o[2];
      } else {
        const double* m = F.qq + 3 * j;
        for (int i = 0; i < Rq / L; ++i)
          y[i] = (q0[i] * m[0] + q1[i] * m[1] + q2[i] * m[2]) + (w0[i] * o[0] + w1[i] * o[1] + w2[i] * o[2]);
      }
    }
    V *ya = pk<V>(Y[kBA + j]), *yw = pk<V>(Y[kBW + j]);
    if (F.bias_identity) {
      const U *xa = pk<U>(X.k[kBA + j]), *xw = pk<U>(X.k[kBW + j]);
      for (int i = 0; i < Ra / L; ++i) ya[i] = xa[i];
      for (int i = 0; i < Rw / L; ++i) yw[i] = xw[i];
    } else {
      const double *m = F.aa + 3 * j, *n = F.ww + 3 * j;
      for (int i = 0; i < Ra / L; ++i) ya[i] = a0[i] * m[0] + a1[i] * m[1] + a2[i] * m[2];
      for (int i = 0; i < Rw / L; ++i) yw[i] = w0[i] * n[0] + w1[i] * n[1] + w2[i] * n[2];
    }
  }
}

/// Column pointers into a Mat15's data for a right-multiplication: columns
/// 0–13 in place (their 16th row is the next column's first element), the
/// last one copied to `last` (its 16th row would be past the end).
OITRACK_KERNEL_INLINE Columns mat15_columns(const double* P15, double* last) {
  Columns X;
  for (int k = 0; k + 1 < kErrDim; ++k) X.k[k] = P15 + kErrDim * k;
  for (int i = 0; i < kErrDim; ++i) last[i] = P15[kErrDim * (kErrDim - 1) + i];
  last[15] = 0.0;
  X.k[kErrDim - 1] = last;
  return X;
}
OITRACK_KERNEL_INLINE Columns padded_columns(const PaddedMat15& P) {
  Columns X;
  for (int k = 0; k < kErrDim; ++k) X.k[k] = P.c[k];
  return X;
}

/// T(i, r) = U(r, i) for rows and columns 0–15, scalar.
OITRACK_KERNEL_INLINE void transpose16_scalar(const PaddedMat15& U, PaddedMat15* T) {
  for (int i = 0; i < 16; ++i)
    for (int r = 0; r < 16; ++r) T->c[i][r] = U.c[r][i];
}

/// Φ P Φᵀ = (Φ P) Φᵀ = Uᵀ Φᵀ with U = P Φᵀ (P symmetric, so Uᵀ = Φ P): two
/// right-multiplications with one transpose between them. Only the upper
/// block triangle of the second is formed (store_upper_symmetric mirrors it).
/// U's pad column is zeroed so T's pad row is, and out's row 15 is 0.
template <int L, class Transpose>
OITRACK_KERNEL_INLINE void phi_p_phit(const double* P15, const PhiBlocks& F, PaddedMat15* out, Transpose&& tr) {
  alignas(64) double last[16];
  PaddedMat15 U, T;
  right_multiply_phi_t<L, 16, 16, 16, 16, 16>(mat15_columns(P15, last), F, U.c);
  for (int r = 0; r < 16; ++r) U.c[15][r] = 0.0;
  tr(U, &T);
  right_multiply_phi_t<L, 4, 8, 12, 12, 16>(padded_columns(T), F, out->c);
  for (int r = 0; r < 16; ++r) out->c[15][r] = 0.0;
}

/// The end of a scalar Kalman row on padded columns (Rows each, Cols of
/// them): c += φ g (g = ν/s) and P(:, j) −= φ φ_j/s, with φ in aligned phi
/// (is = 1/s).
template <int L, int Rows, int Cols>
OITRACK_KERNEL_INLINE void rank1_apply(double (*P)[Rows], double* c, const double* phi, double is, double g) {
  typedef typename Pk<L>::A V;
  constexpr int N = Rows / L;
  V f[N];
  for (int i = 0; i < N; ++i) f[i] = pk<V>(phi)[i];
  V* cv = pk<V>(c);
  for (int i = 0; i < N; ++i) cv[i] += f[i] * g;
  for (int j = 0; j < Cols; ++j) {
    const double k = phi[j] * is;
    V* col = pk<V>(P[j]);
    for (int i = 0; i < N; ++i) col[i] -= f[i] * k;
  }
}

/// One scalar row h = [h_p, 0, h_q, 0, 0] (see kalman::ScalarBatch):
/// φ = P hᵀ, s = hφ + r, ν = e − h c, c += φ ν/s, P −= φ φᵀ/s.
template <int L>
OITRACK_KERNEL_INLINE bool rank1_update(PaddedMat15& P, double* c, const double* hp, const double* hq, double e,
                                        double r, double* nis) {
  typedef typename Pk<L>::A V;
  constexpr int N = 16 / L;
  alignas(64) double phi[16];
  {
    const V *p0 = pk<V>(P.c[kP]), *p1 = pk<V>(P.c[kP + 1]), *p2 = pk<V>(P.c[kP + 2]);
    const V *q0 = pk<V>(P.c[kQ]), *q1 = pk<V>(P.c[kQ + 1]), *q2 = pk<V>(P.c[kQ + 2]);
    V* f = pk<V>(phi);
    for (int i = 0; i < N; ++i)
      f[i] = (p0[i] * hp[0] + p1[i] * hp[1] + p2[i] * hp[2]) + (q0[i] * hq[0] + q1[i] * hq[1] + q2[i] * hq[2]);
  }
  const double s = hp[0] * phi[kP] + hp[1] * phi[kP + 1] + hp[2] * phi[kP + 2] + hq[0] * phi[kQ] +
                   hq[1] * phi[kQ + 1] + hq[2] * phi[kQ + 2] + r;
  if (!(s > 0.0) || !std::isfinite(s)) return false;
  const double nu = e - (hp[0] * c[kP] + hp[1] * c[kP + 1] + hp[2] * c[kP + 2] + hq[0] * c[kQ] +
                         hq[1] * c[kQ + 1] + hq[2] * c[kQ + 2]);
  const double is = 1.0 / s;
  const double g = nu * is;
  rank1_apply<L, 16, kErrDim>(P.c, c, phi, is, g);
  if (nis) *nis += nu * g;
  return true;
}

}  // namespace body

inline void phi_p_phit_generic(const double* P, const PhiBlocks& F, PaddedMat15* out) {
  body::phi_p_phit<2>(P, F, out, body::transpose16_scalar);
}
inline bool all_finite_generic(const double* d, int n) {
  double bad = 0.0;
  for (int i = 0; i < n; ++i) bad += d[i] - d[i];  // 0 for finite values, NaN otherwise
  return bad == 0.0;
}
inline bool store_upper_symmetric_generic(const PaddedMat15& Y, double* d) {
  double bad = 0.0;
  for (int j = 0; j < kErrDim; ++j)
    for (int i = 0; i <= j; ++i) {
      const double v = Y.c[j][i];
      d[kErrDim * j + i] = d[kErrDim * i + j] = v;
      bad += v - v;  // 0 for finite v, NaN otherwise
    }
  return bad == 0.0;
}
inline bool rank1_update_generic(PaddedMat15& P, double* c, const double* hp, const double* hq, double e, double r,
                                 double* nis) {
  return body::rank1_update<2>(P, c, hp, hq, e, r, nis);
}
#if OITRACK_X86_DISPATCH
namespace avx2 {

/// (t₀ … t₃) = the transpose of the 4×4 tile with columns (a₀ … a₃).
OITRACK_TARGET_AVX2 OITRACK_KERNEL_INLINE void transpose4(__m256d a0, __m256d a1, __m256d a2, __m256d a3,
                                                          __m256d* t) {
  const __m256d u0 = _mm256_unpacklo_pd(a0, a1), u1 = _mm256_unpackhi_pd(a0, a1);
  const __m256d u2 = _mm256_unpacklo_pd(a2, a3), u3 = _mm256_unpackhi_pd(a2, a3);
  t[0] = _mm256_permute2f128_pd(u0, u2, 0x20);
  t[1] = _mm256_permute2f128_pd(u1, u3, 0x20);
  t[2] = _mm256_permute2f128_pd(u0, u2, 0x31);
  t[3] = _mm256_permute2f128_pd(u1, u3, 0x31);
}

/// T = Uᵀ (16×16) by 4×4 tiles.
OITRACK_TARGET_AVX2 OITRACK_KERNEL_INLINE void transpose16(const PaddedMat15& U, PaddedMat15* T) {
  for (int I = 0; I < 4; ++I)
    for (int J = 0; J < 4; ++J) {
      // Tile (rows 4I…, cols 4J…) of T from U's columns 4I… rows 4J….
      __m256d t[4];
      transpose4(_mm256_load_pd(&U.c[4 * I][4 * J]), _mm256_load_pd(&U.c[4 * I + 1][4 * J]),
                 _mm256_load_pd(&U.c[4 * I + 2][4 * J]), _mm256_load_pd(&U.c[4 * I + 3][4 * J]), t);
      for (int c = 0; c < 4; ++c) _mm256_store_pd(&T->c[4 * J + c][4 * I], t[c]);
    }
}

}  // namespace avx2

/// Whether all n ≥ 4 doubles at d are finite (OR of x − x, four chains).
OITRACK_TARGET_AVX2 inline bool all_finite_avx2(const double* d, int n) {
  __m256d acc[4] = {_mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd()};
  int i = 0;
  for (; i + 16 <= n; i += 16)
    for (int k = 0; k < 4; ++k) {
      const __m256d x = _mm256_loadu_pd(d + i + 4 * k);
      acc[k] = _mm256_or_pd(acc[k], _mm256_sub_pd(x, x));
    }
  for (; i + 4 <= n; i += 4) {
    const __m256d x = _mm256_loadu_pd(d + i);
    acc[0] = _mm256_or_pd(acc[0], _mm256_sub_pd(x, x));
  }
  if (i < n) {  // the last n − i < 4 values, as the final 4 (n ≥ 4)
    const __m256d x = _mm256_loadu_pd(d + n - 4);
    acc[1] = _mm256_or_pd(acc[1], _mm256_sub_pd(x, x));
  }
  const __m256d all = _mm256_or_pd(_mm256_or_pd(acc[0], acc[1]), _mm256_or_pd(acc[2], acc[3]));
  return _mm256_movemask_pd(_mm256_cmp_pd(all, _mm256_setzero_pd(), _CMP_EQ_OQ)) == 0xF;
}

OITRACK_TARGET_AVX2 inline void phi_p_phit_avx2(const double* P, const PhiBlocks& F, PaddedMat15* out) {
  body::phi_p_phit<4>(P, F, out, avx2::transpose16);
}

/// store_upper_symmetric by tiles: the tiles below the diagonal are
/// transposes of those above, the diagonal tiles are blended with their own
/// transpose, and whole columns are written with unaligned stores (each
/// column's 16th row lands on the next column's first element, which that
/// column overwrites; the last column stops at its 15th row).
OITRACK_TARGET_AVX2 inline bool store_upper_symmetric_avx2(const PaddedMat15& Y, double* d) {
  // OR of x − x per row tile: +0 (all bits clear) for finite x, a NaN otherwise.
  __m256d acc[4] = {_mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd()};
  for (int J = 0; J < 4; ++J) {
    __m256d col[4][4];  // col[c][I]: column 4J + c, rows 4I … 4I + 3
    for (int I = 0; I < 4; ++I) {
      if (I < J) {
        for (int c = 0; c < 4; ++c) col[c][I] = _mm256_load_pd(&Y.c[4 * J + c][4 * I]);
        continue;
      }
      __m256d a[4], t[4];
      for (int r = 0; r < 4; ++r) a[r] = _mm256_load_pd(&Y.c[4 * (I == J ? J : I) + r][4 * J]);
      avx2::transpose4(a[0], a[1], a[2], a[3], t);
      if (I > J) {
        for (int c = 0; c < 4; ++c) col[c][I] = t[c];
      } else {
        // Row r of column c: the tile itself where r ≤ c, its transpose below.
        col[0][I] = _mm256_blend_pd(a[0], t[0], 0xE);
        col[1][I] = _mm256_blend_pd(a[1], t[1], 0xC);
        col[2][I] = _mm256_blend_pd(a[2], t[2], 0x8);
        col[3][I] = a[3];
      }
    }
    for (int c = 0; c < 4; ++c) {
      const int j = 4 * J + c;
      if (j >= kErrDim) break;
      for (int I = 0; I < 4; ++I) acc[I] = _mm256_or_pd(acc[I], _mm256_sub_pd(col[c][I], col[c][I]));
      double* dst = d + kErrDim * j;
      if (j + 1 < kErrDim) {
        for (int I = 0; I < 4; ++I) _mm256_storeu_pd(dst + 4 * I, col[c][I]);
      } else {
        for (int I = 0; I < 3; ++I) _mm256_storeu_pd(dst + 4 * I, col[c][I]);
        _mm256_maskstore_pd(dst + 12, _mm256_set_epi64x(0, -1, -1, -1), col[c][3]);
      }
    }
  }
  // Row and column 15 of Y are 0 or never stored; acc is 0 iff all 225 are finite.
  const __m256d all = _mm256_or_pd(_mm256_or_pd(acc[0], acc[1]), _mm256_or_pd(acc[2], acc[3]));
  return _mm256_movemask_pd(_mm256_cmp_pd(all, _mm256_setzero_pd(), _CMP_EQ_OQ)) == 0xF;
}
OITRACK_TARGET_AVX2 inline bool rank1_update_avx2(PaddedMat15& P, double* c, const double* hp, const double* hq,
                                                  double e, double r, double* nis) {
  return body::rank1_update<4>(P, c, hp, hq, e, r, nis);
}
#endif

/// The kernel sets by ISA, for code compiled once per ISA (MarkerFilter's
/// propagate step).
struct GenericKernels {
  static void phi_p_phit(const double* P, const PhiBlocks& F, PaddedMat15* out) { phi_p_phit_generic(P, F, out); }
  static bool store_upper_symmetric(const PaddedMat15& Y, double* d) { return store_upper_symmetric_generic(Y, d); }
};
#if OITRACK_X86_DISPATCH
struct Avx2Kernels {
  OITRACK_TARGET_AVX2 static void phi_p_phit(const double* P, const PhiBlocks& F, PaddedMat15* out) {
    phi_p_phit_avx2(P, F, out);
  }
  OITRACK_TARGET_AVX2 static bool store_upper_symmetric(const PaddedMat15& Y, double* d) {
    return store_upper_symmetric_avx2(Y, d);
  }
};
#endif

}  // namespace simd

/// out = Φ P Φᵀ for a symmetric P given as 225 column-major doubles (a Mat15's
/// data); only out's upper triangle is valid (see store_upper_symmetric).
inline void phi_p_phit(const double* P, const PhiBlocks& F, PaddedMat15* out) {
#if OITRACK_X86_DISPATCH
  if (simd::isa() == simd::Isa::Avx2Fma) return simd::phi_p_phit_avx2(P, F, out);
#endif
  simd::phi_p_phit_generic(P, F, out);
}

/// Whether every element of P is finite (Eigen's allFinite() runs scalar).
inline bool all_finite(const Mat15& P) {
#if OITRACK_X86_DISPATCH
  if (simd::isa() == simd::Isa::Avx2Fma) return simd::all_finite_avx2(P.data(), kErrDim * kErrDim);
#endif
  return simd::all_finite_generic(P.data(), kErrDim * kErrDim);
}

inline bool PaddedMat15::store_upper_symmetric(Mat15* P) const {
#if OITRACK_X86_DISPATCH
  if (simd::isa() == simd::Isa::Avx2Fma) return simd::store_upper_symmetric_avx2(*this, P->data());
#endif
  return simd::store_upper_symmetric_generic(*this, P->data());
}

/// One scalar Kalman row on a padded covariance; c is 16 long (c[15] unused).
inline bool rank1_update(PaddedMat15& P, double* c, const double* hp, const double* hq, double e, double r,
                         double* nis) {
#if OITRACK_X86_DISPATCH
  if (simd::isa() == simd::Isa::Avx2Fma) return simd::rank1_update_avx2(P, c, hp, hq, e, r, nis);
#endif
  return simd::rank1_update_generic(P, c, hp, hq, e, r, nis);
}

}  // namespace kalman
}  // namespace oitrack
