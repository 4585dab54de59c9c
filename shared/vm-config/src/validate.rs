//! Raw → typed, with range checks. Errors are `(field, message)`.

use crate::raw::*;
use vm_cell::{MAX_JOINTS, NUM_CAMERAS};
use vm_som::{
    Anchor, LearnParams, Manipulability, MapInit, OutputParams, RankPolicy, Schedule, Schedules,
};
use vm_world::{ArmSpec, CameraSpec, JointSpec, ObstacleSpec, SamplerSpec, Vec3};

type VResult<T> = Result<T, (String, String)>;

/// A validated configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// The arm (world side only).
    pub arm: ArmSpec,
    /// The three cameras, index 0 = camera 1 (world side only).
    pub cameras: [CameraSpec; NUM_CAMERAS],
    /// The obstacles (world side only).
    pub obstacles: Vec<ObstacleSpec>,
    /// Where targets are drawn (world side only).
    pub workspace: SamplerSpec,
    /// Everything the learner and controller take.
    pub som: SomConfig,
    /// Training run settings.
    pub training: TrainingConfig,
    /// Evaluation settings.
    pub eval: EvalConfig,
    /// Image-space planning.
    pub planner: PlannerConfig,
    /// Named start/goal scenarios (world side: the simulator shows them to
    /// the cameras as markers).
    pub scenarios: Vec<Scenario>,
    /// The real-time process group.
    pub group: GroupConfig,
}

/// The real-time process group: its cycle, each stage's settings and the
/// supervisor's policy.
#[derive(Clone, Debug, PartialEq)]
pub struct GroupConfig {
    /// Cycle period of the servo (the clock master), µs.
    pub period_us: u64,
    /// Largest joint speed of the servo, rad/s.
    pub servo_max_velocity_radps: f64,
    /// A command beyond a joint limit by more than this is refused, rad.
    pub servo_range_tolerance_rad: f64,
    /// Radius of the end-effector and target markers (lamps), m.
    pub marker_radius_m: f64,
    /// A frame that has not reached the tracker this share of the period
    /// after the `JointState` was sent makes its camera stale for the cycle.
    pub frame_deadline_ratio: f64,
    /// The servo's joint speed limit while the maps learn online (the
    /// learner commands poses directly, not paths), rad/s.
    pub learn_servo_max_velocity_radps: f64,
    /// The tracker looks for a marker within its last extent plus this, px.
    pub tracker_search_radius_px: f64,
    /// A blob whose second moment exceeds a disc's of the same area by this
    /// ratio is flagged partial.
    pub tracker_partial_ratio: f64,
    /// The controller ramps its joint command at most this fast, rad/s.
    pub controller_max_joint_speed_radps: f64,
    /// The arm has settled on a command within this, rad.
    pub controller_settle_rad: f64,
    /// A target sighting that moves this far is a new goal, px.
    pub goal_change_px: f64,
    /// A new goal is planned for once its view has held still this many
    /// cycles.
    pub goal_settle_cycles: u32,
    /// A process silent this long is hung, ms.
    pub heartbeat_deadline_ms: u64,
    /// Each process must report ready within this, s.
    pub ready_timeout_s: f64,
    /// Between SIGTERM and SIGKILL on stop, ms.
    pub stop_grace_ms: u64,
    /// Restart delay: first, and the cap it doubles up to, ms.
    pub restart_backoff_ms: [u64; 2],
    /// At most this many restarts of one process ...
    pub max_restarts: u32,
    /// ... within this window, s; past that the group stops.
    pub restart_window_s: f64,
    /// `SCHED_FIFO` priority of the members where allowed (0: normal
    /// scheduling).
    pub realtime_priority: u32,
    /// For this long after a member's (re)start, its heartbeat deadline is
    /// at least this long, ms.
    pub startup_grace_ms: u64,
}

/// Image-space planning settings.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannerConfig {
    /// The obstacle's image region is grown by this much, px.
    pub margin_px: f64,
    /// Step s of the descent, Eq. (29)-(30), px.
    pub step_px: f64,
    /// Relative residual the potential is solved to (where the path can go).
    pub relative_tolerance: f64,
    /// Most V-cycles per solve.
    pub max_iterations: usize,
    /// Mid-targets are taken this far apart along the planned path, px.
    pub mid_target_spacing_px: f64,
    /// The arm moves between poses in joint steps of at most this, radians
    /// (every intermediate pose is checked for collision).
    pub joint_step_rad: f64,
    /// Visual-feedback corrections at each mid-target.
    pub feedback_steps: usize,
    /// A goal counts as reached within this image error, px.
    pub reach_tolerance_px: f64,
}

