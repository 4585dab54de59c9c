//! The tracker's step: find the two markers in one frame of pixel codes
//! ([`vm_msgs::pixel`]), without IPC and without allocating.
//!
//! Each marker is searched in a window around where it was last found,
//! sixteen pixels at a time and for its own code alone (`scan_window`). A
//! marker that has just left its window (a new target, a jump of the arm)
//! is searched for in the whole frame, 32 pixels at a time; one that stays
//! lost (hidden, out of view) in one row in 16 of the whole frame per
//! cycle, the rows in turn (`ROW_SETS`), so it costs a bounded slice per
//! cycle, and where that finds it the next cycle's window measures it. The
//! centroid weighs each pixel by the coverage its code carries, which makes
//! it sub-pixel. A marker cut by the image border, with a hard edge against
//! an obstacle (a fully covered pixel next to an obstacle pixel, where a
//! whole disc fades out), or whose second moment exceeds that of a whole
//! disc of the same area by more than `partial_ratio`, is flagged partial.

use vm_msgs::{pixel, MarkerSighting, FRAME_SIDE_PX};

const SIDE: usize = FRAME_SIDE_PX;

/// Tracker settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackParams {
    /// Margin of the search window around the marker's last extent, px
    /// (the most it can move in one cycle, with room to spare).
    pub search_radius_px: f64,
    /// Second-moment ratio above which a blob is partial.
    pub partial_ratio: f64,
}

const EDGE_SLOTS: usize = 24;

/// Coverage-weighted pixel sums of one marker, in integers: a pixel's
/// weight is its coverage level (1–64), coordinates are pixel indices.
#[derive(Clone, Copy, Default)]
struct Acc {
    w: u64,
    x: u64,
    y: u64,
    xx: u64,
    yy: u64,
    border: bool,
    /// Obstacle pixels next to fully covered marker pixels (a hard edge,
    /// where a whole disc fades out instead), first few: they are checked
    /// against the disc once its centre is known.
    edge: [(u16, u16); EDGE_SLOTS],
    edges: usize,
    /// A fully covered pixel touches an obstacle pixel (not only the
    /// other marker).
    obstacle_edge: bool,
}

/// A region of the frame, inclusive pixel bounds `(x0, y0, x1, y1)`.
type Rect = (usize, usize, usize, usize);

/// The whole frame.
const WHOLE: Rect = (0, 0, SIDE - 1, SIDE - 1);

/// The rim sums ([`Rim`]) of marker `m` (0 end effector, 1 target) in
/// `rect`: its pixels of less than full coverage, in index order, as the
/// scans that summed the rest visited them. Only a marker whose centre may
/// come from its rim needs them (one cut by an obstacle or the other
/// marker), so they are gathered then, by a second look at the region,
/// instead of in floating point for every rim pixel of every frame.
///
/// Its loop is the one [`scan_row`] had before its sixteen-byte masks
/// (`track_bench`'s path never calls this, so a change to it could not be
/// measured there). One loop for both, taking a closure per marker pixel,
/// made `find` 15–25 % slower in `track_bench`.
fn rim_in(pixels: &[u8], (x0, y0, x1, y1): Rect, m: usize) -> Rim {
    let mut rim = Rim::default();
    for y in y0..=y1 {
        let row = &pixels[y * SIDE..(y + 1) * SIDE];
        let mut x = x0;
        while x <= x1 {
            if x.is_multiple_of(8) && x + 8 <= x1 + 1 {
                let word = u64::from_ne_bytes(row[x..x + 8].try_into().expect("8 bytes"));
                if word & TOP_BITS == 0 {
                    x += 8;
                    continue;
                }
            }
            let code = row[x];
            if code >= pixel::END_EFFECTOR_BASE && kind(code) == m && code & 0x3f != 0x3f {
                rim.add(x as u64, y as u64, code & 0x3f);
            }
            x += 1;
        }
    }
    rim
}

/// Sums over a marker's rim pixels (coverage below full) for a circle fit.
///
/// The renderer, like any area-sampling anti-aliaser, gives a rim pixel the
/// share of it the disc covers: about `r + 0.5 - d` for a pixel centre at
/// distance `d` from the disc's centre. So each rim pixel that still shows
/// the marker says how far the centre is, whatever hides the rest of the
/// disc: with `δ = coverage - 1/2`, `(x - cx)² + (y - cy)² = (r - δ)²`,
/// which is linear in `2cx, 2cy, -2r` and `r² - cx² - cy²`. The sums of the
/// normal equations are kept in coordinates relative to the first rim
/// pixel, so the fit stays exact in f64.
#[derive(Clone, Copy, Default)]
struct Rim {
    origin: Option<(u64, u64)>,
    n: f64,
    /// Σ z zᵀ for z = (x, y, δ, 1), upper triangle row by row.
    zz: [f64; 10],
    /// Σ z t for t = x² + y² - δ².
    zt: [f64; 4],
    /// Σ t².
    tt: f64,
}

/// Fewest rim pixels a circle is fitted to.
const RIM_MIN_PIXELS: f64 = 12.0;
/// A rim fit whose residual is above this (RMS, px) is not trusted.
const RIM_MAX_RMS_PX: f64 = 0.1;
/// The rim pixels must surround the centre this well: the mean of their
/// unit vectors from it at most this long (0 for a whole rim, 2/π ≈ 0.64
/// for half of it, 1 for a point).
const RIM_MAX_ONE_SIDED: f64 = 0.7;

impl Rim {
    #[inline]
    fn add(&mut self, x: u64, y: u64, level: u8) {
        let (ox, oy) = *self.origin.get_or_insert((x, y));
        let x = x as f64 - ox as f64 + 0.5;
        let y = y as f64 - oy as f64 + 0.5;
        let d = (level as f64 + 1.0) / pixel::COVERAGE_LEVELS as f64 - 0.5;
        let z = [x, y, d, 1.0];
        let t = x * x + y * y - d * d;
        let mut k = 0;
        for i in 0..4 {
            for j in i..4 {
                self.zz[k] += z[i] * z[j];
                k += 1;
            }
            self.zt[i] += z[i] * t;
        }
        self.tt += t * t;
        self.n += 1.0;
    }

    /// The centre and radius of the circle through the rim, if the rim
    /// pins it down: enough pixels around enough of it, a small residual.
    fn fit(&self) -> Option<([f64; 2], f64)> {
        if self.n < RIM_MIN_PIXELS {
            return None;
        }
        let (ox, oy) = self.origin?;
        // Row i of the upper triangle starts at 4i - i(i-1)/2.
        let tri = |i: usize, j: usize| 4 * i - i * (i.max(1) - 1) / 2 + (j - i);
        let a: [[f64; 5]; 4] = std::array::from_fn(|i| {
            std::array::from_fn(|j| match j {
                4 => self.zt[i],
                _ => self.zz[tri(i.min(j), i.max(j))],
            })
        });
        let b = solve4(a)?;
        let (cx, cy, r) = (b[0] / 2.0, b[1] / 2.0, -b[2] / 2.0);
        if !(1.0..=MAX_WINDOW_RADIUS_PX).contains(&r) {
            return None;
        }
        // Residual of the linear fit from the sums; it is about 2d (= 2r)
        // times the residual in distance.
        let fitted: f64 = (0..4).map(|i| b[i] * self.zt[i]).sum();
        let ssr = (self.tt - fitted).max(0.0);
        let rms = (ssr / self.n).sqrt() / (2.0 * r);
        // The constant must agree with the centre and radius.
        let k_err = (b[3] - (r * r - cx * cx - cy * cy)).abs() / (2.0 * r);
        // Mean unit vector from the centre to the rim pixels.
        let (mx, my) = (self.zz[3] / self.n - cx, self.zz[6] / self.n - cy);
        let one_sided = mx.hypot(my) / r;
        (rms <= RIM_MAX_RMS_PX && k_err <= RIM_MAX_RMS_PX && one_sided <= RIM_MAX_ONE_SIDED)
            .then_some(([ox as f64 + cx, oy as f64 + cy], r))
    }
}

