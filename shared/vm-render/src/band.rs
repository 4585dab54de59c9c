//! Band rendering: a frame drawn into a buffer that still holds an earlier
//! frame, touching only what differs.
//!
//! A frame is three layers: the static one (the obstacles and the goal
//! marker, which move only when the goal does), the arm's silhouette over
//! it, and the end-effector marker on top. Per buffer a record keeps each
//! link's run on each row drawn there last (link by link, so that a link's
//! unchanged rows are passed over four at a time), and the end-effector
//! marker's box. The next frame in that buffer then writes:
//!
//! - the rows of a marker box (old or new, and the goal's where it moved)
//!   and those where a link's run reaches into an obstacle's or the goal's
//!   columns: the row's old drawing restored from the static layer and the
//!   new one drawn, with the depth tests of [`Renderer::render`] (only the
//!   rows of links whose column bound meets those columns are looked at);
//! - everywhere else, link by link, the rows where the link's run changed
//!   (between two cycles the arm moves a pixel or so): the pixels at the
//!   run's ends that it newly covers or no longer covers, the latter
//!   drawn again where another link's new run covers them. A link whose
//!   image did not move since the buffer was drawn is passed over.
//!
//! A link whose ends did not move keeps its spans from the last frame, and
//! a buffer that already holds the frame asked for is not touched at all.
//! The result is bit for bit [`Renderer::render`]'s (`tests/band.rs`: long
//! random paths, with jumps, goal changes, restarts and buffers in any
//! order).
//!
//! Link by link, rather than row by row over the silhouette's extent (its
//! runs, whether they are one, 512-bit masks where not): a changed row then
//! costs a few compares and stores a link, and rows where a link did not
//! change cost one compare for it. On `render_bench`'s moving path that is
//! 177,000 / 166,000 / 127,000 instructions a frame (cameras 1 / 2 / 3,
//! callgrind) down to 119,000 / 129,000 / 117,000, and with the column
//! bound to 93,700 / 102,700 / 106,300. The links' runs, four rows at a
//! time with AVX where the CPU has it ([`Capsule::fill_runs`]), take that
//! to 67,900 / 75,800 / 81,800, and the runs kept link by link rather than
//! row by row to 63,200 / 71,200 / 80,000 (61,800 / 69,700 / 78,300 once
//! the unused four-lane `each_span` was gone; 58,900 / 66,300 / 75,700
//! with the AVX markers). A link's rows compared sixteen at a time into a
//! mask of those that changed take that to 52,600 / 59,100 / 66,500, and
//! a clear that draws again only the links whose rows and columns meet
//! the cleared link's to 48,200 / 55,800 / 58,400 (48,800 / 56,400 /
//! 57,700 with short spans as masked stores, which mispredict less, and
//! the special rows tested by the near links' own runs).

use crate::{fill_span, marker_box, Capsule, Renderer, EMPTY_RUN, NO_TRUTH, SIDE};
use vm_cell::MAX_JOINTS;
use vm_msgs::{pixel, FrameTruth};
use vm_world::Vec3;

/// An empty run.
const NONE: (u16, u16) = (u16::MAX, 0);

/// A run `x0..=x1` packed as [`crate::pack_run`] packs it.
type Run = u32;

/// The empty run, [`NONE`] packed.
const EMPTY: Run = EMPTY_RUN;

#[inline]
fn unpack(r: Run) -> (u16, u16) {
    (r as u16, (r >> 16) as u16)
}

/// Whether column runs `a` and `b` (either may be empty) share a column.
#[inline]
fn meets(a: (u16, u16), b: (u16, u16)) -> bool {
    a.0 <= a.1 && b.0 <= b.1 && a.0 <= b.1 && b.0 <= a.1
}

/// The rows `.0...1` that hold both row ranges (either may be empty).
#[inline]
fn rows_union(a: (usize, usize), b: (usize, usize)) -> (usize, usize) {
    match (a.0 < a.1, b.0 < b.1) {
        (true, true) => (a.0.min(b.0), a.1.max(b.1)),
        (true, false) => a,
        (false, _) => b,
    }
}

/// Runs kept link by link: link `i`'s run on row `y` at `[i][y]`, so that a
/// link's rows are side by side and compare as plain memory.
type Runs = Box<[[Run; SIDE]; MAX_JOINTS]>;

/// Every run empty.
fn no_runs() -> Runs {
    vec![[EMPTY; SIDE]; MAX_JOINTS]
        .into_boxed_slice()
        .try_into()
        .unwrap_or_else(|_| unreachable!("MAX_JOINTS rows of runs"))
}

/// The first `n` links' runs on row `y` of `runs`.
#[inline]
fn row_of(runs: &Runs, y: usize, n: usize) -> impl Iterator<Item = Run> + '_ {
    runs[..n].iter().map(move |link| link[y])
}

