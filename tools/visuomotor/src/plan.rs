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
    /// Where it ran.
    pub machine: crate::bench::MachineInfo,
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
    dump: Option<&std::path::Path>,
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

        let (mg_psi, mg_stats) = mg.expect("ran");
        let mg_ms = crate::bench::Stats::of(mg_times.clone()).p50;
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
            if let Some(dir) = dump {
                std::fs::create_dir_all(dir)?;
                std::fs::write(dir.join("kind.u8"), problem.kind_grid())?;
                let meta = serde_json::json!({
                    "width": n, "height": n, "start_px": start, "goal_px": goal,
                    "relative_tolerance": tol, "full_multigrid_ms": mg_ms,
                    "kinds": "row-major u8: 0 free, 1 wall, 2 goal (psi = 1); outside the image psi = 0",
                });
                std::fs::write(
                    dir.join("problem.json"),
                    serde_json::to_string_pretty(&meta)?,
                )?;
            }
            let mut times = Vec::new();
            for _ in 0..7 {
                let t = Instant::now();
                let (psi, _) = solve(&problem, Solver::FullMultigrid, &params)?;
                let path = psi.descend(start, 1.0, 100_000)?;
                times.push(t.elapsed().as_secs_f64() * 1e3);
                path_length = path.length_px;
            }
            solve_plus_descent = crate::bench::Stats::of(times).p50;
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
        machine: crate::bench::MachineInfo::measure(),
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

// ---------------------------------------------------------------------------
// Scenarios: plan in image space, execute through the maps, measure with
// ground truth.

use crate::eval::true_error_px;
use vm_cell::{Sighting, MAX_JOINTS, NUM_CAMERAS};
use vm_control::PlannerConfig;
use vm_control::{plan_route, RouteContext};
use vm_mapfile::MapFile;
use vm_planner::Potential;
use vm_sim::Config;
use vm_som::{InVec, JointVec, Map, OutputParams, Ranking};
use vm_world::Vec3;

/// The JSON summary of one planned and executed motion.
#[derive(Clone, Debug, Serialize)]
pub struct PlanReport {
    /// Scenario name (or `random-<k>`).
    pub scenario: String,
    /// Whether the end effector ended within the reach tolerance of the goal.
    pub reached: bool,
    /// Ground-truth image error at the end, mean over the last map's cameras, px.
    pub final_error_px: f64,
    /// Executed poses (every joint step) in which a link touches an obstacle.
    pub collisions: usize,
    /// Smallest link clearance over all executed poses, m.
    pub min_clearance_m: f64,
    /// Points of the planned image path(s).
    pub path_points: usize,
    /// Mid-targets commanded.
    pub mid_targets: usize,
    /// Planning time (potential, descent, matching), ms.
    pub plan_ms: f64,
    /// Whether the maps handed over at a middle point.
    pub changeover: bool,
    /// At the changeover, the largest joint difference between the pose the
    /// first map held at M and the second map's output for M, degrees.
    pub max_joint_jump_deg_at_changeover: f64,
    /// Camera (1-based) each segment was planned in.
    pub plan_cameras: Vec<usize>,
    /// Why planning failed, if it did.
    pub error: Option<String>,
}

/// What a figure needs of a run.
#[derive(Clone, Debug, Default)]
pub struct PlanTrace {
    /// Per segment: plan camera, potential, path.
    pub segments: Vec<(usize, Potential, Vec<[f64; 2]>)>,
    /// Executed poses.
    pub poses: Vec<Vec<f64>>,
    /// The middle point, if any.
    pub middle: Option<[Sighting; NUM_CAMERAS]>,
}

/// Drives the simulated arm through the maps and keeps the metrics.
struct Executor<'a> {
    cell: SimCell,
    maps: &'a [Map; 2],
    out: OutputParams,
    pc: &'a PlannerConfig,
    ranking: Ranking,
    theta: Vec<f64>,
    collisions: usize,
    min_clear: f64,
    poses: Vec<Vec<f64>>,
}

impl<'a> Executor<'a> {
    fn new(cfg: &'a Config, file: &'a MapFile) -> Self {
        let nj = cfg.arm.joints.len();
        Self {
            cell: crate::setup::build_cell(cfg),
            maps: &file.maps,
            out: cfg.som.output,
            pc: &cfg.planner,
            ranking: Ranking::with_capacity(file.maps[0].len().max(file.maps[1].len())),
            theta: vec![0.0; nj],
            collisions: 0,
            min_clear: f64::INFINITY,
            poses: Vec::new(),
        }
    }

