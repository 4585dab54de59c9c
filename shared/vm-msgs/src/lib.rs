//! [internal] The wire contract of the real-time process group: the
//! fixed-size messages the processes exchange through iceoryx2 shared memory,
//! their service names and the protocol version. Nothing else.
//!
//! Every message is `#[repr(C)]`, `Copy` and `ZeroCopySend`, made of numbers
//! and arrays only, and starts with the same [`Header`]. Units are in the
//! field names. A compile-time assertion pins each message's size, so a
//! change of layout is a decision, not an accident. One cycle (see
//! DESIGN.md): `servo_sim` publishes [`JointState`] k; each `camera_sim`
//! renders a [`CameraFrame`] k; `tracker` publishes [`Observation`] k;
//! `som_controller` answers with [`JointCommand`] k; every process sends a
//! [`Heartbeat`].
//!
//! ```
//! use vm_msgs::{Header, JointCommand, Sender};
//! let cmd = JointCommand { header: Header::new(Sender::Controller, 7, 1_000), ..JointCommand::zeroed() };
//! assert_eq!(cmd.header.seq, 7);
//! assert!(cmd.validate(4).is_err(), "a zero command names no joints");
//! ```
#![deny(missing_docs)]

use iceoryx2::prelude::*;
use vm_cell::{MAX_JOINTS, NUM_CAMERAS};

/// Version of this contract; a process refuses messages of another version.
pub const PROTOCOL_VERSION: u32 = 1;

/// Pixels per camera frame side. The frame size is fixed by the message
/// layout; a config whose cameras differ is rejected at load.
pub const FRAME_SIDE_PX: usize = 512;

/// Service names, one place for all of them.
pub mod service {
    /// `servo_sim` → everyone: the arm's state each tick.
    pub const JOINT_STATE: &str = "visuomotor/v1/joint_state";
    /// `camera_sim --camera k` → `tracker` (and the controller's planner).
    pub const CAMERA_FRAME: [&str; 3] = [
        "visuomotor/v1/camera_frame/1",
        "visuomotor/v1/camera_frame/2",
        "visuomotor/v1/camera_frame/3",
    ];
    /// `tracker` → `som_controller`.
    pub const OBSERVATION: &str = "visuomotor/v1/observation";
    /// `som_controller` → `servo_sim`.
    pub const JOINT_COMMAND: &str = "visuomotor/v1/joint_command";
    /// scenario input → `servo_sim` (which places the goal marker in the scene).
    pub const SCENE_GOAL: &str = "visuomotor/v1/scene_goal";
    /// every process → `supervisor`.
    pub const HEARTBEAT: &str = "visuomotor/v1/heartbeat";
}

/// Who sent a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Sender {
    /// `servo_sim`.
    Servo = 1,
    /// `camera_sim --camera 1`.
    Camera1 = 2,
    /// `camera_sim --camera 2`.
    Camera2 = 3,
    /// `camera_sim --camera 3`.
    Camera3 = 4,
    /// `tracker`.
    Tracker = 5,
    /// `som_controller`.
    Controller = 6,
    /// `supervisor`.
    Supervisor = 7,
    /// A scenario or goal input.
    Scenario = 8,
}

impl Sender {
    /// The sender for a raw header value, if it names one.
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            1 => Self::Servo,
            2 => Self::Camera1,
            3 => Self::Camera2,
            4 => Self::Camera3,
            5 => Self::Tracker,
            6 => Self::Controller,
            7 => Self::Supervisor,
            8 => Self::Scenario,
            _ => return None,
        })
    }
}

/// The common header of every message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("VmHeaderV1")]
#[repr(C)]
pub struct Header {
    /// Cycle sequence number: the `JointState` tick this message belongs to.
    pub seq: u64,
    /// When the sender sent it, `CLOCK_MONOTONIC` nanoseconds.
    pub stamp_ns: u64,
    /// When the sender received its input for this cycle, same clock (0 for
    /// the clock master).
    pub input_ns: u64,
    /// [`Sender`] as `u32`.
    pub sender: u32,
    /// [`PROTOCOL_VERSION`] of the sender.
    pub protocol: u32,
}

impl Header {
    /// A header for `sender` at cycle `seq`, sent at `stamp_ns`.
    pub fn new(sender: Sender, seq: u64, stamp_ns: u64) -> Self {
        Self {
            seq,
            stamp_ns,
            input_ns: 0,
            sender: sender as u32,
            protocol: PROTOCOL_VERSION,
        }
    }
}

