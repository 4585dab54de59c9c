//! Band rendering: a frame drawn into a buffer that still holds an earlier
//! frame, touching only what differs.
//!
//! A frame is three layers: the static one (the obstacles and the goal
//! marker, which move only when the goal does), the arm's silhouette over
//! it, and the end-effector marker on top. Per buffer a record keeps, row
//! by row, each link's run drawn there last, their extent, and the
//! end-effector marker's box. The next frame in that buffer then writes,
//! row by row:
//!
//! - nothing where the row holds only the arm on the background and its
//!   runs are the same as before (most rows of a slow motion);
//! - where the row holds only the arm on the background, before and after,
//!   the pixels in one silhouette and not the other (between two cycles
//!   the arm moves a pixel or so): the ends of the run where each
//!   silhouette is one run, else the bytes whose bit differs between them
//!   as 512-bit masks, stored without reading the frame back;
//! - elsewhere (a row with a marker box, or where the silhouette meets an
//!   obstacle's or the goal's columns), the row's old drawing restored from
//!   the static layer and the new one drawn, with the depth tests of
//!   [`Renderer::render`].
//!
//! A link whose ends did not move keeps its spans from the last frame, and
//! a buffer that already holds the frame asked for is not touched at all.
//! The result is bit for bit [`Renderer::render`]'s (`tests/band.rs`: long
//! random paths, with jumps, goal changes, restarts and buffers in any
//! order).

use crate::{fill_span, marker_box, Capsule, Renderer, NO_TRUTH, SIDE};
use vm_cell::MAX_JOINTS;
use vm_msgs::{pixel, FrameTruth};
use vm_world::Vec3;

/// An empty run.
const NONE: (u16, u16) = (u16::MAX, 0);

/// Words of a row's coverage mask: one bit a pixel.
const WORDS: usize = SIDE / 64;

/// A run `x0..=x1` packed as `x0 | x1 << 16`, so that a row of them
/// compares as plain memory.
type Run = u32;

/// The empty run, [`NONE`] packed.
const EMPTY: Run = u16::MAX as u32;

#[inline]
fn pack((x0, x1): (u16, u16)) -> Run {
    x0 as u32 | (x1 as u32) << 16
}

#[inline]
fn unpack(r: Run) -> (u16, u16) {
    (r as u16, (r >> 16) as u16)
}

/// What one row of a buffer holds beyond the static layer.
#[derive(Clone, Copy)]
struct Row {
    /// Each link's run as drawn there (the silhouette is their union).
    spans: [Run; MAX_JOINTS],
    /// Their extent.
    arm: (u16, u16),
    /// Whether they cover it without a gap.
    solid: bool,
    /// The end-effector marker's box columns, if it drew in this row.
    ee: (u16, u16),
}

const EMPTY_ROW: Row = Row {
    spans: [EMPTY; MAX_JOINTS],
    arm: NONE,
    solid: true,
    ee: NONE,
};

/// Sets bits `x0..=x1` of `mask`.
#[inline]
fn set_run(mask: &mut [u64; WORDS], x0: usize, x1: usize) {
    let (w0, w1) = (x0 / 64, x1 / 64);
    let lo = !0u64 << (x0 % 64);
    let hi = !0u64 >> (63 - x1 % 64);
    if w0 == w1 {
        mask[w0] |= lo & hi;
        return;
    }
    mask[w0] |= lo;
    for w in &mut mask[w0 + 1..w1] {
        *w = !0;
    }
    mask[w1] |= hi;
}

/// The first and last column the runs cover (empty if none), and whether
/// they cover all between. The latter may say no where they do (runs that
/// close a gap only together), never yes where they do not: each run is
/// taken as solid only if it meets the extent of those before it.
#[inline]
fn extent(spans: &[Run]) -> ((u16, u16), bool) {
    let (mut lo, mut hi) = NONE;
    let mut solid = true;
    for &r in spans {
        let (x0, x1) = unpack(r);
        if x0 <= x1 {
            if lo <= hi && (x0 > hi + 1 || x1 + 1 < lo) {
                solid = false;
            }
            lo = lo.min(x0);
            hi = hi.max(x1);
        }
    }
    ((lo, hi), solid)
}