    fn seen(&self) -> [Sighting; NUM_CAMERAS] {
        self.cell.measure(&self.theta).end_effector
    }

    /// Moves in joint space to `target` in steps of at most the configured
    /// size, checking every intermediate pose with ground truth.
    fn move_to(&mut self, target: &[f64]) {
        let mut goal = target.to_vec();
        self.cell.arm().clamp_to_limits(&mut goal);
        let span = goal
            .iter()
            .zip(&self.theta)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let steps = (span / self.pc.joint_step_rad).ceil().max(1.0) as usize;
        let from = self.theta.clone();
        for s in 1..=steps {
            let f = s as f64 / steps as f64;
            let pose: Vec<f64> = from
                .iter()
                .zip(&goal)
                .map(|(a, b)| a + f * (b - a))
                .collect();
            let c = self.cell.min_clearance_m(&pose);
            self.min_clear = self.min_clear.min(c);
            self.collisions += usize::from(c <= 0.0);
            self.theta = pose;
        }
        self.poses.push(self.theta.clone());
    }

    /// Puts the arm at a pose without moving through the space between (the
    /// start of a scenario).
    fn place(&mut self, theta: &[f64]) {
        self.theta = theta.to_vec();
        self.cell.arm().clamp_to_limits(&mut self.theta);
        self.poses.push(self.theta.clone());
    }

    /// Map `m`'s output for `u`, then the configured feedback corrections.
    fn reach(&mut self, m: usize, u: &InVec, feedback: usize) {
        let nj = self.theta.len();
        let out = self.maps[m].output(u, &self.out, &mut self.ranking);
        self.move_to(&out.theta_rad.as_slice()[..nj]);
        for _ in 0..feedback {
            let Some(v) = self.maps[m].input_from(&self.seen()) else {
                break;
            };
            let t0 = JointVec::from_column_slice(&pad(&self.theta));
            let t1 = self.maps[m].feedback_step(u, &t0, &v, &self.out, &mut self.ranking);
            self.move_to(&t1.as_slice()[..nj]);
        }
    }
}

fn pad(t: &[f64]) -> [f64; MAX_JOINTS] {
    let mut o = [0.0; MAX_JOINTS];
    o[..t.len()].copy_from_slice(t);
    o
}

/// What planning needs that does not change between motions: the
/// obstacle's image region per camera (the obstacles are static) and each
/// map's example targets.
pub struct PlanContext {
    route: RouteContext,
}

impl PlanContext {
    /// The context for a config and its map file.
    pub fn new(cfg: &Config, file: &MapFile) -> Self {
        let cell = crate::setup::build_cell(cfg);
        let raw = [0, 1, 2].map(|c| obstacle_mask(&cell, c));
        let cams = [file.maps[0].cameras(), file.maps[1].cameras()];
        Self {
            route: RouteContext::new(raw, cams, &file.database, cfg.planner.margin_px),
        }
    }
}

/// Plans and executes a motion from the end effector at `start_m` to the
/// marker at `goal_m`. `plan_camera`: where to plan (None: automatic).
pub fn run_motion(
    cfg: &Config,
    file: &MapFile,
    name: &str,
    start_m: Vec3,
    goal_m: Vec3,
    plan_camera: Option<usize>,
) -> (PlanReport, PlanTrace) {
    run_motion_in(
        &PlanContext::new(cfg, file),
        cfg,
        file,
        name,
        start_m,
        goal_m,
        plan_camera,
    )
}