/// Why a received message was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Invalid {
    /// Another protocol version.
    Protocol(u32),
    /// An unknown sender.
    Sender(u32),
    /// A count out of range (field, value).
    Count(&'static str, u32),
    /// A NaN or infinite number (field, index).
    NotFinite(&'static str, usize),
}

impl core::fmt::Display for Invalid {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Protocol(v) => write!(f, "protocol version {v}, expected {PROTOCOL_VERSION}"),
            Self::Sender(v) => write!(f, "unknown sender {v}"),
            Self::Count(field, v) => write!(f, "{field} = {v} is out of range"),
            Self::NotFinite(field, i) => write!(f, "{field}[{i}] is not a finite number"),
        }
    }
}

fn check_header(h: &Header) -> Result<(), Invalid> {
    if h.protocol != PROTOCOL_VERSION {
        return Err(Invalid::Protocol(h.protocol));
    }
    Sender::from_u32(h.sender).ok_or(Invalid::Sender(h.sender))?;
    Ok(())
}

fn check_finite(field: &'static str, v: &[f64]) -> Result<(), Invalid> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(Invalid::NotFinite(field, i)),
        None => Ok(()),
    }
}

/// The arm's state at one tick, from `servo_sim` (the clock master), with
/// the ground truth the simulator computes (for metrics and safety only).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("VmJointStateV1")]
#[repr(C)]
pub struct JointState {
    /// Common header; `seq` is the tick.
    pub header: Header,
    /// Joint angles, rad; entries past `n_joints` are 0.
    pub joint_rad: [f64; MAX_JOINTS],
    /// Joint velocities, rad/s.
    pub joint_velocity_radps: [f64; MAX_JOINTS],
    /// Per-link signed clearance to the obstacles, m (negative: penetration).
    pub clearance_m: [f64; MAX_JOINTS],
    /// The goal marker's position, world m (for the cameras to render).
    pub goal_m: [f64; 3],
    /// Number of joints.
    pub n_joints: u32,
    /// 1 when any link touches an obstacle.
    pub collision: u32,
    /// Commands rejected so far (NaN, out of range, wrong version).
    pub rejected_commands: u64,
    /// Ticks so far whose command did not arrive in time.
    pub deadline_misses: u64,
}

/// One camera image, rendered straight into the loaned sample.
#[derive(Clone, Copy, ZeroCopySend)]
#[type_name("VmCameraFrameV1")]
#[repr(C)]
pub struct CameraFrame {
    /// Common header; `seq` is the `JointState` tick it shows.
    pub header: Header,
    /// Camera number, 1–3.
    pub camera: u32,
    /// Image width and height, px (both [`FRAME_SIDE_PX`]).
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// Padding, 0.
    pub reserved: u32,
    /// 8-bit grey pixels, row-major, top-left first.
    pub pixels: [u8; FRAME_SIDE_PX * FRAME_SIDE_PX],
}

/// One marker sighting in one camera.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("VmMarkerSightingV1")]
#[repr(C)]
pub struct MarkerSighting {
    /// Sub-pixel centroid `[u, v]`, px (valid when `seen` is 1).
    pub uv_px: [f64; 2],
    /// 1 when the marker was found.
    pub seen: u32,
    /// 1 when it was found but partly occluded (its area is below expectation).
    pub partial: u32,
}

/// What the tracker found in the cycle's frames.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("VmObservationV1")]
#[repr(C)]
pub struct Observation {
    /// Common header; `seq` is the `JointState` tick.
    pub header: Header,
    /// The end-effector marker per camera.
    pub end_effector: [MarkerSighting; NUM_CAMERAS],
    /// The target marker per camera.
    pub target: [MarkerSighting; NUM_CAMERAS],
    /// Per camera, 1 when its frame for this tick did not arrive in time.
    pub stale: [u32; NUM_CAMERAS],
    /// Padding, 0.
    pub reserved: u32,
}

/// The controller's command for one tick.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("VmJointCommandV1")]
#[repr(C)]
pub struct JointCommand {
    /// Common header; `seq` is the `JointState` tick it answers.
    pub header: Header,
    /// Commanded joint angles, rad; entries past `n_joints` are 0.
    pub joint_rad: [f64; MAX_JOINTS],
    /// Number of joints commanded.
    pub n_joints: u32,
    /// Map used: 1, 2, or 0 when holding.
    pub map: u32,
}

