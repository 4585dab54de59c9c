//! Cell-centred geometric multigrid for the potential: the full-multigrid
//! first guess, the V-cycle on the correction equation, its smoothers and
//! transfers.

use super::{neighbour_sum, FREE, GOAL, WALL};

/// The full-multigrid starting guess for a problem of cell kinds `kind`:
/// the half-resolution problem (a coarse cell is goal if any child is, wall if
/// at least two children are wall or outside), solved recursively and then by
/// two V-cycles, interpolated bilinearly to this grid.
pub(super) fn fmg_guess(kind: &[u8], w: usize, h: usize) -> Vec<f64> {
    let fixed = |k: u8| if k == GOAL { 1.0 } else { 0.0 };
    let mut out: Vec<f64> = kind.iter().map(|&k| fixed(k)).collect();
    if w <= 16 || h <= 16 {
        return out;
    }
    let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
    let mut ckind = vec![FREE; cw * ch];
    coarse_kinds(kind, w, h, &mut ckind);
    let mut coarse = fmg_guess(&ckind, cw, ch);
    let mut mg = Multigrid::new(cw, ch, &ckind);
    // Two V-cycles per level, as in standard full multigrid: enough to bring
    // each level near its own discretisation error.
    for _ in 0..2 {
        mg.v_cycle(&mut coarse);
    }
    // Interpolate up with the V-cycle's own prolongation, onto the fixed
    // values (free cells start at 0); clip the bilinear overshoot below 0.
    let free: Vec<bool> = kind.iter().map(|&k| k == FREE).collect();
    let mut rows = vec![0.0; ch * w];
    prolong_add(&coarse, cw, ch, &mut out, &free, w, h, &mut rows);
    for (v, &f) in out.iter_mut().zip(&free) {
        *v = if f { v.max(0.0) } else { *v };
    }
    out
}

/// Defines `$name(args)`, which runs `$any(args)` compiled for AVX2 (as
/// `$avx`) where the CPU has it, and as built otherwise. The bodies are
/// plain loops written to vectorise (a select, not a branch per cell); the
/// compiler contracts no multiply-add either way, so both give the same
/// bits.
macro_rules! avx2_twin {
    ($(#[$m:meta])* fn $name:ident / $avx:ident = $any:ident($($arg:ident: $ty:ty),* $(,)?)) => {
        $(#[$m])*
        fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            if avx2() {
                // SAFETY: the CPU has AVX2.
                return unsafe { $avx($($arg),*) };
            }
            $any($($arg),*)
        }

        /// The same loop compiled for AVX2.
        ///
        /// # Safety
        /// The CPU has AVX2.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        unsafe fn $avx($($arg: $ty),*) {
            $any($($arg),*)
        }
    };
}

/// The full-multigrid coarse problem's cell kinds: a coarse cell is goal if
/// any of its four children is, wall if at least two are wall or outside
/// the image, free otherwise. Cells with all four children inside take a
/// path without a branch per child.
fn coarse_kinds(kind: &[u8], w: usize, h: usize, ckind: &mut [u8]) {
    let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
    let of = |goal: bool, walls: u32| {
        if goal {
            GOAL
        } else if walls >= 2 {
            WALL
        } else {
            FREE
        }
    };
    for cy in 0..ch {
        let out = &mut ckind[cy * cw..(cy + 1) * cw];
        let mut first_edge = 0;
        if 2 * cy + 1 < h {
            let r0 = &kind[2 * cy * w..(2 * cy + 1) * w];
            let r1 = &kind[(2 * cy + 1) * w..(2 * cy + 2) * w];
            let pairs = r0.chunks_exact(2).zip(r1.chunks_exact(2));
            for ((o, a), b) in out
                .iter_mut()
                .zip(pairs.clone().map(|p| p.0))
                .zip(pairs.map(|p| p.1))
            {
                let goal = (a[0] == GOAL) | (a[1] == GOAL) | (b[0] == GOAL) | (b[1] == GOAL);
                let walls = u32::from(a[0] == WALL)
                    + u32::from(a[1] == WALL)
                    + u32::from(b[0] == WALL)
                    + u32::from(b[1] == WALL);
                *o = of(goal, walls);
            }
            first_edge = w / 2;
        }
        // Cells with a child outside: the last column of an odd width, and
        // the whole last row of an odd height.
        for (cx, o) in out.iter_mut().enumerate().skip(first_edge) {
            let (mut goal, mut walls) = (false, 0);
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let (x, y) = (2 * cx + dx, 2 * cy + dy);
                if x >= w || y >= h {
                    walls += 1;
                    continue;
                }
                match kind[y * w + x] {
                    GOAL => goal = true,
                    WALL => walls += 1,
                    _ => {}
                }
            }
            *o = of(goal, walls);
        }
    }
}

/// Over-relaxation of the fine-level red–black smoother: 1.15 takes the
/// Fig. 5 camera-1 problem to 1e-3 in 5 V-cycles instead of 6.
const SMOOTH_OMEGA: f64 = 1.15;

/// Smoothing sweeps before and after each coarse-grid correction. One sweep
/// is ~25 % faster on open images but stalled on a 6-px corridor; two converge.
const SMOOTH: usize = 2;

/// Smoothing sweeps on the finest grid before and after the coarse
/// correction. V(1, 2) there was measured: one cycle more (6, not 5) on the
/// Fig. 5 problem, so more work in all.
const FINE_PRE: usize = 2;
const FINE_POST: usize = 2;

/// Coarse-grid corrections per visit below the finest level (1: a V-cycle;
/// 2, a W-cycle, measured no fewer cycles and more time).
const GAMMA: usize = 1;

