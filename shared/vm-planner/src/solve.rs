//! The harmonic potential and its solvers.

use crate::Mask;

/// Cell kinds.
const FREE: u8 = 0;
const WALL: u8 = 1;
const GOAL: u8 = 2;

/// A planning problem: where the obstacles are and where the goal is.
#[derive(Clone, Debug)]
pub struct Problem {
    mask: Mask,
    goal_px: [f64; 2],
    kind: Vec<u8>,
}

/// Why a problem could not be set up or solved.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SolveError {
    /// The goal is outside the image or inside an obstacle.
    #[error("goal ({x:.1}, {y:.1}) px is outside the image or inside an obstacle")]
    GoalBlocked {
        /// Goal u, px.
        x: f64,
        /// Goal v, px.
        y: f64,
    },
    /// The solver did not reach the tolerance.
    #[error("{solver:?} did not converge in {iterations} iterations (relative residual {residual:.2e}, wanted {tolerance:.0e})")]
    NotConverged {
        /// Which solver.
        solver: Solver,
        /// Iterations (sweeps or cycles) run.
        iterations: usize,
        /// Residual reached.
        residual: f64,
        /// Residual wanted.
        tolerance: f64,
    },
}

impl Problem {
    /// Obstacles from `mask`, the goal at pixel coordinates `goal_px`. The
    /// goal is the disc of radius 1.5 px around it (so a goal between pixel
    /// centres still holds some cells); the image border is a wall.
    pub fn new(mask: Mask, goal_px: [f64; 2]) -> Result<Self, SolveError> {
        let (w, h) = (mask.width(), mask.height());
        let blocked = SolveError::GoalBlocked {
            x: goal_px[0],
            y: goal_px[1],
        };
        if !(goal_px[0] >= 0.0
            && goal_px[1] >= 0.0
            && goal_px[0] < w as f64
            && goal_px[1] < h as f64)
        {
            return Err(blocked);
        }
        if mask.get(goal_px[0] as usize, goal_px[1] as usize) {
            return Err(blocked);
        }
        let mut kind = vec![FREE; w * h];
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if mask.get(x, y) {
                    kind[i] = WALL;
                } else {
                    let (dx, dy) = (x as f64 + 0.5 - goal_px[0], y as f64 + 0.5 - goal_px[1]);
                    if dx * dx + dy * dy <= 1.5 * 1.5 {
                        kind[i] = GOAL;
                    }
                }
            }
        }
        kind[goal_px[1] as usize * w + goal_px[0] as usize] = GOAL;
        Ok(Self {
            mask,
            goal_px,
            kind,
        })
    }

    /// The obstacle mask.
    pub fn mask(&self) -> &Mask {
        &self.mask
    }

    /// The goal, px.
    pub fn goal_px(&self) -> [f64; 2] {
        self.goal_px
    }

    /// The cell kinds, row-major: 0 free, 1 wall (obstacle), 2 goal. For
    /// exporting the problem to other solvers.
    pub fn kind_grid(&self) -> &[u8] {
        &self.kind
    }
}

/// Which solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Solver {
    /// The paper's Eq. (27): lexicographic Gauss–Seidel sweeps.
    GaussSeidel,
    /// Red–black successive over-relaxation with the optimal
    /// `ω = 2 / (1 + sin(π / (N + 1)))`, N the larger grid side.
    Sor,
    /// Geometric multigrid V-cycles (red–black Gauss–Seidel smoothing,
    /// 2 + 2 sweeps, full-weighting restriction, bilinear prolongation).
    Multigrid,
    /// Full multigrid: the problem is first solved loosely on each coarser
    /// grid, coarsest first, and each solution interpolated up as the next
    /// grid's starting guess; then V-cycles as [`Solver::Multigrid`]. The
    /// finest grid starts near its discretisation error instead of from zero.
    FullMultigrid,
}

/// When to stop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveParams {
    /// Stop when every free cell satisfies `|mean of neighbours − ψ| ≤
    /// relative_tolerance · ψ` (the residual relative to the local value).
    pub relative_tolerance: f64,
    /// Give up after this many sweeps (Gauss–Seidel, SOR) or V-cycles.
    pub max_iterations: usize,
    /// Check the residual every this many iterations (it costs a sweep).
    pub check_every: usize,
    /// Where the path will start, px. When set, the residual is checked only
    /// on cells with ψ ≥ ψ(start) / 10: ψ rises along the descent, so the
    /// path never visits the rest, and the image corners far from the goal
    /// no longer set the solve time. `None` checks every cell.
    pub start_px: Option<[f64; 2]>,
}

