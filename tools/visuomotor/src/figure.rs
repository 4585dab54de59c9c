//! Figures like the paper's Fig. 3 and 4: each camera's view with the
//! obstacle, the targets, the reached end-effector positions and the arm
//! poses, drawn from ground truth.

use crate::eval::TargetResult;
use anyhow::Context;
use std::path::{Path, PathBuf};
use vm_cell::{MAX_JOINTS, NUM_CAMERAS};
use vm_raster::{convex_hull, Canvas, Rgb};
use vm_world::{SimCell, Vec3};

const BACKGROUND: Rgb = Rgb(28, 30, 34);
const OBSTACLE: Rgb = Rgb(190, 70, 60);
const ARM: [Rgb; 2] = [Rgb(90, 160, 230), Rgb(120, 210, 140)];
const TARGET: Rgb = Rgb(250, 250, 250);
const REACHED: Rgb = Rgb(255, 200, 40);
const HIDDEN: Rgb = Rgb(120, 120, 120);

/// Writes camera `cam`'s canvas as `{stem}_camera{k}.png` in `dir`.
fn save_view(canvas: &Canvas, dir: &Path, stem: &str, cam: usize) -> anyhow::Result<PathBuf> {
    let path = dir.join(format!("{stem}_camera{}.png", cam + 1));
    canvas
        .save_png(&path)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Draws the obstacles of the scene into a camera's canvas.
pub fn draw_obstacles(canvas: &mut Canvas, cell: &SimCell, cam: usize) {
    for i in 0..cell.scene().obstacles().len() {
        let pts: Vec<[f64; 2]> = cell
            .scene()
            .obstacle_corners(i)
            .iter()
            .filter_map(|&p| cell.cameras()[cam].project_point_unbounded(p))
            .collect();
        canvas.fill_convex_polygon(&convex_hull(&pts), OBSTACLE, 0.85);
    }
}

/// Draws an arm pose as its chain of links, `width` pixels wide.
pub fn draw_arm(
    canvas: &mut Canvas,
    cell: &SimCell,
    cam: usize,
    theta: &[f64],
    colour: Rgb,
    alpha: f64,
) {
    let t = cell.arm().clamped(theta);
    let mut pts = [Vec3::ZERO; MAX_JOINTS + 1];
    cell.arm().forward_kinematics(&t, &mut pts);
    let n = cell.arm().n_joints();
    let camera = &cell.cameras()[cam];
    for k in 0..n {
        if let (Some(a), Some(b)) = (
            camera.project_point_unbounded(pts[k]),
            camera.project_point_unbounded(pts[k + 1]),
        ) {
            canvas.line(a, b, 2.0, colour, alpha);
        }
    }
}

/// Writes one PNG per camera for `results`, named `{stem}_camera{k}.png`.
pub fn draw_views(
    cell: &SimCell,
    results: &[TargetResult],
    dir: &Path,
    stem: &str,
) -> anyhow::Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    for cam in 0..NUM_CAMERAS {
        let [w, h] = cell.cameras()[cam].resolution_px();
        let mut canvas = Canvas::new(w, h, BACKGROUND);
        draw_obstacles(&mut canvas, cell, cam);
        let nj = cell.arm().n_joints();
        for r in results {
            draw_arm(
                &mut canvas,
                cell,
                cam,
                &r.theta.as_slice()[..nj],
                ARM[r.map],
                0.35,
            );
        }
        for r in results {
            let camera = &cell.cameras()[cam];
            let t = cell.arm().clamped(r.theta.as_slice());
            if let Some(p) = camera.project_point_unbounded(cell.arm().end_effector(&t)) {
                canvas.cross(p, 4.0, 1.5, REACHED, 1.0);
            }
            if let Some(p) = camera.project_point_unbounded(r.target.position_m) {
                let seen = r.target.view.image[cam].is_some();
                canvas.ring(p, 5.0, 1.5, if seen { TARGET } else { HIDDEN }, 1.0);
            }
        }
        written.push(save_view(&canvas, dir, stem, cam)?);
    }
    Ok(written)
}

/// Fig. 3 (targets both maps see) and Fig. 4 (targets only one map sees).
pub fn draw_fig3_fig4(
    cell: &SimCell,
    results: &[TargetResult],
    dir: &Path,
    per_figure: usize,
) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let both: Vec<TargetResult> = results
        .iter()
        .filter(|r| r.both)
        .take(per_figure)
        .cloned()
        .collect();
    let one: Vec<TargetResult> = results
        .iter()
        .filter(|r| !r.both)
        .take(per_figure)
        .cloned()
        .collect();
    let mut out = draw_views(cell, &both, dir, "fig3_both_maps")?;
    out.extend(draw_views(cell, &one, dir, "fig4_one_map")?);
    Ok(out)
}

/// Figures like the paper's Fig. 5 and 6: per camera, the obstacle, the
/// potential as a heat map (in the camera a segment was planned in), the
/// planned path, the executed end-effector track and some arm poses.
pub fn draw_plan(
    cell: &SimCell,
    trace: &crate::plan::PlanTrace,
    goal_m: Vec3,
    dir: &Path,
    stem: &str,
) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut written = Vec::new();
    for cam in 0..NUM_CAMERAS {
        let [w, h] = cell.cameras()[cam].resolution_px();
        let mut canvas = Canvas::new(w, h, BACKGROUND);
        // Heat map of log10 ψ for the first segment planned in this camera.
        if let Some((_, psi, _)) = trace.segments.iter().find(|s| s.0 == cam) {
            for y in 0..psi.height().min(h as usize) {
                for x in 0..psi.width().min(w as usize) {
                    let v = psi.at(x, y);
                    if v > 0.0 {
                        let c = vm_raster::heat((v.log10() + 6.0) / 6.0);
                        canvas.blend(x as i64, y as i64, c, 0.55);
                    }
                }
            }
        }
        draw_obstacles(&mut canvas, cell, cam);
        let nj = cell.arm().n_joints();
        let every = (trace.poses.len() / 12).max(1);
        for (k, pose) in trace.poses.iter().enumerate() {
            if k % every == 0 || k + 1 == trace.poses.len() {
                draw_arm(&mut canvas, cell, cam, &pose[..nj], ARM[0], 0.3);
            }
        }
        // Executed end-effector track.
        let camera = &cell.cameras()[cam];
        let track: Vec<[f64; 2]> = trace
            .poses
            .iter()
            .filter_map(|p| camera.project_point_unbounded(cell.arm().end_effector(&p[..nj])))
            .collect();
        for s in track.windows(2) {
            canvas.line(s[0], s[1], 2.0, REACHED, 0.9);
        }
        for (c, _, path) in &trace.segments {
            if *c == cam {
                for s in path.windows(2) {
                    canvas.line(s[0], s[1], 1.5, Rgb(255, 255, 255), 0.9);
                }
            }
        }
        if let Some(m) = trace.middle.and_then(|m| m[cam]) {
            canvas.ring(m, 6.0, 2.0, Rgb(120, 200, 255), 1.0);
        }
        if let Some(p) = camera.project_point_unbounded(goal_m) {
            canvas.ring(p, 5.0, 1.5, TARGET, 1.0);
        }
        written.push(save_view(&canvas, dir, stem, cam)?);
    }
    Ok(written)
}