impl JointCommand {
    /// All zeros.
    pub fn zeroed() -> Self {
        Self {
            header: Header::new(Sender::Controller, 0, 0),
            joint_rad: [0.0; MAX_JOINTS],
            n_joints: 0,
            map: 0,
        }
    }

    /// Checks the header, the joint count against the arm's and every angle
    /// for NaN or infinity (joint limits are the servo's to enforce).
    pub fn validate(&self, n_joints: usize) -> Result<(), Invalid> {
        check_header(&self.header)?;
        if self.n_joints as usize != n_joints {
            return Err(Invalid::Count("n_joints", self.n_joints));
        }
        if self.map > 2 {
            return Err(Invalid::Count("map", self.map));
        }
        check_finite("joint_rad", &self.joint_rad[..n_joints])
    }
}

/// A new goal for the cell: where the target marker stands.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("VmSceneGoalV1")]
#[repr(C)]
pub struct SceneGoal {
    /// Common header.
    pub header: Header,
    /// The goal marker's position, world m.
    pub goal_m: [f64; 3],
    /// Goal number, counting up.
    pub goal_id: u64,
}

impl SceneGoal {
    /// Checks the header and the position.
    pub fn validate(&self) -> Result<(), Invalid> {
        check_header(&self.header)?;
        check_finite("goal_m", &self.goal_m)
    }
}

/// Liveness and per-stage timing, from every process each cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("VmHeartbeatV1")]
#[repr(C)]
pub struct Heartbeat {
    /// Common header; `seq` is the last tick handled.
    pub header: Header,
    /// Time spent on the last cycle's work, ns.
    pub execution_ns: u64,
    /// Cycles handled since start.
    pub cycles: u64,
}

const _: () = assert!(core::mem::size_of::<Header>() == 32);
const _: () = assert!(core::mem::size_of::<JointState>() == 32 + 3 * 64 + 24 + 8 + 16);
const _: () =
    assert!(core::mem::size_of::<CameraFrame>() == 32 + 16 + FRAME_SIDE_PX * FRAME_SIDE_PX);
const _: () = assert!(core::mem::size_of::<MarkerSighting>() == 24);
const _: () = assert!(core::mem::size_of::<Observation>() == 32 + 6 * 24 + 16);
const _: () = assert!(core::mem::size_of::<JointCommand>() == 32 + 64 + 8);
const _: () = assert!(core::mem::size_of::<SceneGoal>() == 32 + 24 + 8);
const _: () = assert!(core::mem::size_of::<Heartbeat>() == 32 + 16);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_have_their_expected_sizes() {
        assert_eq!(core::mem::size_of::<JointState>(), 272);
        assert_eq!(core::mem::size_of::<CameraFrame>(), 262_192);
        assert_eq!(core::mem::size_of::<Observation>(), 192);
        assert_eq!(core::mem::size_of::<JointCommand>(), 104);
        assert_eq!(core::mem::size_of::<SceneGoal>(), 64);
        assert_eq!(core::mem::size_of::<Heartbeat>(), 48);
    }

    #[test]
    fn nan_and_foreign_commands_are_refused() {
        let mut c = JointCommand::zeroed();
        c.n_joints = 4;
        assert_eq!(c.validate(4), Ok(()));
        c.joint_rad[2] = f64::NAN;
        assert_eq!(c.validate(4), Err(Invalid::NotFinite("joint_rad", 2)));
        c.joint_rad[2] = 0.0;
        c.header.protocol = 9;
        assert_eq!(c.validate(4), Err(Invalid::Protocol(9)));
        c.header.protocol = PROTOCOL_VERSION;
        c.header.sender = 99;
        assert_eq!(c.validate(4), Err(Invalid::Sender(99)));
        c.header.sender = Sender::Controller as u32;
        assert_eq!(c.validate(5), Err(Invalid::Count("n_joints", 4)));
    }

    #[test]
    fn every_sender_round_trips() {
        for s in [
            Sender::Servo,
            Sender::Camera1,
            Sender::Camera2,
            Sender::Camera3,
            Sender::Tracker,
            Sender::Controller,
            Sender::Supervisor,
            Sender::Scenario,
        ] {
            assert_eq!(Sender::from_u32(s as u32), Some(s));
        }
        assert_eq!(Sender::from_u32(0), None);
    }
}
