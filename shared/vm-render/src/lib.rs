//! [internal] The camera simulator's renderer: one frame of pixel codes
//! ([`vm_msgs::pixel`]) from the arm's joint angles and the goal marker.
//!
//! The obstacles are static, so their image and their depth per pixel are
//! ray-cast once ([`Renderer::new`]); every frame then starts as a copy of
//! that background. The links are drawn far to near as capsules, row span by
//! row span, and hidden per pixel where an obstacle lies in front. The two
//! markers (lamps at the tool tip and at the goal) are anti-aliased discs
//! whose pixel codes carry their coverage, hidden per pixel by obstacles in
//! front of them, and drawn over the links. Rendering allocates nothing.
//!
//! A frame buffer that is reused (iceoryx2 hands out the same few samples
//! in turn) still holds the frame drawn into it last time. The camera's
//! [`BandRenderer`] keeps a record of what each buffer holds and writes only
//! what differs, bit for bit what [`Renderer::render`] draws from scratch.

mod band;
pub use band::BandRenderer;

use vm_cell::{FRAME_SIDE_PX, MAX_JOINTS};
use vm_msgs::{pixel, FrameTruth};
use vm_world::{Arm, Camera, Scene, Vec3};

/// Renders one camera's frames.
pub struct Renderer {
    camera: Camera,
    arm: Arm,
    marker_radius_m: f64,
    background: Vec<u8>,
    obstacle_depth: Vec<f32>,
    /// Image box of the obstacles `[x0, y0, x1, y1]` (inclusive); empty when
    /// x0 > x1.
    obstacle_box: [usize; 4],
}

const SIDE: usize = FRAME_SIDE_PX;

/// `floor` without a libm call (the baseline x86-64 target has no SSE4.1
/// rounding instruction); exact for |x| < 2⁶³.
#[inline]
fn floor(x: f64) -> i64 {
    let t = trunc(x);
    t - ((t as f64) > x) as i64 // branch-free: the outcome is a coin toss
}

/// Truncation towards zero; 0 for NaN and values beyond ±1e9 (pixel
/// coordinates never are).
#[inline]
fn trunc(x: f64) -> i64 {
    if x.abs() < 1e9 {
        // SAFETY: finite and well within i64.
        unsafe { x.to_int_unchecked::<i64>() }
    } else {
        0
    }
}

/// Fills `row[x0..=x1]` with `v`: eight bytes per store (the spans are a
/// few dozen pixels, too short for a `memset` call to pay off).
#[inline]
fn fill_span(row: &mut [u8], x0: usize, x1: usize, v: u8) {
    let n = (x1 + 1).saturating_sub(x0);
    if n < 8 && x0 + 8 <= row.len() {
        // One masked eight-byte load and store: no branch on the length,
        // which varies from span to span (most band spans are a pixel or
        // three) and mispredicts.
        let w: &mut [u8; 8] = (&mut row[x0..x0 + 8])
            .try_into()
            .unwrap_or_else(|_| unreachable!("eight bytes"));
        let mask = (1u64 << (8 * n)) - 1;
        let was = u64::from_le_bytes(*w);
        *w = ((was & !mask) | (u64::from_ne_bytes([v; 8]) & mask)).to_le_bytes();
        return;
    }
    let span = &mut row[x0..=x1];
    let n = span.len();
    if n < 8 {
        // At the row's end: two overlapping stores, not a `memset` call.
        if n >= 4 {
            span[..4].copy_from_slice(&[v; 4]);
            span[n - 4..].copy_from_slice(&[v; 4]);
        } else if n >= 2 {
            span[..2].copy_from_slice(&[v; 2]);
            span[n - 2..].copy_from_slice(&[v; 2]);
        } else {
            span[0] = v;
        }
        return;
    }
    let word = u64::from_ne_bytes([v; 8]).to_ne_bytes();
    let mut i = 0;
    while i + 8 <= n {
        span[i..i + 8].copy_from_slice(&word);
        i += 8;
    }
    span[n - 8..].copy_from_slice(&word);
}