// The links' masks below (`others`) are bytes.
const _: () = assert!(MAX_JOINTS <= 8);

/// Rows compared at a time by [`changed_rows`].
const CHUNK: usize = 16;

/// Bit `l` set where `a[l]` and `b[l]` differ (at most [`CHUNK`] runs,
/// of one length): a whole chunk compared at once (four SSE2 compares on
/// x86-64, which every x86-64 CPU has, so it inlines where a run-time AVX
/// dispatch could not), a shorter last one run by run.
#[inline]
fn changed_rows(a: &[Run], b: &[Run]) -> u32 {
    match (<&[Run; CHUNK]>::try_from(a), <&[Run; CHUNK]>::try_from(b)) {
        (Ok(a), Ok(b)) => (0..CHUNK).fold(0, |m, l| m | ((a[l] != b[l]) as u32) << l),
        _ => (a.iter().zip(b).enumerate()).fold(0, |m, (l, (x, y))| m | ((x != y) as u32) << l),
    }
}

/// The first and last column the runs cover (empty if none).
#[inline]
fn extent(runs: impl Iterator<Item = Run>) -> (u16, u16) {
    // An empty run is (u16::MAX, 0): min and max pass over it.
    runs.fold(NONE, |(lo, hi), r| {
        let (x0, x1) = unpack(r);
        (lo.min(x0), hi.max(x1))
    })
}