impl Default for SolveParams {
    fn default() -> Self {
        Self {
            relative_tolerance: 1e-6,
            max_iterations: 200_000,
            check_every: 1,
            start_px: None,
        }
    }
}

/// What a solve did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveStats {
    /// Sweeps (Gauss–Seidel, SOR) or V-cycles (multigrid).
    pub iterations: usize,
    /// Final relative residual.
    pub residual: f64,
}

/// The solved field ψ = 1 − Φ on the pixel grid (cell centres at
/// `(x + 0.5, y + 0.5)`): 1 at the goal, 0 on obstacles and beyond the
/// image border, harmonic in between.
#[derive(Clone, Debug)]
pub struct Potential {
    pub(crate) width: usize,
    pub(crate) height: usize,
    pub(crate) psi: Vec<f64>,
    pub(crate) goal_px: [f64; 2],
    pub(crate) kind: Vec<u8>,
}

impl Potential {
    /// Grid width.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Grid height.
    pub fn height(&self) -> usize {
        self.height
    }

    /// ψ at cell `(x, y)`.
    pub fn at(&self, x: usize, y: usize) -> f64 {
        self.psi[y * self.width + x]
    }

    /// The paper's Φ = 1 − ψ at cell `(x, y)` (for figures).
    pub fn phi_at(&self, x: usize, y: usize) -> f64 {
        1.0 - self.at(x, y)
    }

    /// The largest absolute difference to another potential on the same grid.
    pub fn max_abs_diff(&self, other: &Potential) -> f64 {
        self.psi
            .iter()
            .zip(&other.psi)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    /// Whether cell `(x, y)` is an obstacle (or outside).
    pub fn is_wall(&self, x: usize, y: usize) -> bool {
        x >= self.width || y >= self.height || self.kind[y * self.width + x] == WALL
    }

    /// Whether cell `(x, y)` belongs to the goal.
    pub fn is_goal(&self, x: usize, y: usize) -> bool {
        x < self.width && y < self.height && self.kind[y * self.width + x] == GOAL
    }
}

/// Solves the potential of `problem` with `solver`.
pub fn solve(
    problem: &Problem,
    solver: Solver,
    params: &SolveParams,
) -> Result<(Potential, SolveStats), SolveError> {
    let (w, h) = (problem.mask.width(), problem.mask.height());
    let kind = problem.kind.clone();
    let mut psi: Vec<f64> = if solver == Solver::FullMultigrid {
        fmg_guess(&kind, w, h)
    } else {
        kind.iter()
            .map(|&k| if k == GOAL { 1.0 } else { 0.0 })
            .collect()
    };
    let check = params.check_every.max(1);
    let mut iterations = 0;
    let mut residual = f64::INFINITY;
    let omega = 2.0 / (1.0 + (std::f64::consts::PI / (w.max(h) as f64 + 1.0)).sin());
    let mut mg = matches!(solver, Solver::Multigrid | Solver::FullMultigrid)
        .then(|| Multigrid::new(w, h, &kind));
    while iterations < params.max_iterations {
        match solver {
            Solver::GaussSeidel => sweep_lexicographic(&mut psi, &kind, w, h),
            Solver::Sor => {
                sweep_red_black(&mut psi, &kind, w, h, omega, 0);
                sweep_red_black(&mut psi, &kind, w, h, omega, 1);
            }
            Solver::Multigrid | Solver::FullMultigrid => {
                mg.as_mut().expect("built").v_cycle(&mut psi)
            }
        }
        iterations += 1;
        if iterations % check == 0 {
            residual = focused_residual(&psi, &kind, w, h, params.start_px);
            if residual <= params.relative_tolerance {
                break;
            }
        }
    }
    if residual > params.relative_tolerance {
        residual = focused_residual(&psi, &kind, w, h, params.start_px);
        if residual > params.relative_tolerance {
            return Err(SolveError::NotConverged {
                solver,
                iterations,
                residual,
                tolerance: params.relative_tolerance,
            });
        }
    }
    Ok((
        Potential {
            width: w,
            height: h,
            psi,
            goal_px: problem.goal_px,
            kind,
        },
        SolveStats {
            iterations,
            residual,
        },
    ))
}

#[inline]
fn neighbour_sum(u: &[f64], w: usize, h: usize, x: usize, y: usize) -> f64 {
    let i = y * w + x;
    let mut s = 0.0;
    if x > 0 {
        s += u[i - 1];
    }
    if x + 1 < w {
        s += u[i + 1];
    }
    if y > 0 {
        s += u[i - w];
    }
    if y + 1 < h {
        s += u[i + w];
    }
    s
}

/// Eq. (27): one lexicographic Gauss–Seidel sweep; fixed cells stay put and
/// the ring outside the image reads as 0 (the border wall).
fn sweep_lexicographic(u: &mut [f64], kind: &[u8], w: usize, h: usize) {
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if kind[i] == FREE {
                u[i] = 0.25 * neighbour_sum(u, w, h, x, y);
            }
        }
    }
}

