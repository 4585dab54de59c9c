//! The renderer's four-lane paths, with AVX: a link's runs four rows at a
//! time ([`Capsule::fill_runs`]) and a marker four pixels at a time
//! ([`Renderer::paint_marker`]).
//!
//! The arithmetic is the scalar code's, operation for operation, in four
//! lanes: the same products, sums, square roots, conversions and
//! roundings, each correctly rounded in a lane as in a scalar register, and
//! `min`/`max` with the same choice (`a < b ? a : b`, which is what `minpd`
//! does). So the results are bit for bit the scalar ones (`tests`).
//!
//! - The runs: the end caps are applied in every lane and kept where their
//!   test holds, as [`Capsule::span`] tests every row; a quarter of the
//!   instructions a row.
//! - The marker: every pixel of a row's stretch about the centre is tested
//!   against the two rims and given its coverage in the lanes, where
//!   [`Renderer::paint_marker_scalar`] finds the runs inside the rims from
//!   a guess, then corrects it pixel by pixel.
//!
//! Used where the CPU has AVX (std's cached detection) and the numbers are
//! finite; elsewhere the scalar code runs.

use super::{
    ceil, floor, fmax, fmin, marker_box, marker_inside, marker_rims, pixel, px, Capsule, Renderer,
    SIDE,
};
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
        // The end caps where |yc - p.y| <= r: s = √(r² - e²). Most rows of
        // a link are beyond both caps' reach, and there the square root (the
        // slowest instruction of the loop) and the blends are passed over:
        // with no lane in reach, the blends keep every lane.
        for (p0, p1) in self.caps {
            let e = _mm256_sub_pd(yc, p1);
            let reach = _mm256_cmp_pd::<_CMP_LE_OQ>(_mm256_andnot_pd(sign, e), self.r);
            if _mm256_movemask_pd(reach) == 0 {
                continue;
            }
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
        // lo <= hi per lane.
        let m = narrow(_mm256_cmp_pd::<_CMP_LE_OQ>(lo, hi));
        let some = _mm_andnot_si128(_mm_cmpgt_epi32(x0, x1), m);
        Four { x0, x1, some }
    }
}

/// `out[y] = pack_run(c.span(y))` for every row of `y0..y1`, as
/// [`Capsule::fill_runs`] packs them: four rows' runs in one store.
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
) {
    let lanes = Lanes::new(c, slab_a, slab_b);
    let empty = _mm_set1_epi32(super::EMPTY_RUN as i32);
    let mut y = y0;
    while y + 4 <= y1 {
        let f = lanes.four(y);
        let packed = _mm_or_si128(f.x0, _mm_slli_epi32::<16>(f.x1));
        let runs = _mm_blendv_epi8(empty, packed, f.some);
        let four = &mut out[y..y + 4];
        // SAFETY: a 16-byte store into four `u32`s.
        unsafe { _mm_storeu_si128(four.as_mut_ptr() as *mut __m128i, runs) };
        y += 4;
    }
    for (y, run) in out.iter_mut().enumerate().take(y1).skip(y) {
        *run = super::pack_run(c.span(y));
    }
}

/// Four 64-bit lane masks as 32-bit lanes (the low half of each).
#[inline]
#[target_feature(enable = "avx")]
fn narrow(m: __m256d) -> __m128i {
    let m = _mm256_castpd_ps(m);
    _mm_castps_si128(_mm_shuffle_ps::<0b10_00_10_00>(
        _mm256_castps256_ps128(m),
        _mm256_extractf128_ps::<1>(m),
    ))
}

/// Whether this CPU and marker take the four-lane path: the numbers finite,
/// and small enough that the scalar code's `floor` (exact below 1e9) is
/// exact on them too.
#[inline]
pub(crate) fn marker_usable(c: [f64; 2], r: f64, front: f64) -> bool {
    std::is_x86_feature_detected!("avx")
        && front.is_finite()
        && [c[0], c[1], r].iter().all(|v| v.abs() < 1e8)
}