/// Cell-centred geometric multigrid for the correction equation.
pub(super) struct Multigrid {
    levels: Vec<Level>,
}

struct Level {
    w: usize,
    h: usize,
    /// 1 where the unknown is free at this level.
    free: Vec<bool>,
    /// Correction (empty on the finest level).
    e: Vec<f64>,
    /// Right-hand side (restricted residual, scaled by h²; empty on the
    /// finest level).
    f: Vec<f64>,
    /// Ghost coefficient at the image border: a neighbour outside the image
    /// reads as `ghost · e_i`, which puts the border wall where the fine
    /// level has it (half a fine pixel outside the image) on every level.
    ghost: f64,
    /// Scratch for this level's residual (no allocation per cycle).
    r: Vec<f64>,
}

impl Multigrid {
    pub(super) fn new(w: usize, h: usize, kind: &[u8]) -> Self {
        // The finest level's unknown is ψ itself and its right-hand side
        // is 0: it has no correction or right-hand side of its own.
        let mut levels = vec![Level {
            w,
            h,
            free: kind.iter().map(|&k| k == FREE).collect(),
            e: Vec::new(),
            f: Vec::new(),
            ghost: 0.0,
            r: vec![0.0; w * h],
        }];
        while {
            let l = levels.last().expect("one level");
            l.w > 8 && l.h > 8
        } {
            let fine = levels.last().expect("one level");
            let (cw, ch) = (fine.w.div_ceil(2), fine.h.div_ceil(2));
            // A coarse unknown is free only if all its children are: a coarse
            // cell that holds any Dirichlet cell (wall or goal) must keep a
            // zero correction, or the coarse problem contradicts the fine one.
            // An odd fine side leaves coarse cells with missing children:
            // outside the image, i.e. wall (they stay false).
            let mut free = vec![false; cw * ch];
            let fw = fine.w;
            for cy in 0..fine.h / 2 {
                let r0 = &fine.free[2 * cy * fw..(2 * cy + 1) * fw];
                let r1 = &fine.free[(2 * cy + 1) * fw..(2 * cy + 2) * fw];
                let row = &mut free[cy * cw..cy * cw + fw / 2];
                for ((c, a), b) in row
                    .iter_mut()
                    .zip(r0.chunks_exact(2))
                    .zip(r1.chunks_exact(2))
                {
                    *c = a[0] & a[1] & b[0] & b[1];
                }
            }
            // Cell size at this level, in fine pixels; the wall lies
            // a = 1/2 + 1/(2·size) cells from the first centre, and linear
            // extrapolation through it gives the ghost value e (1 − 1/a).
            let size = (1usize << levels.len()) as f64;
            let a = 0.5 + 0.5 / size;
            levels.push(Level {
                w: cw,
                h: ch,
                free,
                e: vec![0.0; cw * ch],
                f: vec![0.0; cw * ch],
                ghost: 1.0 - 1.0 / a,
                r: vec![0.0; cw * ch],
            });
        }
        Self { levels }
    }

    /// One V-cycle on ψ (fine level): smooth, correct from coarse, smooth.
    pub(super) fn v_cycle(&mut self, psi: &mut [f64]) {
        let (w, h) = (self.levels[0].w, self.levels[0].h);
        // Pre-smooth ψ itself (Dirichlet values are in ψ).
        for _ in 0..FINE_PRE {
            smooth_rb(psi, &self.levels[0].free, None, w, h);
        }
        // Residual of Δψ = 0, restricted to level 1 as the right-hand side.
        // (Computing it straight into the coarse cells, without the array,
        // measured more instructions: each child then branches on the border.)
        if self.levels.len() > 1 {
            let (lo, hi) = self.levels.split_at_mut(1);
            let l0 = &mut lo[0];
            laplacian_into(psi, &l0.free, w, h, &mut l0.r);
            restrict(&l0.r, w, &mut hi[0]);
            self.solve_level(1);
            let (lo, hi) = self.levels.split_at_mut(1);
            let (fine, coarse) = (&mut lo[0], &hi[0]);
            // The fine residual is restricted already: its buffer is scratch now.
            prolong_add(
                &coarse.e,
                coarse.w,
                coarse.h,
                psi,
                &fine.free,
                w,
                h,
                &mut fine.r,
            );
        }
        for _ in 0..FINE_POST {
            smooth_rb(psi, &self.levels[0].free, None, w, h);
        }
    }

    /// Recursively solves `Δ e = -f` at level `k` (e starts at 0).
    fn solve_level(&mut self, k: usize) {
        let (w, h) = (self.levels[k].w, self.levels[k].h);
        self.levels[k].e.iter_mut().for_each(|v| *v = 0.0);
        let coarsest = k + 1 == self.levels.len();
        let sweeps = if coarsest { 60 } else { 2 };
        {
            let l = &mut self.levels[k];
            for _ in 0..sweeps {
                smooth_rb_ghost(&mut l.e, &l.free, &l.f, w, h, l.ghost);
            }
        }
        if coarsest {
            return;
        }
        // GAMMA coarse-grid corrections per visit below the finest level
        // (1: a V-cycle). The coarse correction near walls is weak (a coarse
        // cell with any wall child is held at zero); a second pass (a
        // W-cycle) was measured to take no fewer cycles and more time.
        for _ in 0..GAMMA {
            {
                let (lo, hi) = self.levels.split_at_mut(k + 1);
                let l = &mut lo[k];
                correction_residual(l);
                restrict(&l.r, w, &mut hi[0]);
            }
            self.solve_level(k + 1);
            let (lo, hi) = self.levels.split_at_mut(k + 1);
            let fine = &mut lo[k];
            prolong_add(
                &hi[0].e,
                hi[0].w,
                hi[0].h,
                &mut fine.e,
                &fine.free,
                w,
                h,
                &mut fine.r,
            );
        }
        let fine = &mut self.levels[k];
        for _ in 0..SMOOTH {
            smooth_rb_ghost(&mut fine.e, &fine.free, &fine.f, w, h, fine.ghost);
        }
    }
}

