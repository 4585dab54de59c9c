//! Cycle stamps carried along the chain, and the per-cycle reports the
//! supervisor collects (polled, no wake-up).

use super::{check_finite, check_header, Header, Invalid};
use iceoryx2::prelude::*;
use vm_cell::{MAX_JOINTS, NUM_CAMERAS};

/// The `CLOCK_MONOTONIC` stamps of one cycle, ns, filled in stage by stage
/// and carried forward in [`crate::Observation`] and [`crate::JointCommand`],
/// so that the servo, which closes the loop, knows every hop of the cycle. A
/// stamp of 0 means "did not happen" (a stale camera, say).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("VmTraceV1")]
#[repr(C)]
pub struct Trace {
    /// `servo_sim` sent the `JointState`.
    pub state_sent_ns: u64,
    /// Each camera received the `JointState`.
    pub camera_in_ns: [u64; NUM_CAMERAS],
    /// Each camera sent its frame.
    pub camera_sent_ns: [u64; NUM_CAMERAS],
    /// Each camera's rendering time.
    pub camera_exec_ns: [u64; NUM_CAMERAS],
    /// The tracker had the last frame it waited for.
    pub tracker_in_ns: u64,
    /// The tracker sent the `Observation`.
    pub tracker_sent_ns: u64,
    /// The tracker's work time.
    pub tracker_exec_ns: u64,
    /// The controller received the `Observation`.
    pub controller_in_ns: u64,
    /// The controller sent the `JointCommand`.
    pub controller_sent_ns: u64,
    /// The controller's work time.
    pub controller_exec_ns: u64,
    /// `servo_sim` received the `JointCommand`.
    pub command_in_ns: u64,
    /// `servo_sim`'s work time for the tick (dynamics, ground truth).
    pub servo_exec_ns: u64,
}

/// One finished cycle, from `servo_sim` to the supervisor: the stamps, the
/// ground truth and the counters.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("VmCycleReportV5")]
#[repr(C)]
pub struct CycleReport {
    /// Common header; `seq` is the tick.
    pub header: Header,
    /// The cycle's stamps (`command_in_ns` 0: the command did not come).
    pub trace: Trace,
    /// Joint angles at the tick, rad.
    pub joint_rad: [f64; MAX_JOINTS],
    /// The command that answered the tick, rad (0 when none came).
    pub command_rad: [f64; MAX_JOINTS],
    /// Smallest link clearance at the tick, m.
    pub min_clearance_m: f64,
    /// The goal marker, world m.
    pub goal_m: [f64; 3],
    /// The goal's number.
    pub goal_id: u64,
    /// Commands refused so far.
    pub rejected_commands: u64,
    /// Deadline misses so far.
    pub deadline_misses: u64,
    /// 1 when a link touches an obstacle.
    pub collision: u32,
    /// 1 when this tick's command missed its deadline.
    pub missed: u32,
    /// Number of joints.
    pub n_joints: u32,
    /// The map the command came from (0: holding, or no command).
    pub map: u32,
    /// How late the servo woke for the tick that opened this cycle, ns: the
    /// machine's share of the cycle (its timer and scheduler), which the
    /// chain's deadline does not move for.
    pub tick_late_ns: u64,
    /// The cycle missed, and the servo acted instead on a command that came
    /// late, computed from the state this many ticks before (0: none; see
    /// `servo_sim --command-max-age-us`).
    pub late_command_age: u32,
    /// Padding, 0.
    pub reserved: u32,
}

impl CycleReport {
    /// Checks the header, the joint count, the map, the flags and the
    /// angles.
    pub fn validate(&self) -> Result<(), Invalid> {
        check_header(&self.header)?;
        let n = self.n_joints as usize;
        if n == 0 || n > MAX_JOINTS {
            return Err(Invalid::Count("n_joints", self.n_joints));
        }
        if self.map > 2 {
            return Err(Invalid::Count("map", self.map));
        }
        if self.collision > 1 || self.missed > 1 {
            return Err(Invalid::Count("collision", self.collision.max(self.missed)));
        }
        check_finite("joint_rad", &self.joint_rad[..n])?;
        check_finite("command_rad", &self.command_rad[..n])?;
        if self.min_clearance_m.is_nan() {
            return Err(Invalid::NotFinite("min_clearance_m", 0));
        }
        Ok(())
    }
}

/// The tracker's error against ground truth for one cycle, to the
/// supervisor.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("VmTrackerReportV3")]
#[repr(C)]
pub struct TrackerReport {
    /// Common header; `seq` is the tick.
    pub header: Header,
    /// Centroid error, px, end effector in cameras 1–3 then target in
    /// cameras 1–3; NaN where the marker was not seen whole.
    pub error_px: [f64; 2 * NUM_CAMERAS],
    /// Markers found but flagged partial this cycle.
    pub partial: u32,
    /// Bit c set: camera c+1 was stale.
    pub stale_mask: u32,
    /// How long each camera spent rendering its frame ahead of the tick,
    /// ns (0: rendered at the tick, or stale).
    pub ahead_ns: [u32; NUM_CAMERAS],
    /// Padding, 0.
    pub reserved: u32,
}

impl TrackerReport {
    /// Checks the header, the mask and the errors (NaN: not seen whole;
    /// never negative or infinite).
    pub fn validate(&self) -> Result<(), Invalid> {
        check_header(&self.header)?;
        if self.stale_mask >= 1 << NUM_CAMERAS || self.partial > 2 * NUM_CAMERAS as u32 {
            return Err(Invalid::Count("stale_mask", self.stale_mask));
        }
        match self
            .error_px
            .iter()
            .position(|e| e.is_infinite() || *e < 0.0)
        {
            Some(i) => Err(Invalid::NotFinite("error_px", i)),
            None => Ok(()),
        }
    }
}
