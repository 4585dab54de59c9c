//! The file's schema, exactly as written (the `Raw` structs reject unknown
//! keys). Units are in the key names. Each part is validated by the crate
//! that owns its typed spec.

use serde::Deserialize;

#[derive(Deserialize, Debug, Clone)]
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
    #[serde(default)]
    pub group: RawGroup,
    #[serde(default)]
    pub hosts: RawHosts,
}

/// `[hosts]`: the two-host split (`supervisor run --host`, `--split`).
#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
pub struct RawHosts {
    pub cell: Vec<String>,
    pub control: Vec<String>,
    pub listen: String,
    pub connect: String,
    pub scout: bool,
    pub command_max_age_us: u64,
}

impl Default for RawHosts {
    fn default() -> Self {
        Self {
            cell: ["servo", "camera1", "camera2", "camera3", "tracker"]
                .map(String::from)
                .to_vec(),
            control: vec!["controller".into()],
            listen: "tcp/0.0.0.0:7447".into(),
            connect: "tcp/127.0.0.1:7447".into(),
            scout: false,
            command_max_age_us: 20_000,
        }
    }
}

/// The real-time process group. Every key has the default written in
/// `config/default.toml`, so configs made for learning alone still load.
#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
pub struct RawGroup {
    pub period_us: u64,
    pub servo_max_velocity_degps: f64,
    pub servo_range_tolerance_deg: f64,
    pub marker_radius_m: f64,
    pub frame_deadline_ratio: f64,
    pub learn_servo_max_velocity_degps: f64,
    pub tracker_search_radius_px: f64,
    pub tracker_partial_ratio: f64,
    pub controller_max_joint_speed_degps: f64,
    pub controller_settle_deg: f64,
    pub goal_change_px: f64,
    pub goal_settle_cycles: u32,
    pub heartbeat_deadline_ms: u64,
    pub ready_timeout_s: f64,
    pub stop_grace_ms: u64,
    pub restart_backoff_ms: [u64; 2],
    pub max_restarts: u32,
    pub restart_window_s: f64,
    pub realtime_priority: u32,
    pub startup_grace_ms: u64,
    pub cycle_cpu: RawCycleCpu,
    pub idle_poll: bool,
    pub render_ahead: bool,
    pub render_ahead_min_left: f64,
    pub record_frame_every: u64,
    pub warn_miss_ratio: f64,
    pub error_miss_ratio: f64,
    pub warn_p99_ratio: f64,
    pub error_p99_ratio: f64,
}

/// `group.cycle_cpu`: a CPU number or a word (`"auto"`, `"off"`).
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(untagged)]
pub enum RawCycleCpu {
    Cpu(i64),
    Word(String),
}

impl Default for RawGroup {
    fn default() -> Self {
        Self {
            period_us: 1000,
            servo_max_velocity_degps: 180.0,
            servo_range_tolerance_deg: 1.0,
            marker_radius_m: 0.01,
            frame_deadline_ratio: 0.6,
            learn_servo_max_velocity_degps: 36000.0,
            tracker_search_radius_px: 8.0,
            tracker_partial_ratio: 1.12,
            controller_max_joint_speed_degps: 60.0,
            controller_settle_deg: 0.02,
            goal_change_px: 3.0,
            goal_settle_cycles: 15,
            heartbeat_deadline_ms: 100,
            ready_timeout_s: 20.0,
            stop_grace_ms: 500,
            restart_backoff_ms: [20, 1000],
            max_restarts: 5,
            restart_window_s: 10.0,
            realtime_priority: 10,
            startup_grace_ms: 300,
            cycle_cpu: RawCycleCpu::Word("auto".into()),
            idle_poll: true,
            render_ahead: true,
            render_ahead_min_left: 0.6,
            record_frame_every: 10,
            warn_miss_ratio: 0.001,
            error_miss_ratio: 0.01,
            warn_p99_ratio: 0.6,
            error_p99_ratio: 0.95,
        }
    }
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub struct RawPlanner {
    pub margin_px: f64,
    pub step_px: f64,
    pub relative_tolerance: f64,
    pub max_iterations: usize,
    pub mid_target_spacing_px: f64,
    pub mid_target_path_weight: f64,
    pub joint_step_deg: f64,
    pub feedback_steps: usize,
    pub reach_tolerance_px: f64,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub struct RawScenario {
    pub name: String,
    pub start_m: [f64; 3],
    pub goal_m: [f64; 3],
    #[serde(default)]
    pub plan_camera: Option<usize>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub struct RawArm {
    pub base_m: [f64; 3],
    pub joints: Vec<RawJoint>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub struct RawJoint {
    pub name: String,
    pub axis: [f64; 3],
    pub link_m: [f64; 3],
    pub link_radius_m: f64,
    pub limits_deg: [f64; 2],
}

#[derive(Deserialize, Debug, Clone)]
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

#[derive(Deserialize, Debug, Clone)]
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

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub struct RawWorkspace {
    pub min_m: [f64; 3],
    pub max_m: [f64; 3],
    pub obstacle_margin_m: f64,
    pub pose_clearance_m: f64,
    pub ik_seeds: usize,
    pub max_draws_per_target: usize,
}

#[derive(Deserialize, Debug, Clone)]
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

#[derive(Deserialize, Debug, Clone)]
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

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub struct RawTraining {
    pub targets: usize,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub struct RawEval {
    pub targets: usize,
}