/// Writes, on a row with nothing but the arm on the background, the
/// change from one solid run `old` to another `new` (either may be empty):
/// the background where only `old` covers, the arm where only `new` does.
#[inline]
fn write_run_change(line: &mut [u8], old: (u16, u16), new: (u16, u16)) {
    let (a0, a1, b0, b1) = (
        old.0 as usize,
        old.1 as usize,
        new.0 as usize,
        new.1 as usize,
    );
    if old.0 > old.1 || new.0 > new.1 || a1 < b0 || b1 < a0 {
        // Disjoint (or one empty): clear the one, draw the other.
        if a0 <= a1 {
            fill_span(line, a0, a1, pixel::BACKGROUND);
        }
        if b0 <= b1 {
            fill_span(line, b0, b1, pixel::ARM);
        }
        return;
    }
    if a0 < b0 {
        fill_span(line, a0, b0 - 1, pixel::BACKGROUND);
    } else if b0 < a0 {
        fill_span(line, b0, a0 - 1, pixel::ARM);
    }
    if a1 > b1 {
        fill_span(line, b1 + 1, a1, pixel::BACKGROUND);
    } else if b1 > a1 {
        fill_span(line, a1 + 1, b1, pixel::ARM);
    }
}

/// Byte `i` of `SPREAD[b]` is 0xff where bit `i` of `b` is set.
const SPREAD: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut b = 0;
    while b < 256 {
        let mut i = 0;
        while i < 8 {
            if b & (1 << i) != 0 {
                t[b] |= 0xff << (8 * i);
            }
            i += 1;
        }
        b += 1;
    }
    t
};

/// Writes, on a row with nothing but the arm on the background, the
/// pixels covered by the runs `old` or `new` but not both: the arm where
/// `new` covers them, the background where not. Only the words of the
/// row that `hull` (both extents) spans are looked at; eight pixels per
/// store.
#[inline]
fn write_changes(line: &mut [u8], old: &[Run], new: &[Run], hull: (u16, u16), special: (u16, u16)) {
    const ARM8: u64 = 0x0101_0101_0101_0101 * pixel::ARM as u64;
    const BG8: u64 = 0x0101_0101_0101_0101 * pixel::BACKGROUND as u64;
    let mut om = [0u64; WORDS];
    let mut nm = [0u64; WORDS];
    for &r in old {
        let (x0, x1) = unpack(r);
        if x0 <= x1 {
            set_run(&mut om, x0 as usize, x1 as usize);
        }
    }
    for &r in new {
        let (x0, x1) = unpack(r);
        if x0 <= x1 {
            set_run(&mut nm, x0 as usize, x1 as usize);
        }
    }
    for w in hull.0 as usize / 64..=hull.1 as usize / 64 {
        let mut d = om[w] ^ nm[w];
        while d != 0 {
            let b = d.trailing_zeros() as usize / 8;
            let shift = 8 * b;
            let changed = SPREAD[((d >> shift) & 0xff) as usize];
            let arm = SPREAD[((nm[w] >> shift) & 0xff) as usize];
            let x = w * 64 + b * 8;
            let px: &mut [u8; 8] = (&mut line[x..x + 8]).try_into().expect("8 pixels");
            let val = (ARM8 & arm) | (BG8 & !arm);
            // Away from the static layer's special columns every pixel of
            // the eight is the arm or the background, as the new mask says:
            // store them without reading the frame (whose rows were last
            // touched frames ago, and are mostly out of the cache).
            if special.0 > special.1 || x > special.1 as usize || x + 7 < special.0 as usize {
                *px = val.to_le_bytes();
            } else {
                let cur = u64::from_le_bytes(*px);
                *px = ((cur & !changed) | (val & changed)).to_le_bytes();
            }
            d &= !(0xff << shift);
        }
    }
}

/// Which frame a buffer holds: the generation of each link's spans, the
/// end-effector marker's centre and depth, and the static layer's version.
#[derive(Clone, Copy, PartialEq)]
struct FrameKey {
    links: [u32; MAX_JOINTS],
    ee: [u64; 3],
    layer: u64,
}

/// What one frame buffer holds.
struct Record {
    addr: usize,
    valid: bool,
    key: FrameKey,
    truth: FrameTruth,
    /// Rows `y0..y1` may hold more than the static layer.
    rows_used: (usize, usize),
    /// The goal marker's box in the static layer the buffer was drawn on.
    goal_box: Option<[usize; 4]>,
    rows: Vec<Row>,
}