/// Solves the 4×4 system `a[.][..4] x = a[.][4]` by elimination with
/// partial pivoting; `None` if it is singular.
fn solve4(mut a: [[f64; 5]; 4]) -> Option<[f64; 4]> {
    for c in 0..4 {
        let p = (c..4).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-9 {
            return None;
        }
        a.swap(c, p);
        let pivot = a[c];
        for row in a.iter_mut().skip(c + 1) {
            let f = row[c] / pivot[c];
            for (v, pv) in row.iter_mut().zip(pivot).skip(c) {
                *v -= f * pv;
            }
        }
    }
    let mut x = [0.0; 4];
    for c in (0..4).rev() {
        let s: f64 = (c + 1..4).map(|j| a[c][j] * x[j]).sum();
        x[c] = (a[c][4] - s) / a[c][c];
    }
    Some(x)
}

impl Acc {
    #[inline]
    fn add(&mut self, x: usize, y: usize, code: u8) {
        let c = (code & 0x3f) as u64 + 1;
        let (x, y) = (x as u64, y as u64);
        self.w += c;
        self.x += c * x;
        self.y += c * y;
        self.xx += c * x * x;
        self.yy += c * y * y;
        self.border |= x == 0 || y == 0 || x == SIDE as u64 - 1 || y == SIDE as u64 - 1;
    }

    /// [`Acc::add`] and [`Acc::check_cut`] for the fully covered pixels
    /// `x0..=x1` of row `y`, all of code `code`: the sums in closed form,
    /// and the neighbours looked at pixel by pixel only if any of them
    /// hides the marker (as they then are noted, in the same order).
    #[cfg(any(test, not(target_arch = "x86_64")))]
    #[inline]
    fn add_full_run(&mut self, pixels: &[u8], y: usize, x0: usize, x1: usize, code: u8) {
        let (a, b, yy) = (x0 as u64, x1 as u64, y as u64);
        let n = b - a + 1;
        // Σx and Σx² over a..=b, from the sums over 0..=k.
        let s1 = |k: u64| k * (k + 1) / 2;
        let s2 = |k: u64| k * (k + 1) * (2 * k + 1) / 6;
        let (sx, sxx) = if a == 0 {
            (s1(b), s2(b))
        } else {
            (s1(b) - s1(a - 1), s2(b) - s2(a - 1))
        };
        let c = pixel::COVERAGE_LEVELS as u64;
        self.w += c * n;
        self.x += c * sx;
        self.y += c * yy * n;
        self.xx += c * sxx;
        self.yy += c * yy * yy * n;
        let at_border = x0 == 0 || y == 0 || x1 == SIDE - 1 || y == SIDE - 1;
        self.border |= at_border;
        let target = code >= pixel::TARGET_BASE;
        let clear = !at_border
            && !any_hides(&pixels[(y - 1) * SIDE + x0..=(y - 1) * SIDE + x1], target)
            && !any_hides(&pixels[(y + 1) * SIDE + x0..=(y + 1) * SIDE + x1], target)
            && !any_hides(
                &[pixels[y * SIDE + x0 - 1], pixels[y * SIDE + x1 + 1]],
                target,
            );
        if !clear {
            for x in x0..=x1 {
                self.check_cut(pixels, y * SIDE + x, code);
            }
        }
    }

    /// Notes the 4-neighbours of the fully covered pixel at `i` that hide
    /// the marker (an obstacle; for the target, the end-effector marker).
    #[inline]
    fn check_cut(&mut self, pixels: &[u8], i: usize, code: u8) {
        if code & 0x3f != 0x3f {
            return;
        }
        let (x, y) = (i % SIDE, i / SIDE);
        // What can hide this marker: an obstacle; for the target also the
        // end-effector marker, which is drawn over it.
        let target = code >= pixel::TARGET_BASE;
        let hides = |n: u8| {
            n == pixel::OBSTACLE
                || (target && (pixel::END_EFFECTOR_BASE..pixel::TARGET_BASE).contains(&n))
        };
        let mut note = |nx: usize, ny: usize| {
            let n = pixels[ny * SIDE + nx];
            if hides(n) && self.edges < EDGE_SLOTS {
                self.edge[self.edges] = (nx as u16, ny as u16);
                self.edges += 1;
            }
            self.obstacle_edge |= n == pixel::OBSTACLE;
        };
        if x > 0 {
            note(x - 1, y);
        }
        if x + 1 < SIDE {
            note(x + 1, y);
        }
        if y > 0 {
            note(x, y - 1);
        }
        if y + 1 < SIDE {
            note(x, y + 1);
        }
    }

    /// Area in pixels.
    fn area(&self) -> f64 {
        self.w as f64 / pixel::COVERAGE_LEVELS as f64
    }

    /// The centroid (pixel centres at index + 0.5), if at least a pixel's
    /// worth was summed, as [`Acc::sighting`] requires.
    fn centroid(&self) -> Option<[f64; 2]> {
        let w = self.w as f64;
        (self.area() >= 1.0).then(|| [self.x as f64 / w + 0.5, self.y as f64 / w + 0.5])
    }

    /// The sighting of marker `m`, these sums of `rect` of `pixels`.
    fn sighting(&self, pixels: &[u8], rect: Rect, m: usize, partial_ratio: f64) -> MarkerSighting {
        self.sighting_with(pixels, rect, m, partial_ratio, &mut None)
    }

    /// [`Acc::sighting`], with the rim fit of `rect` kept in `fit` once
    /// made: a second sighting of the same sums and region (the window's
    /// check, then its measurement) does not scan the region again.
    fn sighting_with(
        &self,
        pixels: &[u8],
        rect: Rect,
        m: usize,
        partial_ratio: f64,
        fit: &mut Option<Option<([f64; 2], f64)>>,
    ) -> MarkerSighting {
        let area = self.area();
        if area < 1.0 {
            return MarkerSighting::NONE;
        }
        let w = self.w as f64;
        // Pixel centres are at index + 0.5.
        let (mx, my) = (self.x as f64 / w, self.y as f64 / w);
        // Polar second moment about the centroid, in px⁴ (weights scaled to
        // area), each pixel's own 1/6 added; a whole disc of area A has A²/2π.
        let var = (self.xx as f64 / w - mx * mx) + (self.yy as f64 / w - my * my);
        let moment = area * var + area / 6.0;
        let disc = area * area / (2.0 * std::f64::consts::PI);
        // An obstacle pixel well inside the disc the area implies means the
        // obstacle hides part of the marker. (Next to a whole disc in front
        // of an obstacle, a fully covered pixel can touch an obstacle pixel
        // just outside the rim, where the coverage rounds to nothing.)
        let r = (area / std::f64::consts::PI).sqrt();
        let (cx, cy) = (mx + 0.5, my + 0.5);
        let inside = self.edge[..self.edges]
            .iter()
            .filter(|&&(x, y)| {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                dx * dx + dy * dy < (r - 0.25) * (r - 0.25)
            })
            .count();
        let partial = self.border || inside >= 2 || moment > partial_ratio * disc;
        // A marker that something inside the image hides part of (flagged,
        // or with a hard edge too slight to flag, which still pulls the
        // centroid by up to a few tenths of a pixel): its centre from the
        // rim that still shows, where that pins it down (see `Rim::fit`)
        // and at least 15 % of the disc shows. A marker cut by the image
        // border stays partial.
        if (partial || self.edges > 0) && !self.border {
            if let Some((c, r)) = *fit.get_or_insert_with(|| rim_in(pixels, rect, m).fit()) {
                let full = std::f64::consts::PI * r * r;
                if area >= 0.15 * full && area <= 1.1 * full {
                    return MarkerSighting {
                        uv_px: c,
                        seen: 1,
                        partial: 0,
                    };
                }
            }
        }
        MarkerSighting {
            uv_px: [mx + 0.5, my + 0.5],
            seen: 1,
            partial: partial as u32,
        }
    }
}