/// A named start and goal.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Name, e.g. `one-map`.
    pub name: String,
    /// Where the end effector starts, world metres.
    pub start_m: vm_world::Vec3,
    /// The goal marker, world metres.
    pub goal_m: vm_world::Vec3,
    /// Camera (0-based) whose image the collision-free path is planned in;
    /// `None`: the front camera that sees both ends.
    pub plan_camera: Option<usize>,
}

/// The learner's and controller's part of the config. Holds nothing about
/// the arm or the cameras beyond which camera indices each map reads.
#[derive(Clone, Debug, PartialEq)]
pub struct SomConfig {
    /// Neurons per map.
    pub neurons: usize,
    /// Camera indices (0-based) of map 1 and map 2.
    pub map_cameras: [[usize; 2]; 2],
    /// How fresh maps start.
    pub init: MapInit,
    /// Learning coefficients and variants.
    pub learn: LearnParams,
    /// Output after learning (Eq. 2–3).
    pub output: OutputParams,
}

/// Training run settings.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainingConfig {
    /// Learning targets (trials).
    pub targets: usize,
}

/// Evaluation settings.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalConfig {
    /// Default number of test targets.
    pub targets: usize,
}

fn err<T>(field: impl Into<String>, msg: impl Into<String>) -> VResult<T> {
    Err((field.into(), msg.into()))
}

/// `lo <= x <= hi`, NaN rejected.
fn range(field: &str, x: f64, lo: f64, hi: f64) -> VResult<f64> {
    if x >= lo && x <= hi {
        Ok(x)
    } else {
        err(field, format!("must be in [{lo}, {hi}], got {x}"))
    }
}

/// `x > 0` and finite.
fn positive(field: &str, x: f64) -> VResult<f64> {
    if x > 0.0 && x.is_finite() {
        Ok(x)
    } else {
        err(field, format!("must be a positive finite number, got {x}"))
    }
}

fn vec3(field: &str, v: [f64; 3]) -> VResult<Vec3> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(Vec3::new(v[0], v[1], v[2]))
    } else {
        err(field, format!("must be finite, got {v:?}"))
    }
}

fn unit(field: &str, v: [f64; 3]) -> VResult<Vec3> {
    let v = vec3(field, v)?;
    let n = v.length();
    if n < 1e-9 {
        return err(field, format!("must be a non-zero direction, got {v:?}"));
    }
    Ok(v / n)
}

fn schedule(field: &str, s: [f64; 2], lo: f64, hi: f64) -> VResult<Schedule> {
    range(&format!("{field}[0]"), s[0], lo, hi)?;
    range(&format!("{field}[1]"), s[1], lo, hi)?;
    Ok(Schedule {
        start: s[0],
        end: s[1],
    })
}

pub(crate) fn validate(raw: RawConfig) -> VResult<Config> {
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
    let som = validate_som(&raw.som, arm.joints.len())?;
    let training = TrainingConfig {
        targets: range("training.targets", raw.training.targets as f64, 1.0, 1e8)? as usize,
    };
    if training.targets < som.neurons {
        return err(
            "training.targets",
            format!(
                "must be at least som.neurons ({}), got {}",
                som.neurons, training.targets
            ),
        );
    }
    let p = &raw.planner;
    let planner = PlannerConfig {
        margin_px: range("planner.margin_px", p.margin_px, 0.0, 100.0)?,
        step_px: range("planner.step_px", p.step_px, 0.05, 50.0)?,
        relative_tolerance: range(
            "planner.relative_tolerance",
            p.relative_tolerance,
            1e-14,
            0.5,
        )?,
        max_iterations: range("planner.max_iterations", p.max_iterations as f64, 1.0, 1e7)?
            as usize,
        mid_target_spacing_px: range(
            "planner.mid_target_spacing_px",
            p.mid_target_spacing_px,
            0.5,
            200.0,
        )?,
        joint_step_rad: range("planner.joint_step_deg", p.joint_step_deg, 0.01, 45.0)?.to_radians(),
        feedback_steps: range(
            "planner.feedback_steps",
            p.feedback_steps as f64,
            0.0,
            100.0,
        )? as usize,
        reach_tolerance_px: range(
            "planner.reach_tolerance_px",
            p.reach_tolerance_px,
            0.0,
            100.0,
        )?,
    };
    let mut scenarios: Vec<Scenario> = Vec::new();
    for (i, sc) in raw.scenarios.iter().enumerate() {
        let f = format!("scenarios[{i}]");
        if sc.name.is_empty() || scenarios.iter().any(|s| s.name == sc.name) {
            return err(
                format!("{f}.name"),
                format!("must be a unique, non-empty name, got \"{}\"", sc.name),
            );
        }
        if let Some(c) = sc.plan_camera {
            if c == 0 || c > NUM_CAMERAS {
                return err(
                    format!("{f}.plan_camera"),
                    format!("must be a camera number in 1..={NUM_CAMERAS}, got {c}"),
                );
            }
        }
        scenarios.push(Scenario {
            name: sc.name.clone(),
            start_m: vec3(&format!("{f}.start_m"), sc.start_m)?,
            goal_m: vec3(&format!("{f}.goal_m"), sc.goal_m)?,
            plan_camera: sc.plan_camera.map(|c| c - 1),
        });
    }
    let eval = EvalConfig {
        targets: range("eval.targets", raw.eval.targets as f64, 1.0, 1e8)? as usize,
    };
    let group = validate_group(&raw.group)?;
    Ok(Config {
        arm,
        cameras,
        obstacles,
        workspace,
        som,
        training,
        eval,
        planner,
        scenarios,
        group,
    })
}

