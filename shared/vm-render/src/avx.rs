//! A link's runs four rows at a time, with AVX ([`Capsule::fill_runs`]).
//!
//! The arithmetic is [`Capsule::span`]'s, operation for operation, in four
//! lanes: the same products, sums, square roots and roundings, each
//! correctly rounded in a lane as in a scalar register, and `min`/`max`
//! with the same choice (`a < b ? a : b`, which is what `minpd` does). The
//! end caps are applied in every lane and kept where their test holds, as
//! `span` tests every row. So the runs are bit for bit `span`'s
//! (`tests::avx_spans_are_the_scalar_spans`), for a quarter of the
//! instructions a row.
//!
//! Used where the CPU has AVX (std's cached detection) and the capsule's
//! numbers are finite; elsewhere [`Capsule::each_span`] runs.

use super::{px, Capsule, SIDE};
use std::arch::x86_64::*;

/// Whether this CPU and capsule take the four-lane path.
#[inline]
pub(crate) fn usable(c: &Capsule) -> bool {
    std::is_x86_feature_detected!("avx")
        && [c.pa[0], c.pa[1], c.pb[0], c.pb[1], c.r]
            .iter()
            .all(|v| v.is_finite())
}

/// The four rows from `y` on, as `columns` gives them: each row's first
/// and last column (as `i32` lanes), and which rows have a run (a lane of
/// all ones).
#[derive(Clone, Copy)]
struct Four {
    x0: __m128i,
    x1: __m128i,
    some: __m128i,
}

/// What the four-lane loop needs of a capsule, broadcast once.
struct Lanes {
    pa0: __m256d,
    pa1: __m256d,
    qa: __m256d,
    la: __m256d,
    qb: __m256d,
    rr: __m256d,
    r: __m256d,
    r2: __m256d,
    caps: [(__m256d, __m256d); 2],
}

impl Lanes {
    #[target_feature(enable = "avx")]
    fn new(c: &Capsule, (qa, la): (f64, f64), (qb, rr): (f64, f64)) -> Self {
        let v = _mm256_set1_pd;
        Self {
            pa0: v(c.pa[0]),
            pa1: v(c.pa[1]),
            qa: v(qa),
            la: v(la),
            qb: v(qb),
            rr: v(rr),
            r: v(c.r),
            r2: v(c.r * c.r),
            caps: [(v(c.pa[0]), v(c.pa[1])), (v(c.pb[0]), v(c.pb[1]))],
        }
    }

    /// Rows `y..y + 4`: [`Capsule::span`]'s arithmetic in four lanes.
    #[target_feature(enable = "avx")]
    fn four(&self, y: usize) -> Four {
        let v = _mm256_set1_pd;
        let sign = v(-0.0);
        // y + ½ for the four rows: exact (halves of small whole numbers).
        let yc = _mm256_add_pd(v(px(y) + 0.5), _mm256_set_pd(3.0, 2.0, 1.0, 0.0));
        let ey = _mm256_sub_pd(yc, self.pa1);
        // Slab A: t0 = -ey·qa, t1 = la + t0.
        let t0 = _mm256_mul_pd(_mm256_xor_pd(ey, sign), self.qa);
        let t1 = _mm256_add_pd(self.la, t0);
        let mut blo = _mm256_min_pd(t0, t1);
        let mut bhi = _mm256_max_pd(t0, t1);
        // Slab B: ey·qb ∓ rr.
        let cb = _mm256_mul_pd(ey, self.qb);
        let (s0, s1) = (_mm256_sub_pd(cb, self.rr), _mm256_add_pd(cb, self.rr));
        blo = _mm256_max_pd(blo, _mm256_min_pd(s0, s1));
        bhi = _mm256_min_pd(bhi, _mm256_max_pd(s0, s1));
        let band = _mm256_cmp_pd::<_CMP_LE_OQ>(blo, bhi);
        let mut lo = _mm256_blendv_pd(v(f64::INFINITY), _mm256_add_pd(blo, self.pa0), band);
        let mut hi = _mm256_blendv_pd(v(f64::NEG_INFINITY), _mm256_add_pd(bhi, self.pa0), band);
        // The end caps where |yc - p.y| <= r: s = √(r² - e²).
        for (p0, p1) in self.caps {
            let e = _mm256_sub_pd(yc, p1);
            let reach = _mm256_cmp_pd::<_CMP_LE_OQ>(_mm256_andnot_pd(sign, e), self.r);
            let s = _mm256_sqrt_pd(_mm256_sub_pd(self.r2, _mm256_mul_pd(e, e)));
            lo = _mm256_blendv_pd(lo, _mm256_min_pd(lo, _mm256_sub_pd(p0, s)), reach);
            hi = _mm256_blendv_pd(hi, _mm256_max_pd(hi, _mm256_add_pd(p0, s)), reach);
        }
        // `columns`: lo <= hi, then the pixel centres inside, clipped.
        let held = |x: __m256d| {
            _mm256_min_pd(
                _mm256_max_pd(_mm256_sub_pd(x, v(0.5)), v(-1.0)),
                v(SIDE as f64),
            )
        };
        let a = _mm256_round_pd::<{ _MM_FROUND_TO_POS_INF | _MM_FROUND_NO_EXC }>(held(lo));
        let b = _mm256_round_pd::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(held(hi));
        let x0 = _mm_max_epi32(_mm256_cvttpd_epi32(a), _mm_setzero_si128());
        let x1 = _mm_min_epi32(_mm256_cvttpd_epi32(b), _mm_set1_epi32(SIDE as i32 - 1));
        // lo <= hi per lane, as 32-bit lanes: the low halves of the
        // 64-bit masks.
        let m = _mm256_castpd_ps(_mm256_cmp_pd::<_CMP_LE_OQ>(lo, hi));
        let m = _mm_shuffle_ps::<0b10_00_10_00>(
            _mm256_castps256_ps128(m),
            _mm256_extractf128_ps::<1>(m),
        );
        let some = _mm_andnot_si128(_mm_cmpgt_epi32(x0, x1), _mm_castps_si128(m));
        Four { x0, x1, some }
    }
}

