//! The real-time process group's settings (`[group]`): the cycle, each
//! stage's settings and the supervisor's policy.

use crate::check::{err, range, VResult};
use crate::raw::{RawCycleCpu, RawGroup};

/// Where the members' cycle threads run (`group.cycle_cpu`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CycleCpu {
    /// The last CPU the supervisor may use, when it may use two or more;
    /// else as [`CycleCpu::Off`].
    Auto,
    /// Where the scheduler puts them.
    Off,
    /// This CPU, always.
    Cpu(usize),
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
    /// The CPU the members' cycle threads share (the supervisor and the
    /// members' other threads keep off it).
    pub cycle_cpu: CycleCpu,
    /// While the group runs, idle CPUs poll instead of sleeping (a PM QoS
    /// latency of 0, held by the supervisor), where allowed.
    pub idle_poll: bool,
    /// The cameras render the next tick's pose as soon as the servo knows
    /// it (its command came), in the cycle's idle time, and send the frame
    /// at the tick; a frame whose pose or goal changed since is rendered at
    /// the tick. Frames are the same bit for bit either way.
    pub render_ahead: bool,
    /// ... when at least this share of the period is left once the
    /// command came; with less, the frames' rendering and the cameras'
    /// second wake-up would crowd the next tick, and they render at it.
    pub render_ahead_min_left: f64,
    /// A recording keeps the camera frames of every this many cycles (0:
    /// none, and the recorder does not subscribe to them).
    pub record_frame_every: u64,
    /// Deadline misses, as a share of cycles: past `warn` a second's status
    /// line is flagged; past `error` a run fails `--check`.
    pub miss_ratio: Thresholds,
    /// The e2e p99 as a share of the period, the same way.
    pub p99_ratio: Thresholds,
}

/// A warn and an error threshold (warn ≤ error).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Thresholds {
    /// Flagged on the status line.
    pub warn: f64,
    /// Fails `supervisor run --check`.
    pub error: f64,
}

fn thresholds(name: &str, warn: f64, error: f64, max: f64) -> VResult<Thresholds> {
    let w = range(&format!("group.warn_{name}"), warn, 0.0, max)?;
    let e = range(&format!("group.error_{name}"), error, 0.0, max)?;
    if w > e {
        return err(
            format!("group.warn_{name}"),
            format!("must not exceed group.error_{name} ({e}), got {w}"),
        );
    }
    Ok(Thresholds { warn: w, error: e })
}

impl GroupConfig {
    /// Validates `[group]`.
    pub fn validate(g: &RawGroup) -> VResult<Self> {
        validate_group(g)
    }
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
        cycle_cpu: cycle_cpu(&g.cycle_cpu)?,
        idle_poll: g.idle_poll,
        render_ahead: g.render_ahead,
        render_ahead_min_left: range(
            "group.render_ahead_min_left",
            g.render_ahead_min_left,
            0.0,
            1.0,
        )?,
        record_frame_every: range(
            "group.record_frame_every",
            g.record_frame_every as f64,
            0.0,
            1_000_000.0,
        )? as u64,
        miss_ratio: thresholds("miss_ratio", g.warn_miss_ratio, g.error_miss_ratio, 1.0)?,
        p99_ratio: thresholds("p99_ratio", g.warn_p99_ratio, g.error_p99_ratio, 100.0)?,
    })
}

impl std::str::FromStr for CycleCpu {
    type Err = String;

    /// `auto`, `off` or a CPU number (the command line's form).
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Self::Auto),
            "off" => Ok(Self::Off),
            n => match n.parse::<usize>() {
                Ok(c) if c < 1024 => Ok(Self::Cpu(c)),
                _ => Err(format!(
                    "must be auto, off or a CPU number in [0, 1023], got {n:?}"
                )),
            },
        }
    }
}

fn cycle_cpu(raw: &RawCycleCpu) -> VResult<CycleCpu> {
    const FIELD: &str = "group.cycle_cpu";
    match raw {
        RawCycleCpu::Cpu(n) if (0..1024).contains(n) => Ok(CycleCpu::Cpu(*n as usize)),
        RawCycleCpu::Word(w) if w == "auto" => Ok(CycleCpu::Auto),
        RawCycleCpu::Word(w) if w == "off" => Ok(CycleCpu::Off),
        RawCycleCpu::Cpu(n) => err(FIELD, format!("must be a CPU number in [0, 1023], got {n}")),
        RawCycleCpu::Word(w) => err(
            FIELD,
            format!("must be \"auto\", \"off\" or a CPU number, got {w:?}"),
        ),
    }
}