/// Red–black Gauss–Seidel on `Σ nb u − 4u + f = 0` (f = None: f = 0).
/// Interior cells take a path without bounds checks; the hot loop of every
/// solve.
fn smooth_rb(u: &mut [f64], free: &[bool], f: Option<&[f64]>, w: usize, h: usize) {
    for colour in 0..2 {
        for y in 0..h {
            let start = (y + colour) % 2;
            if y == 0 || y + 1 == h || w < 3 {
                for x in (start..w).step_by(2) {
                    let i = y * w + x;
                    if free[i] {
                        let rhs = f.map_or(0.0, |f| f[i]);
                        u[i] = 0.25 * (neighbour_sum(u, w, h, x, y) + rhs);
                    }
                }
                continue;
            }
            let row = y * w;
            // Edge cells of the row.
            for x in [0, w - 1] {
                if (x + y + colour) % 2 == 0 && free[row + x] {
                    let rhs = f.map_or(0.0, |f| f[row + x]);
                    u[row + x] = 0.25 * (neighbour_sum(u, w, h, x, y) + rhs);
                }
            }
            let first = if start == 0 { 2 } else { 1 };
            // Rows above, here and below as slices of one length, so the
            // neighbour reads need no bounds checks of their own.
            let (above, rest) = u.split_at_mut(row);
            let (cur, below) = rest.split_at_mut(w);
            let up = &above[row - w..];
            let down = &below[..w];
            let fr = &free[row..row + w];
            // Every slice here is `w` long and 1 <= x, x + 1 < w: the reads
            // need no checks, which the compiler does not see for x - 1.
            debug_assert!(cur.len() == w && up.len() == w && down.len() == w && fr.len() == w);
            match f {
                None => {
                    let mut x = first;
                    #[cfg(target_arch = "x86_64")]
                    if avx2() {
                        // SAFETY: the CPU has AVX2; the slices are `w` long.
                        x = unsafe { simd::row(cur, up, down, fr, None, first) };
                    }
                    while x + 1 < w {
                        // SAFETY: 1 <= x - 1 < x + 1 < w, the slices' length.
                        unsafe {
                            if *fr.get_unchecked(x) {
                                let gs = 0.25
                                    * (*cur.get_unchecked(x - 1)
                                        + *cur.get_unchecked(x + 1)
                                        + *up.get_unchecked(x)
                                        + *down.get_unchecked(x));
                                let c = cur.get_unchecked_mut(x);
                                *c += SMOOTH_OMEGA * (gs - *c);
                            }
                        }
                        x += 2;
                    }
                }
                Some(f) => {
                    let fr2 = &f[row..row + w];
                    let mut x = first;
                    while x + 1 < w {
                        // SAFETY: as above; `fr2` is `w` long too.
                        unsafe {
                            if *fr.get_unchecked(x) {
                                *cur.get_unchecked_mut(x) = 0.25
                                    * (*cur.get_unchecked(x - 1)
                                        + *cur.get_unchecked(x + 1)
                                        + *up.get_unchecked(x)
                                        + *down.get_unchecked(x)
                                        + *fr2.get_unchecked(x));
                            }
                        }
                        x += 2;
                    }
                }
            }
        }
    }
}

/// Whether the CPU has AVX2 (detected once; `is_x86_feature_detected`
/// caches it).
#[cfg(target_arch = "x86_64")]
#[inline]
pub(super) fn avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

/// The smoothers' interior rows eight cells at a time (the four of one
/// colour in one vector, [`simd::rows8`]), then four (two that update and
/// two of the other colour, which keep the value they were loaded with:
/// this sweep never changes them, and every updating cell reads only them),
/// then the scalar loop. Each lane
/// does the scalar loop's operations in its order, without fused
/// multiply-adds: the results are the scalar loop's, bit for bit (tested).
#[cfg(target_arch = "x86_64")]
mod simd {
    use super::SMOOTH_OMEGA;
    use std::arch::x86_64::*;