/// What the marker's four-lane test needs, broadcast once.
struct MarkerLanes {
    cx: __m256d,
    inner: __m256d,
    outer: __m256d,
    rim: __m256d,
    front: __m256d,
    first: __m128i,
    full: __m128i,
}

impl MarkerLanes {
    /// Pixels `s..s + 4` of a row whose dy² is `dy2`: each tested against
    /// the rims and given its code, then, if `test`, against the obstacles
    /// in front (`depth`, the row's); written into `line` where it shows.
    /// Returns whether an obstacle hid a pixel.
    #[inline]
    #[target_feature(enable = "avx")]
    fn four(&self, line: &mut [u8], depth: &[f32], test: bool, dy2: __m256d, s: usize) -> bool {
        let v = _mm256_set1_pd;
        // A lane's pixel centre is px(x) plus its offset: exact.
        let centres = _mm256_set_pd(3.5, 2.5, 1.5, 0.5);
        let dx = _mm256_sub_pd(_mm256_add_pd(v(px(s)), centres), self.cx);
        let d2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), dy2);
        let within = _mm256_cmp_pd::<_CMP_LT_OQ>(d2, self.outer);
        if _mm256_movemask_pd(within) == 0 {
            return false;
        }
        let covered = narrow(_mm256_cmp_pd::<_CMP_LE_OQ>(d2, self.inner));
        // (r + ½ − d).clamp(0, 1) as f32, then `pixel::marker`'s rounding.
        let cover = _mm256_min_pd(
            _mm256_max_pd(_mm256_sub_pd(self.rim, _mm256_sqrt_pd(d2)), v(0.0)),
            v(1.0),
        );
        let levels = pixel::COVERAGE_LEVELS;
        let level = _mm_cvttps_epi32(_mm_add_ps(
            _mm_mul_ps(_mm256_cvtpd_ps(cover), _mm_set1_ps(levels as f32)),
            _mm_set1_ps(0.5),
        ));
        let shows = _mm_cmpgt_epi32(level, _mm_setzero_si128());
        let code = _mm_add_epi32(
            self.first,
            _mm_min_epi32(level, _mm_set1_epi32(levels as i32)),
        );
        let code = _mm_blendv_epi8(code, self.full, covered);
        let mut write = _mm_and_si128(narrow(within), _mm_or_si128(shows, covered));
        let mut hid = false;
        if test {
            let depth = &depth[s..s + 4];
            // SAFETY: a 16-byte load of four `f32`s.
            let depth = unsafe { _mm_loadu_ps(depth.as_ptr()) };
            let hidden = narrow(_mm256_cmp_pd::<_CMP_LT_OQ>(
                _mm256_cvtps_pd(depth),
                self.front,
            ));
            hid = _mm_testz_si128(write, hidden) == 0;
            write = _mm_andnot_si128(hidden, write);
        }
        // Byte 0 of each 32-bit lane, into the low four bytes.
        let bytes = _mm_setr_epi8(0, 4, 8, 12, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
        let m = _mm_cvtsi128_si32(_mm_shuffle_epi8(write, bytes)) as u32;
        if m != 0 {
            let k = _mm_cvtsi128_si32(_mm_shuffle_epi8(code, bytes)) as u32;
            let four: &mut [u8; 4] = (&mut line[s..s + 4]).try_into().expect("four");
            *four = ((k & m) | (u32::from_le_bytes(*four) & !m)).to_le_bytes();
        }
        hid
    }
}