/// One link's spans in the current frame.
struct Link {
    /// The link's end points, bit for bit: unchanged means the same
    /// spans.
    key: [u64; 6],
    generation: u32,
    capsule: Option<Capsule>,
    /// The rows `.0...1` where [`BandRenderer::spans`] holds its runs.
    rows: (usize, usize),
}

/// The goal marker as the static layer holds it.
#[derive(Clone, Copy)]
struct Goal {
    key: Option<[u64; 3]>,
    uv: [f64; 2],
    whole: bool,
    r: f64,
    drawn: bool,
    /// Its box, if it touches the image.
    bbox: Option<[usize; 4]>,
}

/// A [`Renderer`] that draws into reused buffers by the band that changed.
pub struct BandRenderer {
    full: Renderer,
    /// The obstacles and the goal marker.
    layer: Vec<u8>,
    layer_version: u64,
    goal: Goal,
    /// Per row, the columns `.0..=.1` where the static layer is not
    /// background (the obstacles' box, the goal marker's box): there a
    /// link is drawn pixel by pixel.
    special: Vec<(u16, u16)>,
    /// Per row, the nearest and farthest obstacle depth seen in it
    /// (`(inf, -inf)` where none is).
    obstacle_rows: Vec<(f32, f32)>,
    links: Vec<Link>,
    /// `spans[y * MAX_JOINTS + i]`: link `i`'s run on row `y` (one row's
    /// runs side by side).
    spans: Vec<Run>,
    records: Vec<Record>,
    next: usize,
    /// Buffers drawn into whole (first seen, or forgotten).
    pub fresh_buffers: u64,
}