    /// The lanes of cells `x..x + 4` that update: lanes 0 and 2, where
    /// `free` says so.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn update_mask(free: &[bool], x: usize) -> __m256d {
        // SAFETY (caller): x + 4 <= free.len().
        let bytes = (free.as_ptr().add(x) as *const u32).read_unaligned();
        let lanes = _mm256_cvtepu8_epi64(_mm_cvtsi32_si128(bytes as i32));
        let free = _mm256_cmpgt_epi64(lanes, _mm256_setzero_si256());
        let colour = _mm256_set_epi64x(0, -1, 0, -1);
        _mm256_castsi256_pd(_mm256_and_si256(free, colour))
    }

    /// A cell's new value from its old one `c` and its neighbour sum: with
    /// no right-hand side over-relaxed Gauss–Seidel, `c + ω (sum/4 − c)`
    /// (`smooth_rb`); with one, plain Gauss–Seidel, `(sum + f)/4`
    /// (`smooth_rb_ghost`). The scalar loops' operations, in their order.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn relaxed(c: __m256d, sum: __m256d, rhs: Option<__m256d>) -> __m256d {
        let quarter = _mm256_set1_pd(0.25);
        match rhs {
            None => {
                let gs = _mm256_mul_pd(quarter, sum);
                _mm256_add_pd(
                    c,
                    _mm256_mul_pd(_mm256_set1_pd(SMOOTH_OMEGA), _mm256_sub_pd(gs, c)),
                )
            }
            Some(f) => _mm256_mul_pd(quarter, _mm256_add_pd(sum, f)),
        }
    }

    /// Bytes 0, 4, 2 and 6 of eight `free` flags, the order [`rows8`]
    /// holds its cells in, as lanes that update.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn update_mask8(free: &[bool], x: usize) -> __m256d {
        // SAFETY (caller): x + 8 <= free.len().
        let bytes = (free.as_ptr().add(x) as *const i64).read_unaligned();
        let picked = _mm_shuffle_epi8(
            _mm_cvtsi64_si128(bytes),
            _mm_setr_epi8(0, 4, 2, 6, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1),
        );
        let lanes = _mm256_cvtepu8_epi64(picked);
        _mm256_castsi256_pd(_mm256_cmpgt_epi64(lanes, _mm256_setzero_si256()))
    }

    /// Eight row cells at a time, `first, first + 2, …` updating: the four
    /// cells that update are gathered into one vector in the order
    /// `x, x + 4, x + 2, x + 6` (an unpack of the two halves), their right
    /// neighbours are the other unpack, their left ones that same vector
    /// turned (and the last cell of the block before), so no lane is
    /// wasted on a cell that keeps its value and no load reads what the
    /// block before has just stored. Each lane still does the scalar loop's
    /// operations in its order. Returns the first cell left over.
    ///
    /// # Safety
    /// AVX2; every slice `w = cur.len()` long; `first >= 1`.
    #[target_feature(enable = "avx2")]
    unsafe fn rows8(
        cur: &mut [f64],
        up: &[f64],
        down: &[f64],
        free: &[bool],
        f: Option<&[f64]>,
        first: usize,
    ) -> usize {
        let w = cur.len();
        let p = cur.as_mut_ptr();
        let mut x = first;
        // A block reads cells x - 1 ..= x + 7.
        if x + 8 > w {
            return x;
        }
        // Lane 0: the cell left of the block.
        let mut before = _mm256_set1_pd(*p.add(x - 1));
        while x + 8 <= w {
            let (c0, c1) = (_mm256_loadu_pd(p.add(x)), _mm256_loadu_pd(p.add(x + 4)));
            // Cells x, x + 4, x + 2, x + 6 and x + 1, x + 5, x + 3, x + 7.
            let c = _mm256_unpacklo_pd(c0, c1);
            let right = _mm256_unpackhi_pd(c0, c1);
            // x + 7, x + 3, x + 1, x + 5; lane 0 is the next block's left.
            let turned = _mm256_permute4x64_pd::<0b01_00_10_11>(right);
            let left = _mm256_blend_pd::<0b0001>(turned, before);
            before = turned;
            let gather = |q: *const f64| {
                _mm256_unpacklo_pd(_mm256_loadu_pd(q.add(x)), _mm256_loadu_pd(q.add(x + 4)))
            };
            let (u, d) = (gather(up.as_ptr()), gather(down.as_ptr()));
            let sum = _mm256_add_pd(_mm256_add_pd(_mm256_add_pd(left, right), u), d);
            let new = relaxed(c, sum, f.map(|f| gather(f.as_ptr())));
            let kept = _mm256_blendv_pd(c, new, update_mask8(free, x));
            _mm256_storeu_pd(p.add(x), _mm256_unpacklo_pd(kept, right));
            _mm256_storeu_pd(p.add(x + 4), _mm256_unpackhi_pd(kept, right));
            x += 8;
        }
        x
    }

    /// The interior loop of a smoother on row cells `first, first + 2, …`;
    /// returns the first cell left for the scalar loop. With `f = None`,
    /// over-relaxed Gauss–Seidel with `f = 0` (`smooth_rb`); with a
    /// right-hand side, plain Gauss–Seidel (`smooth_rb_ghost`).
    ///
    /// # Safety
    /// AVX2; every slice `w = cur.len()` long; `first >= 1`.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn row(
        cur: &mut [f64],
        up: &[f64],
        down: &[f64],
        free: &[bool],
        f: Option<&[f64]>,
        first: usize,
    ) -> usize {
        let w = cur.len();
        let mut x = rows8(cur, up, down, free, f, first);
        let p = cur.as_mut_ptr();
        // A block's reads reach x + 4, which must be < w.
        if x + 5 > w {
            return x;
        }
        // The next block's row cells are read before this block is stored:
        // its left neighbours overlap this block's store, and a load that
        // straddles a store just made stalls (store forwarding fails; a
        // first version was 2.3x slower than the scalar loop).
        let (mut l, mut c, mut r) = (
            _mm256_loadu_pd(p.add(x - 1)),
            _mm256_loadu_pd(p.add(x)),
            _mm256_loadu_pd(p.add(x + 1)),
        );
        loop {
            let more = x + 9 <= w;
            let next = more.then(|| {
                (
                    _mm256_loadu_pd(p.add(x + 3)),
                    _mm256_loadu_pd(p.add(x + 4)),
                    _mm256_loadu_pd(p.add(x + 5)),
                )
            });
            let u = _mm256_loadu_pd(up.as_ptr().add(x));
            let d = _mm256_loadu_pd(down.as_ptr().add(x));
            let sum = _mm256_add_pd(_mm256_add_pd(_mm256_add_pd(l, r), u), d);
            let new = relaxed(c, sum, f.map(|f| _mm256_loadu_pd(f.as_ptr().add(x))));
            _mm256_storeu_pd(p.add(x), _mm256_blendv_pd(c, new, update_mask(free, x)));
            x += 4;
            match next {
                Some(n) => (l, c, r) = n,
                None => return x,
            }
        }
    }
}

