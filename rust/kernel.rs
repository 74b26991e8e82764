//! The fused training kernel: one member's whole Adam step (forward, backward, Adam) in one
//! function compiled for the machine's vector unit, with products through a register-tiled
//! micro-kernel that needs no packing.
//!
//! `matrixmultiply` (the reference path, [`crate::ensemble::TrainKernel::Reference`]) packs
//! both operands of every product into its own buffers and pads 30-row minibatches to its
//! 8- or 16-row tiles; at the learner's shapes (30 × 128 · 128 × 128, three products a step)
//! that overhead and the scalar-ish elementwise loops around the products are what keep the
//! step below the core's peak. Here the weight rows are read in place (row-major, one row of
//! 64 (AVX-512) or 16 (AVX2) outputs per vector tile, the left operand broadcast one scalar
//! at a time), the one product whose right operand would be read down its columns (the
//! back-propagated error through `Wᵀ`) is computed transposed against a transposed copy of
//! the 30 × width error (a few kilobytes, not the weight matrix), and the elementwise parts
//! (biases, LeakyReLU and its derivative, the loss, Adam) are compiled for the same vector
//! unit as the products.
//!
//! **Same numbers as the reference.** Every output element is accumulated exactly as
//! `matrixmultiply` accumulates it: from zero, one multiply-add per term in the order of the
//! shared index, in blocks of 256 terms (its `kc`) each added to the output, the multiply-add
//! fused where `matrixmultiply` picks a fused kernel (AVX-512F, AVX2 + FMA, NEON) and a
//! rounded product then a rounded sum where it does not (AVX, SSE2, no SIMD). Which variant
//! runs is decided once, from the CPU's features, by the same rule. The elementwise code is
//! the reference's, operation for operation (Rust never contracts `a * b + c` into a fused
//! multiply-add, and a square root or a division is correctly rounded at any width), so a
//! trained ensemble is bit-for-bit the one the reference path trains; the tests check it.

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;
use std::sync::OnceLock;

/// `matrixmultiply`'s `kc` for `f32`: the shared index is summed in blocks of this many
/// terms, each block's sum added to the output.
pub(crate) const KC: usize = 256;

/// The vector unit the kernel runs on (chosen once per process).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// AVX-512F: 16 lanes, fused multiply-add (built with Rust 1.89 or newer).
    Avx512,
    /// AVX2 with FMA: 8 lanes, fused.
    Avx2Fma,
    /// AVX without FMA: 8 lanes, a rounded product then a rounded sum.
    Avx,
    /// Scalar code (other CPUs), fused or not as `matrixmultiply` is there.
    Scalar { fused: bool },
}

impl Isa {
    /// The variant for this CPU, by `matrixmultiply`'s rule for its `f32` kernels.
    pub fn detect() -> Isa {
        static ISA: OnceLock<Isa> = OnceLock::new();
        *ISA.get_or_init(|| {
            #[cfg(target_arch = "x86_64")]
            {
                #[cfg(has_avx512)]
                if std::is_x86_feature_detected!("avx512f") {
                    return Isa::Avx512;
                }
                if std::is_x86_feature_detected!("fma") && std::is_x86_feature_detected!("avx2") {
                    return Isa::Avx2Fma;
                }
                if std::is_x86_feature_detected!("avx") {
                    return Isa::Avx;
                }
                Isa::Scalar { fused: false }
            }
            #[cfg(target_arch = "aarch64")]
            {
                Isa::Scalar {
                    fused: std::arch::is_aarch64_feature_detected!("neon"),
                }
            }
            #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
            {
                Isa::Scalar { fused: false }
            }
        })
    }

    /// Every variant this build has, the fastest first.
    pub fn all() -> Vec<Isa> {
        let mut v = Vec::new();
        #[cfg(all(target_arch = "x86_64", has_avx512))]
        v.push(Isa::Avx512);
        #[cfg(target_arch = "x86_64")]
        v.extend([Isa::Avx2Fma, Isa::Avx]);
        v.extend([Isa::Scalar { fused: true }, Isa::Scalar { fused: false }]);
        v
    }

