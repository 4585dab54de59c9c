//! Planning in image space for the simulated cell: the obstacle's image
//! region, the potential, the path, and the planner benchmark.

use serde::Serialize;
use std::time::Instant;
use vm_planner::{solve, Mask, Problem, SolveParams, Solver};
use vm_raster::{convex_hull, Canvas, Rgb};
use vm_world::SimCell;

/// The obstacles' region in camera `cam`'s image, as a camera would render
/// it: the filled convex hull of each box's projected corners.
pub fn obstacle_mask(cell: &SimCell, cam: usize) -> Mask {
    let camera = &cell.cameras()[cam];
    let [w, h] = camera.resolution_px();
    let mut canvas = Canvas::new(w, h, Rgb(0, 0, 0));
    for i in 0..cell.scene().obstacles().len() {
        let pts: Vec<[f64; 2]> = cell
            .scene()
            .obstacle_corners(i)
            .iter()
            .filter_map(|&p| camera.project_point_unbounded(p))
            .collect();
        canvas.fill_convex_polygon(&convex_hull(&pts), Rgb(255, 255, 255), 1.0);
    }
    let mut mask = Mask::new(w as usize, h as usize);
    for y in 0..h {
        for x in 0..w {
            if canvas.pixel(x, y).0 > 127 {
                mask.set(x as usize, y as usize, true);
            }
        }
    }
    mask
}

/// Timing of one solver on one grid.
#[derive(Clone, Debug, Serialize)]
pub struct SolverTiming {
    /// Grid side, cells (= pixels).
    pub grid: usize,
    /// Solver name.
    pub solver: String,
    /// Median wall time over the runs, ms (or the capped time if it did not finish).
    pub ms: f64,
    /// Runs timed.
    pub runs: usize,
    /// Sweeps or V-cycles of the last run.
    pub iterations: usize,
    /// Relative residual reached.
    pub residual: f64,
    /// Whether it reached the tolerance.
    pub converged: bool,
    /// Largest |ψ − ψ_multigrid| on the grid.
    pub max_abs_diff_to_multigrid: f64,
}

/// The planner benchmark's report.
#[derive(Clone, Debug, Serialize)]
pub struct PlanBench {
    /// Relative residual every solver was run to.
    pub relative_tolerance: f64,
    /// Every solver on every grid.
    pub timings: Vec<SolverTiming>,
    /// Per grid: Gauss–Seidel time over multigrid time (a lower bound where
    /// Gauss–Seidel hit its time cap).
    pub gauss_seidel_over_multigrid: Vec<(usize, f64, bool)>,
    /// 512 × 512 multigrid solve plus the descent of one path, ms (median).
    pub solve_plus_descent_512_ms: f64,
    /// Largest distance from the 512 × 512 path at this tolerance to the
    /// path from a 1e-10 solve, px: how much accuracy the plan lost.
    pub path_deviation_px: f64,
    /// Path length of that descent, px.
    pub path_length_px: f64,
}