fn validate_group(g: &RawGroup) -> VResult<GroupConfig> {
    let period_us = range("group.period_us", g.period_us as f64, 100.0, 100_000.0)? as u64;
    let frame_deadline_ratio = range(
        "group.frame_deadline_ratio",
        g.frame_deadline_ratio,
        0.05,
        0.95,
    )?;
    let [b0, b1] = g.restart_backoff_ms;
    if b0 == 0 || b0 > b1 || b1 > 60_000 {
        return err(
            "group.restart_backoff_ms",
            format!("must be [first, cap] with 0 < first <= cap <= 60000, got [{b0}, {b1}]"),
        );
    }
    Ok(GroupConfig {
        period_us,
        servo_max_velocity_radps: range(
            "group.servo_max_velocity_degps",
            g.servo_max_velocity_degps,
            1.0,
            3600.0,
        )?
        .to_radians(),
        servo_range_tolerance_rad: range(
            "group.servo_range_tolerance_deg",
            g.servo_range_tolerance_deg,
            0.0,
            45.0,
        )?
        .to_radians(),
        marker_radius_m: range("group.marker_radius_m", g.marker_radius_m, 1e-4, 0.2)?,
        frame_deadline_ratio,
        learn_servo_max_velocity_radps: range(
            "group.learn_servo_max_velocity_degps",
            g.learn_servo_max_velocity_degps,
            1.0,
            36_000.0,
        )?
        .to_radians(),
        tracker_search_radius_px: range(
            "group.tracker_search_radius_px",
            g.tracker_search_radius_px,
            1.0,
            512.0,
        )?,
        tracker_partial_ratio: range(
            "group.tracker_partial_ratio",
            g.tracker_partial_ratio,
            1.0,
            10.0,
        )?,
        controller_max_joint_speed_radps: range(
            "group.controller_max_joint_speed_degps",
            g.controller_max_joint_speed_degps,
            0.1,
            3600.0,
        )?
        .to_radians(),
        controller_settle_rad: range(
            "group.controller_settle_deg",
            g.controller_settle_deg,
            1e-4,
            10.0,
        )?
        .to_radians(),
        goal_change_px: range("group.goal_change_px", g.goal_change_px, 0.1, 512.0)?,
        goal_settle_cycles: range(
            "group.goal_settle_cycles",
            g.goal_settle_cycles as f64,
            0.0,
            100_000.0,
        )? as u32,
        heartbeat_deadline_ms: range(
            "group.heartbeat_deadline_ms",
            g.heartbeat_deadline_ms as f64,
            5.0,
            60_000.0,
        )? as u64,
        ready_timeout_s: range("group.ready_timeout_s", g.ready_timeout_s, 0.1, 600.0)?,
        stop_grace_ms: range("group.stop_grace_ms", g.stop_grace_ms as f64, 0.0, 60_000.0)? as u64,
        restart_backoff_ms: [b0, b1],
        max_restarts: range("group.max_restarts", g.max_restarts as f64, 0.0, 1000.0)? as u32,
        restart_window_s: range("group.restart_window_s", g.restart_window_s, 0.1, 86_400.0)?,
        realtime_priority: range(
            "group.realtime_priority",
            g.realtime_priority as f64,
            0.0,
            99.0,
        )? as u32,
        startup_grace_ms: range(
            "group.startup_grace_ms",
            g.startup_grace_ms as f64,
            0.0,
            60_000.0,
        )? as u64,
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

fn output_rule(field: &str, v: &str) -> VResult<vm_som::OutputRule> {
    match v {
        "paper" => Ok(vm_som::OutputRule::Paper),
        "trapezoid" => Ok(vm_som::OutputRule::Trapezoid),
        other => err(
            field,
            format!("must be \"paper\" or \"trapezoid\", got \"{other}\""),
        ),
    }
}

fn validate_som(s: &RawSom, n_joints: usize) -> VResult<SomConfig> {
    let neurons = range("som.neurons", s.neurons as f64, 2.0, 100_000.0)? as usize;
    let mut map_cameras = [[0usize; 2]; 2];
    for (m, (name, cams)) in [
        ("som.map1_cameras", s.map1_cameras),
        ("som.map2_cameras", s.map2_cameras),
    ]
    .into_iter()
    .enumerate()
    {
        if cams[0] == cams[1] || cams.iter().any(|&c| c == 0 || c > NUM_CAMERAS) {
            return err(
                name,
                format!("must be two different camera numbers in 1..={NUM_CAMERAS}, got {cams:?}"),
            );
        }
        map_cameras[m] = [cams[0] - 1, cams[1] - 1];
    }
    let rank = RankPolicy {
        max_rank: range("som.jacobian_rank", s.jacobian_rank as f64, 1.0, 4.0)? as usize,
        relative_tolerance: range(
            "som.pinv_relative_tolerance",
            s.pinv_relative_tolerance,
            0.0,
            1.0,
        )?,
    };
    if rank.max_rank > n_joints {
        return err(
            "som.jacobian_rank",
            format!(
                "cannot exceed the joint count {n_joints}, got {}",
                rank.max_rank
            ),
        );
    }
    let manipulability = match s.manipulability.as_str() {
        "paper" => Manipulability::Paper,
        "log" => Manipulability::Log,
        other => {
            return err(
                "som.manipulability",
                format!("must be \"paper\" or \"log\", got \"{other}\""),
            )
        }
    };
    let anchor = match s.anchor.as_str() {
        "paper" => Anchor::Paper,
        "feedback" => Anchor::Feedback,
        other => {
            return err(
                "som.anchor",
                format!("must be \"paper\" or \"feedback\", got \"{other}\""),
            )
        }
    };
    let rule = output_rule("som.output_rule", &s.output_rule)?;
    let desire_rule = output_rule("som.desire_rule", &s.desire_rule)?;
    let weight_cutoff = range("som.weight_cutoff", s.weight_cutoff, 1e-12, 0.999)?;
    let sc = &s.schedule;
    let schedules = Schedules {
        eps_w: schedule("som.schedule.eps_w", sc.eps_w, 0.0, 1.0)?,
        eps_j: schedule("som.schedule.eps_j", sc.eps_j, 0.0, 1.0)?,
        eps_theta: schedule("som.schedule.eps_theta", sc.eps_theta, 0.0, 1.0)?,
        eps_xi_m: schedule("som.schedule.eps_xi_m", sc.eps_xi_m, 0.0, 1.0)?,
        eps_xi_o: schedule("som.schedule.eps_xi_o", sc.eps_xi_o, 0.0, 1.0)?,
        lambda: schedule("som.schedule.lambda", sc.lambda, 0.0, neurons as f64)?,
        kp: schedule("som.schedule.kp", sc.kp, 0.0, 100.0)?,
        explore_rad: schedule("som.schedule.explore_rad", sc.explore_rad, 0.0, 1.0)?,
        explore_null_rad: schedule(
            "som.schedule.explore_null_rad",
            sc.explore_null_rad,
            0.0,
            1.0,
        )?,
    };
    Ok(SomConfig {
        neurons,
        map_cameras,
        init: MapInit {
            theta_spread_rad: range(
                "som.init_theta_spread_rad",
                s.init_theta_spread_rad,
                0.0,
                3.2,
            )?,
            jacobian_scale_px_per_rad: range(
                "som.init_jacobian_px_per_rad",
                s.init_jacobian_px_per_rad,
                0.0,
                1e6,
            )?,
            rank,
        },
        learn: LearnParams {
            schedules,
            weight_cutoff,
            alpha_m: range("som.alpha_manipulability", s.alpha_manipulability, 0.0, 1e6)?,
            alpha_o: range("som.alpha_obstacle", s.alpha_obstacle, 0.0, 1e6)?,
            d0_m: positive("som.d0_m", s.d0_m)?,
            manipulability,
            anchor,
            max_step_rad: positive("som.max_step_rad", s.max_step_rad)?,
            babble_tries: range("som.babble_tries", s.babble_tries as f64, 0.0, 10_000.0)? as usize,
            babble_rad: range("som.babble_rad", s.babble_rad, 0.0, 10.0)?,
            babble_until: range("som.babble_until", s.babble_until, 0.0, 1.0)?,
            desire_rule,
            carry_theta: s.carry_theta,
        },
        output: OutputParams {
            lambda: range("som.output_lambda", s.output_lambda, 0.0, neurons as f64)?,
            weight_cutoff: range(
                "som.output_weight_cutoff",
                s.output_weight_cutoff,
                1e-12,
                0.999,
            )?,
            rule,
            robust: s.output_robust,
        },
    })
}