/// Neighbours of `(x, y)` that lie outside the image.
#[inline]
fn missing_neighbours(w: usize, h: usize, x: usize, y: usize) -> usize {
    usize::from(x == 0) + usize::from(x + 1 == w) + usize::from(y == 0) + usize::from(y + 1 == h)
}

/// Red–black Gauss–Seidel on `Σ nb e + m·ghost·e − 4e + f = 0`, m the number
/// of neighbours outside the image.
fn smooth_rb_ghost(u: &mut [f64], free: &[bool], f: &[f64], w: usize, h: usize, ghost: f64) {
    let edge = |u: &mut [f64], x: usize, y: usize| {
        let i = y * w + x;
        if free[i] {
            let m = missing_neighbours(w, h, x, y) as f64;
            u[i] = (neighbour_sum(u, w, h, x, y) + f[i]) / (4.0 - m * ghost);
        }
    };
    for colour in 0..2 {
        for y in 0..h {
            let start = (y + colour) % 2;
            if y == 0 || y + 1 == h || w < 3 {
                for x in (start..w).step_by(2) {
                    edge(u, x, y);
                }
                continue;
            }
            let row = y * w;
            if start == 0 {
                edge(u, 0, y);
            }
            if (w - 1 + y + colour).is_multiple_of(2) {
                edge(u, w - 1, y);
            }
            let (above, rest) = u.split_at_mut(row);
            let (cur, below) = rest.split_at_mut(w);
            let (up, down) = (&above[row - w..], &below[..w]);
            let (fr, ff) = (&free[row..row + w], &f[row..row + w]);
            let mut x = if start == 0 { 2 } else { 1 };
            debug_assert!(cur.len() == w && up.len() == w && down.len() == w);
            debug_assert!(fr.len() == w && ff.len() == w);
            #[cfg(target_arch = "x86_64")]
            if avx2() {
                // SAFETY: the CPU has AVX2; the slices are `w` long.
                x = unsafe { simd::row(cur, up, down, fr, Some(ff), x) };
            }
            while x + 1 < w {
                // SAFETY: 1 <= x - 1 < x + 1 < w, every slice's length.
                unsafe {
                    if *fr.get_unchecked(x) {
                        *cur.get_unchecked_mut(x) = 0.25
                            * (*cur.get_unchecked(x - 1)
                                + *cur.get_unchecked(x + 1)
                                + *up.get_unchecked(x)
                                + *down.get_unchecked(x)
                                + *ff.get_unchecked(x));
                    }
                }
                x += 2;
            }
        }
    }
}

/// A coarse level's residual `r = f + Σ nb e − (4 − m·ghost) e` on free
/// cells (m the neighbours outside the image), 0 elsewhere. The border
/// cells cell by cell; the interior rows (m = 0) by [`residual_row`].
fn correction_residual(l: &mut Level) {
    let (w, h) = (l.w, l.h);
    let cell = |l: &Level, x: usize, y: usize| {
        let i = y * w + x;
        if l.free[i] {
            let missing = missing_neighbours(w, h, x, y) as f64;
            l.f[i] + neighbour_sum(&l.e, w, h, x, y) - (4.0 - missing * l.ghost) * l.e[i]
        } else {
            0.0
        }
    };
    for y in 0..h {
        if y == 0 || y + 1 == h || w < 3 {
            for x in 0..w {
                l.r[y * w + x] = cell(l, x, y);
            }
            continue;
        }
        for x in [0, w - 1] {
            l.r[y * w + x] = cell(l, x, y);
        }
        let row = y * w;
        let (e, f, free) = (&l.e, &l.f, &l.free);
        residual_row(
            &mut l.r[row + 1..row + w - 1],
            &free[row + 1..row + w - 1],
            Some(&f[row + 1..row + w - 1]),
            &e[row..row + w],
            &e[row - w + 1..row - 1],
            &e[row + w + 1..row + 2 * w - 1],
        );
    }
}

avx2_twin! {
    /// The interior of one row of a residual: `r[i]` for row cell `i + 1`,
    /// `cur` the whole row. With `f` (a coarse level, [`correction_residual`])
    /// `f + Σ nb − 4e`, the neighbour sum from 0.0 as `neighbour_sum` has it
    /// and `4 − 0·ghost` being 4; without (the fine level, [`laplacian_into`])
    /// `Σ nb − 4u`. Either way the cell-by-cell formula's bits, by a select
    /// rather than a branch per cell, so that it vectorises.
    fn residual_row / residual_row_avx2 = residual_row_any(
        r: &mut [f64],
        free: &[bool],
        f: Option<&[f64]>,
        cur: &[f64],
        up: &[f64],
        down: &[f64],
    )
}

#[inline(always)]
fn residual_row_any(
    r: &mut [f64],
    free: &[bool],
    f: Option<&[f64]>,
    cur: &[f64],
    up: &[f64],
    down: &[f64],
) {
    let cells = r.iter_mut().zip(free).zip(cur.windows(3)).zip(up).zip(down);
    match f {
        Some(f) => {
            for (((((r, &fr), c), &u), &d), &f) in cells.zip(f) {
                let v = f + (0.0 + c[0] + c[2] + u + d) - 4.0 * c[1];
                *r = if fr { v } else { 0.0 };
            }
        }
        None => {
            for ((((r, &fr), c), &u), &d) in cells {
                let v = c[0] + c[2] + u + d - 4.0 * c[1];
                *r = if fr { v } else { 0.0 };
            }
        }
    }
}