/// A pixel index as `f64`: exact, and one signed conversion where `usize`
/// takes the unsigned sequence (the baseline x86-64 target has no unsigned
/// conversion instruction).
#[inline]
fn px(i: usize) -> f64 {
    i as i64 as f64
}

/// `ceil` without a libm call.
#[inline]
fn ceil(x: f64) -> i64 {
    let t = trunc(x);
    t + ((t as f64) < x) as i64
}

/// `min` and `max` for numbers known not to be NaN (one instruction each,
/// where `f64::min` must also handle NaN).
#[inline]
fn fmin(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

#[inline]
fn fmax(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

impl Renderer {
    /// Ray-casts the static scene once.
    pub fn new(camera: Camera, arm: Arm, scene: &Scene, marker_radius_m: f64) -> Self {
        let mut background = vec![pixel::BACKGROUND; SIDE * SIDE];
        let mut obstacle_depth = vec![f32::INFINITY; SIDE * SIDE];
        let mut bx = [usize::MAX, usize::MAX, 0, 0];
        // Only pixels inside the projected corners of some obstacle can see
        // one: cast rays there (a restarted camera is back sooner).
        let mut region = [SIDE, SIDE, 0usize, 0usize];
        for i in 0..scene.obstacles().len() {
            for p in scene.obstacle_corners(i) {
                match camera.project_point_unbounded(p) {
                    Some(uv) => {
                        let (x, y) = (uv[0].max(0.0) as usize, uv[1].max(0.0) as usize);
                        region = [
                            region[0].min(x.saturating_sub(1)),
                            region[1].min(y.saturating_sub(1)),
                            region[2].max((x + 2).min(SIDE)),
                            region[3].max((y + 2).min(SIDE)),
                        ];
                    }
                    // A corner behind the camera: the obstacle may fill any
                    // part of the image.
                    None => region = [0, 0, SIDE, SIDE],
                }
            }
        }
        for y in region[1]..region[3].min(SIDE) {
            for x in region[0]..region[2].min(SIDE) {
                let d = camera.pixel_ray(x as f64 + 0.5, y as f64 + 0.5);
                let len = d.length();
                if let Some(t) = scene.cast_ray_m(camera.position_m(), d / len, 100.0) {
                    let i = y * SIDE + x;
                    background[i] = pixel::OBSTACLE;
                    obstacle_depth[i] = (t / len) as f32;
                    bx = [bx[0].min(x), bx[1].min(y), bx[2].max(x), bx[3].max(y)];
                }
            }
        }
        if bx[0] == usize::MAX {
            bx = [1, 1, 0, 0];
        }
        Self {
            camera,
            arm,
            marker_radius_m,
            background,
            obstacle_depth,
            obstacle_box: bx,
        }
    }

    /// The static background (obstacles only).
    pub fn background(&self) -> &[u8] {
        &self.background
    }

    /// Renders the arm at `joint_rad` and, if given, the goal marker at
    /// `goal_m` into `pixels` (`SIDE²` codes) from scratch; returns the
    /// ground truth. This is the reference a [`BandRenderer`] matches bit
    /// for bit; the camera uses the latter.
    pub fn render(&self, joint_rad: &[f64], goal_m: Option<Vec3>, pixels: &mut [u8]) -> FrameTruth {
        pixels[..SIDE * SIDE].copy_from_slice(&self.background);
        let n = self.arm.n_joints();
        let mut pts = [Vec3::ZERO; MAX_JOINTS + 1];
        self.arm.forward_kinematics(&joint_rad[..n], &mut pts);
        // Links, far to near.
        let mut order = [0usize; MAX_JOINTS];
        let mut depth = [0.0f64; MAX_JOINTS];
        for i in 0..n {
            order[i] = i;
            depth[i] = 0.5 * (self.camera.depth_m(pts[i]) + self.camera.depth_m(pts[i + 1]));
        }
        for i in 1..n {
            let mut j = i;
            while j > 0 && depth[order[j - 1]] < depth[order[j]] {
                order.swap(j - 1, j);
                j -= 1;
            }
        }
        for &i in &order[..n] {
            let r = self.arm.spec().joints[i].link_radius_m;
            self.draw_capsule(pts[i], pts[i + 1], r, pixels);
        }
        let mut truth = NO_TRUTH;
        let mut target_r = None;
        if let Some(g) = goal_m {
            if let Some((uv, whole, r)) = self.draw_marker(g, pixel::TARGET_BASE, pixels) {
                truth.target_uv_px = uv;
                truth.target_whole = whole as u32;
                target_r = Some(r);
            }
        }
        if let Some((uv, whole, r)) = self.draw_marker(pts[n], pixel::END_EFFECTOR_BASE, pixels) {
            truth.end_effector_uv_px = uv;
            truth.end_effector_whole = whole as u32;
            // The end-effector marker is drawn over the target's.
            if let Some(rt) = target_r {
                let t = truth.target_uv_px;
                if (uv[0] - t[0]).hypot(uv[1] - t[1]) < r + rt + 1.0 {
                    truth.target_whole = 0;
                }
            }
        }
        truth
    }

    /// A capsule from `a` to `b` of radius `r_m`, as a stadium in the image
    /// with the mean projected radius, filled span by span.
    fn draw_capsule(&self, a: Vec3, b: Vec3, r_m: f64, pixels: &mut [u8]) {
        let Some(c) = self.capsule(a, b, r_m) else {
            return;
        };
        for y in c.y_lo..=c.y_hi {
            let Some((x0, x1)) = c.span(y) else {
                continue;
            };
            let row = &mut pixels[y * SIDE..(y + 1) * SIDE];
            let b = &self.obstacle_box;
            if y < b[1] || y > b[3] || x1 < b[0] || x0 > b[2] {
                fill_span(row, x0, x1, pixel::ARM);
                continue;
            }
            // Outside the obstacle's columns nothing can hide the link.
            let (bx0, bx1) = (b[0].max(x0), b[2].min(x1));
            if x0 < bx0 {
                fill_span(row, x0, bx0 - 1, pixel::ARM);
            }
            if bx1 < x1 {
                fill_span(row, bx1 + 1, x1, pixel::ARM);
            }
            let depth_row = &self.obstacle_depth[y * SIDE..(y + 1) * SIDE];
            let (t0, k) = c.depth_line(y);
            for x in bx0..=bx1 {
                if c.visible(t0, k, x, depth_row[x]) {
                    row[x] = pixel::ARM;
                }
            }
        }
    }

    /// The image stadium of the capsule from `a` to `b` of radius `r_m`;
    /// `None` if an end is behind the camera or it lies above the image.
    pub(crate) fn capsule(&self, a: Vec3, b: Vec3, r_m: f64) -> Option<Capsule> {
        let pa = self.camera.project_point_unbounded(a)?;
        let pb = self.camera.project_point_unbounded(b)?;
        let (da, db) = (self.camera.depth_m(a), self.camera.depth_m(b));
        let f = self.camera.spec().focal_px[0];
        let r = 0.5 * (f * r_m / da + f * r_m / db);
        Capsule::stadium(pa, pb, r, (da, db, r_m))
    }

    /// The marker of radius `r` (pixels) centred at `c`, whose front is at
    /// depth `front`: its pixel codes from `base` written into `pixels`
    /// where no obstacle is in front. Returns whether it was drawn whole:
    /// inside the image, and no obstacle hid any of it.
    ///
    /// Four pixels at a time where the CPU has AVX ([`avx::paint_marker`]),
    /// bit for bit [`Renderer::paint_marker_scalar`].
    #[inline]
    pub(crate) fn paint_marker(
        &self,
        c: [f64; 2],
        r: f64,
        front: f64,
        base: u8,
        pixels: &mut [u8],
    ) -> bool {
        #[cfg(target_arch = "x86_64")]
        if avx::marker_usable(c, r, front) {
            // SAFETY: `marker_usable` found AVX on this CPU.
            return unsafe { avx::paint_marker(self, c, r, front, base, pixels) };
        }
        self.paint_marker_scalar(c, r, front, base, pixels)
    }

    /// [`Renderer::paint_marker`] a pixel at a time: each row's run inside
    /// the outer circle and the run inside the inner one, from a square-root
    /// guess, and the coverage of the pixels between.
    pub(crate) fn paint_marker_scalar(
        &self,
        c: [f64; 2],
        r: f64,
        front: f64,
        base: u8,
        pixels: &mut [u8],
    ) -> bool {
        let inside = marker_inside(c, r);
        let mut unhidden = true;
        let Some([x0, y0, x1, y1]) = marker_box(c, r) else {
            return false;
        };
        let (inner, outer) = marker_rims(r);
        let full = pixel::marker(base, 1.0).expect("full coverage shows");
        let b = &self.obstacle_box;
        let d2 = |x: usize, dy: f64| {
            let dx = px(x) + 0.5 - c[0];
            dx * dx + dy * dy
        };
        for y in y0..=y1 {
            let dy = px(y) + 0.5 - c[1];
            // The pixels with d² < outer, then those with d² <= inner, are
            // runs about the centre (d² grows with |dx|, in floating point
            // too): find their ends from a square-root guess, made exact.
            let Some((lo, hi)) = run(x0, x1, c[0], outer - dy * dy, |x| d2(x, dy) < outer) else {
                continue;
            };
            let (ilo, ihi) =
                run(lo, hi, c[0], inner - dy * dy, |x| d2(x, dy) <= inner).unwrap_or((hi + 1, hi));
            let hides = y >= b[1] && y <= b[3];
            let line = &mut pixels[y * SIDE..(y + 1) * SIDE];
            let mut put = |x: usize, code: u8, line: &mut [u8]| {
                if hides
                    && x >= b[0]
                    && x <= b[2]
                    && (self.obstacle_depth[y * SIDE + x] as f64) < front
                {
                    unhidden = false;
                } else {
                    line[x] = code;
                }
            };
            for x in (lo..ilo).chain(ihi + 1..=hi) {
                let cover = (r + 0.5 - d2(x, dy).sqrt()).clamp(0.0, 1.0) as f32;
                if let Some(code) = pixel::marker(base, cover) {
                    put(x, code, line);
                }
            }
            if ilo <= ihi {
                if hides && ihi >= b[0] && ilo <= b[2] {
                    for x in ilo..=ihi {
                        put(x, full, line);
                    }
                } else {
                    fill_span(line, ilo, ihi, full);
                }
            }
        }
        inside && unhidden
    }

    /// A marker at `p`; returns its true projection, whether it was drawn
    /// whole (inside the image, nothing in front of it) and its radius.
    fn draw_marker(&self, p: Vec3, base: u8, pixels: &mut [u8]) -> Option<([f64; 2], bool, f64)> {
        let (c, r, front) = self.marker_at(p)?;
        let whole = self.paint_marker(c, r, front, base, pixels);
        Some((c, whole, r))
    }

    /// The projected centre, radius (pixels) and front depth of a marker at
    /// `p`; `None` behind the camera.
    pub(crate) fn marker_at(&self, p: Vec3) -> Option<([f64; 2], f64, f64)> {
        let c = self.camera.project_point_unbounded(p)?;
        let depth = self.camera.depth_m(p);
        let r = self.camera.spec().focal_px[0] * self.marker_radius_m / depth;
        Some((c, r, depth - self.marker_radius_m))
    }
}

/// The truth of a frame with neither marker in view.
pub(crate) const NO_TRUTH: FrameTruth = FrameTruth {
    end_effector_uv_px: [f64::NAN; 2],
    target_uv_px: [f64::NAN; 2],
    end_effector_whole: 0,
    target_whole: 0,
};

/// Whether the marker of radius `r` at `c` lies inside the image.
#[inline]
pub(crate) fn marker_inside(c: [f64; 2], r: f64) -> bool {
    c[0] - r >= 0.0 && c[1] - r >= 0.0 && c[0] + r <= SIDE as f64 && c[1] + r <= SIDE as f64
}

/// The squared distances from a marker's centre within which a pixel's
/// centre is fully covered (`<=` the first) and partly covered (`<` the
/// second).
#[inline]
pub(crate) fn marker_rims(r: f64) -> (f64, f64) {
    ((r - 0.5).max(0.0).powi(2), (r + 0.5).powi(2))
}

/// The pixel box `[x0, y0, x1, y1]` (inclusive) a marker of radius `r` at
/// `c` may touch; `None` when it lies wholly above or left of the image.
pub(crate) fn marker_box(c: [f64; 2], r: f64) -> Option<[usize; 4]> {
    let x0 = floor(c[0] - r - 1.0).max(0) as usize;
    let y0 = floor(c[1] - r - 1.0).max(0) as usize;
    let x1 = (ceil(c[0] + r + 1.0) as isize).min(SIDE as isize - 1);
    let y1 = (ceil(c[1] + r + 1.0) as isize).min(SIDE as isize - 1);
    if x1 < 0 || y1 < 0 {
        return None;
    }
    Some([x0, y0, x1 as usize, y1 as usize])
}

/// The run of `x` in `x0..=x1` where `inside(x)` holds, for a predicate
/// that holds on one run about `cx` if anywhere (it is a bound on the
/// distance from `cx`): `w2` is the run's squared half-width, a guess that
/// the predicate then corrects by a pixel or two.
#[inline]
fn run(
    x0: usize,
    x1: usize,
    cx: f64,
    w2: f64,
    inside: impl Fn(usize) -> bool,
) -> Option<(usize, usize)> {
    if x0 > x1 {
        return None;
    }
    let clamp = |v: f64| (floor(v).max(x0 as i64) as usize).min(x1);
    // The pixel nearest the centre: if it is out, all are.
    let m = clamp(cx);
    if !inside(m) {
        return None;
    }
    let w = if w2 > 0.0 { w2.sqrt() } else { 0.0 };
    let mut lo = clamp(cx - w).min(m);
    if inside(lo) {
        while lo > x0 && inside(lo - 1) {
            lo -= 1;
        }
    } else {
        while !inside(lo) {
            lo += 1;
        }
    }
    let mut hi = clamp(cx + w).max(m);
    if inside(hi) {
        while hi < x1 && inside(hi + 1) {
            hi += 1;
        }
    } else {
        while !inside(hi) {
            hi -= 1;
        }
    }
    Some((lo, hi))
}

/// `lo..hi` widened by the end cap of radius `r` at `p` on the row whose
/// centre is at `yc`, if it reaches that row.
#[inline]
fn cap(p: [f64; 2], r: f64, yc: f64, lo: f64, hi: f64) -> (f64, f64) {
    let e = yc - p[1];
    if e.abs() <= r {
        let s = (r * r - e * e).sqrt();
        (fmin(lo, p[0] - s), fmax(hi, p[0] + s))
    } else {
        (lo, hi)
    }
}

/// `x` held to `-1..=SIDE`: a pixel coordinate beyond the image on either
/// side rounds to a column the clip then drops, whatever its size.
#[inline]
fn hold(x: f64) -> f64 {
    fmin(fmax(x, -1.0), SIDE as f64)
}

/// The pixels whose centres `lo..=hi` covers, clipped to the image.
#[inline]
fn columns(lo: f64, hi: f64) -> Option<(usize, usize)> {
    if lo > hi {
        return None;
    }
    let x0 = ceil(hold(lo - 0.5)).max(0) as usize;
    let x1 = (floor(hold(hi - 0.5)) as isize).min(SIDE as isize - 1);
    (x1 >= x0 as isize).then_some((x0, x1 as usize))
}

#[cfg(target_arch = "x86_64")]
mod avx;

/// A row's run `x0..=x1` packed as `x0 | x1 << 16` (so that a row of them
/// compares as plain memory), and [`EMPTY_RUN`] for none.
#[inline]
pub(crate) fn pack_run(run: Option<(usize, usize)>) -> u32 {
    match run {
        Some((x0, x1)) => x0 as u32 | (x1 as u32) << 16,
        None => EMPTY_RUN,
    }
}

/// No run, packed as `x0 = u16::MAX`, `x1 = 0`: `min` and `max` over runs
/// pass over it.
pub(crate) const EMPTY_RUN: u32 = u16::MAX as u32;

/// One link's stadium in the image, as [`Renderer::capsule`] finds it.
#[derive(Clone, Copy)]
pub(crate) struct Capsule {
    pub pa: [f64; 2],
    pub pb: [f64; 2],
    pub da: f64,
    pub db: f64,
    pub r: f64,
    pub r_m: f64,
    pub ux: f64,
    pub uy: f64,
    pub len: f64,
    slab_a: Option<(f64, f64)>,
    slab_b: Option<(f64, f64)>,
    /// The rows it may cover, `y_lo..=y_hi`.
    pub y_lo: usize,
    pub y_hi: usize,
}

impl Capsule {
    /// The stadium of radius `r` (pixels) from `pa` to `pb` in the image;
    /// `depth` is the ends' depths and the link's radius in metres.
    /// `None` if it lies above the image.
    pub(crate) fn stadium(
        pa: [f64; 2],
        pb: [f64; 2],
        r: f64,
        depth: (f64, f64, f64),
    ) -> Option<Self> {
        let (da, db, r_m) = depth;
        let (dx, dy) = (pb[0] - pa[0], pb[1] - pa[1]);
        let len = dx.hypot(dy);
        let (ux, uy) = if len > 1e-9 {
            (dx / len, dy / len)
        } else {
            (1.0, 0.0)
        };
        let y_lo = floor(pa[1].min(pb[1]) - r).max(0) as usize;
        let y_hi = (ceil(pa[1].max(pb[1]) + r) as isize).min(SIDE as isize - 1);
        if y_hi < 0 {
            return None;
        }
        // The band is the intersection of two slabs, each an x-interval
        // per row that moves linearly with the row: precompute the slopes.
        //   slab A: 0 <= (x - ax)·ux + ey·uy <= len
        //   slab B: -r <= (x - ax)·uy - ey·ux <= r      (ey = yc - ay)
        const EPS: f64 = 1e-9;
        Some(Self {
            pa,
            pb,
            da,
            db,
            r,
            r_m,
            ux,
            uy,
            len,
            slab_a: (ux.abs() > EPS).then(|| (uy / ux, len / ux)),
            slab_b: (uy.abs() > EPS).then(|| (ux / uy, r / uy)),
            y_lo,
            y_hi: y_hi as usize,
        })
    }

    /// The pixels `x0..=x1` of row `y` it covers (clipped to the image).
    #[inline]
    pub fn span(&self, y: usize) -> Option<(usize, usize)> {
        let (pa, pb, r) = (self.pa, self.pb, self.r);
        let yc = px(y) + 0.5;
        let ey = yc - pa[1];
        let (mut blo, mut bhi) = (f64::NEG_INFINITY, f64::INFINITY);
        match self.slab_a {
            Some((q, l)) => {
                let t0 = -ey * q;
                let t1 = l + t0;
                blo = fmax(blo, fmin(t0, t1));
                bhi = fmin(bhi, fmax(t0, t1));
            }
            // ux = 0: the condition does not depend on x.
            None => {
                let c = ey * self.uy;
                if !(0.0..=self.len).contains(&c) {
                    blo = f64::INFINITY;
                }
            }
        }
        match self.slab_b {
            Some((q, rr)) => {
                let c = ey * q;
                let (t0, t1) = (c - rr, c + rr);
                blo = fmax(blo, fmin(t0, t1));
                bhi = fmin(bhi, fmax(t0, t1));
            }
            None => {
                if (ey * self.ux).abs() > r {
                    blo = f64::INFINITY;
                }
            }
        }
        let (mut lo, mut hi) = if blo <= bhi {
            (blo + pa[0], bhi + pa[0])
        } else {
            (f64::INFINITY, f64::NEG_INFINITY)
        };
        // The end caps, only on the rows they reach.
        for p in [pa, pb] {
            (lo, hi) = cap(p, r, yc, lo, hi);
        }
        columns(lo, hi)
    }

    /// `put(y, self.span(y))` for every row `y` of `y0..y1`, bit for bit:
    /// the same arithmetic, with the choices that do not depend on the row
    /// (which slabs apply, which rows an end cap may reach) made once.
    #[inline]
    pub fn each_span(
        &self,
        y0: usize,
        y1: usize,
        mut put: impl FnMut(usize, Option<(usize, usize)>),
    ) {
        let (Some((qa, la)), Some((qb, rr))) = (self.slab_a, self.slab_b) else {
            for y in y0..y1 {
                put(y, self.span(y));
            }
            return;
        };
        let (pa, pb, r) = (self.pa, self.pb, self.r);
        // The rows an end cap may reach, a row wider on each side than
        // `|y + ½ - p.y| <= r` allows: inside them the test itself decides.
        let cap_rows = |p: [f64; 2]| (floor(p[1] - r - 0.5) - 1, ceil(p[1] + r - 0.5) + 1);
        let (ca, cb) = (cap_rows(pa), cap_rows(pb));
        // y + ½, counted up: exact (halves of small whole numbers), and no
        // unsigned conversion a row.
        let mut yc = px(y0) + 0.5;
        for y in y0..y1 {
            let yc_row = yc;
            yc += 1.0;
            let yc = yc_row;
            let ey = yc - pa[1];
            // As `span`: fmax(-inf, v) and fmin(inf, v) are v.
            let t0 = -ey * qa;
            let t1 = la + t0;
            let mut blo = fmin(t0, t1);
            let mut bhi = fmax(t0, t1);
            let c = ey * qb;
            let (s0, s1) = (c - rr, c + rr);
            blo = fmax(blo, fmin(s0, s1));
            bhi = fmin(bhi, fmax(s0, s1));
            let (mut lo, mut hi) = if blo <= bhi {
                (blo + pa[0], bhi + pa[0])
            } else {
                (f64::INFINITY, f64::NEG_INFINITY)
            };
            for (p, (c0, c1)) in [(pa, ca), (pb, cb)] {
                if y as i64 >= c0 && y as i64 <= c1 {
                    (lo, hi) = cap(p, r, yc, lo, hi);
                }
            }
            put(y, columns(lo, hi));
        }
    }

    /// `out[y] = pack_run(self.span(y))` for every row `y` of
    /// `rows.0..rows.1`: four rows at a time where the CPU has AVX, else
    /// [`Capsule::each_span`].
    #[inline]
    pub fn fill_runs(&self, rows: (usize, usize), out: &mut [u32]) {
        #[cfg(target_arch = "x86_64")]
        if let (Some(a), Some(b)) = (self.slab_a, self.slab_b) {
            if avx::usable(self) {
                // SAFETY: `usable` found AVX on this CPU.
                unsafe { avx::fill_runs(self, a, b, rows, out) };
                return;
            }
        }
        self.each_span(rows.0, rows.1, |y, run| out[y] = pack_run(run));
    }

    /// The line along row `y` whose value at pixel `x` is `t0 + (x + ½)·k`,
    /// the clamped position along the link that [`Capsule::visible`] uses.
    #[inline]
    pub fn depth_line(&self, y: usize) -> (f64, f64) {
        let ey = px(y) + 0.5 - self.pa[1];
        if self.len > 1e-9 {
            (
                (-self.pa[0] * self.ux + ey * self.uy) / self.len,
                self.ux / self.len,
            )
        } else {
            (0.0, 0.0)
        }
    }

    /// Whether the link is in front of an obstacle at depth `obstacle` at
    /// pixel `x` of the row `depth_line` was made for.
    #[inline]
    pub fn visible(&self, t0: f64, k: f64, x: usize, obstacle: f32) -> bool {
        let t = (t0 + (px(x) + 0.5) * k).clamp(0.0, 1.0);
        let d = self.da + t * (self.db - self.da) - self.r_m;
        (obstacle as f64) >= d
    }
}