    /// Whether this CPU has the features the variant uses.
    pub fn available(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            match self {
                Isa::Avx512 => cfg!(has_avx512) && std::is_x86_feature_detected!("avx512f"),
                Isa::Avx2Fma => {
                    std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
                }
                Isa::Avx => std::is_x86_feature_detected!("avx"),
                Isa::Scalar { .. } => true,
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            matches!(self, Isa::Scalar { .. })
        }
    }

    /// A short name for reports.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512f",
            Isa::Avx2Fma => "avx2+fma",
            Isa::Avx => "avx",
            Isa::Scalar { fused: true } => "scalar (fused multiply-add)",
            Isa::Scalar { fused: false } => "scalar",
        }
    }
}

/// One vector width's operations. `madd(a, b, c)` is `c + a·b`, fused iff `FUSED`.
pub(crate) trait Simd: Copy {
    type V: Copy;
    /// The scalar lanes with the same multiply-add (for columns past the last vector).
    type Tail: Simd;
    const LANES: usize;
    unsafe fn zero() -> Self::V;
    unsafe fn splat(x: f32) -> Self::V;
    unsafe fn load(p: *const f32) -> Self::V;
    unsafe fn store(p: *mut f32, v: Self::V);
    unsafe fn madd(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V;
    /// Transposes the `LANES × LANES` block at `src` (rows of `lds`) into `dst` (rows of
    /// `ldd`).
    unsafe fn transpose_block(src: *const f32, lds: usize, dst: *mut f32, ldd: usize);
    /// [`gemm`] with this width's tiles.
    #[allow(clippy::too_many_arguments)]
    unsafe fn mm<E: Epilogue>(
        m: usize,
        k: usize,
        n: usize,
        a: Strided,
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        accumulate: bool,
        epi: &mut E,
    );
}

/// Scalar lanes (the tail columns of every variant, and the whole of the scalar one).
#[derive(Clone, Copy)]
pub(crate) struct Scalar<const F: bool>;

impl<const F: bool> Simd for Scalar<F> {
    type V = f32;
    type Tail = Self;
    const LANES: usize = 1;
    #[inline(always)]
    unsafe fn zero() -> f32 {
        0.0
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> f32 {
        x
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> f32 {
        *p
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: f32) {
        *p = v
    }
    #[inline(always)]
    unsafe fn madd(a: f32, b: f32, c: f32) -> f32 {
        if F {
            a.mul_add(b, c)
        } else {
            c + a * b
        }
    }
    #[inline(always)]
    unsafe fn add(a: f32, b: f32) -> f32 {
        a + b
    }
    #[inline(always)]
    unsafe fn transpose_block(src: *const f32, _lds: usize, dst: *mut f32, _ldd: usize) {
        *dst = *src
    }
    #[inline(always)]
    unsafe fn mm<E: Epilogue>(
        m: usize,
        k: usize,
        n: usize,
        a: Strided,
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        accumulate: bool,
        epi: &mut E,
    ) {
        gemm::<Self, 8, 1, 8, E>(m, k, n, a, b, ldb, c, ldc, accumulate, epi)
    }
}

#[cfg(all(target_arch = "x86_64", has_avx512))]
#[derive(Clone, Copy)]
pub(crate) struct Avx512;

// Compiled only by Rust 1.89 or newer, where these intrinsics are stable (`build.rs`).
#[cfg(all(target_arch = "x86_64", has_avx512))]
#[allow(clippy::incompatible_msrv)]
impl Simd for Avx512 {
    type V = __m512;
    type Tail = Scalar<true>;
    const LANES: usize = 16;
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn zero() -> __m512 {
        _mm512_setzero_ps()
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn splat(x: f32) -> __m512 {
        _mm512_set1_ps(x)
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn load(p: *const f32) -> __m512 {
        _mm512_loadu_ps(p)
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn store(p: *mut f32, v: __m512) {
        _mm512_storeu_ps(p, v)
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn madd(a: __m512, b: __m512, c: __m512) -> __m512 {
        _mm512_fmadd_ps(a, b, c)
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn add(a: __m512, b: __m512) -> __m512 {
        _mm512_add_ps(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn transpose_block(src: *const f32, lds: usize, dst: *mut f32, ldd: usize) {
        let mut r = [_mm512_setzero_ps(); 16];
        for (i, ri) in r.iter_mut().enumerate() {
            *ri = _mm512_loadu_ps(src.add(i * lds));
        }
        // Pairs of rows interleaved within each 128-bit lane: t[2i] = [a0 b0 a1 b1 | …].
        let mut t = [_mm512_setzero_ps(); 16];
        for i in 0..8 {
            t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
            t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
        }
        // Quads: u[4g + c], lane L, holds column 4L + c of rows 4g..4g + 3.
        let mut u = [_mm512_setzero_ps(); 16];
        for g in 0..4 {
            let t0 = _mm512_castps_pd(t[4 * g]);
            let t1 = _mm512_castps_pd(t[4 * g + 1]);
            let t2 = _mm512_castps_pd(t[4 * g + 2]);
            let t3 = _mm512_castps_pd(t[4 * g + 3]);
            u[4 * g] = _mm512_castpd_ps(_mm512_unpacklo_pd(t0, t2));
            u[4 * g + 1] = _mm512_castpd_ps(_mm512_unpackhi_pd(t0, t2));
            u[4 * g + 2] = _mm512_castpd_ps(_mm512_unpacklo_pd(t1, t3));
            u[4 * g + 3] = _mm512_castpd_ps(_mm512_unpackhi_pd(t1, t3));
        }
        // A 4 × 4 transpose of 128-bit lanes: output row 4L + c gathers lane L of the u[4g + c].
        for c in 0..4 {
            let (v0, v1, v2, v3) = (u[c], u[4 + c], u[8 + c], u[12 + c]);
            let x0 = _mm512_shuffle_f32x4::<0x88>(v0, v1);
            let x1 = _mm512_shuffle_f32x4::<0xdd>(v0, v1);
            let x2 = _mm512_shuffle_f32x4::<0x88>(v2, v3);
            let x3 = _mm512_shuffle_f32x4::<0xdd>(v2, v3);
            _mm512_storeu_ps(dst.add(c * ldd), _mm512_shuffle_f32x4::<0x88>(x0, x2));
            _mm512_storeu_ps(dst.add((4 + c) * ldd), _mm512_shuffle_f32x4::<0x88>(x1, x3));
            _mm512_storeu_ps(dst.add((8 + c) * ldd), _mm512_shuffle_f32x4::<0xdd>(x0, x2));
            _mm512_storeu_ps(
                dst.add((12 + c) * ldd),
                _mm512_shuffle_f32x4::<0xdd>(x1, x3),
            );
        }
    }
    #[inline(always)]
    unsafe fn mm<E: Epilogue>(
        m: usize,
        k: usize,
        n: usize,
        a: Strided,
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        accumulate: bool,
        epi: &mut E,
    ) {
        // 24 of the 32 registers accumulate: 6 rows × 64 columns, or 12 × 32 where the
        // output is narrower (the transposed product's padded minibatch).
        if n >= 64 {
            gemm::<Self, 6, 4, 12, E>(m, k, n, a, b, ldb, c, ldc, accumulate, epi)
        } else {
            gemm::<Self, 12, 2, 12, E>(m, k, n, a, b, ldb, c, ldc, accumulate, epi)
        }
    }
}

/// AVX (8 lanes); `F` says whether the multiply-add is fused (AVX2 + FMA) or not (AVX).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(crate) struct Avx8<const F: bool>;

#[cfg(target_arch = "x86_64")]
impl<const F: bool> Simd for Avx8<F> {
    type V = __m256;
    type Tail = Scalar<F>;
    const LANES: usize = 8;
    #[inline]
    #[target_feature(enable = "avx")]
    unsafe fn zero() -> __m256 {
        _mm256_setzero_ps()
    }
    #[inline]
    #[target_feature(enable = "avx")]
    unsafe fn splat(x: f32) -> __m256 {
        _mm256_set1_ps(x)
    }
    #[inline]
    #[target_feature(enable = "avx")]
    unsafe fn load(p: *const f32) -> __m256 {
        _mm256_loadu_ps(p)
    }
    #[inline]
    #[target_feature(enable = "avx")]
    unsafe fn store(p: *mut f32, v: __m256) {
        _mm256_storeu_ps(p, v)
    }
    #[inline(always)]
    unsafe fn madd(a: __m256, b: __m256, c: __m256) -> __m256 {
        if F {
            fmadd256(a, b, c)
        } else {
            add256(c, mul256(a, b))
        }
    }
    #[inline]
    #[target_feature(enable = "avx")]
    unsafe fn add(a: __m256, b: __m256) -> __m256 {
        _mm256_add_ps(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx")]
    unsafe fn transpose_block(src: *const f32, lds: usize, dst: *mut f32, ldd: usize) {
        let mut r = [_mm256_setzero_ps(); 8];
        for (i, ri) in r.iter_mut().enumerate() {
            *ri = _mm256_loadu_ps(src.add(i * lds));
        }
        let mut t = [_mm256_setzero_ps(); 8];
        for i in 0..4 {
            t[2 * i] = _mm256_unpacklo_ps(r[2 * i], r[2 * i + 1]);
            t[2 * i + 1] = _mm256_unpackhi_ps(r[2 * i], r[2 * i + 1]);
        }
        // u[4g + c], lane L, holds column 4L + c of rows 4g..4g + 3.
        let mut u = [_mm256_setzero_ps(); 8];
        for g in 0..2 {
            let (t0, t1, t2, t3) = (t[4 * g], t[4 * g + 1], t[4 * g + 2], t[4 * g + 3]);
            u[4 * g] = _mm256_shuffle_ps::<0x44>(t0, t2);
            u[4 * g + 1] = _mm256_shuffle_ps::<0xee>(t0, t2);
            u[4 * g + 2] = _mm256_shuffle_ps::<0x44>(t1, t3);
            u[4 * g + 3] = _mm256_shuffle_ps::<0xee>(t1, t3);
        }
        for c in 0..4 {
            let (lo, hi) = (u[c], u[4 + c]);
            _mm256_storeu_ps(dst.add(c * ldd), _mm256_permute2f128_ps::<0x20>(lo, hi));
            _mm256_storeu_ps(
                dst.add((4 + c) * ldd),
                _mm256_permute2f128_ps::<0x31>(lo, hi),
            );
        }
    }
    #[inline(always)]
    unsafe fn mm<E: Epilogue>(
        m: usize,
        k: usize,
        n: usize,
        a: Strided,
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        accumulate: bool,
        epi: &mut E,
    ) {
        // 12 of the 16 registers accumulate: 6 rows × 16 columns.
        gemm::<Self, 6, 2, 12, E>(m, k, n, a, b, ldb, c, ldc, accumulate, epi)
    }
}

#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn fmadd256(a: __m256, b: __m256, c: __m256) -> __m256 {
    _mm256_fmadd_ps(a, b, c)
}

#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx")]
unsafe fn mul256(a: __m256, b: __m256) -> __m256 {
    _mm256_mul_ps(a, b)
}

#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx")]
unsafe fn add256(a: __m256, b: __m256) -> __m256 {
    _mm256_add_ps(a, b)
}

/// Work run on each finished block of a product's output, while the block is still in
/// the nearest cache: `(row, column, rows, columns)` of `C`. Called once per element, after
/// the last of its 256-term blocks.
pub(crate) trait Epilogue {
    fn tile(&mut self, i: usize, j: usize, rows: usize, cols: usize);
}

/// No epilogue.
pub(crate) struct NoEpilogue;

impl Epilogue for NoEpilogue {
    #[inline(always)]
    fn tile(&mut self, _: usize, _: usize, _: usize, _: usize) {}
}

/// A strided matrix operand: element `(i, k)` at `ptr[i * rs + k * cs]`.
#[derive(Clone, Copy)]
pub(crate) struct Strided {
    pub ptr: *const f32,
    pub rs: usize,
    pub cs: usize,
}

/// One `MR × (NV · LANES)` tile of `C (+)= A · B` over `k` terms: `a` strided, `b` rows of
/// `ldb` (the tile's columns contiguous), `c` rows of `ldc`. `add_to_c`: `C += AB`, else
/// `C = AB`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn tile<S: Simd, const MR: usize, const NV: usize>(
    k: usize,
    a: Strided,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
    add_to_c: bool,
) {
    let mut acc = [[S::zero(); NV]; MR];
    let mut ap = a.ptr;
    let mut bp = b;
    for _ in 0..k {
        let mut bv = [S::zero(); NV];
        for v in 0..NV {
            bv[v] = S::load(bp.add(v * S::LANES));
        }
        for i in 0..MR {
            let av = S::splat(*ap.add(i * a.rs));
            for v in 0..NV {
                acc[i][v] = S::madd(av, bv[v], acc[i][v]);
            }
        }
        ap = ap.add(a.cs);
        bp = bp.add(ldb);
    }
    for i in 0..MR {
        for v in 0..NV {
            let cp = c.add(i * ldc + v * S::LANES);
            let r = if add_to_c {
                S::add(S::load(cp), acc[i][v])
            } else {
                acc[i][v]
            };
            S::store(cp, r);
        }
    }
}

/// Every row of one column block of width `NV · LANES`: tiles of `MR` rows, the remaining
/// rows in tiles of 8, 4, 2 and 1 (any tile computes any element the same way).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn rows<S: Simd, const MR: usize, const NV: usize, E: Epilogue>(
    m: usize,
    k: usize,
    a: Strided,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
    add_to_c: bool,
    epi: Option<(&mut E, usize)>,
) {
    let mut epi = epi;
    let mut i = 0;
    let at = |i: usize| Strided {
        ptr: a.ptr.add(i * a.rs),
        ..a
    };
    let cols = NV * S::LANES;
    while i + MR <= m {
        tile::<S, MR, NV>(k, at(i), b, ldb, c.add(i * ldc), ldc, add_to_c);
        if let Some((e, j)) = epi.as_mut() {
            e.tile(i, *j, MR, cols);
        }
        i += MR;
    }
    macro_rules! rest {
        ($($r:literal),*) => {$(
            if $r < MR && m - i >= $r {
                tile::<S, $r, NV>(k, at(i), b, ldb, c.add(i * ldc), ldc, add_to_c);
                if let Some((e, j)) = epi.as_mut() {
                    e.tile(i, *j, $r, cols);
                }
                i += $r;
            }
        )*};
    }
    rest!(8, 4, 2, 1);
    debug_assert_eq!(i, m);
}

/// `C (+)= A · B`, `A` is `m × k` (strided), `B` is `k × n` in rows of `ldb`, `C` is
/// `m × n` in rows of `ldc`, summed as `matrixmultiply` sums (see the module's notes).
/// Column blocks of `NVW` vectors with row tiles of `MRW`, then single vectors with row
/// tiles of `MRN`, then scalar columns.
///
/// # Safety
/// The operands must hold every element these strides address, the CPU must have the
/// features `S` uses, and `c` must not overlap `a` or `b`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn gemm<
    S: Simd,
    const MRW: usize,
    const NVW: usize,
    const MRN: usize,
    E: Epilogue,
>(
    m: usize,
    k: usize,
    n: usize,
    a: Strided,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
    accumulate: bool,
    epi: &mut E,
) {
    if m == 0 || n == 0 {
        return;
    }
    let mut k0 = 0;
    while k0 < k {
        let kc = KC.min(k - k0);
        let add_to_c = accumulate || k0 > 0;
        let a0 = Strided {
            ptr: a.ptr.add(k0 * a.cs),
            ..a
        };
        let b0 = b.add(k0 * ldb);
        let last = k0 + kc == k;
        let mut j = 0;
        let wide = NVW * S::LANES;
        while j + wide <= n {
            let e = if last { Some((&mut *epi, j)) } else { None };
            rows::<S, MRW, NVW, E>(m, kc, a0, b0.add(j), ldb, c.add(j), ldc, add_to_c, e);
            j += wide;
        }
        while j + S::LANES <= n {
            let e = if last { Some((&mut *epi, j)) } else { None };
            rows::<S, MRN, 1, E>(m, kc, a0, b0.add(j), ldb, c.add(j), ldc, add_to_c, e);
            j += S::LANES;
        }
        while j < n {
            let e = if last { Some((&mut *epi, j)) } else { None };
            rows::<S::Tail, 8, 1, E>(m, kc, a0, b0.add(j), ldb, c.add(j), ldc, add_to_c, e);
            j += 1;
        }
        k0 += kc;
    }
    if k == 0 {
        if !accumulate {
            for i in 0..m {
                std::slice::from_raw_parts_mut(c.add(i * ldc), n).fill(0.0);
            }
        }
        epi.tile(0, 0, m, n);
    }
}

/// `dst = srcᵀ`: `src` is `rows × cols` in rows of `lds`, `dst` is `cols × rows` in rows of
/// `ldd`; `LANES × LANES` blocks in registers, the edges one element at a time.
///
/// # Safety
/// Both operands hold every element these strides address and do not overlap; `S`'s
/// features are present.
#[inline(always)]
pub(crate) unsafe fn transpose<S: Simd>(
    rows: usize,
    cols: usize,
    src: *const f32,
    lds: usize,
    dst: *mut f32,
    ldd: usize,
) {
    let l = S::LANES;
    let (rb, cb) = (rows - rows % l, cols - cols % l);
    for i in (0..rb).step_by(l) {
        for j in (0..cb).step_by(l) {
            S::transpose_block(src.add(i * lds + j), lds, dst.add(j * ldd + i), ldd);
        }
    }
    for i in 0..rows {
        let from = if i < rb { cb } else { 0 };
        for j in from..cols {
            *dst.add(j * ldd + i) = *src.add(i * lds + j);
        }
    }
}

/// `unsafe fn $name(isa, args) -> R` that runs `$body::<S>(args)` for the variant `isa`,
/// inside a function compiled for that variant's features (so the elementwise code around
/// the products is vectorised for the same unit). The caller makes sure that
/// `isa.available()`.
macro_rules! multiversioned {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($p:ident: $t:ty),* $(,)?) -> $r:ty = $body:ident;) => {
        $(#[$meta])*
        #[allow(clippy::too_many_arguments)]
        $vis unsafe fn $name(isa: $crate::kernel::Isa, $($p: $t),*) -> $r {
            #[cfg(all(target_arch = "x86_64", has_avx512))]
            #[target_feature(enable = "avx512f,avx2,fma,avx")]
            unsafe fn avx512($($p: $t),*) -> $r {
                $body::<$crate::kernel::Avx512>($($p),*)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma,avx")]
            unsafe fn avx2fma($($p: $t),*) -> $r {
                $body::<$crate::kernel::Avx8<true>>($($p),*)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx")]
            unsafe fn avx($($p: $t),*) -> $r {
                $body::<$crate::kernel::Avx8<false>>($($p),*)
            }
            // SAFETY: the caller has checked that the CPU has `isa`'s features.
            unsafe {
                match isa {
                    #[cfg(all(target_arch = "x86_64", has_avx512))]
                    $crate::kernel::Isa::Avx512 => avx512($($p),*),
                    #[cfg(target_arch = "x86_64")]
                    $crate::kernel::Isa::Avx2Fma => avx2fma($($p),*),
                    #[cfg(target_arch = "x86_64")]
                    $crate::kernel::Isa::Avx => avx($($p),*),
                    $crate::kernel::Isa::Scalar { fused: true } => {
                        $body::<$crate::kernel::Scalar<true>>($($p),*)
                    }
                    $crate::kernel::Isa::Scalar { fused: false } => {
                        $body::<$crate::kernel::Scalar<false>>($($p),*)
                    }
                    #[allow(unreachable_patterns)]
                    other => unreachable!("{} is not in this build", other.name()),
                }
            }
        }
    };
}
pub(crate) use multiversioned;

#[cfg(test)]
#[inline(always)]
unsafe fn transpose_slices<S: Simd>(rows: usize, cols: usize, src: &[f32], dst: &mut [f32]) {
    assert!(src.len() >= rows * cols && dst.len() >= rows * cols);
    transpose::<S>(rows, cols, src.as_ptr(), cols, dst.as_mut_ptr(), rows)
}

#[cfg(test)]
multiversioned! {
    /// `dst = srcᵀ` (`src` is `rows × cols`, row-major) through `isa`'s [`transpose`].
    pub(crate) fn transpose_on(rows: usize, cols: usize, src: &[f32], dst: &mut [f32]) -> ()
        = transpose_slices;
}

/// `C = A · B` for `n × n` row-major matrices through [`gemm`] (the square product the
/// speed report measures the core's peak with).
///
/// # Safety
/// `a`, `b` and `c` hold `n²` elements each; `S`'s features are present.
#[inline(always)]
unsafe fn square<S: Simd>(n: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
    let a = Strided {
        ptr: a.as_ptr(),
        rs: n,
        cs: 1,
    };
    // Panels of 256 rows of C so that the 256-row block of B a panel reads stays in cache.
    let mut i = 0;
    while i < n {
        let rows = 256.min(n - i);
        let ai = Strided {
            ptr: a.ptr.add(i * n),
            ..a
        };
        let ci = c.as_mut_ptr().add(i * n);
        S::mm(rows, n, n, ai, b.as_ptr(), n, ci, n, false, &mut NoEpilogue);
        i += rows;
    }
}

multiversioned! {
    fn square_product(n: usize, a: &[f32], b: &[f32], c: &mut [f32]) -> () = square;
}

/// Which implementation a speed measurement uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Product {
    /// This module's micro-kernel.
    Fused,
    /// `matrixmultiply`'s SGEMM.
    Matrixmultiply,
}

/// GFLOP/s of `n × n` single-precision products on the calling thread, repeated for at least
/// `seconds` (after one untimed product); the best repetition counts.
pub fn square_gflops(product: Product, n: usize, seconds: f64) -> f64 {
    let n = n.max(1);
    let a: Vec<f32> = (0..n * n)
        .map(|i| ((i % 97) as f32 - 48.0) / 97.0)
        .collect();
    let b: Vec<f32> = (0..n * n)
        .map(|i| ((i % 89) as f32 - 44.0) / 89.0)
        .collect();
    let mut c = vec![0.0f32; n * n];
    let run = |c: &mut [f32]| match product {
        // SAFETY: `detect` found the variant's features.
        Product::Fused => unsafe { square_product(Isa::detect(), n, &a, &b, c) },
        // SAFETY: every operand holds n² elements, row-major.
        Product::Matrixmultiply => unsafe {
            matrixmultiply::sgemm(
                n,
                n,
                n,
                1.0,
                a.as_ptr(),
                n as isize,
                1,
                b.as_ptr(),
                n as isize,
                1,
                0.0,
                c.as_mut_ptr(),
                n as isize,
                1,
            )
        },
    };
    run(&mut c);
    let start = std::time::Instant::now();
    let mut best = f64::INFINITY;
    while start.elapsed().as_secs_f64() < seconds || !best.is_finite() {
        let t = std::time::Instant::now();
        run(&mut c);
        best = best.min(t.elapsed().as_secs_f64());
    }
    std::hint::black_box(&c);
    2.0 * (n as f64).powi(3) / best / 1e9
}