/// Which marker a code belongs to: 0 end effector, 1 target.
#[inline]
fn kind(code: u8) -> usize {
    (code >= pixel::TARGET_BASE) as usize
}

/// Finds the markers in the frames of one camera, remembering where they
/// were.
#[derive(Clone, Copy, Debug)]
pub struct MarkerTracker {
    params: TrackParams,
    last: [Option<[f64; 2]>; 2],
    radius: [f64; 2],
    /// The next row set to search, an index into [`ROW_SET_ORDER`].
    row_set: usize,
    lost_for: [u32; 2],
}

/// The target's disc, where the end-effector marker (drawn over it) hides
/// part of it: the visible part's area `a_v` and centroid `m_v` (pixel
/// centres), the end-effector disc's centre `e` and radius `r_e`; the
/// target's centre and radius. The
/// hidden lens is added back by a fixed point: from a guess of the
/// target's centre and radius, the lens it shares with the end effector's
/// disc (closed form), then the centre and radius of visible part plus
/// lens; a few rounds. `None` when the end effector hides half of it or
/// more (too little left to fit), or the rounds do not settle.
pub fn target_behind_end_effector(
    a_v: f64,
    m_v: [f64; 2],
    e: [f64; 2],
    r_e: f64,
) -> Option<([f64; 2], f64)> {
    let pi = std::f64::consts::PI;
    let (mut t, mut r) = (m_v, (a_v / pi).sqrt());
    for _ in 0..40 {
        let (dx, dy) = (e[0] - t[0], e[1] - t[1]);
        let d = dx.hypot(dy);
        let (a_l, c_l) = lens(d, r, r_e);
        if a_l > a_v {
            return None; // the end effector hides half of it or more
        }
        let a = a_v + a_l;
        let (ux, uy) = if d > 1e-9 {
            (dx / d, dy / d)
        } else {
            (0.0, 0.0)
        };
        let lens_c = [t[0] + c_l * ux, t[1] + c_l * uy];
        let next = [
            (a_v * m_v[0] + a_l * lens_c[0]) / a,
            (a_v * m_v[1] + a_l * lens_c[1]) / a,
        ];
        let moved = (next[0] - t[0]).hypot(next[1] - t[1]);
        t = next;
        r = (a / pi).sqrt();
        if moved < 1e-4 {
            return Some((t, r));
        }
    }
    None
}

/// The lens two discs share: radius `r` at the origin, radius `big_r` at
/// distance `d` along +x. Its area and its centroid's x.
fn lens(d: f64, r: f64, big_r: f64) -> (f64, f64) {
    let pi = std::f64::consts::PI;
    if d >= r + big_r {
        return (0.0, 0.0);
    }
    if d + big_r <= r {
        return (pi * big_r * big_r, d); // the other disc inside this one
    }
    if d + r <= big_r {
        return (pi * r * r, 0.0); // this disc inside the other
    }
    // The chord: x from this centre, y = d - x from the other's.
    let x = (d * d + r * r - big_r * big_r) / (2.0 * d);
    let y = d - x;
    let seg = |rad: f64, h: f64| {
        let h = h.clamp(-rad, rad);
        let s = (rad * rad - h * h).max(0.0);
        let area = rad * rad * (h / rad).acos() - h * s.sqrt();
        let centroid = if area > 1e-12 {
            2.0 / 3.0 * s.powf(1.5) / area
        } else {
            rad
        };
        (area, centroid)
    };
    let (a1, c1) = seg(r, x); // this disc beyond the chord, towards the other
    let (a2, c2) = seg(big_r, y); // the other disc beyond the chord, towards this
    let a = a1 + a2;
    (a, (a1 * c1 + a2 * (d - c2)) / a)
}

/// The largest marker radius a tracking window is sized for, px.
const MAX_WINDOW_RADIUS_PX: f64 = 64.0;

/// Cycles a lost marker is searched for in the whole frame before the
/// search falls back to one set of rows per cycle ([`ROW_SETS`]).
const FULL_SCANS: u32 = 2;

/// Interleaved sets of rows a marker lost for longer is searched in, one
/// set a cycle: set `s` holds rows `s`, `s + ROW_SETS`, `s + 2 ROW_SETS`, ….
/// A set is 32 rows (16 KiB; one eighth of the frame's rows, 64 in a
/// stripe, were searched before), spread over the whole frame: any blob
/// at least 16 rows tall (a whole marker of radius 8 px or more) is met in
/// the first cycle, and, in the order [`ROW_SET_ORDER`] gives, one 8 rows
/// tall within 4 cycles, 4 rows within 8, and any pixel within 16.
const ROW_SETS: usize = 16;

/// The order the row sets are searched in: bit-reversed (0, 8, 4, 12, 2,
/// …). Any `2^(i+1)` consecutive cycles hold an aligned run of `2^i` of
/// them, whose rows are `ROW_SETS / 2^i` apart.
const ROW_SET_ORDER: [usize; ROW_SETS] = {
    let bits = ROW_SETS.trailing_zeros();
    let mut order = [0; ROW_SETS];
    let mut i = 0;
    while i < ROW_SETS {
        order[i] = i.reverse_bits() >> (usize::BITS - bits);
        i += 1;
    }
    order
};

const TOP_BITS: u64 = 0x8080_8080_8080_8080;

/// Accumulates the marker pixels of one row segment: from each pixel on,
/// the next marker pixel found by a sixteen-byte mask, and a run of fully
/// covered pixels measured eight bytes at a time.
#[cfg(any(test, not(target_arch = "x86_64")))]
#[inline]
fn scan_row(pixels: &[u8], y: usize, x0: usize, x1: usize, acc: &mut [Acc; 2]) {
    let row: &[u8; SIDE] = (&pixels[y * SIDE..(y + 1) * SIDE])
        .try_into()
        .expect("a row");
    let mut x = x0;
    while x <= x1 {
        // The marker pixels of x's sixteen-byte chunk at or after x, and
        // not past x1.
        let base = x & !15;
        let mut m = top_bits16(&row.as_chunks::<16>().0[x / 16]) >> (x - base);
        let left = x1 - x + 1;
        if left < 16 {
            m &= (1 << left) - 1;
        }
        if m == 0 {
            x = base + 16;
            continue;
        }
        let px = x + m.trailing_zeros() as usize;
        let code = row[px];
        let a = &mut acc[kind(code)];
        if code & 0x3f == 0x3f {
            // A run of fully covered pixels: summed in closed form.
            let end = px + same_run(row, px, x1, code);
            a.add_full_run(pixels, y, px, end, code);
            x = end + 1;
            continue;
        }
        a.add(px, y, code);
        x = px + 1;
    }
}

