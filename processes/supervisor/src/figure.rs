//! The run's picture: each camera's view of the cell at the end, as the
//! camera simulator renders it, with the end effector's path (ground truth)
//! drawn over it.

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

/// Writes `camera{k}-run.png` for each camera into `dir`.
pub fn trajectories(
    cfg: &Config,
    poses: &[[f64; vm_msgs::MAX_JOINTS]],
    goal: Option<Vec3>,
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
        let pts: Vec<[f64; 2]> = poses
            .iter()
            .filter_map(|p| camera.project_point(arm.end_effector(&p[..n])))
            .collect();
        for w in pts.windows(2) {
            canvas.line(w[0], w[1], 2.0, Rgb(30, 60, 220), 0.9);
        }
        if let Some(p) = pts.first() {
            canvas.ring(*p, 6.0, 2.0, Rgb(30, 60, 220), 1.0);
        }
        let path = dir.join(format!("camera{}-run.png", k + 1));
        canvas
            .save_png(&path)
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
    }
    Ok(())
}
