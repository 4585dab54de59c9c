//! The file's schema, exactly as written. Units are in the key names.

use serde::Deserialize;

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct RawConfig {
    pub arm: RawArm,
    pub cameras: Vec<RawCamera>,
    #[serde(default)]
    pub obstacles: Vec<RawObstacle>,
    pub workspace: RawWorkspace,
    pub som: RawSom,
    pub training: RawTraining,
    pub eval: RawEval,
    pub planner: RawPlanner,
    #[serde(default)]
    pub scenarios: Vec<RawScenario>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct RawPlanner {
    pub margin_px: f64,
    pub step_px: f64,
    pub relative_tolerance: f64,
    pub max_iterations: usize,
    pub mid_target_spacing_px: f64,
    pub joint_step_deg: f64,
    pub feedback_steps: usize,
    pub reach_tolerance_px: f64,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct RawScenario {
    pub name: String,
    pub start_m: [f64; 3],
    pub goal_m: [f64; 3],
    #[serde(default)]
    pub plan_camera: Option<usize>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct RawArm {
    pub base_m: [f64; 3],
    pub joints: Vec<RawJoint>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct RawJoint {
    pub name: String,
    pub axis: [f64; 3],
    pub link_m: [f64; 3],
    pub link_radius_m: f64,
    pub limits_deg: [f64; 2],
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct RawCamera {
    pub name: String,
    pub position_m: [f64; 3],
    pub look_at_m: [f64; 3],
    pub up: [f64; 3],
    pub focal_px: [f64; 2],
    pub principal_px: [f64; 2],
    pub resolution_px: [u32; 2],
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct RawObstacle {
    /// For people reading the file; not used.
    #[allow(dead_code)]
    pub name: String,
    pub center_m: [f64; 3],
    pub size_m: [f64; 3],
    #[serde(default)]
    pub yaw_deg: f64,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct RawWorkspace {
    pub min_m: [f64; 3],
    pub max_m: [f64; 3],
    pub obstacle_margin_m: f64,
    pub pose_clearance_m: f64,
    pub ik_seeds: usize,
    pub max_draws_per_target: usize,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct RawSom {
    pub neurons: usize,
    pub map1_cameras: [usize; 2],
    pub map2_cameras: [usize; 2],
    pub jacobian_rank: usize,
    pub pinv_relative_tolerance: f64,
    pub weight_cutoff: f64,
    pub output_lambda: f64,
    pub output_rule: String,
    pub output_robust: bool,
    pub output_weight_cutoff: f64,
    pub alpha_manipulability: f64,
    pub alpha_obstacle: f64,
    pub d0_m: f64,
    pub manipulability: String,
    pub anchor: String,
    pub max_step_rad: f64,
    pub babble_tries: usize,
    pub babble_rad: f64,
    pub babble_until: f64,
    pub desire_rule: String,
    pub carry_theta: bool,
    pub init_theta_spread_rad: f64,
    pub init_jacobian_px_per_rad: f64,
    pub schedule: RawSchedules,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct RawSchedules {
    pub eps_w: [f64; 2],
    pub eps_j: [f64; 2],
    pub eps_theta: [f64; 2],
    pub eps_xi_m: [f64; 2],
    pub eps_xi_o: [f64; 2],
    pub lambda: [f64; 2],
    pub kp: [f64; 2],
    pub explore_rad: [f64; 2],
    pub explore_null_rad: [f64; 2],
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct RawTraining {
    pub targets: usize,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct RawEval {
    pub targets: usize,
}