impl BandRenderer {
    /// A band renderer over `full`, remembering up to `buffers` frame
    /// buffers (a publisher's pool; more are drawn whole when first seen).
    pub fn new(full: Renderer, buffers: usize) -> Self {
        let layer = full.background.clone();
        let obstacle_rows = full
            .obstacle_depth
            .chunks_exact(SIDE)
            .map(|row| {
                row.iter()
                    .filter(|d| d.is_finite())
                    .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &d| {
                        (lo.min(d), hi.max(d))
                    })
            })
            .collect();
        let mut s = Self {
            obstacle_rows,
            full,
            layer,
            layer_version: 0,
            goal: Goal {
                key: None,
                uv: [f64::NAN; 2],
                whole: false,
                r: 0.0,
                drawn: false,
                bbox: None,
            },
            special: vec![NONE; SIDE],
            links: (0..MAX_JOINTS)
                .map(|_| Link {
                    key: [u64::MAX; 6],
                    generation: 0,
                    capsule: None,
                    rows: (0, 0),
                })
                .collect(),
            spans: vec![EMPTY; SIDE * MAX_JOINTS],
            records: (0..buffers.max(1))
                .map(|_| Record {
                    addr: 0,
                    valid: false,
                    key: FrameKey {
                        links: [0; MAX_JOINTS],
                        ee: [0; 3],
                        layer: 0,
                    },
                    truth: NO_TRUTH,
                    rows_used: (0, 0),
                    goal_box: None,
                    rows: vec![EMPTY_ROW; SIDE],
                })
                .collect(),
            next: 0,
            fresh_buffers: 0,
        };
        s.update_special();
        s
    }

    /// The renderer it draws as.
    pub fn renderer(&self) -> &Renderer {
        &self.full
    }

    /// Renders as [`Renderer::render`] does into `pixels`, a buffer that
    /// holds whatever this renderer last drew into it (or anything, the
    /// first time it is seen).
    pub fn render(
        &mut self,
        joint_rad: &[f64],
        goal_m: Option<Vec3>,
        pixels: &mut [u8],
    ) -> FrameTruth {
        let pixels = &mut pixels[..SIDE * SIDE];
        self.set_goal(goal_m);
        let full = &self.full;
        let n = full.arm.n_joints();
        let mut pts = [Vec3::ZERO; MAX_JOINTS + 1];
        full.arm.forward_kinematics(&joint_rad[..n], &mut pts);
        let mut key = FrameKey {
            links: [0; MAX_JOINTS],
            ee: [u64::MAX; 3],
            layer: self.layer_version,
        };
        // The links' spans, recomputed only for those whose image moved.
        let mut arm_rows = (SIDE, 0usize);
        for i in 0..n {
            let r = full.arm.spec().joints[i].link_radius_m;
            let (a, b) = (pts[i], pts[i + 1]);
            let k = [a.x, a.y, a.z, b.x, b.y, b.z].map(f64::to_bits);
            let link = &mut self.links[i];
            if link.key != k {
                link.key = k;
                link.generation = link.generation.wrapping_add(1);
                for y in link.rows.0..link.rows.1 {
                    self.spans[y * MAX_JOINTS + i] = EMPTY;
                }
                link.capsule = full.capsule(a, b, r);
                link.rows = (0, 0);
                if let Some(c) = &link.capsule {
                    if c.y_lo <= c.y_hi {
                        link.rows = (c.y_lo, c.y_hi + 1);
                    }
                    fill_spans(c, link.rows, i, &mut self.spans);
                }
            }
            key.links[i] = link.generation;
            if link.rows.0 < link.rows.1 {
                arm_rows = (arm_rows.0.min(link.rows.0), arm_rows.1.max(link.rows.1));
            }
        }
        let ee = full.marker_at(pts[n]);
        let ee_box = ee
            .and_then(|(c, r, _)| marker_box(c, r))
            .filter(|b| b[0] <= b[2] && b[1] <= b[3]);
        if let Some((c, _, front)) = ee {
            key.ee = [c[0].to_bits(), c[1].to_bits(), front.to_bits()];
        }

        // The buffer's record.
        let addr = pixels.as_ptr() as usize;
        let ri = match self.records.iter().position(|r| r.valid && r.addr == addr) {
            Some(i) => i,
            None => {
                let i = self.next;
                self.next = (self.next + 1) % self.records.len();
                let rec = &mut self.records[i];
                rec.addr = addr;
                rec.valid = false;
                i
            }
        };
        let rec = &mut self.records[ri];
        if rec.valid && rec.key == key {
            return rec.truth;
        }
        if !rec.valid {
            pixels.copy_from_slice(&self.layer);
            self.fresh_buffers += 1;
            rec.rows.fill(EMPTY_ROW);
            rec.rows_used = (0, 0);
            rec.goal_box = self.goal.bbox;
            rec.key.layer = self.layer_version;
            rec.valid = true;
        }
        // Rows whose static layer changed since the buffer was drawn: the
        // old goal's box and the new one's are restored whole.
        let relayer = rec.key.layer != self.layer_version;
        let boxes = if relayer {
            [rec.goal_box, self.goal.bbox]
        } else {
            [None, None]
        };
        let (mut y0, mut y1) = arm_rows;
        if rec.rows_used.0 < rec.rows_used.1 {
            y0 = y0.min(rec.rows_used.0);
            y1 = y1.max(rec.rows_used.1);
        }
        for b in boxes.iter().flatten().chain(ee_box.iter()) {
            y0 = y0.min(b[1]);
            y1 = y1.max(b[3] + 1);
        }
        // Each box as the rows it spans and its columns, an empty run where
        // there is none.
        let rows_cols = |b: &Option<[usize; 4]>| match b {
            Some(b) => (b[1], b[3], (b[0] as u16, b[2] as u16)),
            None => (1, 0, NONE),
        };
        let (ee_b, old_b, new_b) = (
            rows_cols(&ee_box),
            rows_cols(&boxes[0]),
            rows_cols(&boxes[1]),
        );
        let cols = |b: &(usize, usize, (u16, u16)), y: usize| {
            if y >= b.0 && y <= b.1 {
                b.2
            } else {
                NONE
            }
        };
        for y in y0..y1 {
            // All MAX_JOINTS of them (those past the arm's stay empty), so
            // that comparing and copying a row takes no call.
            let row_spans: &[Run; MAX_JOINTS] = (&self.spans[y * MAX_JOINTS..(y + 1) * MAX_JOINTS])
                .try_into()
                .expect("a row of spans");
            let new_ee = cols(&ee_b, y);
            let old = &mut rec.rows[y];
            let extra = if relayer {
                [cols(&old_b, y), cols(&new_b, y)]
            } else {
                [NONE, NONE]
            };
            let quiet = new_ee.0 > new_ee.1
                && old.ee.0 > old.ee.1
                && extra[0].0 > extra[0].1
                && extra[1].0 > extra[1].1;
            let special = self.special[y];
            let clear = |hull: (u16, u16)| {
                hull.0 > hull.1 || special.0 > special.1 || hull.1 < special.0 || hull.0 > special.1
            };
            // The same runs as before, on the background alone: the row
            // holds the frame already (most rows of a slow motion).
            if quiet && old.spans == *row_spans && (special.0 > special.1 || clear(old.arm)) {
                continue;
            }
            let (new_arm, solid) = extent(&row_spans[..n]);
            let old_arm = old.arm;
            let hull = (old_arm.0.min(new_arm.0), old_arm.1.max(new_arm.1));
            let line = &mut pixels[y * SIDE..(y + 1) * SIDE];
            // Nothing but the arm on the background in this row, before and
            // after: only the pixels in one silhouette and not the other
            // change.
            if quiet && clear(hull) {
                if solid && old.solid {
                    write_run_change(line, old_arm, new_arm);
                } else {
                    write_changes(line, &old.spans[..n], &row_spans[..n], hull, special);
                }
            } else {
                let layer = &self.layer[y * SIDE..(y + 1) * SIDE];
                for run in [old_arm, old.ee, extra[0], extra[1]] {
                    if run.0 <= run.1 {
                        copy_span(line, layer, run.0 as usize, run.1 as usize);
                    }
                }
                let row = RowCtx {
                    full: &self.full,
                    obstacle: self.obstacle_rows[y],
                    y,
                    special,
                    layer,
                };
                for (link, &run) in self.links[..n].iter().zip(row_spans) {
                    row.draw_link(link, unpack(run), line);
                }
            }
            old.spans = *row_spans;
            old.arm = new_arm;
            old.solid = solid;
            old.ee = new_ee;
        }
        // The rows that may now hold more than the static layer: the arm's
        // and the end-effector marker's (a superset; the rows between that
        // hold nothing are skipped next time at the cost of a compare).
        let mut used = arm_rows;
        if let Some(b) = ee_box {
            used = (used.0.min(b[1]), used.1.max(b[3] + 1));
        }
        rec.rows_used = if used.0 < used.1 { used } else { (0, 0) };

        // The end-effector marker on top, and the truth.
        let mut truth = NO_TRUTH;
        let g = self.goal;
        if g.drawn {
            truth.target_uv_px = g.uv;
            truth.target_whole = g.whole as u32;
        }
        if let Some((c, r, front)) = ee {
            let whole = self
                .full
                .paint_marker(c, r, front, pixel::END_EFFECTOR_BASE, pixels);
            truth.end_effector_uv_px = c;
            truth.end_effector_whole = whole as u32;
            if g.drawn {
                let t = g.uv;
                if (c[0] - t[0]).hypot(c[1] - t[1]) < r + g.r + 1.0 {
                    truth.target_whole = 0;
                }
            }
        }
        rec.key = key;
        rec.truth = truth;
        rec.goal_box = self.goal.bbox;
        truth
    }

    /// Redraws the static layer if the goal moved (or came or went).
    fn set_goal(&mut self, goal_m: Option<Vec3>) {
        let key = goal_m.map(|g| [g.x, g.y, g.z].map(f64::to_bits));
        if key == self.goal.key {
            return;
        }
        let old = self.goal.bbox;
        if let Some(b) = old {
            for y in b[1]..=b[3] {
                let (a, e) = (y * SIDE + b[0], y * SIDE + b[2] + 1);
                self.layer[a..e].copy_from_slice(&self.full.background[a..e]);
            }
        }
        self.goal = Goal {
            key,
            uv: [f64::NAN; 2],
            whole: false,
            r: 0.0,
            drawn: false,
            bbox: None,
        };
        if let Some(g) = goal_m {
            if let Some((c, r, front)) = self.full.marker_at(g) {
                let whole =
                    self.full
                        .paint_marker(c, r, front, pixel::TARGET_BASE, &mut self.layer);
                self.goal = Goal {
                    key,
                    uv: c,
                    whole,
                    r,
                    drawn: true,
                    bbox: marker_box(c, r).filter(|b| b[0] <= b[2] && b[1] <= b[3]),
                };
            }
        }
        self.layer_version += 1;
        self.update_special();
    }

    /// The special columns of every row (the obstacles' box and the goal's).
    fn update_special(&mut self) {
        let ob = self.full.obstacle_box;
        let gb = self.goal.bbox;
        for (y, s) in self.special.iter_mut().enumerate() {
            let mut v = NONE;
            if ob[0] <= ob[2] && y >= ob[1] && y <= ob[3] {
                v = (ob[0] as u16, ob[2] as u16);
            }
            if let Some(b) = gb {
                if y >= b[1] && y <= b[3] {
                    v = (v.0.min(b[0] as u16), v.1.max(b[2] as u16));
                }
            }
            *s = v;
        }
    }
}

