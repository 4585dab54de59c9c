//! The run's picture: each camera's view of the cell at the end, as the
//! camera simulator renders it, with the end effector's path (ground truth)
//! drawn over it; and, for the first goal, the route the planner makes from
//! the start pose (the potential as a heat map, the obstacle margin, the
//! planned path, its mid-targets and the changeover point), with a legend.
//!
//! The route is planned again here, from the frames rendered at the start
//! pose and the true projections of the end effector and the goal: what
//! the controller planned from the tracker's sightings, which are within
//! 0.05 px of those (a figure from ground truth, as the metrics are).

use std::path::Path;
use vm_msgs::pixel;
use vm_raster::{Canvas, Rgb};
use vm_sim::Config;
use vm_world::{Arm, Camera, Vec3};

fn colour(code: u8) -> Rgb {
    match code {
        c if c >= pixel::TARGET_BASE => Rgb(230, 60, 40),
        c if c >= pixel::END_EFFECTOR_BASE => Rgb(40, 200, 60),
        pixel::ARM => Rgb(150, 150, 160),
        pixel::OBSTACLE => Rgb(90, 70, 50),
        _ => Rgb(245, 245, 240),
    }
}

/// The first goal's route, planned from the start pose.
pub struct PlannedRoute {
    /// The route.
    pub route: vm_control::Route,
    /// The end effector at the start, per camera.
    pub start: [vm_cell::Sighting; 3],
    /// The goal, per camera.
    pub goal: [vm_cell::Sighting; 3],
    /// The obstacle region inflated by the margin, per camera.
    pub margin: [vm_planner::Mask; 3],
}

/// Plans the route from `start_rad` to `goal` as the controller would, on
/// ground truth; `None` when there is none (the figure then shows the run
/// only).
pub fn plan_first_goal(
    cfg: &Config,
    maps: &vm_mapfile::MapFile,
    start_rad: &[f64],
    goal: Vec3,
    plan_camera: Option<usize>,
) -> Option<PlannedRoute> {
    let renderers = crate::setup::renderers(cfg);
    let side = vm_msgs::FRAME_SIDE_PX;
    let mut codes = vec![0u8; side * side];
    let mut raw = Vec::new();
    let mut start = [None; 3];
    let mut at_goal = [None; 3];
    for (c, r) in renderers.iter().enumerate() {
        let t = r.render(start_rad, Some(goal), &mut codes);
        raw.push(vm_control::mask_from_codes(
            &codes,
            side,
            pixel::OBSTACLE,
            None,
        ));
        start[c] = (t.end_effector_whole == 1).then_some(t.end_effector_uv_px);
        at_goal[c] = (t.target_whole == 1).then_some(t.target_uv_px);
    }
    let raw: [vm_planner::Mask; 3] = raw.try_into().ok()?;
    let cams = [maps.maps[0].cameras(), maps.maps[1].cameras()];
    let ctx = vm_control::RouteContext::new(raw, cams, &maps.database, cfg.planner.margin_px);
    let params = cfg.planner.route_params(cfg.som.output);
    let route =
        vm_control::plan_route(&ctx, &params, &maps.maps, &start, &at_goal, plan_camera).ok()?;
    let margin = [0, 1, 2].map(|c| ctx.masks(c).1.clone());
    Some(PlannedRoute {
        route,
        start,
        goal: at_goal,
        margin,
    })
}