/// [`Renderer::paint_marker_scalar`] four pixels at a time. On each row
/// that reaches into the outer rim:
/// - the pixels a pixel or more inside the inner rim are filled with the
///   full code (where no obstacle's box is in the way);
/// - every other pixel within a pixel of the outer rim's chord is tested
///   against both rims, given its coverage code, tested against the
///   obstacles' depth and written where it shows, four at once.
///
/// # Safety
/// The CPU must have AVX.
#[target_feature(enable = "avx")]
pub(crate) unsafe fn paint_marker(
    rd: &Renderer,
    c: [f64; 2],
    r: f64,
    front: f64,
    base: u8,
    pixels: &mut [u8],
) -> bool {
    let Some([x0, y0, x1, y1]) = marker_box(c, r) else {
        return false;
    };
    if x1 < x0 + 3 {
        // Fewer than four columns: the marker at the image's right edge.
        return rd.paint_marker_scalar(c, r, front, base, pixels);
    }
    let (inner, outer) = marker_rims(r);
    let full = pixel::marker(base, 1.0).expect("full coverage shows");
    let v = _mm256_set1_pd;
    let lanes = MarkerLanes {
        cx: v(c[0]),
        inner: v(inner),
        outer: v(outer),
        rim: v(r + 0.5),
        front: v(front),
        first: _mm_set1_epi32(base as i32 - 1),
        full: _mm_set1_epi32(full as i32),
    };
    let b = rd.obstacle_box;
    let mut unhidden = true;
    for y in y0..=y1 {
        let dy = px(y) + 0.5 - c[1];
        let dy2 = dy * dy;
        // d² = dx² + dy² is at least dy² (rounding keeps the order).
        if dy2 >= outer {
            continue;
        }
        // The pixels inside the outer rim have centres within √(outer −
        // dy²) of the centre; a pixel more bounds them, and the lanes'
        // tests decide.
        let w = (outer - dy2).sqrt() + 1.0;
        let (lo, hi) = (fmax(c[0] - w, px(x0)), fmin(c[0] + w, px(x1)));
        if lo > hi {
            continue;
        }
        let (lo, hi) = (floor(lo) as usize, ceil(hi) as usize);
        // Those with centres within √(inner − dy²) − 1 are inside the
        // inner rim by a margin no rounding reaches (d² < inner − 1).
        let (mut m0, mut m1) = (hi + 1, hi);
        if inner - dy2 > 1.0 {
            let w = (inner - dy2).sqrt() - 1.0;
            let (a, z) = (fmax(c[0] - w - 0.5, px(lo)), fmin(c[0] + w - 0.5, px(hi)));
            if a <= z {
                (m0, m1) = (ceil(a) as usize, floor(z) as usize);
            }
        }
        let row = y * SIDE;
        let line = &mut pixels[row..row + SIDE];
        let depth = &rd.obstacle_depth[row..row + SIDE];
        // Outside the obstacles' box their depth is infinite.
        let hides = y >= b[1] && y <= b[3];
        if m0 > m1 || (hides && m1 >= b[0] && m0 <= b[2]) {
            (m0, m1) = (hi + 1, hi);
        } else {
            super::fill_span(line, m0, m1, full);
        }
        // The rest of the chord four pixels at a time, the last four at
        // most the box's last four columns: a pixel tested twice is
        // written the same twice.
        let dy2 = v(dy2);
        let mut x = lo;
        while x <= hi {
            if x >= m0 && x <= m1 {
                x = m1 + 1;
                continue;
            }
            let s = x.min(x1 - 3);
            let test = hides && s + 3 >= b[0] && s <= b[2];
            if lanes.four(line, depth, test, dy2, s) {
                unhidden = false;
            }
            x = s + 4;
        }
    }
    marker_inside(c, r) && unhidden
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
            // Stored from an offset of three `u32`s, so that the 16-byte
            // stores are not all aligned.
            let mut packed = vec![0u32; SIDE + 3];
            if avx {
                // SAFETY: this CPU has AVX.
                unsafe { fill_runs(&c, a, b, (y0, y1), &mut packed[3..]) };
            }
            c.each_span(y0, y1, |y, s| scalar[y] = s);
            for y in y0..y1 {
                let at = format!("capsule {pa:?} {pb:?} r {r}, row {y}");
                assert_eq!(scalar[y], c.span(y), "{at}");
                if avx {
                    let want = super::super::pack_run(c.span(y));
                    assert_eq!(packed[y + 3], want, "{at}");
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
    /// Markers of every size, partly off the image, partly behind the
    /// obstacles and with every coverage, painted both ways over the
    /// background, on each camera of a cell with two obstacles.
    #[test]
    fn avx_markers_are_the_scalar_markers() {
        let avx = std::is_x86_feature_detected!("avx");
        let cell = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/cells/two-obstacles.toml"
        );
        let cfg = vm_sim::Config::load(cell).expect("config");
        let scene = vm_world::Scene::new(cfg.obstacles.clone());
        let mut rng = Rng(0x2545_f491_4f6c_dd1d);
        let (mut painted, mut hidden, mut clipped, mut pixels) = (0usize, 0usize, 0usize, 0usize);
        for k in 0..3 {
            let rd = Renderer::new(
                vm_world::Camera::new(cfg.cameras[k].clone()),
                vm_world::Arm::new(cfg.arm.clone()),
                &scene,
                cfg.group.marker_radius_m,
            );
            let depths: Vec<f32> = rd
                .obstacle_depth
                .iter()
                .copied()
                .filter(|d| d.is_finite())
                .collect();
            assert!(!depths.is_empty(), "camera {} sees an obstacle", k + 1);
            let near = depths.iter().copied().fold(f32::INFINITY, f32::min) as f64;
            let far = depths.iter().copied().fold(0.0, f32::max) as f64;
            let bx = rd.obstacle_box;
            let (mut a, mut s) = (rd.background.clone(), rd.background.clone());
            for n in 0..6_000 {
                // Half of them over the obstacles' box, the rest anywhere
                // about the image.
                let c = if n % 2 == 0 {
                    [
                        rng.between(bx[0] as f64 - 20.0, bx[2] as f64 + 20.0),
                        rng.between(bx[1] as f64 - 20.0, bx[3] as f64 + 20.0),
                    ]
                } else {
                    [rng.between(-40.0, 552.0), rng.between(-40.0, 552.0)]
                };
                let r = if n % 7 == 0 {
                    rng.between(0.05, 1.5)
                } else {
                    rng.between(0.5, 30.0)
                };
                let front = rng.between(near - 0.05, far + 0.05);
                let base = if n % 3 == 0 {
                    pixel::TARGET_BASE
                } else {
                    pixel::END_EFFECTOR_BASE
                };
                let want = rd.paint_marker_scalar(c, r, front, base, &mut s);
                let got = if avx {
                    // SAFETY: this CPU has AVX.
                    unsafe { paint_marker(&rd, c, r, front, base, &mut a) }
                } else {
                    rd.paint_marker(c, r, front, base, &mut a)
                };
                let at = format!("camera {} marker at {c:?} r {r} front {front}", k + 1);
                assert_eq!(got, want, "{at}: drawn whole");
                // Compare, then restore, the marker's box (and the whole
                // frame now and then: nothing is written outside it).
                let Some([x0, y0, x1, y1]) = marker_box(c, r) else {
                    continue;
                };
                let mut drawn = 0;
                for y in y0..=y1 {
                    let (i, j) = (y * SIDE + x0.min(x1 + 1), y * SIDE + x1 + 1);
                    assert_eq!(a[i..j], s[i..j], "{at}: row {y}");
                    drawn += (i..j).filter(|&i| s[i] != rd.background[i]).count();
                    a[i..j].copy_from_slice(&rd.background[i..j]);
                    s[i..j].copy_from_slice(&rd.background[i..j]);
                }
                if n % 500 == 0 {
                    assert!(
                        a == rd.background && s == rd.background,
                        "{at}: outside its box"
                    );
                }
                painted += (drawn > 0) as usize;
                pixels += drawn;
                hidden += (drawn > 0 && !want && marker_inside(c, r)) as usize;
                clipped += (drawn > 0 && !marker_inside(c, r)) as usize;
            }
        }
        // Not vacuous: most were painted, many partly hidden, many cut by
        // the image's edges.
        eprintln!("{painted} markers painted ({pixels} pixels), {hidden} partly hidden, {clipped} at an edge");
        assert!(
            painted > 12_000 && hidden > 1_000 && clipped > 1_000,
            "{painted} painted, {hidden} partly hidden, {clipped} at an edge"
        );
    }
}