/// The sums of marker `m` (0 end effector, 1 target) over `rect`: the same
/// [`Acc`] as [`scan_row`] gives for it over the rect's rows, to the bit.
///
/// Sixteen pixels at a time, without a branch per pixel: a chunk's weights
/// (its marker-`m` pixels' coverage levels, 0 for the rest) are summed by
/// `psadbw`, and their products with the column offsets and their squares
/// by `pmaddwd`, exactly in integers. Whether any fully covered pixel of
/// the chunk touches a code that hides the marker is one test of its four
/// neighbour vectors; only a row where one does (a marker cut by an
/// obstacle or, for the target, by the end-effector marker) has its edge
/// pixels noted one by one, in the order [`Acc::check_cut`] noted them. The
/// image's top and bottom rows (no neighbour row beyond them) are summed
/// pixel by pixel.
///
/// The window's other marker costs nothing here; [`scan_row`] summed it
/// too, for nothing (`find` keeps marker `m`'s sums alone).
#[cfg(target_arch = "x86_64")]
fn scan_window(pixels: &[u8], (x0, y0, x1, y1): Rect, m: usize) -> Acc {
    use std::arch::x86_64::*;
    let frame: &[u8; SIDE * SIDE] = pixels[..SIDE * SIDE].try_into().expect("a frame");
    let load = |i: usize| {
        let bytes: &[u8; 16] = frame[i..i + 16].try_into().expect("16 bytes");
        // SAFETY: SSE2 is part of x86-64; one unaligned load of 16 bytes.
        unsafe { _mm_loadu_si128(bytes.as_ptr() as *const __m128i) }
    };
    let mut acc = Acc::default();
    let target = m == 1;
    let is_mine = |code: u8| code >= pixel::END_EFFECTOR_BASE && kind(code) == m;
    let base = x0 & !15;
    let (first, last) = (x0 / 16, x1 / 16);
    // SAFETY (every block below): SSE2 arithmetic on registers only.
    let (lanes_first, lanes_last, kind_bits, zero) = unsafe {
        let lane = _mm_setr_epi8(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        let from = _mm_cmpgt_epi8(lane, _mm_set1_epi8((x0 - base) as i8 - 1));
        let to = _mm_cmplt_epi8(lane, _mm_set1_epi8((x1 - last * 16) as i8 + 1));
        let all = _mm_set1_epi8(-1);
        let (f, l) = if first == last {
            (_mm_and_si128(from, to), all)
        } else {
            (from, to)
        };
        let kind = if target {
            pixel::TARGET_BASE
        } else {
            pixel::END_EFFECTOR_BASE
        };
        (f, l, _mm_set1_epi8(kind as i8), _mm_setzero_si128())
    };
    let c0 = unsafe { _mm_set1_epi8(0xc0u8 as i8) };
    let c3f = unsafe { _mm_set1_epi8(0x3f) };
    let one = unsafe { _mm_set1_epi8(1) };
    let obstacle = unsafe { _mm_set1_epi8(pixel::OBSTACLE as i8) };
    let ee_kind = unsafe { _mm_set1_epi8(pixel::END_EFFECTOR_BASE as i8) };
    let step = unsafe { _mm_set1_epi16(16) };
    let hides = |v: __m128i| unsafe {
        let o = _mm_cmpeq_epi8(v, obstacle);
        if target {
            _mm_or_si128(o, _mm_cmpeq_epi8(_mm_and_si128(v, c0), ee_kind))
        } else {
            o
        }
    };
    // Column offsets from `base` of a chunk's low and high eight lanes.
    let dx0 = unsafe {
        (
            _mm_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7),
            _mm_setr_epi16(8, 9, 10, 11, 12, 13, 14, 15),
        )
    };
    for y in y0..=y1 {
        let row = y * SIDE;
        if y == 0 || y == SIDE - 1 {
            for x in x0..=x1 {
                let code = frame[row + x];
                if is_mine(code) {
                    acc.add(x, y, code);
                    acc.check_cut(pixels, row + x, code);
                }
            }
            continue;
        }
        let (mut sw, mut sx, mut sxx) = (zero, zero, zero);
        let (mut seen, mut cut) = (false, false);
        let mut dx = dx0;
        for j in first..=last {
            let i = row + j * 16;
            let v = load(i);
            let (dlo, dhi) = dx;
            dx = unsafe { (_mm_add_epi16(dlo, step), _mm_add_epi16(dhi, step)) };
            let mine = unsafe {
                let k = _mm_cmpeq_epi8(_mm_and_si128(v, c0), kind_bits);
                if j == first {
                    _mm_and_si128(k, lanes_first)
                } else if j == last {
                    _mm_and_si128(k, lanes_last)
                } else {
                    k
                }
            };
            let bits = unsafe { _mm_movemask_epi8(mine) } as u32;
            if bits == 0 {
                continue;
            }
            seen = true;
            if (j == 0 && bits & 1 != 0) || (j == SIDE / 16 - 1 && bits & 0x8000 != 0) {
                acc.border = true;
            }
            let full = unsafe {
                let level = _mm_and_si128(v, c3f);
                let w = _mm_and_si128(_mm_add_epi8(level, one), mine);
                sw = _mm_add_epi64(sw, _mm_sad_epu8(w, zero));
                let (wlo, whi) = (_mm_unpacklo_epi8(w, zero), _mm_unpackhi_epi8(w, zero));
                // w·dx ≤ 64·511 fits an i16; w·dx² summed in pairs ≤ 3.4e7.
                let (wdlo, wdhi) = (_mm_mullo_epi16(wlo, dlo), _mm_mullo_epi16(whi, dhi));
                sx = _mm_add_epi32(
                    sx,
                    _mm_add_epi32(_mm_madd_epi16(wlo, dlo), _mm_madd_epi16(whi, dhi)),
                );
                sxx = _mm_add_epi32(
                    sxx,
                    _mm_add_epi32(_mm_madd_epi16(wdlo, dlo), _mm_madd_epi16(wdhi, dhi)),
                );
                _mm_movemask_epi8(_mm_and_si128(_mm_cmpeq_epi8(level, c3f), mine)) as u32
            };
            if full != 0 && !cut {
                // Rows y ± 1 exist; x - 1 and x + 16 stay in the frame (at
                // the image's side they read the row before or after, which
                // can only send the row the exact way for nothing).
                let near = unsafe {
                    _mm_or_si128(
                        _mm_or_si128(hides(load(i - SIDE)), hides(load(i + SIDE))),
                        _mm_or_si128(hides(load(i - 1)), hides(load(i + 1))),
                    )
                };
                cut = unsafe { _mm_movemask_epi8(near) } as u32 & full != 0;
            }
        }
        if !seen {
            continue;
        }
        // Exact integers: every lane, and each sum of a row's lanes, is
        // non-negative and below 2³² (a whole row of full marker pixels
        // gives 64 Σ dx² < 2.9e9), so the wrapping 32-bit adds are exact.
        let (w, sx, sxx) = unsafe {
            let w =
                _mm_cvtsi128_si64(sw) as u64 + _mm_cvtsi128_si64(_mm_unpackhi_epi64(sw, sw)) as u64;
            let h = |v: __m128i| {
                let v = _mm_add_epi32(v, _mm_shuffle_epi32::<0b01_00_11_10>(v));
                let v = _mm_add_epi32(v, _mm_shuffle_epi32::<0b10_11_00_01>(v));
                _mm_cvtsi128_si32(v) as u32 as u64
            };
            (w, h(sx), h(sxx))
        };
        let (b, yy) = (base as u64, y as u64);
        acc.w += w;
        acc.x += b * w + sx;
        acc.y += yy * w;
        acc.xx += b * b * w + 2 * b * sx + sxx;
        acc.yy += yy * yy * w;
        if cut {
            for x in x0..=x1 {
                let code = frame[row + x];
                if is_mine(code) {
                    acc.check_cut(pixels, row + x, code);
                }
            }
        }
    }
    acc
}

/// [`scan_row`] over the rect's rows, marker `m`'s sums.
#[cfg(not(target_arch = "x86_64"))]
fn scan_window(pixels: &[u8], (x0, y0, x1, y1): Rect, m: usize) -> Acc {
    let mut a = [Acc::default(); 2];
    for y in y0..=y1 {
        scan_row(pixels, y, x0, x1, &mut a);
    }
    a[m]
}