/// [`run_motion`] with a context shared between motions.
pub fn run_motion_in(
    ctx: &PlanContext,
    cfg: &Config,
    file: &MapFile,
    name: &str,
    start_m: Vec3,
    goal_m: Vec3,
    plan_camera: Option<usize>,
) -> (PlanReport, PlanTrace) {
    let mut ex = Executor::new(cfg, file);
    let mut trace = PlanTrace::default();
    let mut report = PlanReport {
        scenario: name.to_string(),
        reached: false,
        final_error_px: f64::NAN,
        collisions: 0,
        min_clearance_m: f64::NAN,
        path_points: 0,
        mid_targets: 0,
        plan_ms: 0.0,
        changeover: false,
        max_joint_jump_deg_at_changeover: 0.0,
        plan_cameras: Vec::new(),
        error: None,
    };
    let result = (|| -> anyhow::Result<usize> {
        let maps = &file.maps;
        let pc = &cfg.planner;
        // Go to the start through the maps (the controller's own pose for it).
        let start_view = ex.cell.see_point(start_m);
        let (m0, u0) = crate::eval::choose_map(maps, &vm_cell::TargetView { image: start_view })
            .ok_or_else(|| anyhow::anyhow!("no map sees the start"))?;
        let out = maps[m0].output(&u0, &ex.out, &mut ex.ranking);
        ex.place(&out.theta_rad.as_slice()[..ex.theta.len()]);
        ex.reach(m0, &u0, pc.feedback_steps);
        let s = ex.seen();
        let g = ex.cell.see_point(goal_m);
        let t_plan = Instant::now();
        let route = plan_route(
            &ctx.route,
            &pc.route_params(cfg.som.output),
            maps,
            &s,
            &g,
            plan_camera,
        )
        .map_err(|e| anyhow::anyhow!(e))?;
        report.plan_ms = t_plan.elapsed().as_secs_f64() * 1e3;
        trace.middle = route.middle;
        report.changeover = route.middle.is_some();
        let mut legs: Vec<(usize, Vec<[f64; 4]>)> = Vec::new();
        for leg in route.legs {
            report.plan_cameras.push(leg.camera + 1);
            report.path_points += leg.path.len();
            trace.segments.push((leg.camera, leg.potential, leg.path));
            legs.push((leg.map, leg.mids));
        }
        let mut last_m = legs[0].0;
        for (k, (m, mids)) in legs.iter().enumerate() {
            if k > 0 {
                // Changeover: the pose the first map holds at M against the
                // second map's output for M.
                let cams = maps[*m].cameras();
                let mid_view = trace.middle.expect("two-map");
                let u = vm_som::input_from(cams, &mid_view).expect("M is seen by all cameras");

                let new = maps[*m].output(&u, &ex.out, &mut ex.ranking).theta_rad;
                let jump = ex
                    .theta
                    .iter()
                    .enumerate()
                    .map(|(j, t)| (new[j] - t).abs())
                    .fold(0.0, f64::max);
                report.max_joint_jump_deg_at_changeover = jump.to_degrees();
            }
            for (i, q) in mids.iter().enumerate() {
                let u = InVec::new(q[0], q[1], q[2], q[3]);
                let last = i + 1 == mids.len();
                ex.reach(
                    *m,
                    &u,
                    if last {
                        cfg.planner.feedback_steps.max(3)
                    } else {
                        cfg.planner.feedback_steps
                    },
                );
                report.mid_targets += 1;
            }
            last_m = *m;
        }
        Ok(last_m)
    })();
    match result {
        Ok(m) => {
            report.final_error_px =
                true_error_px(&ex.cell, &ex.theta, goal_m, file.maps[m].cameras());
            report.reached = report.final_error_px <= cfg.planner.reach_tolerance_px;
        }
        Err(e) => report.error = Some(format!("{e:#}")),
    }
    report.collisions = ex.collisions;
    report.min_clearance_m = ex.min_clear;
    trace.poses = std::mem::take(&mut ex.poses);
    (report, trace)
}

/// The baseline without planning: from the start, command the goal through
/// the map that sees it and move there in joint space.
pub fn run_straight(
    cfg: &Config,
    file: &MapFile,
    start_m: Vec3,
    goal_m: Vec3,
) -> (bool, usize, f64) {
    let mut ex = Executor::new(cfg, file);
    let maps = &file.maps;
    let start_view = ex.cell.see_point(start_m);
    let Some((m0, u0)) = crate::eval::choose_map(maps, &vm_cell::TargetView { image: start_view })
    else {
        return (false, 0, f64::NAN);
    };
    let out = maps[m0].output(&u0, &ex.out, &mut ex.ranking);
    ex.place(&out.theta_rad.as_slice()[..ex.theta.len()]);
    ex.reach(m0, &u0, cfg.planner.feedback_steps);
    ex.collisions = 0;
    ex.min_clear = f64::INFINITY;
    let g = ex.cell.see_point(goal_m);
    let Some((m, u)) = crate::eval::choose_map(maps, &vm_cell::TargetView { image: g }) else {
        return (false, 0, f64::NAN);
    };
    ex.reach(m, &u, cfg.planner.feedback_steps.max(3));
    let err = true_error_px(&ex.cell, &ex.theta, goal_m, maps[m].cameras());
    (
        err <= cfg.planner.reach_tolerance_px && ex.collisions == 0,
        ex.collisions,
        ex.min_clear,
    )
}