/// Draws camera `cam`'s part of the route: the heat map of log10 ψ of the
/// leg planned in it, the margin's edge, the planned path and mid-targets.
fn draw_route(canvas: &mut Canvas, p: &PlannedRoute, cam: usize, maps: [[usize; 2]; 2]) {
    let side = vm_msgs::FRAME_SIDE_PX;
    if let Some(leg) = p.route.legs.iter().find(|l| l.camera == cam) {
        let psi = &leg.potential;
        for y in 0..psi.height().min(side) {
            for x in 0..psi.width().min(side) {
                let v = psi.at(x, y);
                if v > 0.0 {
                    let c = vm_raster::heat((v.log10() + 6.0) / 6.0);
                    canvas.blend(x as i64, y as i64, c, 0.45);
                }
            }
        }
    }
    // The margin's edge: inflated pixels with a free neighbour.
    let m = &p.margin[cam];
    for y in 1..m.height().saturating_sub(1) {
        for x in 1..m.width().saturating_sub(1) {
            if m.get(x, y)
                && (!m.get(x - 1, y) || !m.get(x + 1, y) || !m.get(x, y - 1) || !m.get(x, y + 1))
            {
                canvas.blend(x as i64, y as i64, MARGIN, 1.0);
            }
        }
    }
    for leg in &p.route.legs {
        if leg.camera == cam {
            for s in leg.path.windows(2) {
                canvas.line(s[0], s[1], 2.0, PLANNED, 0.95);
            }
        }
        // Mid-targets, in each of the leg's map's cameras.
        let mc = maps[leg.map];
        if let Some(k) = mc.iter().position(|&c| c == cam) {
            for mid in &leg.mids {
                canvas.fill_disc([mid[2 * k], mid[2 * k + 1]], 2.5, PLANNED, 1.0);
            }
        }
    }
    if let Some(m) = p.route.middle.and_then(|m| m[cam]) {
        canvas.ring(m, 8.0, 2.5, MIDDLE, 1.0);
    }
}

const EXECUTED: Rgb = Rgb(30, 60, 220);
const PLANNED: Rgb = Rgb(20, 20, 20);
const MARGIN: Rgb = Rgb(200, 120, 40);
const MIDDLE: Rgb = Rgb(0, 190, 210);
const START: Rgb = Rgb(30, 60, 220);
const GOAL: Rgb = Rgb(230, 60, 40);

/// Writes `camera{k}-run.png` for each camera into `dir`; with `plan`, the
/// first goal's route under the run's path, and a legend.
pub fn trajectories(
    cfg: &Config,
    poses: &[[f64; vm_msgs::MAX_JOINTS]],
    goal: Option<Vec3>,
    plan: Option<(&PlannedRoute, [[usize; 2]; 2])>,
    dir: &Path,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    let arm = Arm::new(cfg.arm.clone());
    let renderers = crate::setup::renderers(cfg);
    let n = cfg.arm.joints.len();
    let Some(last) = poses.last() else {
        return Ok(());
    };
    for (k, spec) in cfg.cameras.iter().enumerate() {
        let camera = Camera::new(spec.clone());
        let r = &renderers[k];
        let side = vm_msgs::FRAME_SIDE_PX;
        let mut codes = vec![0u8; side * side];
        r.render(&last[..n], goal, &mut codes);
        let mut canvas = Canvas::new(side as u32, side as u32, Rgb(255, 255, 255));
        for (i, &c) in codes.iter().enumerate() {
            canvas.blend((i % side) as i64, (i / side) as i64, colour(c), 1.0);
        }
        if let Some((p, maps)) = plan {
            draw_route(&mut canvas, p, k, maps);
        }
        let pts: Vec<[f64; 2]> = poses
            .iter()
            .filter_map(|p| camera.project_point(arm.end_effector(&p[..n])))
            .collect();
        for w in pts.windows(2) {
            canvas.line(w[0], w[1], 2.0, EXECUTED, 0.9);
        }
        if let Some(p) = pts.first() {
            canvas.ring(*p, 6.0, 2.0, START, 1.0);
        }
        if let Some(g) = plan.and_then(|(p, _)| p.goal[k]) {
            canvas.cross(g, 7.0, 2.0, GOAL, 1.0);
        }
        let legend: Vec<(&str, Rgb)> = match plan {
            Some(_) => vec![
                ("executed path (end effector)", EXECUTED),
                ("start (ring)", START),
                ("first goal (cross)", GOAL),
                ("planned path, mid-targets (dots)", PLANNED),
                ("obstacle margin (edge)", MARGIN),
                ("changeover point M (ring)", MIDDLE),
                ("potential, log10 psi (heat)", Rgb(250, 200, 60)),
            ],
            None => vec![
                ("executed path (end effector)", EXECUTED),
                ("start (ring)", START),
            ],
        };
        let title = format!("camera {}", k + 1);
        let path = dir.join(format!("camera{}-run.png", k + 1));
        crate::plots::with_legend(&canvas, &title, &legend, &path)?;
    }
    Ok(())
}