/// How many pixels after `x` (up to `x1`) have `code`, as `row[x]` does:
/// eight compared at a time.
#[cfg(any(test, not(target_arch = "x86_64")))]
#[inline]
fn same_run(row: &[u8; SIDE], x: usize, x1: usize, code: u8) -> usize {
    const ONES: u64 = 0x0101_0101_0101_0101;
    let mut end = x;
    while end < x1 {
        let n = (x1 - end).min(8);
        let same = if end + 9 <= SIDE {
            let word = u64::from_le_bytes(row[end + 1..end + 9].try_into().expect("8 bytes"));
            let diff = word ^ (ONES * code as u64);
            // The first differing byte is the lowest (little-endian).
            if diff == 0 {
                8
            } else {
                diff.trailing_zeros() as usize / 8
            }
        } else {
            row[end + 1..].iter().take_while(|&&c| c == code).count()
        };
        let s = same.min(n);
        end += s;
        if s < 8 {
            break;
        }
    }
    end - x
}

/// Bit `k` set where byte `k` of `chunk` has its top bit set (a marker
/// code).
#[inline]
fn top_bits16(chunk: &[u8; 16]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // SAFETY: SSE2 is part of x86-64; one unaligned 16-byte load of
        // the 16-byte array.
        unsafe { _mm_movemask_epi8(_mm_loadu_si128(chunk.as_ptr() as *const __m128i)) as u32 }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        chunk
            .iter()
            .enumerate()
            .fold(0, |m, (k, &c)| m | (u32::from(c >> 7) << k))
    }
}

/// Whether any byte of `bytes` is a code that hides a marker (an obstacle;
/// for the target also the end-effector marker), eight at a time.
#[cfg(any(test, not(target_arch = "x86_64")))]
#[inline]
fn any_hides(bytes: &[u8], target: bool) -> bool {
    const ONES: u64 = 0x0101_0101_0101_0101;
    let has_zero = |v: u64| v.wrapping_sub(ONES) & !v & TOP_BITS != 0;
    let test = |v: u64| {
        has_zero(v ^ (ONES * pixel::OBSTACLE as u64))
            || (target && has_zero((v & (ONES * 0xc0)) ^ (ONES * pixel::END_EFFECTOR_BASE as u64)))
    };
    let mut chunks = bytes.chunks_exact(8);
    for c in &mut chunks {
        if test(u64::from_ne_bytes(c.try_into().expect("8 bytes"))) {
            return true;
        }
    }
    let rest = chunks.remainder();
    let mut w = [0xffu8; 8];
    w[..rest.len()].copy_from_slice(rest);
    // 0xff pads: not an obstacle, and its top bits are 11, not 10.
    test(u64::from_ne_bytes(w))
}

impl MarkerTracker {
    /// A tracker with no history.
    pub fn new(params: TrackParams) -> Self {
        Self {
            params,
            last: [None; 2],
            radius: [16.0; 2],
            row_set: 0,
            lost_for: [0; 2],
        }
    }

    /// The window marker `m`, last at `p`, is searched in: its radius (from
    /// its last area) plus the configured margin for motion; inclusive
    /// pixel bounds `(x0, y0, x1, y1)`.
    fn window(&self, m: usize, p: [f64; 2]) -> (usize, usize, usize, usize) {
        let r = self.radius[m] + self.params.search_radius_px;
        let x0 = (p[0] - r).max(0.0) as usize;
        let y0 = (p[1] - r).max(0.0) as usize;
        let x1 = ((p[0] + r) as usize).min(SIDE - 1);
        let y1 = ((p[1] + r) as usize).min(SIDE - 1);
        (x0, y0, x1, y1)
    }