/// The JSON summary of `visuomotor plan --random N`.
#[derive(Clone, Debug, Serialize)]
pub struct RandomReport {
    /// Pairs tried.
    pub pairs: usize,
    /// Seed.
    pub seed: u64,
    /// Planned: share that reached the goal without any collision.
    pub success_rate: f64,
    /// Planned: pairs that reached the goal.
    pub reached: usize,
    /// Planned: executed poses in collision, summed over pairs.
    pub collisions: usize,
    /// Planned: pairs with at least one colliding pose.
    pub pairs_with_collision: usize,
    /// Planned: smallest clearance over all pairs, m.
    pub min_clearance_m: f64,
    /// Planned: pairs that used two maps.
    pub changeovers: usize,
    /// Planned: largest joint jump at a changeover, degrees.
    pub max_joint_jump_deg_at_changeover: f64,
    /// Planned: median planning time, ms.
    pub plan_ms_median: f64,
    /// Planned: why failed pairs failed (first few).
    pub failures: Vec<String>,
    /// Straight baseline: share that reached without collision.
    pub baseline_success_rate: f64,
    /// Straight baseline: executed poses in collision, summed.
    pub baseline_collisions: usize,
    /// Straight baseline: pairs with at least one colliding pose.
    pub baseline_pairs_with_collision: usize,
    /// Straight baseline: smallest clearance, m.
    pub baseline_min_clearance_m: f64,
}

/// A pair of `run_random` that failed, with what its figures need.
pub struct FailedPair {
    /// Index of the pair.
    pub index: usize,
    /// Its goal, m.
    pub goal_m: Vec3,
    /// Its planned and executed motion.
    pub trace: PlanTrace,
}

/// Runs `n` random start/goal pairs (test targets of stream `seed`). Returns
/// the summary and the first ten failed pairs' traces (for figures).
pub fn run_random(
    cfg: &Config,
    file: &MapFile,
    n: usize,
    seed: u64,
) -> anyhow::Result<(RandomReport, Vec<FailedPair>)> {
    let (targets, _) = crate::train::sample_targets(
        cfg,
        crate::streams::derive(seed, crate::streams::EVAL_TARGETS),
        2 * n,
    )?;
    let mut r = RandomReport {
        pairs: n,
        seed,
        success_rate: 0.0,
        reached: 0,
        collisions: 0,
        pairs_with_collision: 0,
        min_clearance_m: f64::INFINITY,
        changeovers: 0,
        max_joint_jump_deg_at_changeover: 0.0,
        plan_ms_median: f64::NAN,
        failures: Vec::new(),
        baseline_success_rate: 0.0,
        baseline_collisions: 0,
        baseline_pairs_with_collision: 0,
        baseline_min_clearance_m: f64::INFINITY,
    };
    let ctx = PlanContext::new(cfg, file);
    let (mut ok, mut base_ok) = (0, 0);
    let mut plan_ms = Vec::new();
    let mut failed = Vec::new();
    for k in 0..n {
        let (a, b) = (targets[2 * k].position_m, targets[2 * k + 1].position_m);
        let (p, trace) = run_motion_in(&ctx, cfg, file, &format!("random-{k}"), a, b, None);
        r.reached += usize::from(p.reached);
        r.collisions += p.collisions;
        r.pairs_with_collision += usize::from(p.collisions > 0);
        r.min_clearance_m = r.min_clearance_m.min(p.min_clearance_m);
        r.changeovers += usize::from(p.changeover);
        r.max_joint_jump_deg_at_changeover = r
            .max_joint_jump_deg_at_changeover
            .max(p.max_joint_jump_deg_at_changeover);
        plan_ms.push(p.plan_ms);
        if p.reached && p.collisions == 0 {
            ok += 1;
        } else if r.failures.len() < 10 {
            failed.push(FailedPair {
                index: k,
                goal_m: b,
                trace,
            });
            r.failures.push(format!(
                "pair {k}: reached {} ({:.2} px), {} colliding poses{}",
                p.reached,
                p.final_error_px,
                p.collisions,
                p.error.map(|e| format!(", {e}")).unwrap_or_default()
            ));
        }
        let (bok, bcol, bclear) = run_straight(cfg, file, a, b);
        base_ok += usize::from(bok);
        r.baseline_collisions += bcol;
        r.baseline_pairs_with_collision += usize::from(bcol > 0);
        r.baseline_min_clearance_m = r.baseline_min_clearance_m.min(bclear);
    }
    r.plan_ms_median = crate::bench::Stats::of(plan_ms).p50;
    r.success_rate = ok as f64 / n as f64;
    r.baseline_success_rate = base_ok as f64 / n as f64;
    Ok((r, failed))
}