/// Benchmarks the solvers on the camera-1 obstacle mask of `cell`, scaled
/// to grids of side 128, 256 and 512 (the full image). Gauss–Seidel runs are
/// capped at `gs_cap_s` seconds each.
pub fn bench(
    cell: &SimCell,
    start: [f64; 2],
    goal: [f64; 2],
    margin_px: f64,
    gs_cap_s: f64,
    tol: f64,
) -> anyhow::Result<PlanBench> {
    let full = obstacle_mask(cell, 0).inflate(margin_px);
    let mut timings = Vec::new();
    let mut ratios = Vec::new();
    let mut solve_plus_descent = f64::NAN;
    let mut path_length = f64::NAN;
    let mut deviation = f64::NAN;
    for &n in &[128usize, 256, 512] {
        let scale = full.width() as f64 / n as f64;
        let mut mask = Mask::new(n, n);
        for y in 0..n {
            for x in 0..n {
                let (fx, fy) = (
                    ((x as f64 + 0.5) * scale) as usize,
                    ((y as f64 + 0.5) * scale) as usize,
                );
                mask.set(x, y, full.get(fx, fy));
            }
        }
        let problem = Problem::new(mask, [goal[0] / scale, goal[1] / scale])?;
        let start_n = [start[0] / scale, start[1] / scale];
        let params = SolveParams {
            relative_tolerance: tol,
            max_iterations: usize::MAX,
            check_every: 2,
            start_px: Some(start_n),
        };
        let mut mg_times = Vec::new();
        let mut mg = None;
        for _ in 0..7 {
            let t = Instant::now();
            let r = solve(&problem, Solver::FullMultigrid, &params)?;
            mg_times.push(t.elapsed().as_secs_f64() * 1e3);
            mg = Some(r);
        }
        mg_times.sort_by(f64::total_cmp);
        let (mg_psi, mg_stats) = mg.expect("ran");
        let mg_ms = mg_times[mg_times.len() / 2];
        timings.push(SolverTiming {
            grid: n,
            solver: "full_multigrid".into(),
            ms: mg_ms,
            runs: mg_times.len(),
            iterations: mg_stats.iterations,
            residual: mg_stats.residual,
            converged: true,
            max_abs_diff_to_multigrid: 0.0,
        });
        if n == 512 {
            let mut times = Vec::new();
            for _ in 0..7 {
                let t = Instant::now();
                let (psi, _) = solve(&problem, Solver::FullMultigrid, &params)?;
                let path = psi.descend(start, 1.0, 100_000)?;
                times.push(t.elapsed().as_secs_f64() * 1e3);
                path_length = path.length_px;
            }
            times.sort_by(f64::total_cmp);
            solve_plus_descent = times[times.len() / 2];
            let (fine, _) = solve(
                &problem,
                Solver::FullMultigrid,
                &SolveParams {
                    relative_tolerance: 1e-10,
                    ..params
                },
            )?;
            let reference = fine.descend(start, 1.0, 100_000)?;
            let (psi, _) = solve(&problem, Solver::FullMultigrid, &params)?;
            let path = psi.descend(start, 1.0, 100_000)?;
            deviation = path
                .points
                .iter()
                .map(|p| {
                    reference
                        .points
                        .windows(2)
                        .map(|s| point_segment_distance(*p, s[0], s[1]))
                        .fold(f64::INFINITY, f64::min)
                })
                .fold(0.0, f64::max);
        }
        for (name, solver) in [
            ("multigrid", Solver::Multigrid),
            ("sor", Solver::Sor),
            ("gauss_seidel", Solver::GaussSeidel),
        ] {
            // One run, stopped at the tolerance or after as many sweeps as
            // fit in the time cap; the residual is checked every 10 sweeps.
            let budget = estimate_sweeps(&problem, solver, gs_cap_s);
            let p = SolveParams {
                relative_tolerance: tol,
                max_iterations: budget,
                check_every: if solver == Solver::Multigrid { 1 } else { 10 },
                start_px: Some(start_n),
            };
            let t = Instant::now();
            let outcome = solve(&problem, solver, &p);
            let ms = t.elapsed().as_secs_f64() * 1e3;
            let (converged, iterations, residual, diff) = match outcome {
                Ok((psi, stats)) => (
                    true,
                    stats.iterations,
                    stats.residual,
                    psi.max_abs_diff(&mg_psi),
                ),
                Err(vm_planner::SolveError::NotConverged {
                    iterations,
                    residual,
                    ..
                }) => (false, iterations, residual, f64::NAN),
                Err(e) => return Err(e.into()),
            };
            timings.push(SolverTiming {
                grid: n,
                solver: name.into(),
                ms,
                runs: 1,
                iterations,
                residual,
                converged,
                max_abs_diff_to_multigrid: diff,
            });
            if solver == Solver::GaussSeidel {
                ratios.push((n, ms / mg_ms, converged));
            }
        }
    }
    Ok(PlanBench {
        relative_tolerance: tol,
        timings,
        gauss_seidel_over_multigrid: ratios,
        solve_plus_descent_512_ms: solve_plus_descent,
        path_deviation_px: deviation,
        path_length_px: path_length,
    })
}

/// Distance from `p` to the segment `a`–`b`, px.
fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((p[0] - a[0] - t * dx).powi(2) + (p[1] - a[1] - t * dy).powi(2)).sqrt()
}

/// How many sweeps of `solver` fit in `cap_s` seconds on this problem
/// (measured on 50 sweeps).
fn estimate_sweeps(problem: &Problem, solver: Solver, cap_s: f64) -> usize {
    let p = SolveParams {
        relative_tolerance: 0.0,
        max_iterations: 50,
        check_every: 50,
        start_px: None,
    };
    let t = Instant::now();
    let _ = solve(problem, solver, &p);
    let per = t.elapsed().as_secs_f64() / 50.0;
    ((cap_s / per) as usize).max(50)
}