/// `r = Σ nb u − 4u` on free cells, 0 elsewhere (outside the image reads 0).
fn laplacian_into(u: &[f64], free: &[bool], w: usize, h: usize, r: &mut [f64]) {
    for y in 0..h {
        let row = y * w;
        if y == 0 || y + 1 == h || w < 3 {
            for x in 0..w {
                let i = row + x;
                r[i] = if free[i] {
                    neighbour_sum(u, w, h, x, y) - 4.0 * u[i]
                } else {
                    0.0
                };
            }
            continue;
        }
        let (up, cur, down) = (&u[row - w..row], &u[row..row + w], &u[row + w..row + 2 * w]);
        let (fr, rr) = (&free[row..row + w], &mut r[row..row + w]);
        for x in [0, w - 1] {
            rr[x] = if fr[x] {
                neighbour_sum(u, w, h, x, y) - 4.0 * cur[x]
            } else {
                0.0
            };
        }
        residual_row(
            &mut rr[1..w - 1],
            &fr[1..w - 1],
            None,
            cur,
            &up[1..w - 1],
            &down[1..w - 1],
        );
    }
}

/// Full weighting of a fine residual onto the coarse right-hand side. The
/// coarse operator has spacing 2, so its `h²` factor is 4: the sum of the
/// four children is the restricted value.
fn restrict(r: &[f64], w: usize, coarse: &mut Level) {
    let cw = coarse.w;
    let h = r.len() / w;
    for cy in 0..coarse.h {
        let (f, free) = (
            &mut coarse.f[cy * cw..(cy + 1) * cw],
            &coarse.free[cy * cw..(cy + 1) * cw],
        );
        // Coarse cells whose four children are all inside: a select, not a
        // branch, so that the row vectorises.
        let mut done = 0;
        if 2 * cy + 1 < h {
            let rows = (
                &r[2 * cy * w..(2 * cy + 1) * w],
                &r[(2 * cy + 1) * w..(2 * cy + 2) * w],
            );
            restrict_row(f, free, rows.0, rows.1);
            done = w / 2;
        }
        // A free coarse cell has all four children inside the image, so
        // the rest (an odd side's last cells) are not free.
        for (i, v) in f.iter_mut().enumerate().skip(done) {
            debug_assert!(!free[i]);
            *v = 0.0;
        }
    }
}

avx2_twin! {
    /// One coarse row of [`restrict`] over the coarse cells with all children
    /// inside: `f = r00 + r01 + r10 + r11` where free, else 0.
    fn restrict_row / restrict_row_avx2 = restrict_row_any(
        f: &mut [f64],
        free: &[bool],
        r0: &[f64],
        r1: &[f64],
    )
}

#[inline(always)]
fn restrict_row_any(f: &mut [f64], free: &[bool], r0: &[f64], r1: &[f64]) {
    let cells = f
        .iter_mut()
        .zip(free)
        .zip(r0.chunks_exact(2))
        .zip(r1.chunks_exact(2));
    for (((f, &fr), a), b) in cells {
        let v = a[0] + a[1] + b[0] + b[1];
        *f = if fr { v } else { 0.0 };
    }
}

/// Adds the bilinearly interpolated coarse correction to free fine cells.
#[allow(clippy::too_many_arguments)]
fn prolong_add(
    e: &[f64],
    cw: usize,
    ch: usize,
    u: &mut [f64],
    free: &[bool],
    w: usize,
    h: usize,
    rows: &mut [f64],
) {
    // Bilinear interpolation is separable: interpolate each coarse row along
    // x once (fine centre x + 0.5 lies at coarse x/2 with weight 3/4 and its
    // neighbour on x's side with 1/4; 0 beyond the edge), then blend two such
    // rows per fine row.
    let rows = &mut rows[..ch * w];
    for cy in 0..ch {
        let src = &e[cy * cw..(cy + 1) * cw];
        let dst = &mut rows[cy * w..(cy + 1) * w];
        interpolate_row(src, dst);
    }
    for y in 0..h {
        let cy = y / 2;
        if cy >= ch {
            continue;
        }
        let ny = if y % 2 == 0 {
            cy.checked_sub(1)
        } else {
            (cy + 1 < ch).then_some(cy + 1)
        };
        let near = &rows[cy * w..(cy + 1) * w];
        let urow = &mut u[y * w..(y + 1) * w];
        let frow = &free[y * w..(y + 1) * w];
        match ny {
            Some(ny) => blend_rows(urow, frow, near, Some(&rows[ny * w..(ny + 1) * w])),
            None => blend_rows(urow, frow, near, None),
        }
    }
}

/// One coarse row interpolated along x onto a fine row: fine cells 2cx and
/// 2cx + 1 of coarse cell cx take `0.75 · src[cx]` plus a quarter of the
/// neighbour on the left and on the right (`+ 0.0` beyond the edge). The
/// edges apart, without a branch per cell.
fn interpolate_row(src: &[f64], dst: &mut [f64]) {
    let (cw, w) = (src.len(), dst.len());
    debug_assert_eq!(cw, w.div_ceil(2));
    let edge = |cx: usize, dst: &mut [f64]| {
        let c = 0.75 * src[cx];
        dst[2 * cx] = c + if cx > 0 { 0.25 * src[cx - 1] } else { 0.0 };
        if let Some(d) = dst.get_mut(2 * cx + 1) {
            *d = c + if cx + 1 < cw { 0.25 * src[cx + 1] } else { 0.0 };
        }
    };
    edge(0, dst);
    if cw < 2 {
        return;
    }
    // Coarse cells 1..cw-1 have both neighbours and both fine cells.
    for (pair, s) in dst[2..2 * (cw - 1)].chunks_exact_mut(2).zip(src.windows(3)) {
        let c = 0.75 * s[1];
        pair[0] = c + 0.25 * s[0];
        pair[1] = c + 0.25 * s[2];
    }
    edge(cw - 1, dst);
}

