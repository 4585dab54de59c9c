//! The world's part of the config (`[arm]`, `[[cameras]]`, `[[obstacles]]`,
//! `[workspace]`), validated into the simulator's specs. Only the world's
//! side reads it: the learner and the controller never do.

use crate::{ArmSpec, CameraSpec, JointSpec, ObstacleSpec, SamplerSpec, Vec3};
use vm_cell::{MAX_JOINTS, NUM_CAMERAS};
use vm_config::check::{err, finite3, positive, range, VResult};
use vm_config::raw::{RawArm, RawCamera, RawConfig};
use vm_config::{ConfigError, Document};

/// The simulated cell as the config describes it.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldSpec {
    /// The arm.
    pub arm: ArmSpec,
    /// The three cameras, index 0 = camera 1.
    pub cameras: [CameraSpec; NUM_CAMERAS],
    /// The obstacles.
    pub obstacles: Vec<ObstacleSpec>,
    /// Where targets are drawn.
    pub workspace: SamplerSpec,
}

impl WorldSpec {
    /// Validates the world's part of `doc`.
    pub fn from_document(doc: &Document) -> Result<Self, ConfigError> {
        doc.section(validate_world)
    }
}

fn vec3(field: &str, v: [f64; 3]) -> VResult<Vec3> {
    let [x, y, z] = finite3(field, v)?;
    Ok(Vec3::new(x, y, z))
}

fn unit(field: &str, v: [f64; 3]) -> VResult<Vec3> {
    let v = vec3(field, v)?;
    let n = v.length();
    if n < 1e-9 {
        return err(field, format!("must be a non-zero direction, got {v:?}"));
    }
    Ok(v / n)
}

/// Validates `[arm]`, `[[cameras]]`, `[[obstacles]]` and `[workspace]`.
pub fn validate_world(raw: &RawConfig) -> VResult<WorldSpec> {
    let arm = validate_arm(&raw.arm)?;
    if raw.cameras.len() != NUM_CAMERAS {
        return err(
            "cameras",
            format!(
                "exactly {NUM_CAMERAS} cameras are needed (two front, one top), got {}",
                raw.cameras.len()
            ),
        );
    }
    let mut cameras = Vec::with_capacity(NUM_CAMERAS);
    for (i, c) in raw.cameras.iter().enumerate() {
        cameras.push(validate_camera(&format!("cameras[{i}]"), c)?);
    }
    let cameras: [CameraSpec; NUM_CAMERAS] = cameras.try_into().expect("length checked");
    let mut obstacles = Vec::new();
    for (i, o) in raw.obstacles.iter().enumerate() {
        let f = format!("obstacles[{i}]");
        let size = vec3(&format!("{f}.size_m"), o.size_m)?;
        if !(size.x > 0.0 && size.y > 0.0 && size.z > 0.0) {
            return err(
                format!("{f}.size_m"),
                format!("every side must be positive, got {size:?}"),
            );
        }
        obstacles.push(ObstacleSpec {
            center_m: vec3(&format!("{f}.center_m"), o.center_m)?,
            half_extents_m: size * 0.5,
            yaw_rad: range(&format!("{f}.yaw_deg"), o.yaw_deg, -360.0, 360.0)?.to_radians(),
        });
    }
    let w = &raw.workspace;
    let min_m = vec3("workspace.min_m", w.min_m)?;
    let max_m = vec3("workspace.max_m", w.max_m)?;
    if !(min_m.x < max_m.x && min_m.y < max_m.y && min_m.z < max_m.z) {
        return err(
            "workspace.max_m",
            format!("must exceed workspace.min_m on every axis, got min {min_m:?} max {max_m:?}"),
        );
    }
    let workspace = SamplerSpec {
        min_m,
        max_m,
        obstacle_margin_m: range(
            "workspace.obstacle_margin_m",
            w.obstacle_margin_m,
            0.0,
            10.0,
        )?,
        pose_clearance_m: range("workspace.pose_clearance_m", w.pose_clearance_m, 0.0, 10.0)?,
        ik_seeds: range("workspace.ik_seeds", w.ik_seeds as f64, 1.0, 1000.0)? as usize,
        max_draws_per_target: range(
            "workspace.max_draws_per_target",
            w.max_draws_per_target as f64,
            1.0,
            1e7,
        )? as usize,
    };
    Ok(WorldSpec {
        arm,
        cameras,
        obstacles,
        workspace,
    })
}

fn validate_arm(a: &RawArm) -> VResult<ArmSpec> {
    if a.joints.is_empty() || a.joints.len() > MAX_JOINTS {
        return err(
            "arm.joints",
            format!("needs 1 to {MAX_JOINTS} joints, got {}", a.joints.len()),
        );
    }
    let mut joints = Vec::new();
    for (i, j) in a.joints.iter().enumerate() {
        let f = format!("arm.joints[{i}]");
        let [lo, hi] = j.limits_deg;
        range(&format!("{f}.limits_deg[0]"), lo, -360.0, 360.0)?;
        range(&format!("{f}.limits_deg[1]"), hi, -360.0, 360.0)?;
        if lo >= hi {
            return err(
                format!("{f}.limits_deg"),
                format!(
                    "min must be below max, got [{lo}, {hi}] (joint \"{}\")",
                    j.name
                ),
            );
        }
        joints.push(JointSpec {
            axis: unit(&format!("{f}.axis"), j.axis)?,
            link_m: vec3(&format!("{f}.link_m"), j.link_m)?,
            link_radius_m: range(&format!("{f}.link_radius_m"), j.link_radius_m, 0.0, 1.0)?,
            limits_rad: [lo.to_radians(), hi.to_radians()],
        });
    }
    Ok(ArmSpec {
        base_m: vec3("arm.base_m", a.base_m)?,
        joints,
    })
}

fn validate_camera(f: &str, c: &RawCamera) -> VResult<CameraSpec> {
    let position_m = vec3(&format!("{f}.position_m"), c.position_m)?;
    let look_at_m = vec3(&format!("{f}.look_at_m"), c.look_at_m)?;
    let forward = look_at_m - position_m;
    if forward.length() < 1e-6 {
        return err(format!("{f}.look_at_m"), "must differ from position_m");
    }
    let up = unit(&format!("{f}.up"), c.up)?;
    if forward.normalize().cross(up).length() < 1e-3 {
        return err(
            format!("{f}.up"),
            format!(
                "must not be parallel to the viewing direction of camera \"{}\"",
                c.name
            ),
        );
    }
    let [w, h] = c.resolution_px;
    let side = vm_cell::FRAME_SIDE_PX as u32;
    if w != side || h != side {
        return err(
            format!("{f}.resolution_px"),
            format!("must be [{side}, {side}], the size of the frame message, got [{w}, {h}]"),
        );
    }
    Ok(CameraSpec {
        position_m,
        look_at_m,
        up,
        focal_px: [
            positive(&format!("{f}.focal_px[0]"), c.focal_px[0])?,
            positive(&format!("{f}.focal_px[1]"), c.focal_px[1])?,
        ],
        principal_px: [
            range(
                &format!("{f}.principal_px[0]"),
                c.principal_px[0],
                0.0,
                w as f64,
            )?,
            range(
                &format!("{f}.principal_px[1]"),
                c.principal_px[1],
                0.0,
                h as f64,
            )?,
        ],
        resolution_px: [w, h],
    })
}