/// What drawing a link on one row needs.
#[derive(Clone, Copy)]
struct RowCtx<'a> {
    full: &'a Renderer,
    /// The row's nearest and farthest obstacle depth.
    obstacle: (f32, f32),
    y: usize,
    special: (u16, u16),
    /// The row of the static layer.
    layer: &'a [u8],
}

/// Draws one link's run on row `y` over the static layer: filled outside
/// the row's special columns, pixel by pixel (the goal marker stays in
/// front, an obstacle hides the link where it is nearer) inside them.
impl RowCtx<'_> {
    #[inline]
    fn draw_link(&self, link: &Link, run: (u16, u16), line: &mut [u8]) {
        let RowCtx {
            full,
            obstacle: (omin, omax),
            y,
            special,
            layer,
        } = *self;
        let Some(c) = &link.capsule else { return };
        if run.0 > run.1 {
            return;
        }
        let (x0, x1) = (run.0 as usize, run.1 as usize);
        let (s0, s1) = (special.0 as usize, special.1 as usize);
        if special.0 > special.1 || x1 < s0 || x0 > s1 {
            fill_span(line, x0, x1, pixel::ARM);
            return;
        }
        let (p0, p1) = (x0.max(s0), x1.min(s1));
        if x0 < p0 {
            fill_span(line, x0, p0 - 1, pixel::ARM);
        }
        if p1 < x1 {
            fill_span(line, p1 + 1, x1, pixel::ARM);
        }
        // The link's depth along the run lies between its ends' depths: where
        // every obstacle pixel of the row is farther than the link's far end,
        // or nearer than its near end, the depth test's outcome is known and
        // the run is a byte select (bit for bit the per-pixel test: the margin
        // is far above the rounding of the interpolated depth).
        const MARGIN_M: f64 = 1e-9;
        let (near, far) = (c.da.min(c.db) - c.r_m, c.da.max(c.db) - c.r_m);
        let (line, layer) = (&mut line[p0..=p1], &layer[p0..=p1]);
        if omin as f64 >= far + MARGIN_M {
            // In front of every obstacle: the arm wherever the goal is not.
            for (px, &l) in line.iter_mut().zip(layer) {
                *px = if l < pixel::TARGET_BASE {
                    pixel::ARM
                } else {
                    *px
                };
            }
            return;
        }
        if (omax as f64) < near - MARGIN_M {
            // Behind every obstacle: the arm only on the background.
            for (px, &l) in line.iter_mut().zip(layer) {
                *px = if l == pixel::BACKGROUND {
                    pixel::ARM
                } else {
                    *px
                };
            }
            return;
        }
        let depth_row = &full.obstacle_depth[y * SIDE + p0..=y * SIDE + p1];
        let (t0, k) = c.depth_line(y);
        for (i, (px, &l)) in line.iter_mut().zip(layer).enumerate() {
            if l < pixel::TARGET_BASE && c.visible(t0, k, p0 + i, depth_row[i]) {
                *px = pixel::ARM;
            }
        }
    }
}

/// Link `i`'s runs on `rows` into `spans`.
fn fill_spans(c: &Capsule, rows: (usize, usize), i: usize, spans: &mut [Run]) {
    c.each_span(rows.0, rows.1, |y, run| {
        spans[y * MAX_JOINTS + i] = match run {
            Some((x0, x1)) => pack((x0 as u16, x1 as u16)),
            None => EMPTY,
        };
    });
}

/// Copies `src[x0..=x1]` into `dst`, eight bytes per move.
#[inline]
fn copy_span(dst: &mut [u8], src: &[u8], x0: usize, x1: usize) {
    let (d, s) = (&mut dst[x0..=x1], &src[x0..=x1]);
    let n = d.len();
    if n < 8 {
        if n >= 4 {
            d[..4].copy_from_slice(&s[..4]);
            d[n - 4..].copy_from_slice(&s[n - 4..]);
        } else {
            for (a, b) in d.iter_mut().zip(s) {
                *a = *b;
            }
        }
        return;
    }
    let mut i = 0;
    while i + 8 <= n {
        d[i..i + 8].copy_from_slice(&s[i..i + 8]);
        i += 8;
    }
    d[n - 8..].copy_from_slice(&s[n - 8..]);
}