avx2_twin! {
    /// `u += 0.75 · near + 0.25 · far` (far `None`: 0) on the free cells of a
    /// row, without a branch per cell (a select: a cell that is not free keeps
    /// its value), so that the loop vectorises; where the CPU has AVX2, it is
    /// compiled for it. No fused multiply-adds either way: the same bits.
    fn blend_rows / blend_rows_avx2 = blend_rows_any(
        u: &mut [f64],
        free: &[bool],
        near: &[f64],
        far: Option<&[f64]>,
    )
}

#[inline(always)]
fn blend_rows_any(u: &mut [f64], free: &[bool], near: &[f64], far: Option<&[f64]>) {
    match far {
        Some(far) => {
            for (((u, &f), &n), &r) in u.iter_mut().zip(free).zip(near).zip(far) {
                let v = *u + (0.75 * n + 0.25 * r);
                *u = if f { v } else { *u };
            }
        }
        None => {
            for ((u, &f), &n) in u.iter_mut().zip(free).zip(near) {
                let v = *u + 0.75 * n;
                *u = if f { v } else { *u };
            }
        }
    }
}

/// xorshift64, seeded: values in [0, 1).
#[cfg(test)]
pub(super) fn rng(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod simd_tests {
    use super::*;

    /// The vector rows give the scalar loops' values, bit for bit, for
    /// every row length and start, with walls anywhere.
    #[test]
    fn the_vector_rows_are_the_scalar_rows_bit_for_bit() {
        if !avx2() {
            eprintln!("no AVX2 on this CPU: the scalar loops run, nothing to compare");
            return;
        }
        let mut r = rng(3);
        let mut compared = 0;
        for w in [3, 4, 5, 6, 7, 8, 9, 10, 13, 64, 65, 511, 512] {
            for first in [1, 2] {
                for _ in 0..20 {
                    let mut row: Vec<f64> = (0..w).map(|_| r()).collect();
                    let up: Vec<f64> = (0..w).map(|_| r()).collect();
                    let down: Vec<f64> = (0..w).map(|_| r()).collect();
                    let f: Vec<f64> = (0..w).map(|_| r() - 0.5).collect();
                    let free: Vec<bool> = (0..w).map(|_| r() < 0.8).collect();
                    // Over-relaxed, f = 0.
                    let mut want = row.clone();
                    let mut x = first;
                    while x + 1 < w {
                        if free[x] {
                            let gs = 0.25 * (want[x - 1] + want[x + 1] + up[x] + down[x]);
                            want[x] += SMOOTH_OMEGA * (gs - want[x]);
                        }
                        x += 2;
                    }
                    let mut got = row.clone();
                    // SAFETY: AVX2 checked; all slices are `w` long; first >= 1.
                    let mut x = unsafe { simd::row(&mut got, &up, &down, &free, None, first) };
                    assert_eq!((x - first) % 2, 0);
                    while x + 1 < w {
                        if free[x] {
                            let gs = 0.25 * (got[x - 1] + got[x + 1] + up[x] + down[x]);
                            got[x] += SMOOTH_OMEGA * (gs - got[x]);
                        }
                        x += 2;
                    }
                    assert_eq!(
                        got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        want.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        "sor, w {w}, first {first}"
                    );
                    // Plain, with a right-hand side.
                    let mut want = row.clone();
                    let mut x = first;
                    while x + 1 < w {
                        if free[x] {
                            want[x] = 0.25 * (want[x - 1] + want[x + 1] + up[x] + down[x] + f[x]);
                        }
                        x += 2;
                    }
                    // SAFETY: as above.
                    let mut x = unsafe { simd::row(&mut row, &up, &down, &free, Some(&f), first) };
                    while x + 1 < w {
                        if free[x] {
                            row[x] = 0.25 * (row[x - 1] + row[x + 1] + up[x] + down[x] + f[x]);
                        }
                        x += 2;
                    }
                    assert_eq!(
                        row.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        want.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        "gs, w {w}, first {first}"
                    );
                    compared += 1;
                }
            }
        }
        assert_eq!(compared, 13 * 2 * 20);
    }
}

#[cfg(test)]
mod transfer_tests {
    use super::*;

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    const SIZES: [(usize, usize); 7] = [
        (3, 3),
        (4, 7),
        (17, 16),
        (18, 33),
        (33, 34),
        (64, 64),
        (65, 31),
    ];

    /// The rule cell by cell, as the function stated it before its rows
    /// were split into a branch-free interior and edges.
    #[test]
    fn coarse_kinds_follow_the_child_rule() {
        let mut r = rng(11);
        for (w, h) in SIZES {
            for _ in 0..10 {
                let kind: Vec<u8> = (0..w * h)
                    .map(|_| match r() {
                        x if x < 0.3 => WALL,
                        x if x < 0.35 => GOAL,
                        _ => FREE,
                    })
                    .collect();
                let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
                let mut got = vec![9; cw * ch];
                coarse_kinds(&kind, w, h, &mut got);
                for cy in 0..ch {
                    for cx in 0..cw {
                        let (mut goal, mut walls) = (false, 0);
                        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                            let (x, y) = (2 * cx + dx, 2 * cy + dy);
                            if x >= w || y >= h {
                                walls += 1;
                            } else if kind[y * w + x] == GOAL {
                                goal = true;
                            } else if kind[y * w + x] == WALL {
                                walls += 1;
                            }
                        }
                        let want = if goal {
                            GOAL
                        } else if walls >= 2 {
                            WALL
                        } else {
                            FREE
                        };
                        assert_eq!(got[cy * cw + cx], want, "{w}x{h} at ({cx}, {cy})");
                    }
                }
            }
        }
    }

    /// A coarse unknown is free only if its four children are all inside
    /// and free, on every level.
    #[test]
    fn coarse_unknowns_are_free_where_all_children_are() {
        let mut r = rng(21);
        for (w, h) in SIZES {
            let kind: Vec<u8> = (0..w * h)
                .map(|_| if r() < 0.1 { WALL } else { FREE })
                .collect();
            let mg = Multigrid::new(w, h, &kind);
            for pair in mg.levels.windows(2) {
                let (fine, coarse) = (&pair[0], &pair[1]);
                for cy in 0..coarse.h {
                    for cx in 0..coarse.w {
                        let child = |dx: usize, dy: usize| {
                            let (x, y) = (2 * cx + dx, 2 * cy + dy);
                            x < fine.w && y < fine.h && fine.free[y * fine.w + x]
                        };
                        let want = child(0, 0) && child(1, 0) && child(0, 1) && child(1, 1);
                        assert_eq!(coarse.free[cy * coarse.w + cx], want, "{w}x{h}");
                    }
                }
            }
        }
    }

    /// Bilinear prolongation and the fine residual, against the per-cell
    /// formulas with a branch per cell, bit for bit.
    #[test]
    fn prolongation_and_residual_are_the_per_cell_formulas_bit_for_bit() {
        let mut r = rng(5);
        for (w, h) in SIZES {
            let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
            for _ in 0..10 {
                let e: Vec<f64> = (0..cw * ch).map(|_| r() - 0.5).collect();
                let u0: Vec<f64> = (0..w * h).map(|_| r()).collect();
                let free: Vec<bool> = (0..w * h).map(|_| r() < 0.8).collect();

                let mut got = u0.clone();
                let mut rows = vec![0.0; ch * w];
                prolong_add(&e, cw, ch, &mut got, &free, w, h, &mut rows);
                let mut want = u0.clone();
                let ex = |cx: isize, cy: usize| -> f64 {
                    if cx < 0 || cx as usize >= cw {
                        0.0
                    } else {
                        e[cy * cw + cx as usize]
                    }
                };
                for y in 0..h {
                    let cy = y / 2;
                    for x in 0..w {
                        if !free[y * w + x] {
                            continue;
                        }
                        let cx = (x / 2) as isize;
                        let side = if x % 2 == 0 { cx - 1 } else { cx + 1 };
                        let row = |cy: usize| 0.75 * ex(cx, cy) + 0.25 * ex(side, cy);
                        let (near, far) = (row(cy), {
                            let ny = if y % 2 == 0 {
                                cy.checked_sub(1)
                            } else {
                                (cy + 1 < ch).then_some(cy + 1)
                            };
                            ny.map(row)
                        });
                        // The edge rows of the old code added 0.0 for the
                        // missing neighbour: 0.75 c + 0.0.
                        let near = if side < 0 || side as usize >= cw {
                            0.75 * ex(cx, cy) + 0.0
                        } else {
                            near
                        };
                        let far = far.map(|_| {
                            let ny = if y % 2 == 0 { cy - 1 } else { cy + 1 };
                            if side < 0 || side as usize >= cw {
                                0.75 * ex(cx, ny) + 0.0
                            } else {
                                0.75 * ex(cx, ny) + 0.25 * ex(side, ny)
                            }
                        });
                        want[y * w + x] += match far {
                            Some(f) => 0.75 * near + 0.25 * f,
                            None => 0.75 * near,
                        };
                    }
                }
                assert_eq!(bits(&got), bits(&want), "prolong {w}x{h}");

                let mut got = vec![7.0; w * h];
                laplacian_into(&u0, &free, w, h, &mut got);
                let want: Vec<f64> = (0..w * h)
                    .map(|i| {
                        let (x, y) = (i % w, i / w);
                        if free[i] {
                            neighbour_sum(&u0, w, h, x, y) - 4.0 * u0[i]
                        } else {
                            0.0
                        }
                    })
                    .collect();
                assert_eq!(bits(&got), bits(&want), "laplacian {w}x{h}");

                let ghost = -0.4;
                let mut l = Level {
                    w,
                    h,
                    free: free.clone(),
                    e: u0.iter().map(|v| v - 0.5).collect(),
                    f: (0..w * h).map(|_| r() - 0.5).collect(),
                    ghost,
                    r: vec![7.0; w * h],
                };
                correction_residual(&mut l);
                let want: Vec<f64> = (0..w * h)
                    .map(|i| {
                        let (x, y) = (i % w, i / w);
                        if free[i] {
                            let m = missing_neighbours(w, h, x, y) as f64;
                            l.f[i] + neighbour_sum(&l.e, w, h, x, y) - (4.0 - m * ghost) * l.e[i]
                        } else {
                            0.0
                        }
                    })
                    .collect();
                assert_eq!(bits(&l.r), bits(&want), "correction residual {w}x{h}");
            }
        }
    }
}