/// `out[y * stride + at] = pack(c.span(y))` for every row of `y0..y1`, as
/// [`Capsule::fill_runs`] packs them.
///
/// # Safety
/// The CPU must have AVX.
#[target_feature(enable = "avx")]
pub(crate) unsafe fn fill_runs(
    c: &Capsule,
    slab_a: (f64, f64),
    slab_b: (f64, f64),
    (y0, y1): (usize, usize),
    out: &mut [u32],
    (stride, at): (usize, usize),
) {
    let lanes = Lanes::new(c, slab_a, slab_b);
    let empty = _mm_set1_epi32(super::EMPTY_RUN as i32);
    let mut y = y0;
    while y + 4 <= y1 {
        let f = lanes.four(y);
        let packed = _mm_or_si128(f.x0, _mm_slli_epi32::<16>(f.x1));
        let runs = _mm_blendv_epi8(empty, packed, f.some);
        let o = y * stride + at;
        if stride == 1 {
            let four = &mut out[o..o + 4];
            // SAFETY: a 16-byte store into four `u32`s.
            unsafe { _mm_storeu_si128(four.as_mut_ptr() as *mut __m128i, runs) };
            y += 4;
            continue;
        }
        out[o] = _mm_cvtsi128_si32(runs) as u32;
        out[o + stride] = _mm_extract_epi32::<1>(runs) as u32;
        out[o + 2 * stride] = _mm_extract_epi32::<2>(runs) as u32;
        out[o + 3 * stride] = _mm_extract_epi32::<3>(runs) as u32;
        y += 4;
    }
    for y in y..y1 {
        out[y * stride + at] = super::pack_run(c.span(y));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (xorshift64*).
    struct Rng(u64);
    impl Rng {
        fn unit(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn between(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.unit()
        }
    }

    #[test]
    fn avx_spans_are_the_scalar_spans() {
        // Without AVX only the scalar loop is there to check.
        let avx = std::is_x86_feature_detected!("avx");
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let (mut rows, mut covered) = (0usize, 0usize);
        for n in 0..20_000 {
            let pa = [rng.between(-300.0, 800.0), rng.between(-300.0, 800.0)];
            let mut pb = [rng.between(-300.0, 800.0), rng.between(-300.0, 800.0)];
            // Links nearly along a row or a column, and nearly a point,
            // where a slab's slope is huge.
            match n % 5 {
                0 => pb[1] = pa[1] + rng.between(-1e-6, 1e-6),
                1 => pb[0] = pa[0] + rng.between(-1e-6, 1e-6),
                2 => {
                    pb = [
                        pa[0] + rng.between(-0.5, 0.5),
                        pa[1] + rng.between(-0.5, 0.5),
                    ]
                }
                _ => {}
            }
            let r = rng.between(0.2, 40.0);
            let Some(c) = Capsule::stadium(pa, pb, r, (1.0, 1.0, 0.01)) else {
                continue;
            };
            let (Some(a), Some(b)) = (c.slab_a, c.slab_b) else {
                continue;
            };
            // A range that starts anywhere in the capsule's rows.
            let y0 = c.y_lo + (rng.unit() * 8.0) as usize;
            let y1 = (c.y_hi + 1).min(SIDE);
            let mut scalar = vec![None; SIDE];
            // Packed with a stride of two (the lanes stored one by one),
            // and of one from an offset (four at once, as the band
            // renderer's table is laid out).
            let mut strided = vec![0u32; 2 * SIDE];
            let mut side_by_side = vec![0u32; SIDE + 3];
            if avx {
                // SAFETY: this CPU has AVX.
                unsafe {
                    fill_runs(&c, a, b, (y0, y1), &mut strided, (2, 1));
                    fill_runs(&c, a, b, (y0, y1), &mut side_by_side, (1, 3));
                }
            }
            c.each_span(y0, y1, |y, s| scalar[y] = s);
            for y in y0..y1 {
                let at = format!("capsule {pa:?} {pb:?} r {r}, row {y}");
                assert_eq!(scalar[y], c.span(y), "{at}");
                if avx {
                    let want = super::super::pack_run(c.span(y));
                    assert_eq!(strided[2 * y + 1], want, "{at}");
                    assert_eq!(side_by_side[y + 3], want, "{at}");
                }
                rows += 1;
                covered += scalar[y].is_some() as usize;
            }
        }
        // The cases are not vacuous: many rows, most of them covered.
        assert!(
            rows > 1_000_000 && covered > rows / 4,
            "{rows} rows, {covered} covered"
        );
    }
}