/// Writes, on a row with nothing but the arm on the background outside
/// the static layer's special columns, one link's change from run `old` to
/// run `new`: the arm where it newly covers, the background where it no
/// longer does, except where another link's new run covers (links overlap
/// at the joints), which `others` draws again (given the cleared columns
/// `x0..=x1`, it fills every other link's new run there).
///
/// Done for every link whose run changed, in any order, this leaves the
/// row as the new silhouette: a pixel some new run covers is the arm (it
/// was and no clear touched it, or it was drawn, or drawn again after a
/// clear), one that only old runs covered the background (the clear of a
/// link that covered it), and the rest is not touched. Only the pixels at
/// a moving run's ends are written, a few stores a link.
#[inline]
fn write_link_change(
    line: &mut [u8],
    old: (u16, u16),
    new: (u16, u16),
    others: impl Fn(&mut [u8], usize, usize),
) {
    let (o0, o1, n0, n1) = (
        old.0 as usize,
        old.1 as usize,
        new.0 as usize,
        new.1 as usize,
    );
    // The background on `x0..=x1`, and the arm again where another link's
    // new run covers it.
    let clear = |line: &mut [u8], x0: usize, x1: usize| {
        fill_span(line, x0, x1, pixel::BACKGROUND);
        others(line, x0, x1);
    };
    if o0 > o1 || n0 > n1 || o1 < n0 || n1 < o0 {
        // Disjoint, or one empty: the one cleared, the other drawn.
        if o0 <= o1 {
            clear(line, o0, o1);
        }
        if n0 <= n1 {
            fill_span(line, n0, n1, pixel::ARM);
        }
        return;
    }
    // Overlapping: each end moved in or out.
    if n0 < o0 {
        fill_span(line, n0, o0 - 1, pixel::ARM);
    } else if o0 < n0 {
        clear(line, o0, n0 - 1);
    }
    if n1 > o1 {
        fill_span(line, o1 + 1, n1, pixel::ARM);
    } else if o1 > n1 {
        clear(line, n1 + 1, o1);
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
    /// The goal marker's box in the static layer the buffer was drawn on.
    goal_box: Option<[usize; 4]>,
    /// The end-effector marker's box drawn in it.
    ee_box: Option<[usize; 4]>,
    /// Per link, the rows `.0...1` where its runs in `rows` may be
    /// non-empty.
    link_rows: [(usize, usize); MAX_JOINTS],
    /// Per link, columns that hold all its runs in `rows` (a bound).
    link_cols: [(u16, u16); MAX_JOINTS],
    /// Each link's run on each row drawn in the buffer.
    rows: Runs,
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
    /// Columns `.0..=.1` that hold all of them (a bound; empty for none).
    cols: (u16, u16),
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
    /// The rows `.0...1` outside which `special` is empty, and the columns
    /// its rows span together.
    special_rows: (usize, usize),
    special_cols: (u16, u16),
    /// Per row, the nearest and farthest obstacle depth seen in it
    /// (`(inf, -inf)` where none is).
    obstacle_rows: Vec<(f32, f32)>,
    links: Vec<Link>,
    /// Each link's run on each row in the current frame.
    spans: Runs,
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
            special_rows: (0, 0),
            special_cols: NONE,
            links: (0..MAX_JOINTS)
                .map(|_| Link {
                    key: [u64::MAX; 6],
                    generation: 0,
                    capsule: None,
                    rows: (0, 0),
                    cols: NONE,
                })
                .collect(),
            spans: no_runs(),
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
                    goal_box: None,
                    ee_box: None,
                    link_rows: [(0, 0); MAX_JOINTS],
                    link_cols: [NONE; MAX_JOINTS],
                    rows: no_runs(),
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
        for i in 0..n {
            let r = full.arm.spec().joints[i].link_radius_m;
            let (a, b) = (pts[i], pts[i + 1]);
            let k = [a.x, a.y, a.z, b.x, b.y, b.z].map(f64::to_bits);
            let link = &mut self.links[i];
            if link.key != k {
                link.key = k;
                link.generation = link.generation.wrapping_add(1);
                let was = link.rows;
                link.capsule = full.capsule(a, b, r);
                link.rows = (0, 0);
                link.cols = link.capsule.as_ref().map_or(NONE, columns_bound);
                if let Some(c) = &link.capsule {
                    if c.y_lo <= c.y_hi {
                        link.rows = (c.y_lo, c.y_hi + 1);
                    }
                    c.fill_runs(link.rows, &mut self.spans[i]);
                }
                // The old rows the new ones do not cover (those they do
                // were all written).
                let now = link.rows;
                for y in (was.0..was.1.min(now.0)).chain(was.0.max(now.1)..was.1) {
                    self.spans[i][y] = EMPTY;
                }
            }
            key.links[i] = link.generation;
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
        let Self {
            full,
            layer,
            special,
            special_rows,
            special_cols,
            obstacle_rows,
            links,
            spans,
            records,
            ..
        } = self;
        let rec = &mut records[ri];
        if rec.valid && rec.key == key {
            return rec.truth;
        }
        let was_valid = rec.valid;
        if !rec.valid {
            pixels.copy_from_slice(layer);
            self.fresh_buffers += 1;
            rec.rows.iter_mut().for_each(|link| link.fill(EMPTY));
            rec.link_rows = [(0, 0); MAX_JOINTS];
            rec.link_cols = [NONE; MAX_JOINTS];
            rec.ee_box = None;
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
        // Each box as the rows it spans and its columns, an empty run where
        // there is none.
        let rows_cols = |b: &Option<[usize; 4]>| match b {
            Some(b) => (b[1], b[3], (b[0] as u16, b[2] as u16)),
            None => (1, 0, NONE),
        };
        let restore = [
            rows_cols(&rec.ee_box),
            rows_cols(&boxes[0]),
            rows_cols(&boxes[1]),
        ];
        let cols = |b: &(usize, usize, (u16, u16)), y: usize| {
            if y >= b.0 && y <= b.1 {
                b.2
            } else {
                NONE
            }
        };
        // A row drawn again from the static layer with the depth tests of
        // [`Renderer::render`]: the old drawing restored (the arm's extent,
        // the old end-effector marker's box, the goal boxes that changed),
        // the new one drawn. Its record then holds the new runs, which the
        // links' pass below finds unchanged.
        let redraw = |y: usize, drawn: &mut Runs, pixels: &mut [u8]| {
            let line = &mut pixels[y * SIDE..(y + 1) * SIDE];
            let layer = &layer[y * SIDE..(y + 1) * SIDE];
            for run in [
                extent(row_of(drawn, y, n)),
                cols(&restore[0], y),
                cols(&restore[1], y),
                cols(&restore[2], y),
            ] {
                if run.0 <= run.1 {
                    copy_span(line, layer, run.0 as usize, run.1 as usize);
                }
            }
            let ctx = RowCtx {
                full,
                obstacle: obstacle_rows[y],
                y,
                special: special[y],
                layer,
            };
            for (i, (link, run)) in links[..n].iter().zip(row_of(spans, y, n)).enumerate() {
                ctx.draw_link(link, unpack(run), line);
                drawn[i][y] = run;
            }
        };
        // The links whose image moved since this buffer was drawn.
        let moved = (0..n).fold(0u32, |m, i| {
            m | (((!was_valid || rec.key.links[i] != links[i].generation) as u32) << i)
        });
        // The rows of a marker box, old or new, and of the goal boxes that
        // changed: drawn again whole.
        let mut noisy = (SIDE, 0usize);
        for b in boxes
            .iter()
            .flatten()
            .chain(ee_box.iter())
            .chain(rec.ee_box.iter())
        {
            noisy = (noisy.0.min(b[1]), noisy.1.max(b[3] + 1));
        }
        for y in noisy.0..noisy.1.min(SIDE) {
            redraw(y, &mut rec.rows, pixels);
        }
        // The rows where a link's run, old or new, reaches into the static
        // layer's special columns: drawn again whole, with the depth tests.
        // Only links whose columns, old or new, meet those can: the rows
        // of those links.
        let (mut near, mut near_links) = ((0, 0), 0u8);
        for (i, link) in links[..n].iter().enumerate() {
            let (oc, nc) = (rec.link_cols[i], link.cols);
            if meets((oc.0.min(nc.0), oc.1.max(nc.1)), *special_cols) {
                near = rows_union(near, rows_union(rec.link_rows[i], link.rows));
                near_links |= 1 << i;
            }
        }
        let ys = special_rows.0.max(near.0)..special_rows.1.min(near.1);
        for (y, &cols) in ys.clone().zip(special.get(ys).unwrap_or_default()) {
            if y >= noisy.0 && y < noisy.1 {
                continue;
            }
            // Even with the same runs: a link's depth may have changed, and
            // with it what an obstacle hides. (The other links' runs cannot
            // meet the special columns.)
            let mut m = near_links;
            let mut reaches = false;
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                reaches |= meets(unpack(rec.rows[i][y]), cols) || meets(unpack(spans[i][y]), cols);
            }
            if reaches {
                redraw(y, &mut rec.rows, pixels);
            }
        }
        // Per link, the other links whose new runs can meet its old ones
        // (rows and columns both meet): the only ones a clear of its old
        // pixels must draw again.
        let mut others = [0u8; MAX_JOINTS];
        for (i, o) in others[..n].iter_mut().enumerate() {
            let (rows, cols) = (rec.link_rows[i], rec.link_cols[i]);
            for (j, l) in links[..n].iter().enumerate() {
                let rows_meet = rows.0.max(l.rows.0) < rows.1.min(l.rows.1);
                if j != i && rows_meet && meets(cols, l.cols) {
                    *o |= 1 << j;
                }
            }
        }
        // Everywhere else a row holds the arm on the background alone:
        // link by link, the rows where its run changed, by the ends that
        // moved. A link whose image did not move since this buffer was
        // drawn is passed over whole. The rows are compared sixteen at a
        // time, and only those that changed are visited.
        for (i, link) in links[..n].iter().enumerate() {
            if moved & 1 << i == 0 {
                continue;
            }
            let (y0, y1) = rows_union(rec.link_rows[i], link.rows);
            let new = &spans[i][y0..y1];
            let old = &mut rec.rows[i][y0..y1];
            let mask = others[i];
            let mut base = 0;
            while base < new.len() {
                let end = (base + CHUNK).min(new.len());
                let mut m = changed_rows(&old[base..end], &new[base..end]);
                if m == 0 {
                    base = end;
                    continue;
                }
                while m != 0 {
                    let k = base + m.trailing_zeros() as usize;
                    m &= m - 1;
                    let y = y0 + k;
                    let line = &mut pixels[y * SIDE..(y + 1) * SIDE];
                    let redraw_others = |line: &mut [u8], x0: usize, x1: usize| {
                        let mut o = mask;
                        while o != 0 {
                            let j = o.trailing_zeros() as usize;
                            o &= o - 1;
                            let (a, b) = unpack(spans[j][y]);
                            let (p0, p1) = ((a as usize).max(x0), (b as usize).min(x1));
                            if p0 <= p1 {
                                fill_span(line, p0, p1, pixel::ARM);
                            }
                        }
                    };
                    write_link_change(line, unpack(old[k]), unpack(new[k]), redraw_others);
                }
                old[base..end].copy_from_slice(&new[base..end]);
                base = end;
            }
            rec.link_rows[i] = link.rows;
            rec.link_cols[i] = link.cols;
        }
        rec.ee_box = ee_box;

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
        let lo = self.special.iter().position(|s| s.0 <= s.1);
        let hi = self.special.iter().rposition(|s| s.0 <= s.1);
        self.special_rows = match (lo, hi) {
            (Some(lo), Some(hi)) => (lo, hi + 1),
            _ => (0, 0),
        };
        self.special_cols = self
            .special
            .iter()
            .fold(NONE, |(lo, hi), &(a, b)| (lo.min(a), hi.max(b)));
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

/// Columns that hold every run of capsule `c`: its ends' columns widened
/// by its radius and a pixel, clipped to the image (a bound, never less
/// than the runs).
fn columns_bound(c: &Capsule) -> (u16, u16) {
    let lo = c.pa[0].min(c.pb[0]) - c.r - 1.0;
    let hi = c.pa[0].max(c.pb[0]) + c.r + 1.0;
    if lo.is_nan() || hi.is_nan() || lo > hi {
        return (0, SIDE as u16 - 1);
    }
    if hi < 0.0 || lo > (SIDE - 1) as f64 {
        return NONE;
    }
    (lo.max(0.0) as u16, hi.min((SIDE - 1) as f64) as u16)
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