/// One colour of a red–black SOR sweep.
fn sweep_red_black(u: &mut [f64], kind: &[u8], w: usize, h: usize, omega: f64, colour: usize) {
    for y in 0..h {
        let start = (y + colour) % 2;
        for x in (start..w).step_by(2) {
            let i = y * w + x;
            if kind[i] == FREE {
                let gs = 0.25 * neighbour_sum(u, w, h, x, y);
                u[i] += omega * (gs - u[i]);
            }
        }
    }
}

/// [`relative_residual`] over the cells a descent from `start` can visit:
/// those with ψ ≥ ψ(start) / 10 (all cells while ψ(start) is still 0).
fn focused_residual(u: &[f64], kind: &[u8], w: usize, h: usize, start: Option<[f64; 2]>) -> f64 {
    let Some(p) = start else {
        return relative_residual(u, kind, w, h);
    };
    let (x, y) = (
        (p[0].max(0.0) as usize).min(w - 1),
        (p[1].max(0.0) as usize).min(h - 1),
    );
    let floor = 0.1 * u[y * w + x];
    if !(floor > 0.0) {
        return relative_residual(u, kind, w, h);
    }
    // max r/ψ over the cells with ψ ≥ floor.
    let mut worst: f64 = 0.0;
    for y in 0..h {
        let row = y * w;
        let interior = y > 0 && y + 1 < h && w >= 3;
        for x in 0..w {
            let i = row + x;
            let v = u[i];
            if kind[i] != FREE || v < floor {
                continue;
            }
            let s = if interior && x > 0 && x + 1 < w {
                u[i - 1] + u[i + 1] + u[i - w] + u[i + w]
            } else {
                neighbour_sum(u, w, h, x, y)
            };
            let r = (0.25 * s - v).abs();
            if r > worst * v {
                worst = r / v;
            }
        }
    }
    worst
}

/// `max |mean of neighbours − ψ| / ψ` over free cells (0/0 counts as 0).
fn relative_residual(u: &[f64], kind: &[u8], w: usize, h: usize) -> f64 {
    let mut worst: f64 = 0.0;
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if kind[i] != FREE {
                continue;
            }
            let r = (0.25 * neighbour_sum(u, w, h, x, y) - u[i]).abs();
            if r == 0.0 {
                continue;
            }
            // A transient overshoot below 0 near a wall (prolongation) counts
            // by its magnitude; the exact discrete solution is positive.
            let rel = if u[i] != 0.0 {
                r / u[i].abs()
            } else {
                f64::INFINITY
            };
            worst = worst.max(rel);
        }
    }
    worst
}

