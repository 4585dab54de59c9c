//! The harmonic potential and its solvers: the problem (free, wall and
//! goal cells), the driver [`solve`] and the residuals it stops on. The
//! solvers themselves are in `relax` (the paper's Gauss–Seidel, SOR) and
//! `multigrid`.

use crate::Mask;

mod multigrid;
mod relax;

use multigrid::{fmg_guess, Multigrid};
use relax::{sweep_lexicographic, sweep_red_black};

/// Cell kinds.
pub(crate) const FREE: u8 = 0;
pub(crate) const WALL: u8 = 1;
pub(crate) const GOAL: u8 = 2;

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
        let mut kind: Vec<u8> = mask
            .cells()
            .iter()
            .map(|&m| if m { WALL } else { FREE })
            .collect();
        // The goal disc, looked for in a box round it that holds every cell
        // centre within 1.5 px (|x + 0.5 − g| <= 1.5 means g − 2 <= x <= g + 1).
        let span = |g: f64, n: usize| {
            let lo = (g - 2.5).floor().max(0.0) as usize;
            (lo, ((g + 2.5).ceil() as usize).min(n))
        };
        let ((x0, x1), (y0, y1)) = (span(goal_px[0], w), span(goal_px[1], h));
        for y in y0..y1 {
            for x in x0..x1 {
                let i = y * w + x;
                if kind[i] == FREE {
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
pub(crate) fn neighbour_sum(u: &[f64], w: usize, h: usize, x: usize, y: usize) -> f64 {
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
    let cell = |worst: &mut f64, x: usize, y: usize| {
        let i = y * w + x;
        let v = u[i];
        if kind[i] != FREE || v < floor {
            return;
        }
        let interior = x > 0 && y > 0 && x + 1 < w && y + 1 < h;
        let s = if interior {
            u[i - 1] + u[i + 1] + u[i - w] + u[i + w]
        } else {
            neighbour_sum(u, w, h, x, y)
        };
        let r = (0.25 * s - v).abs();
        if r > *worst * v {
            *worst = r / v;
        }
    };
    for y in 0..h {
        let mut x = 0;
        #[cfg(target_arch = "x86_64")]
        if y > 0 && y + 1 < h && w >= 6 && multigrid::avx2() {
            cell(&mut worst, 0, y);
            x = 1;
            loop {
                // SAFETY: the CPU has AVX2; 0 < y < h - 1, w >= 6, x >= 1.
                x = unsafe { residual_rows::skip_from(u, kind, w, y, floor, worst, x) };
                if x + 5 > w {
                    break;
                }
                // A block with a cell that may raise the worst: cell by cell.
                for _ in 0..4 {
                    cell(&mut worst, x, y);
                    x += 1;
                }
            }
        }
        while x < w {
            cell(&mut worst, x, y);
            x += 1;
        }
    }
    worst
}

/// The residual check's interior rows in AVX2: blocks of four cells none of
/// which could raise the worst residual so far are passed over.
#[cfg(target_arch = "x86_64")]
mod residual_rows {
    use super::FREE;
    use std::arch::x86_64::*;

    /// From interior cell `x` of row `y`, the first cell of the first block
    /// of four (`x, x + 4, …`, all interior) with a cell the scalar check
    /// would take as the new worst, or the first cell past the last whole
    /// block. A block is passed over when every cell is wall or goal, below
    /// the floor, or has `r ≤ worst · v`: the scalar check skips those, and
    /// since the worst only grows (and `worst · v` with it), a cell that
    /// does not beat it now does not beat it later in the row either. The
    /// residual is computed as the scalar check does, operation for
    /// operation.
    ///
    /// # Safety
    /// AVX2; `0 < y < h − 1` for `u.len() = kind.len() = w·h`; `w >= 6`;
    /// `x >= 1`.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn skip_from(
        u: &[f64],
        kind: &[u8],
        w: usize,
        y: usize,
        floor: f64,
        worst: f64,
        mut x: usize,
    ) -> usize {
        let row = y * w;
        let p = u.as_ptr();
        let (quarter, floor, worst) = (
            _mm256_set1_pd(0.25),
            _mm256_set1_pd(floor),
            _mm256_set1_pd(worst),
        );
        let sign = _mm256_set1_pd(-0.0);
        while x + 5 <= w {
            let i = row + x;
            let v = _mm256_loadu_pd(p.add(i));
            let s = _mm256_add_pd(
                _mm256_add_pd(
                    _mm256_add_pd(_mm256_loadu_pd(p.add(i - 1)), _mm256_loadu_pd(p.add(i + 1))),
                    _mm256_loadu_pd(p.add(i - w)),
                ),
                _mm256_loadu_pd(p.add(i + w)),
            );
            let r = _mm256_andnot_pd(sign, _mm256_sub_pd(_mm256_mul_pd(quarter, s), v));
            let bytes = (kind.as_ptr().add(i) as *const u32).read_unaligned();
            let free = _mm256_cmpeq_epi64(
                _mm256_cvtepu8_epi64(_mm_cvtsi32_si128(bytes as i32)),
                _mm256_set1_epi64x(i64::from(FREE)),
            );
            // Taken by the scalar check: free, not below the floor (NaN is
            // not below it) and r > worst · v.
            let taken = _mm256_and_pd(
                _mm256_and_pd(
                    _mm256_castsi256_pd(free),
                    _mm256_cmp_pd::<_CMP_NLT_UQ>(v, floor),
                ),
                _mm256_cmp_pd::<_CMP_GT_OQ>(r, _mm256_mul_pd(worst, v)),
            );
            if _mm256_movemask_pd(taken) != 0 {
                return x;
            }
            x += 4;
        }
        x
    }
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

    /// Cell kinds: walls where the mask is set, the goal disc (centres within
    /// 1.5 px) elsewhere, the goal's own cell always; goals at the borders
    /// and between pixel centres.
    #[test]
    fn cell_kinds_follow_the_mask_and_the_goal_disc() {
        let (w, h) = (23, 17);
        let mut mask = Mask::new(w, h);
        for i in 0..w * h {
            if (i * 7919) % 5 == 0 {
                mask.set(i % w, i / w, true);
            }
        }
        let mut tried = 0;
        for goal in [
            [0.0, 0.0],
            [22.9, 16.9],
            [5.5, 8.0],
            [11.2, 0.7],
            [0.3, 9.99],
            [17.0, 12.5],
        ] {
            let Ok(p) = Problem::new(mask.clone(), goal) else {
                assert!(mask.get(goal[0] as usize, goal[1] as usize));
                continue;
            };
            tried += 1;
            for y in 0..h {
                for x in 0..w {
                    let (dx, dy) = (x as f64 + 0.5 - goal[0], y as f64 + 0.5 - goal[1]);
                    let want = if mask.get(x, y) {
                        WALL
                    } else if dx * dx + dy * dy <= 2.25 {
                        GOAL
                    } else {
                        FREE
                    };
                    let want = if (x, y) == (goal[0] as usize, goal[1] as usize) {
                        GOAL
                    } else {
                        want
                    };
                    assert_eq!(p.kind[y * w + x], want, "goal {goal:?} at ({x}, {y})");
                }
            }
        }
        assert!(tried >= 4);
    }

    /// The residual check with its AVX2 skip of blocks that cannot raise
    /// the worst gives the cell-by-cell check's value, bit for bit.
    #[test]
    fn the_focused_residual_is_the_cell_by_cell_one() {
        let reference = |u: &[f64], kind: &[u8], w: usize, h: usize, floor: f64| {
            let mut worst: f64 = 0.0;
            for y in 0..h {
                for x in 0..w {
                    let i = y * w + x;
                    let v = u[i];
                    if kind[i] != FREE || v < floor {
                        continue;
                    }
                    let r = (0.25 * neighbour_sum(u, w, h, x, y) - v).abs();
                    if r > worst * v {
                        worst = r / v;
                    }
                }
            }
            worst
        };
        let mut rnd = multigrid::rng(0x9e37_79b9_7f4a_7c15);
        for (w, h) in [(6, 3), (7, 5), (9, 9), (16, 4), (33, 17), (64, 40)] {
            for round in 0..20 {
                // Smooth with noise, so that the worst grows now and then
                // along a row, not only at its first cells.
                let u: Vec<f64> = (0..w * h)
                    .map(|i| {
                        let (x, y) = ((i % w) as f64, (i / w) as f64);
                        let v = 0.5 + 0.3 * (0.2 * x + 0.1 * y).sin() + 0.01 * rnd();
                        if round == 7 && i == w + 2 {
                            f64::NAN
                        } else {
                            v
                        }
                    })
                    .collect();
                // Walls round the border (whose cells, reading zero outside,
                // would hold the worst residual), so that it is found inside.
                let kind: Vec<u8> = (0..w * h)
                    .map(|i| match rnd() {
                        _ if i % w == 0 || i % w == w - 1 || i < w || i >= w * (h - 1) => WALL,
                        r if r < 0.15 => WALL,
                        r if r < 0.18 => GOAL,
                        _ => FREE,
                    })
                    .collect();
                // The start's ψ sets the floor at a tenth of it.
                let start = [rnd() * w as f64, rnd() * h as f64];
                let (sx, sy) = (start[0] as usize, start[1] as usize);
                let floor = 0.1 * u[sy * w + sx];
                let got = focused_residual(&u, &kind, w, h, Some(start));
                if floor > 0.0 {
                    let want = reference(&u, &kind, w, h, floor);
                    assert_eq!(got.to_bits(), want.to_bits(), "{w}x{h} round {round}");
                }
            }
        }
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
        // Each solver's answer, checked cell by cell against the discrete
        // Laplace equation itself (written out here, not the solvers'
        // residual): every free cell is the mean of its four neighbours,
        // beyond the border counting as wall, to the requested tolerance.
        let n = 32;
        let p = room_with_wall(n);
        let tol = 1e-6;
        let params = SolveParams {
            relative_tolerance: tol,
            ..SolveParams::default()
        };
        for solver in [
            Solver::GaussSeidel,
            Solver::Sor,
            Solver::Multigrid,
            Solver::FullMultigrid,
        ] {
            let (psi, _) = solve(&p, solver, &params).unwrap();
            let at = |x: i64, y: i64| {
                if x < 0 || y < 0 || x >= n as i64 || y >= n as i64 {
                    0.0
                } else {
                    psi.at(x as usize, y as usize)
                }
            };
            let mut worst: f64 = 0.0;
            for y in 0..n {
                for x in 0..n {
                    let v = psi.at(x, y);
                    assert!((0.0..=1.0).contains(&v), "{solver:?}: {v}");
                    if psi.is_wall(x, y) {
                        assert_eq!(v, 0.0, "{solver:?}: walls hold 0");
                        continue;
                    }
                    if psi.is_goal(x, y) {
                        assert_eq!(v, 1.0, "{solver:?}: the goal holds 1");
                        continue;
                    }
                    let (xi, yi) = (x as i64, y as i64);
                    let mean =
                        0.25 * (at(xi - 1, yi) + at(xi + 1, yi) + at(xi, yi - 1) + at(xi, yi + 1));
                    assert!(v > 0.0, "{solver:?}: a free cell at 0 ({x}, {y})");
                    worst = worst.max((mean - v).abs() / v);
                }
            }
            assert!(
                worst <= tol,
                "{solver:?}: relative Laplacian residual {worst:.2e}"
            );
        }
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