    /// Asks the CPU to bring the cache lines of the windows the next
    /// [`Self::find`] will search into its cache, all at once. A frame comes
    /// from another process, drawn long before, and is not in the cache when
    /// the tracker reads it; the row-by-row scan waits on one line after
    /// another, where these requests wait on all of them together (and on
    /// the next frames' while this one is measured). Changes nothing but
    /// timing (a no-op off x86-64).
    pub fn prefetch(&self, pixels: &[u8]) {
        #[cfg(target_arch = "x86_64")]
        for m in 0..2 {
            let Some(p) = self.last[m] else { continue };
            let (x0, y0, x1, y1) = self.window(m, p);
            for y in y0..=y1 {
                let (a, b) = (y * SIDE + x0, y * SIDE + x1);
                for i in (a..=b).step_by(64).chain([b]) {
                    // SAFETY: a hint for the address of `pixels[i]`, an
                    // index of it; prefetching never faults.
                    unsafe {
                        use std::arch::x86_64::*;
                        _mm_prefetch::<_MM_HINT_T0>(pixels.as_ptr().add(i) as *const i8);
                    }
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = pixels;
    }

    /// Finds `[end effector, target]` in `pixels` (`SIDE²` codes).
    pub fn find(&mut self, pixels: &[u8]) -> [MarkerSighting; 2] {
        let mut out = [MarkerSighting::NONE; 2];
        let mut chosen = [Acc::default(); 2];
        let mut lost = [false; 2];
        for m in 0..2 {
            let Some(p) = self.last[m] else {
                lost[m] = true;
                continue;
            };
            let rect = self.window(m, p);
            let (x0, y0, x1, y1) = rect;
            let a = scan_window(pixels, rect, m);
            // Trust the window only if the blob does not reach its edge.
            let mut fit = None;
            let s = a.sighting_with(pixels, rect, m, f64::INFINITY, &mut fit);
            if s.seen == 0 {
                lost[m] = true;
                continue;
            }
            let c = s.uv_px;
            let reach = (a.area() / std::f64::consts::PI).sqrt() + 2.0;
            let inside = (c[0] - reach >= x0 as f64 || x0 == 0)
                && (c[0] + reach <= (x1 + 1) as f64 || x1 == SIDE - 1)
                && (c[1] - reach >= y0 as f64 || y0 == 0)
                && (c[1] + reach <= (y1 + 1) as f64 || y1 == SIDE - 1);
            if inside {
                out[m] = a.sighting_with(pixels, rect, m, self.params.partial_ratio, &mut fit);
                chosen[m] = a;
                self.radius[m] = (a.area() / std::f64::consts::PI).sqrt();
                self.last[m] = Some(out[m].uv_px);
            } else {
                // Moved too far for the window, or larger than the window
                // was sized for (found by a few of its rows, in the search
                // of a lost marker): look there next cycle, in a window that holds
                // what was seen and twice the radius it was sized for.
                self.last[m] = Some(c);
                let seen_r = (a.area() / std::f64::consts::PI).sqrt();
                self.radius[m] = (2.0 * self.radius[m]).max(seen_r).min(MAX_WINDOW_RADIUS_PX);
            }
        }
        if lost[0] || lost[1] {
            // Just lost (a target moved, the arm jumped): scan the whole frame
            // and measure there. Lost for longer (hidden, out of view): one
            // set of rows per cycle, and measure in the window next cycle.
            let fresh = (0..2).any(|m| lost[m] && self.lost_for[m] < FULL_SCANS);
            let mut a = [Acc::default(); 2];
            if fresh {
                scan_all(pixels, &mut a, lost);
            } else {
                let set = ROW_SET_ORDER[self.row_set];
                for y in (set..SIDE).step_by(ROW_SETS) {
                    scan_block::<false>(pixels, y * SIDE, SIDE, &mut a, lost);
                }
                self.row_set = (self.row_set + 1) % ROW_SETS;
            }
            for m in 0..2 {
                if lost[m] {
                    let found = if fresh {
                        let s = a[m].sighting(pixels, WHOLE, m, self.params.partial_ratio);
                        out[m] = s;
                        chosen[m] = a[m];
                        s.any().map(|c| (c, a[m].area()))
                    } else {
                        // One row in ROW_SETS was summed: where, and about
                        // how large. The window measures it next cycle
                        // (and grows if it was sized too small).
                        a[m].centroid().map(|c| (c, ROW_SETS as f64 * a[m].area()))
                    };
                    self.last[m] = found.map(|f| f.0);
                    self.radius[m] = match found {
                        Some((_, area)) => (area / std::f64::consts::PI)
                            .sqrt()
                            .min(MAX_WINDOW_RADIUS_PX),
                        None => 16.0,
                    };
                    self.lost_for[m] = if found.is_some() {
                        0
                    } else {
                        self.lost_for[m] + 1
                    };
                }
            }
        }
        for (lost_for, lost) in self.lost_for.iter_mut().zip(lost) {
            if !lost {
                *lost_for = 0;
            }
        }
        unhide_target(&mut out, &chosen);
        out
    }

    /// Finds the markers with a full scan, for a first frame or tests.
    pub fn find_full(&mut self, pixels: &[u8]) -> [MarkerSighting; 2] {
        let mut a = [Acc::default(); 2];
        scan_all(pixels, &mut a, [true; 2]);
        let mut out = [0, 1].map(|m| a[m].sighting(pixels, WHOLE, m, self.params.partial_ratio));
        for (last, s) in self.last.iter_mut().zip(&out) {
            *last = s.any();
        }
        unhide_target(&mut out, &a);
        out
    }
}

/// A target flagged partial only because the end-effector marker, seen
/// whole, covers part of it (no image border, no obstacle edge) is taken
/// as whole at the centre [`target_behind_end_effector`] fits, if the fit
/// has a radius within 30 % of the end effector's (markers that overlap in
/// the image are near each other).
fn unhide_target(out: &mut [MarkerSighting; 2], acc: &[Acc; 2]) {
    let (ee, tg) = (out[0], out[1]);
    let (Some(e), true) = (ee.whole(), tg.seen == 1 && tg.partial == 1) else {
        return;
    };
    let a = &acc[1];
    if a.border || a.obstacle_edge || a.edges == 0 {
        return;
    }
    // The end effector's radius comes from its area: only a whole one's
    // (not one whose centre its rim gave) will do.
    if acc[0].border || acc[0].edges > 0 {
        return;
    }
    let r_e = (acc[0].area() / std::f64::consts::PI).sqrt();
    let r_v = (a.area() / std::f64::consts::PI).sqrt();
    let d = (tg.uv_px[0] - e[0]).hypot(tg.uv_px[1] - e[1]);
    if d > r_v + r_e + 1.0 {
        return; // not overlapping: something else hides it
    }
    // The end effector's rim pixels show its code alone: the target loses
    // the rest of each of them, a band half a pixel wide. (Measured: with
    // the bare radius 0.47 px mean error, with the band 0.054 px.)
    if let Some((t, r)) = target_behind_end_effector(a.area(), tg.uv_px, e, r_e + 0.5) {
        if (r - r_e).abs() <= 0.3 * r_e {
            out[1] = MarkerSighting {
                uv_px: t,
                seen: 1,
                partial: 0,
            };
        }
    }
}

/// Accumulates every marker pixel of a run of whole rows starting at pixel
/// index `start`: 256 pixels passed over at once where none is a marker
/// (their top bits OR-ed together), and elsewhere, 64 at a time, SSE2 finds
/// the marker bytes (top bit set) of each block; only those are visited,
/// in index order.
///
/// Only the markers `want` names are summed (the other's sums stay empty):
/// rows searched for a lost target may hold the followed end effector,
/// whose pixels would each cost four neighbour loads for nothing. With
/// `CUT` false, the sums alone: no neighbour is looked at (the rows above
/// and below a searched row are not searched, and would cost their own
/// cache lines), so the edges stay empty.
fn scan_block<const CUT: bool>(
    pixels: &[u8],
    start: usize,
    len: usize,
    acc: &mut [Acc; 2],
    want: [bool; 2],
) {
    let block = &pixels[start..start + len];
    // Whole rows of 512 pixels: groups of 256 with no remainder.
    debug_assert!(len.is_multiple_of(256));
    for (g, group) in block.chunks_exact(256).enumerate() {
        // Most of a frame holds no marker: a group of four blocks is
        // passed over on one test of its bytes' top bits together.
        if !any_top_bit256(group.try_into().expect("256 bytes")) {
            continue;
        }
        for (q, chunk) in group.chunks_exact(64).enumerate() {
            let w = g * 4 + q;
            let mut m = top_bits64(chunk.try_into().expect("64 bytes"));
            while m != 0 {
                let b = m.trailing_zeros() as usize;
                m &= m - 1;
                let i = start + w * 64 + b;
                let code = pixels[i];
                if !want[kind(code)] {
                    continue;
                }
                let a = &mut acc[kind(code)];
                a.add(i % SIDE, i / SIDE, code);
                if CUT {
                    a.check_cut(pixels, i, code);
                }
            }
        }
    }
}

/// Whether any byte of the 256 in `bytes` has its top bit set (a marker
/// code): sixteen SSE2 loads OR-ed together, then one test.
#[inline]
fn any_top_bit256(bytes: &[u8; 256]) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // SAFETY: SSE2 is part of x86-64; sixteen unaligned 16-byte loads
        // inside the 256-byte array.
        unsafe {
            let p = bytes.as_ptr() as *const __m128i;
            let mut v = _mm_loadu_si128(p);
            for k in 1..16 {
                v = _mm_or_si128(v, _mm_loadu_si128(p.add(k)));
            }
            _mm_movemask_epi8(v) != 0
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        bytes.iter().any(|&c| c & 0x80 != 0)
    }
}

/// Bit `k` set where byte `k` of `chunk` has its top bit set (a marker
/// code): [`top_bits16`] of its four quarters.
#[inline]
fn top_bits64(chunk: &[u8; 64]) -> u64 {
    let (q, _) = chunk.as_chunks::<16>();
    let m = |k: usize| u64::from(top_bits16(&q[k]));
    m(0) | m(1) << 16 | m(2) << 32 | m(3) << 48
}

/// Accumulates every marker pixel of the frame.
fn scan_all(pixels: &[u8], acc: &mut [Acc; 2], want: [bool; 2]) {
    scan_block::<true>(pixels, 0, SIDE * SIDE, acc, want);
}

/// The process's cycle: its ports, its step and its wake-up, driven by
/// `vm_node::run` in the binary (and by the tests without a process).
pub mod stage;

/// The tests' xorshift generator (seeded, no dependency).
#[cfg(test)]
struct TestRng(u64);

#[cfg(test)]
impl TestRng {
    fn next(&mut self) -> u64 {
        let s = &mut self.0;
        *s ^= *s << 13;
        *s ^= *s >> 7;
        *s ^= *s << 17;
        *s
    }

    /// Uniform in [0, 1).
    fn uniform(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in 0..n.
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

#[cfg(test)]
mod rim_tests {
    use super::*;

    /// A disc of radius `r` at `c` drawn as the renderer draws it, with the
    /// pixels where `hide(x, y)` left out.
    fn disc(c: [f64; 2], r: f64, hide: impl Fn(f64, f64) -> bool) -> Rim {
        let mut rim = Rim::default();
        let (inner, outer) = ((r - 0.5).max(0.0).powi(2), (r + 0.5).powi(2));
        for y in 0..SIDE {
            for x in 0..SIDE {
                let (dx, dy) = (x as f64 + 0.5 - c[0], y as f64 + 0.5 - c[1]);
                let d2 = dx * dx + dy * dy;
                if d2 <= inner || d2 >= outer || hide(x as f64 + 0.5, y as f64 + 0.5) {
                    continue;
                }
                let cover = (r + 0.5 - d2.sqrt()).clamp(0.0, 1.0) as f32;
                if let Some(code) = pixel::marker(pixel::TARGET_BASE, cover) {
                    if code & 0x3f != 0x3f {
                        rim.add(x as u64, y as u64, code & 0x3f);
                    }
                }
            }
        }
        rim
    }

    #[test]
    fn the_rim_gives_the_centre_of_a_disc_however_much_of_it_is_hidden_until_too_little_shows() {
        let (c, r) = ([241.25, 250.82], 10.24);
        // Hidden below a line from 8 px above the centre to 8 px below it:
        // from a sixth of the rim to most of it.
        for cut in [-8.0, -4.0, 0.0, 4.0, 8.0] {
            let rim = disc(c, r, |_, y| y > c[1] + cut);
            match rim.fit() {
                Some((f, fr)) => {
                    let e = (f[0] - c[0]).hypot(f[1] - c[1]);
                    assert!(e < 0.01 && (fr - r).abs() < 0.02, "cut {cut}: {f:?} r {fr}");
                }
                // A rim all on one side is not trusted.
                None => assert!(cut < 0.0, "cut {cut}: no fit"),
            }
        }
        // A whole rim, and a rim with half its pixels hidden at random
        // (an arm's thin link across it): the same centre.
        let whole = disc(c, r, |_, _| false).fit().unwrap().0;
        let striped = disc(c, r, |x, _| (x as usize).is_multiple_of(2))
            .fit()
            .unwrap()
            .0;
        for f in [whole, striped] {
            assert!((f[0] - c[0]).hypot(f[1] - c[1]) < 0.01, "{f:?}");
        }
        // Too few pixels: a tiny disc.
        assert!(disc([100.3, 80.6], 1.2, |_, _| false).fit().is_none());
    }
}

#[cfg(test)]
mod run_tests {
    use super::*;
    use vm_world::{Arm, Camera, Scene, Vec3};

    /// [`scan_row`] as it was before runs: every marker pixel on its own,
    /// with the rim summed as it goes (as before [`rim_in`]).
    fn scan_row_per_pixel(
        pixels: &[u8],
        y: usize,
        x0: usize,
        x1: usize,
        acc: &mut [Acc; 2],
        rims: &mut [Rim; 2],
    ) {
        for x in x0..=x1 {
            let code = pixels[y * SIDE + x];
            if code >= pixel::END_EFFECTOR_BASE {
                let a = &mut acc[kind(code)];
                a.add(x, y, code);
                a.check_cut(pixels, y * SIDE + x, code);
                if code & 0x3f != 0x3f {
                    rims[kind(code)].add(x as u64, y as u64, code & 0x3f);
                }
            }
        }
    }

    /// [`scan_block`] as it was: every pixel of the block in turn.
    fn scan_all_per_pixel(pixels: &[u8], acc: &mut [Acc; 2], rims: &mut [Rim; 2]) {
        for (i, &code) in pixels.iter().enumerate() {
            if code >= pixel::END_EFFECTOR_BASE {
                let a = &mut acc[kind(code)];
                a.add(i % SIDE, i / SIDE, code);
                a.check_cut(pixels, i, code);
                if code & 0x3f != 0x3f {
                    rims[kind(code)].add((i % SIDE) as u64, (i / SIDE) as u64, code & 0x3f);
                }
            }
        }
    }

    fn same_rim(a: &Rim, b: &Rim) -> bool {
        a.origin == b.origin
            && a.n.to_bits() == b.n.to_bits()
            && a.zz.map(f64::to_bits) == b.zz.map(f64::to_bits)
            && a.zt.map(f64::to_bits) == b.zt.map(f64::to_bits)
            && a.tt.to_bits() == b.tt.to_bits()
    }

    fn same(a: &Acc, b: &Acc) -> bool {
        (
            a.w,
            a.x,
            a.y,
            a.xx,
            a.yy,
            a.border,
            a.edges,
            a.obstacle_edge,
        ) == (
            b.w,
            b.x,
            b.y,
            b.xx,
            b.yy,
            b.border,
            b.edges,
            b.obstacle_edge,
        ) && a.edge[..a.edges] == b.edge[..b.edges]
    }

    /// Windows of rendered frames (markers whole, cut by obstacles, by each
    /// other and by the image border) sum to the same bits with runs, and
    /// whole frames with the vector block scan.
    #[test]
    fn runs_and_blocks_sum_as_pixel_by_pixel() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/");
        let mut rng = TestRng(7);
        let mut rnd = move || rng.uniform();
        let (mut windows, mut cut, mut edged, mut rimmed) = (0, 0, 0, 0);
        for cell in ["default.toml", "cells/two-obstacles.toml"] {
            let cfg = vm_sim::Config::load(format!("{root}{cell}")).expect("config");
            let arm = Arm::new(cfg.arm.clone());
            let scene = Scene::new(cfg.obstacles.clone());
            let n = cfg.arm.joints.len();
            let obstacle = scene.obstacles()[0].center_m;
            for k in 0..3 {
                let r = vm_render::Renderer::new(
                    Camera::new(cfg.cameras[k].clone()),
                    arm.clone(),
                    &scene,
                    cfg.group.marker_radius_m,
                );
                let mut px = vec![0u8; SIDE * SIDE];
                for _ in 0..150 {
                    let th: Vec<f64> = cfg
                        .arm
                        .joints
                        .iter()
                        .map(|j| j.limits_rad[0] + rnd() * (j.limits_rad[1] - j.limits_rad[0]))
                        .collect();
                    let ee = arm.end_effector(&th[..n]);
                    let goal = match (rnd() * 3.0) as u32 {
                        0 => ee + Vec3::new(0.012, 0.0, 0.006),
                        1 => obstacle + Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * 0.25,
                        _ => Vec3::new(0.2 + 0.4 * rnd(), -0.3 + 0.6 * rnd(), 0.4 * rnd()),
                    };
                    let truth = r.render(&th, Some(goal), &mut px);
                    // The whole frame, as a lost marker is searched for.
                    let (mut a, mut b) = ([Acc::default(); 2], [Acc::default(); 2]);
                    let mut rims = [Rim::default(); 2];
                    scan_all(&px, &mut a, [true; 2]);
                    scan_all_per_pixel(&px, &mut b, &mut rims);
                    for m in 0..2 {
                        assert!(
                            same(&a[m], &b[m]) && same_rim(&rim_in(&px, WHOLE, m), &rims[m]),
                            "{cell} camera {}: whole-frame sums of marker {m} differ",
                            k + 1
                        );
                        assert!(
                            same(&scan_window(&px, WHOLE, m), &b[m]),
                            "{cell} camera {}: the whole frame as a window sums marker {m} otherwise",
                            k + 1
                        );
                        // One marker alone, as for a lost one: its sums the
                        // same, the other's untouched.
                        let mut one = [Acc::default(); 2];
                        scan_all(&px, &mut one, [m == 0, m == 1]);
                        assert!(
                            same(&one[m], &b[m]) && same(&one[1 - m], &Acc::default()),
                            "{cell} camera {}: marker {m} alone sums otherwise",
                            k + 1
                        );
                        rimmed += (rims[m].n > 0.0) as usize;
                    }
                    for c in [truth.end_effector_uv_px, truth.target_uv_px] {
                        if !c[0].is_finite() {
                            continue;
                        }
                        let x0 = (c[0] - 30.0).clamp(0.0, SIDE as f64 - 1.0) as usize;
                        let y0 = (c[1] - 30.0).clamp(0.0, SIDE as f64 - 1.0) as usize;
                        let x1 = ((c[0] + 30.0).max(0.0) as usize).min(SIDE - 1);
                        let y1 = ((c[1] + 30.0).max(0.0) as usize).min(SIDE - 1);
                        let (mut a, mut b) = ([Acc::default(); 2], [Acc::default(); 2]);
                        let mut rims = [Rim::default(); 2];
                        for y in y0..=y1 {
                            scan_row(&px, y, x0, x1, &mut a);
                            scan_row_per_pixel(&px, y, x0, x1, &mut b, &mut rims);
                        }
                        for m in 0..2 {
                            let rim = rim_in(&px, (x0, y0, x1, y1), m);
                            assert!(
                                same(&a[m], &b[m]) && same_rim(&rim, &rims[m]),
                                "{cell} camera {}: marker {m} sums differ",
                                k + 1
                            );
                            assert!(
                                same(&scan_window(&px, (x0, y0, x1, y1), m), &b[m]),
                                "{cell} camera {}: marker {m}'s window sums otherwise",
                                k + 1
                            );
                            cut += (a[m].border) as usize;
                            edged += (a[m].edges > 0) as usize;
                        }
                        windows += 1;
                    }
                }
            }
        }
        assert!(
            windows > 500 && cut > 5 && edged > 20 && rimmed > 500,
            "{windows} windows, {cut} at the border, {edged} with hidden edges, {rimmed} rims"
        );
    }

    /// The vector window scan against the pixel-by-pixel one on frames no
    /// renderer draws: codes at random, dense and sparse, and all of one
    /// code (the largest sums); windows of every width and place, the
    /// frame's edges and corners included, one pixel to the whole frame.
    #[test]
    fn window_sums_match_pixel_by_pixel_on_any_codes_and_windows() {
        let mut rng = TestRng(0x9e37_79b9_7f4a_7c15);
        let mut next = move |n: usize| rng.below(n);
        let codes = [
            0u8,
            1,
            pixel::OBSTACLE,
            pixel::END_EFFECTOR_BASE + 63,
            pixel::END_EFFECTOR_BASE + 20,
            pixel::TARGET_BASE + 63,
            pixel::TARGET_BASE,
        ];
        let mut px = vec![0u8; SIDE * SIDE];
        let (mut windows, mut edged, mut full_slots) = (0, 0, 0);
        for frame in 0..40 {
            match frame {
                0 => px.fill(pixel::TARGET_BASE + 63),
                1 => px.fill(pixel::END_EFFECTOR_BASE + 63),
                _ => {
                    // One code in `sparse` marker pixels, the rest at random.
                    let sparse = [1, 4, 30, 1000][frame % 4];
                    for c in px.iter_mut() {
                        *c = if next(sparse) == 0 {
                            codes[next(codes.len())]
                        } else {
                            codes[next(3)]
                        };
                    }
                }
            }
            for w in 0..60 {
                let (x0, y0) = (next(SIDE), next(SIDE));
                let (x1, y1) = match w {
                    0 => (SIDE - 1, SIDE - 1),
                    1 => (x0, y0),
                    _ => {
                        let span = [3, 20, 60, 160, SIDE][w % 5];
                        (
                            (x0 + next(span)).min(SIDE - 1),
                            (y0 + next(span)).min(SIDE - 1),
                        )
                    }
                };
                let rect = match w {
                    0 => WHOLE,
                    2 => (0, y0, x1, y1),
                    3 => (x0, 0, SIDE - 1, y1),
                    4 => (x0, y0, SIDE - 1, SIDE - 1),
                    _ => (x0, y0, x1, y1),
                };
                let (bx0, by0, bx1, by1) = rect;
                let mut b = [Acc::default(); 2];
                let mut rims = [Rim::default(); 2];
                for y in by0..=by1 {
                    scan_row_per_pixel(&px, y, bx0, bx1, &mut b, &mut rims);
                }
                for (m, b) in b.iter().enumerate() {
                    let a = scan_window(&px, rect, m);
                    assert!(
                        same(&a, b),
                        "frame {frame}, window {rect:?}: marker {m} sums otherwise \
                         (w {} / {}, edges {} / {})",
                        a.w,
                        b.w,
                        a.edges,
                        b.edges
                    );
                    edged += (a.edges > 0) as usize;
                    full_slots += (a.edges == EDGE_SLOTS) as usize;
                }
                windows += 1;
            }
        }
        assert!(
            windows == 2400 && edged > 500 && full_slots > 100,
            "{windows} windows, {edged} with edges, {full_slots} with every edge slot used"
        );
    }
}

#[cfg(test)]
mod search_tests {
    use super::*;

    /// A whole target disc of radius `r` at `c`, drawn as the renderer
    /// draws it.
    fn frame_with_disc(c: [f64; 2], r: f64) -> Vec<u8> {
        let mut px = vec![0u8; SIDE * SIDE];
        let (x0, x1) = ((c[0] - r - 2.0) as usize, (c[0] + r + 2.0) as usize);
        let (y0, y1) = ((c[1] - r - 2.0) as usize, (c[1] + r + 2.0) as usize);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d = (x as f64 + 0.5 - c[0]).hypot(y as f64 + 0.5 - c[1]);
                let cover = (r + 0.5 - d).clamp(0.0, 1.0) as f32;
                if let Some(code) = pixel::marker(pixel::TARGET_BASE, cover) {
                    px[y * SIDE + x] = code;
                }
            }
        }
        px
    }

    /// The row sets' order visits every set once a sweep, and any run of
    /// `2^(i+1)` cycles holds sets every `ROW_SETS / 2^i` rows apart.
    #[test]
    fn the_row_sets_cover_the_frame_more_finely_the_longer_the_search() {
        let mut sorted = ROW_SET_ORDER;
        sorted.sort();
        assert_eq!(sorted, std::array::from_fn(|i| i));
        for run in [2, 4, 8, 16] {
            let spacing = ROW_SETS / (run / 2);
            for start in 0..ROW_SETS {
                let sets: Vec<usize> = (0..run)
                    .map(|k| ROW_SET_ORDER[(start + k) % ROW_SETS])
                    .collect();
                for y in 0..SIDE - spacing {
                    assert!(
                        (y..y + spacing).any(|r| sets.contains(&(r % ROW_SETS))),
                        "cycles {start}..{}: rows {y}..{} not searched",
                        start + run,
                        y + spacing
                    );
                }
            }
        }
    }

    /// A target that appears while lost for long (past the whole-frame
    /// scans) is measured whole within a few cycles of the first searched
    /// row that crosses it: at once for a disc 16 rows tall or more, and,
    /// whatever the phase of the search when it appears, within 8 cycles
    /// for one 4 rows tall, and 16 for any.
    #[test]
    fn a_target_appearing_while_lost_is_measured_within_its_bound_at_every_phase() {
        let params = TrackParams {
            search_radius_px: 8.0,
            partial_ratio: 1.12,
        };
        let empty = vec![0u8; SIDE * SIDE];
        let mut rng = TestRng(11);
        let mut rnd = move || rng.uniform();
        // (radius, the most cycles until whole: the search's bound for its
        // height, plus the window's two cycles to grow to it).
        for (r, bound) in [
            (12.0, 3),
            (8.5, 6),
            (4.5, 10),
            (2.5, 18),
            (20.0, 3),
            (40.0, 4),
        ] {
            for phase in 0..ROW_SETS {
                let c = [
                    r + 3.0 + rnd() * (SIDE as f64 - 2.0 * r - 6.0),
                    r + 3.0 + rnd() * (SIDE as f64 - 2.0 * r - 6.0),
                ];
                let disc = frame_with_disc(c, r);
                let mut t = MarkerTracker::new(params);
                for _ in 0..FULL_SCANS as usize + phase {
                    assert_eq!(t.find(&empty)[1], MarkerSighting::NONE);
                }
                let k = (1..=40)
                    .find(|_| t.find(&disc)[1].whole().is_some())
                    .unwrap_or_else(|| panic!("r {r} at {c:?}, phase {phase}: never whole"));
                assert!(
                    k <= bound,
                    "r {r} at {c:?}, phase {phase}: whole after {k} cycles (bound {bound})"
                );
                let uv = t.find(&disc)[1].whole().expect("still whole");
                assert!(
                    (uv[0] - c[0]).hypot(uv[1] - c[1]) < 0.05,
                    "{uv:?} for {c:?}"
                );
            }
        }
    }
}