/// The full-multigrid starting guess for a problem of cell kinds `kind`:
/// the half-resolution problem (a coarse cell is goal if any child is, wall if
/// at least two children are wall or outside), solved recursively and then by
/// two V-cycles, interpolated bilinearly to this grid.
fn fmg_guess(kind: &[u8], w: usize, h: usize) -> Vec<f64> {
    let fixed = |k: u8| if k == GOAL { 1.0 } else { 0.0 };
    if w <= 16 || h <= 16 {
        return kind.iter().map(|&k| fixed(k)).collect();
    }
    let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
    let mut ckind = vec![FREE; cw * ch];
    for cy in 0..ch {
        for cx in 0..cw {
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
            ckind[cy * cw + cx] = if goal {
                GOAL
            } else if walls >= 2 {
                WALL
            } else {
                FREE
            };
        }
    }
    let mut coarse = fmg_guess(&ckind, cw, ch);
    let mut mg = Multigrid::new(cw, ch, &ckind);
    // Two V-cycles per level, as in standard full multigrid: enough to bring
    // each level near its own discretisation error.
    for _ in 0..2 {
        mg.v_cycle(&mut coarse);
    }
    // Interpolate up with the V-cycle's own prolongation, onto the fixed
    // values (free cells start at 0); clip the bilinear overshoot below 0.
    let mut out: Vec<f64> = kind.iter().map(|&k| fixed(k)).collect();
    let free: Vec<bool> = kind.iter().map(|&k| k == FREE).collect();
    let mut rows = vec![0.0; ch * w];
    prolong_add(&coarse, cw, ch, &mut out, &free, w, h, &mut rows);
    for (v, &f) in out.iter_mut().zip(&free) {
        if f {
            *v = v.max(0.0);
        }
    }
    out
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
struct Multigrid {
    levels: Vec<Level>,
}

struct Level {
    w: usize,
    h: usize,
    /// 1 where the unknown is free at this level.
    free: Vec<bool>,
    /// Correction.
    e: Vec<f64>,
    /// Right-hand side (restricted residual, scaled by h²).
    f: Vec<f64>,
    /// Ghost coefficient at the image border: a neighbour outside the image
    /// reads as `ghost · e_i`, which puts the border wall where the fine
    /// level has it (half a fine pixel outside the image) on every level.
    ghost: f64,
    /// Scratch for this level's residual (no allocation per cycle).
    r: Vec<f64>,
}

impl Multigrid {
    fn new(w: usize, h: usize, kind: &[u8]) -> Self {
        let mut levels = vec![Level {
            w,
            h,
            free: kind.iter().map(|&k| k == FREE).collect(),
            e: vec![0.0; w * h],
            f: vec![0.0; w * h],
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
            let mut free = vec![true; cw * ch];
            for y in 0..fine.h {
                for x in 0..fine.w {
                    if !fine.free[y * fine.w + x] {
                        free[(y / 2) * cw + x / 2] = false;
                    }
                }
            }
            // An odd fine side leaves coarse cells with missing children:
            // outside the image, i.e. wall.
            for y in 0..ch {
                for x in 0..cw {
                    if 2 * x + 1 >= fine.w || 2 * y + 1 >= fine.h {
                        free[y * cw + x] = false;
                    }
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
    fn v_cycle(&mut self, psi: &mut [f64]) {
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
        // W-cycle below the finest level: two coarse-grid corrections per
        // visit. The coarse correction near walls is weak (a coarse cell with
        // any wall child is held at zero); a second pass recovers most of it
        // for little work, the coarse grids being small.
        for _ in 0..GAMMA {
            {
                let (lo, hi) = self.levels.split_at_mut(k + 1);
                let l = &mut lo[k];
                for i in 0..w * h {
                    l.r[i] = if l.free[i] {
                        let (x, y) = (i % w, i / w);
                        let missing = missing_neighbours(w, h, x, y) as f64;
                        l.f[i] + neighbour_sum(&l.e, w, h, x, y)
                            - (4.0 - missing * l.ghost) * l.e[i]
                    } else {
                        0.0
                    };
                }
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
            match f {
                None => {
                    let mut x = first;
                    while x + 1 < w {
                        if fr[x] {
                            let gs = 0.25 * (cur[x - 1] + cur[x + 1] + up[x] + down[x]);
                            cur[x] += SMOOTH_OMEGA * (gs - cur[x]);
                        }
                        x += 2;
                    }
                }
                Some(f) => {
                    let fr2 = &f[row..row + w];
                    let mut x = first;
                    while x + 1 < w {
                        if fr[x] {
                            cur[x] = 0.25 * (cur[x - 1] + cur[x + 1] + up[x] + down[x] + fr2[x]);
                        }
                        x += 2;
                    }
                }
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
            if (w - 1 + y + colour) % 2 == 0 {
                edge(u, w - 1, y);
            }
            let (above, rest) = u.split_at_mut(row);
            let (cur, below) = rest.split_at_mut(w);
            let (up, down) = (&above[row - w..], &below[..w]);
            let (fr, ff) = (&free[row..row + w], &f[row..row + w]);
            let mut x = if start == 0 { 2 } else { 1 };
            while x + 1 < w {
                if fr[x] {
                    cur[x] = 0.25 * (cur[x - 1] + cur[x + 1] + up[x] + down[x] + ff[x]);
                }
                x += 2;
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
        for x in 1..w - 1 {
            rr[x] = if fr[x] {
                cur[x - 1] + cur[x + 1] + up[x] + down[x] - 4.0 * cur[x]
            } else {
                0.0
            };
        }
    }
}

/// Full weighting of a fine residual onto the coarse right-hand side. The
/// coarse operator has spacing 2, so its `h²` factor is 4: the sum of the
/// four children is the restricted value.
fn restrict(r: &[f64], w: usize, coarse: &mut Level) {
    let cw = coarse.w;
    for cy in 0..coarse.h {
        for cx in 0..cw {
            let i = cy * cw + cx;
            if !coarse.free[i] {
                coarse.f[i] = 0.0;
                continue;
            }
            // A free coarse cell has all four children inside the image.
            let (x, y) = (2 * cx, 2 * cy);
            let a = y * w + x;
            coarse.f[i] = r[a] + r[a + 1] + r[a + w] + r[a + w + 1];
        }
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
        for (x, d) in dst.iter_mut().enumerate() {
            let cx = x / 2;
            if cx >= cw {
                continue;
            }
            let n = if x % 2 == 0 {
                cx.checked_sub(1)
            } else {
                (cx + 1 < cw).then_some(cx + 1)
            };
            *d = 0.75 * src[cx] + n.map_or(0.0, |n| 0.25 * src[n]);
        }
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
            Some(ny) => {
                let far = &rows[ny * w..(ny + 1) * w];
                for x in 0..w {
                    if frow[x] {
                        urow[x] += 0.75 * near[x] + 0.25 * far[x];
                    }
                }
            }
            None => {
                for x in 0..w {
                    if frow[x] {
                        urow[x] += 0.75 * near[x];
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn room_with_wall(n: usize) -> Problem {
        let mut m = Mask::new(n, n);
        for y in 0..(n * 3 / 4) {
            m.set(n / 2, y, true);
        }
        Problem::new(m, [n as f64 * 0.85, n as f64 * 0.2]).unwrap()
    }

    #[test]
    fn the_three_solvers_agree() {
        let p = room_with_wall(32);
        let params = SolveParams {
            relative_tolerance: 1e-8,
            ..SolveParams::default()
        };
        let (gs, s_gs) = solve(&p, Solver::GaussSeidel, &params).unwrap();
        let (sor, s_sor) = solve(&p, Solver::Sor, &params).unwrap();
        let (mg, s_mg) = solve(&p, Solver::Multigrid, &params).unwrap();
        let (fmg, s_fmg) = solve(&p, Solver::FullMultigrid, &params).unwrap();
        assert!(gs.max_abs_diff(&fmg) < 1e-7, "{}", gs.max_abs_diff(&fmg));
        assert!(s_fmg.iterations <= s_mg.iterations, "{s_fmg:?} vs {s_mg:?}");
        assert!(gs.max_abs_diff(&sor) < 1e-7, "{}", gs.max_abs_diff(&sor));
        assert!(gs.max_abs_diff(&mg) < 1e-7, "{}", gs.max_abs_diff(&mg));
        assert!(
            s_sor.iterations * 5 < s_gs.iterations,
            "{s_sor:?} vs {s_gs:?}"
        );
        assert!(
            s_mg.iterations * 20 < s_gs.iterations,
            "{s_mg:?} vs {s_gs:?}"
        );
    }

    #[test]
    fn solution_is_harmonic_and_bounded() {
        let p = room_with_wall(32);
        let (psi, _) = solve(&p, Solver::Multigrid, &SolveParams::default()).unwrap();
        for y in 0..32 {
            for x in 0..32 {
                let v = psi.at(x, y);
                assert!((0.0..=1.0).contains(&v), "{v}");
            }
        }
        assert_eq!(psi.at(16, 0), 0.0, "walls hold 0");
    }

    #[test]
    fn goal_in_an_obstacle_is_refused() {
        let mut m = Mask::new(8, 8);
        m.set(4, 4, true);
        assert!(matches!(
            Problem::new(m.clone(), [4.5, 4.5]),
            Err(SolveError::GoalBlocked { .. })
        ));
        assert!(matches!(
            Problem::new(m, [9.0, 1.0]),
            Err(SolveError::GoalBlocked { .. })
        ));
    }

    #[test]
    fn non_convergence_is_an_error_not_a_hang() {
        let p = room_with_wall(64);
        let params = SolveParams {
            relative_tolerance: 1e-12,
            max_iterations: 10,
            check_every: 1,
            start_px: None,
        };
        assert!(matches!(
            solve(&p, Solver::GaussSeidel, &params),
            Err(SolveError::NotConverged { .. })
        ));
    }
}
