//! [internal] The wire contract of the real-time process group: the
//! fixed-size messages the processes exchange through iceoryx2 shared memory,
//! their service names and the protocol version. Nothing else.
//!
//! Every message is `#[repr(C)]`, `Copy` and `ZeroCopySend`, made of numbers
//! and arrays only, and starts with the same [`Header`]. Units are in the
//! field names. A compile-time assertion pins each message's size, so a
//! change of layout is a decision, not an accident. One cycle:
//! `servo_sim` publishes [`JointState`] k; each `camera_sim`
//! renders a [`CameraFrame`] k; `tracker` publishes [`Observation`] k;
//! `som_controller` answers with [`JointCommand`] k; every process sends a
//! [`Heartbeat`].
//!
//! Every header carries the [`RunId`] the supervisor drew for its run. A
//! receiver takes a message only from its own run and from the sender it
//! expects ([`Header::check_origin`]); whatever else arrives on a service is
//! dropped and counted in [`Dropped`], which every process reports in its
//! heartbeat. Two groups that share a prefix by mistake, a member started by
//! hand beside a live group, or a stray publisher cannot steer the arm.
//!
//! ```
//! use vm_msgs::{Foreign, Header, JointCommand, RunId, Sender};
//! let run = RunId(0x5eed);
//! let cmd = JointCommand { header: Header::new(run, Sender::Controller, 7, 1_000), ..JointCommand::zeroed(run) };
//! assert_eq!(cmd.header.seq, 7);
//! assert_eq!(cmd.header.check_origin(run, Sender::Controller), Ok(()));
//! assert_eq!(cmd.header.check_origin(RunId(1), Sender::Controller), Err(Foreign::OtherRun(0x5eed)));
//! assert!(cmd.validate(4).is_err(), "a zero command names no joints");
//! ```
#![deny(missing_docs)]

use iceoryx2::prelude::*;
pub use vm_cell::{MAX_JOINTS, NUM_CAMERAS};

mod trace;
pub use trace::{CycleReport, Trace, TrackerReport};

/// Version of this contract; a process refuses messages of another version.
/// Version 2 added [`Header::run_id`]; 4 added
/// [`CycleReport::tick_late_ns`]; 5 added what a replay needs
/// ([`ControllerStatus::joint_state_seq`], [`ControllerStatus::routes_taken`],
/// [`ReplayCue`]); 6 added what crosses between hosts
/// ([`ControllerStatus::frames_wanted`], [`ObstacleView`], [`Sender::Bridge`]);
/// 7 added rendering ahead ([`service::JOINT_STATE_AHEAD`],
/// [`CameraFrame::ahead_ns`], [`TrackerReport::ahead_ns`]).
pub const PROTOCOL_VERSION: u32 = 7;

pub use vm_cell::FRAME_SIDE_PX;

/// Pixels in one frame.
pub const FRAME_PIXELS: usize = FRAME_SIDE_PX * FRAME_SIDE_PX;

/// What the 8-bit pixel values of a [`CameraFrame`] mean. The cameras
/// render these codes; the tracker and the planner read them. Values of 128
/// and above are markers, so a test of the top bit of eight pixels at once
/// finds them. A marker's pixel value also carries how much of the pixel the
/// marker covers, for sub-pixel centroids.
pub mod pixel {
    /// Nothing in front of the camera.
    pub const BACKGROUND: u8 = 0;
    /// An obstacle.
    pub const OBSTACLE: u8 = 40;
    /// A link of the arm.
    pub const ARM: u8 = 80;
    /// First value of the end-effector marker (coverage 1/64); up to 191
    /// (full coverage).
    pub const END_EFFECTOR_BASE: u8 = 128;
    /// First value of the target marker (coverage 1/64); up to 255.
    pub const TARGET_BASE: u8 = 192;
    /// Coverage steps per marker code range.
    pub const COVERAGE_LEVELS: u8 = 64;

    /// The code of a marker pixel with `coverage` in (0, 1]; `base` is
    /// [`END_EFFECTOR_BASE`] or [`TARGET_BASE`]. `None` for coverage too small
    /// to show.
    #[inline]
    pub fn marker(base: u8, coverage: f32) -> Option<u8> {
        // Round half up without a libm call.
        let level = (coverage * COVERAGE_LEVELS as f32 + 0.5) as i32;
        if level < 1 {
            return None;
        }
        Some(base + (level.min(COVERAGE_LEVELS as i32) as u8 - 1))
    }

    /// Coverage in (0, 1] of a marker pixel code (its base is given by the
    /// code's top two bits).
    #[inline]
    pub fn coverage(code: u8) -> f32 {
        ((code & 0x3f) as f32 + 1.0) / COVERAGE_LEVELS as f32
    }
}

/// Service names, one place for all of them.
pub mod service {
    /// `servo_sim` → everyone: the arm's state each tick.
    pub const JOINT_STATE: &str = "visuomotor/v1/joint_state";
    /// `servo_sim` → the cameras: the next tick's state, as soon as the
    /// servo knows it (its command came), so that they may render it while
    /// the cycle idles. Its `seq` is the tick it is for; the tick's own
    /// `JointState` is the one that counts.
    pub const JOINT_STATE_AHEAD: &str = "visuomotor/v1/joint_state_ahead";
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
    /// `servo_sim` → `supervisor`: the stamps and ground truth of each
    /// finished cycle.
    pub const CYCLE_REPORT: &str = "visuomotor/v1/cycle_report";
    /// `tracker` → `supervisor`: its error against ground truth.
    pub const TRACKER_REPORT: &str = "visuomotor/v1/tracker_report";
    /// Wake-up events, one per hop; publish-subscribe carries the data.
    pub mod event {
        /// `servo_sim` has published a `JointState`.
        pub const JOINT_STATE: &str = "visuomotor/v1/event/joint_state";
        /// A camera has published a frame (event id = camera number).
        pub const CAMERA_FRAME: &str = "visuomotor/v1/event/camera_frame";
        /// `tracker` has published an `Observation`.
        pub const OBSERVATION: &str = "visuomotor/v1/event/observation";
        /// `som_controller` has published a `JointCommand`.
        pub const JOINT_COMMAND: &str = "visuomotor/v1/event/joint_command";
    }
    /// scenario input → `servo_sim` (which places the goal marker in the scene).
    pub const SCENE_GOAL: &str = "visuomotor/v1/scene_goal";
    /// every process → `supervisor`.
    pub const HEARTBEAT: &str = "visuomotor/v1/heartbeat";
    /// `som_controller` → `supervisor`: its state each cycle.
    pub const CONTROLLER_STATUS: &str = "visuomotor/v1/controller_status";
    /// `supervisor replay` → `som_controller --replay`: when the recorded
    /// run took each planned route.
    pub const REPLAY_CUE: &str = "visuomotor/v1/replay_cue";
    /// The cell host's `zenoh_bridge --views` → a controller on another
    /// host (`som_controller --views`): the obstacle region each camera
    /// saw, sent when the controller's status asks for frames (which never
    /// cross).
    pub const OBSTACLE_VIEW: &str = "visuomotor/v1/obstacle_view";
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
    /// `zenoh_bridge` (its heartbeats, and the obstacle views it makes).
    Bridge = 9,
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
            9 => Self::Bridge,
            _ => return None,
        })
    }
}

/// The run a message belongs to: a random number the supervisor draws at
/// start and hands to every member it starts (restarted members keep it).
/// It scopes messages to one run; it is not a credential (any process of the
/// same user can read it from a message and use it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RunId(pub u64);

impl RunId {
    /// The run of members started by hand with `--standalone` (no
    /// supervisor). A supervisor never draws it, so standalone members never
    /// talk to a supervised run.
    pub const STANDALONE: Self = Self(0);
}

impl core::fmt::Display for RunId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:016x}", self.0)
    }
}

/// The common header of every message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("VmHeaderV2")]
#[repr(C)]
pub struct Header {
    /// Cycle sequence number: the `JointState` tick this message belongs to.
    pub seq: u64,
    /// When the sender sent it, `CLOCK_MONOTONIC` nanoseconds.
    pub stamp_ns: u64,
    /// When the sender received its input for this cycle, same clock (0 for
    /// the clock master).
    pub input_ns: u64,
    /// The sender's [`RunId`].
    pub run_id: u64,
    /// [`Sender`] as `u32`.
    pub sender: u32,
    /// [`PROTOCOL_VERSION`] of the sender.
    pub protocol: u32,
}

impl Header {
    /// A header for `sender` of run `run` at cycle `seq`, sent at `stamp_ns`.
    pub fn new(run: RunId, sender: Sender, seq: u64, stamp_ns: u64) -> Self {
        Self {
            seq,
            stamp_ns,
            input_ns: 0,
            run_id: run.0,
            sender: sender as u32,
            protocol: PROTOCOL_VERSION,
        }
    }

    /// The sender, when the message is of this protocol version and of run
    /// `run`. What every receiver checks first.
    pub fn origin(&self, run: RunId) -> Result<Sender, Foreign> {
        if self.protocol != PROTOCOL_VERSION {
            return Err(Foreign::Protocol(self.protocol));
        }
        if self.run_id != run.0 {
            return Err(Foreign::OtherRun(self.run_id));
        }
        Sender::from_u32(self.sender).ok_or(Foreign::Sender(self.sender))
    }

    /// Ok when the message is of this protocol version, of run `run`, and
    /// from `from`.
    pub fn check_origin(&self, run: RunId, from: Sender) -> Result<(), Foreign> {
        match self.origin(run)? {
            s if s == from => Ok(()),
            s => Err(Foreign::Sender(s as u32)),
        }
    }
}

/// Why a received message is not for this receiver at all.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Foreign {
    /// Another run (its run id).
    OtherRun(u64),
    /// Not the sender this service expects (the sender's raw value).
    Sender(u32),
    /// Another protocol version.
    Protocol(u32),
}

impl core::fmt::Display for Foreign {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::OtherRun(r) => write!(f, "from another run ({r:016x})"),
            Self::Sender(s) => write!(f, "from an unexpected sender ({s})"),
            Self::Protocol(v) => write!(f, "protocol version {v}, expected {PROTOCOL_VERSION}"),
        }
    }
}

/// Messages a receiver dropped, by cause. Every process counts its own and
/// reports them in its [`Heartbeat`]; the supervisor's report lists them
/// per member.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("VmDroppedV1")]
#[repr(C)]
pub struct Dropped {
    /// Messages of another run (another group on the same prefix, a member
    /// started by hand, a stray publisher).
    pub other_run: u64,
    /// Messages of this run from a sender that does not publish on that
    /// service.
    pub wrong_sender: u64,
    /// Messages of another protocol version, or that failed validation
    /// (NaN, counts out of range).
    pub malformed: u64,
}

impl Dropped {
    /// Counts one message refused for `why`.
    #[inline]
    pub fn foreign(&mut self, why: Foreign) {
        match why {
            Foreign::OtherRun(_) => self.other_run = self.other_run.saturating_add(1),
            Foreign::Sender(_) => self.wrong_sender = self.wrong_sender.saturating_add(1),
            Foreign::Protocol(_) => self.malformed = self.malformed.saturating_add(1),
        }
    }

    /// Counts one message that failed validation.
    #[inline]
    pub fn invalid(&mut self) {
        self.malformed = self.malformed.saturating_add(1);
    }

    /// All dropped messages (saturating: the counts come from other
    /// processes and may be anything).
    pub fn total(&self) -> u64 {
        self.other_run
            .saturating_add(self.wrong_sender)
            .saturating_add(self.malformed)
    }
}

/// A message with the common [`Header`] (every message of this contract).
pub trait Message: Copy + core::fmt::Debug + ZeroCopySend + 'static {
    /// The header.
    fn header(&self) -> &Header;
}

macro_rules! message {
    ($($t:ty),* $(,)?) => {$(
        impl Message for $t {
            #[inline]
            fn header(&self) -> &Header {
                &self.header
            }
        }
    )*};
}

message!(
    ObstacleView,
    JointState,
    CameraFrame,
    Observation,
    JointCommand,
    SceneGoal,
    Heartbeat,
    ControllerStatus,
    CycleReport,
    TrackerReport,
    ReplayCue
);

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
/// the ground truth the simulator computes (for metrics and safety only; the
/// controller reads the joint angles and the link clearances, which a real
/// cell measures too).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("VmJointStateV2")]
#[repr(C)]
pub struct JointState {
    /// Common header; `seq` is the tick.
    pub header: Header,
    /// Joint angles, rad; entries past `n_joints` are 0.
    pub joint_rad: [f64; MAX_JOINTS],
    /// Joint velocities, rad/s.
    pub joint_velocity_radps: [f64; MAX_JOINTS],
    /// Per-link signed clearance to the obstacles, m (negative:
    /// penetration). Exact for the nearest link, so their minimum is exact;
    /// a link farther than that may carry a cheaper lower bound, still
    /// above the minimum.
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
    /// The goal's number (counts up with every new [`SceneGoal`]; 0: none).
    pub goal_id: u64,
}

impl JointState {
    /// Checks the header, the joint count, the angles (finite) and the
    /// clearances (not NaN; infinite: nothing near), and the flags.
    pub fn validate(&self) -> Result<(), Invalid> {
        check_header(&self.header)?;
        let n = self.n_joints as usize;
        if n == 0 || n > MAX_JOINTS {
            return Err(Invalid::Count("n_joints", self.n_joints));
        }
        if self.collision > 1 {
            return Err(Invalid::Count("collision", self.collision));
        }
        check_finite("joint_rad", &self.joint_rad[..n])?;
        check_finite("joint_velocity_radps", &self.joint_velocity_radps[..n])?;
        if let Some(i) = self.clearance_m[..n].iter().position(|c| c.is_nan()) {
            return Err(Invalid::NotFinite("clearance_m", i));
        }
        if self.goal_id > 0 {
            check_finite("goal_m", &self.goal_m)?;
        }
        Ok(())
    }
}

/// Ground truth a camera simulator knows about its frame: where the markers
/// really project. For the tracker's error metric only.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("VmFrameTruthV1")]
#[repr(C)]
pub struct FrameTruth {
    /// True projection `[u, v]` of the end-effector marker's centre, px.
    pub end_effector_uv_px: [f64; 2],
    /// True projection of the target marker's centre, px.
    pub target_uv_px: [f64; 2],
    /// 1 when the end-effector marker is drawn whole (in the image, nothing
    /// in front of any part of it).
    pub end_effector_whole: u32,
    /// 1 when the target marker is drawn whole.
    pub target_whole: u32,
}

/// The bytes of an [`ObstacleView`]'s bit mask.
pub const OBSTACLE_VIEW_BYTES: usize = FRAME_PIXELS / 8;

/// Where one camera's frame showed the obstacle ([`pixel::OBSTACLE`]), one
/// bit a pixel: what a controller on another host plans around, in place
/// of the 256 KiB frame (`service::OBSTACLE_VIEW`).
#[derive(Clone, Copy, ZeroCopySend)]
#[type_name("VmObstacleViewV1")]
#[repr(C)]
pub struct ObstacleView {
    /// Common header (sender [`Sender::Bridge`]); `seq` is the tick of the
    /// frame it was taken from.
    pub header: Header,
    /// The frame's `JointState` send stamp, ns.
    pub state_sent_ns: u64,
    /// Camera number, 1–3.
    pub camera: u32,
    /// Pixels set in `bits`.
    pub count: u32,
    /// Bit `i % 8` of byte `i / 8` is pixel `i` (row-major, top-left
    /// first): set where the frame had the obstacle's code.
    pub bits: [u8; OBSTACLE_VIEW_BYTES],
}

impl core::fmt::Debug for ObstacleView {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ObstacleView")
            .field("header", &self.header)
            .field("camera", &self.camera)
            .field("count", &self.count)
            .finish_non_exhaustive()
    }
}

impl ObstacleView {
    /// An all-zero view (a buffer to copy into).
    pub fn empty() -> Self {
        // SAFETY: `ObstacleView` is `#[repr(C)]` integers and bytes only.
        unsafe { core::mem::zeroed() }
    }

    /// The view of `frame`'s obstacle pixels (`header` is the caller's).
    pub fn of_frame(header: Header, frame: &CameraFrame) -> Self {
        let mut v = Self {
            header,
            state_sent_ns: frame.state_sent_ns,
            camera: frame.camera,
            count: 0,
            bits: [0; OBSTACLE_VIEW_BYTES],
        };
        v.count = pack_obstacle(&frame.pixels, &mut v.bits);
        v
    }

    /// Writes the view into `pixels` as a frame of obstacle codes on a
    /// background of zeros (what the planner reads a frame for).
    pub fn unpack_into(&self, pixels: &mut [u8]) {
        for (byte, out) in self.bits.iter().zip(pixels.chunks_exact_mut(8)) {
            for (k, p) in out.iter_mut().enumerate() {
                *p = if byte >> k & 1 == 1 {
                    pixel::OBSTACLE
                } else {
                    0
                };
            }
        }
    }

    /// Checks the header, the camera number and the count against the bits.
    pub fn validate(&self) -> Result<(), Invalid> {
        check_header(&self.header)?;
        if !(1..=NUM_CAMERAS as u32).contains(&self.camera) {
            return Err(Invalid::Count("camera", self.camera));
        }
        let set: u32 = self.bits.iter().map(|b| b.count_ones()).sum();
        if set != self.count {
            return Err(Invalid::Count("count", self.count));
        }
        Ok(())
    }
}

/// Packs where `pixels` has the obstacle's code into `bits`; returns how
/// many.
fn pack_obstacle(pixels: &[u8; FRAME_PIXELS], bits: &mut [u8; OBSTACLE_VIEW_BYTES]) -> u32 {
    let mut count = 0;
    for (b, px) in bits.iter_mut().zip(pixels.chunks_exact(8)) {
        let mut v = 0u8;
        for (k, &p) in px.iter().enumerate() {
            v |= ((p == pixel::OBSTACLE) as u8) << k;
        }
        count += v.count_ones();
        *b = v;
    }
    count
}

/// One camera image, rendered straight into the loaned sample.
#[derive(Clone, Copy, ZeroCopySend)]
#[type_name("VmCameraFrameV3")]
#[repr(C)]
pub struct CameraFrame {
    /// Common header; `seq` is the `JointState` tick it shows, `input_ns`
    /// when the camera received that `JointState`.
    pub header: Header,
    /// The `JointState`'s send stamp, ns (carried on for latency).
    pub state_sent_ns: u64,
    /// Time the camera spent on the tick's frame once the tick's
    /// `JointState` came (rendering, or only sending a frame rendered
    /// ahead), ns.
    pub exec_ns: u64,
    /// Camera number, 1–3.
    pub camera: u32,
    /// Image width, px ([`FRAME_SIDE_PX`]).
    pub width_px: u32,
    /// Image height, px ([`FRAME_SIDE_PX`]).
    pub height_px: u32,
    /// Time spent rendering this frame ahead of its tick, ns (0: rendered
    /// at the tick; see [`service::JOINT_STATE_AHEAD`]).
    pub ahead_ns: u32,
    /// Ground truth, for metrics only.
    pub truth: FrameTruth,
    /// 8-bit pixel codes (see [`pixel`]), row-major, top-left first.
    pub pixels: [u8; FRAME_PIXELS],
}

impl CameraFrame {
    /// Checks the header, the camera number and the image size (the
    /// pixels are codes; any byte is one).
    pub fn validate(&self) -> Result<(), Invalid> {
        check_header(&self.header)?;
        if self.camera == 0 || self.camera as usize > NUM_CAMERAS {
            return Err(Invalid::Count("camera", self.camera));
        }
        let side = FRAME_SIDE_PX as u32;
        if self.width_px != side || self.height_px != side {
            return Err(Invalid::Count("width_px", self.width_px));
        }
        Ok(())
    }
}

impl core::fmt::Debug for CameraFrame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("CameraFrame")
            .field("header", &self.header)
            .field("camera", &self.camera)
            .field("truth", &self.truth)
            .finish_non_exhaustive()
    }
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
    /// 1 when it was found but partly hidden or cut by the image border.
    pub partial: u32,
}

impl MarkerSighting {
    /// Not seen.
    pub const NONE: Self = Self {
        uv_px: [0.0; 2],
        seen: 0,
        partial: 0,
    };

    /// The centroid when seen whole.
    pub fn whole(&self) -> Option<[f64; 2]> {
        (self.seen == 1 && self.partial == 0).then_some(self.uv_px)
    }

    /// The centroid when seen at all.
    pub fn any(&self) -> Option<[f64; 2]> {
        (self.seen == 1).then_some(self.uv_px)
    }
}

/// What the tracker found in the cycle's frames.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("VmObservationV2")]
#[repr(C)]
pub struct Observation {
    /// Common header; `seq` is the `JointState` tick.
    pub header: Header,
    /// Stamps of the cycle so far.
    pub trace: Trace,
    /// The end-effector marker per camera.
    pub end_effector: [MarkerSighting; NUM_CAMERAS],
    /// The target marker per camera.
    pub target: [MarkerSighting; NUM_CAMERAS],
    /// Per camera, 1 when its frame for this tick did not arrive in time.
    pub stale: [u32; NUM_CAMERAS],
    /// Padding, 0.
    pub reserved: u32,
}

impl Observation {
    /// Checks the header and every seen centroid for NaN.
    pub fn validate(&self) -> Result<(), Invalid> {
        check_header(&self.header)?;
        for s in self.end_effector.iter().chain(&self.target) {
            if s.seen > 1 || s.partial > 1 {
                return Err(Invalid::Count("seen", s.seen.max(s.partial)));
            }
            if s.seen == 1 {
                check_finite("uv_px", &s.uv_px)?;
            }
        }
        Ok(())
    }
}

/// What the controller is doing ([`ControllerStatus::state`]).
pub mod controller_state {
    /// No goal seen yet.
    pub const IDLE: u32 = 0;
    /// A path is being planned (on the worker thread); holding.
    pub const PLANNING: u32 = 1;
    /// Following the planned path.
    pub const FOLLOWING: u32 = 2;
    /// At the goal, within the reach tolerance.
    pub const REACHED: u32 = 3;
    /// No usable observation: holding the last safe command.
    pub const HOLDING: u32 = 4;
    /// Planning failed; holding.
    pub const FAILED: u32 = 5;
    /// Learning online.
    pub const LEARNING: u32 = 6;
    /// Online learning is over and the maps are saved.
    pub const LEARNED: u32 = 7;
    /// The largest state.
    pub const MAX: u32 = LEARNED;

    /// The state as a word.
    pub fn name(code: u32) -> &'static str {
        match code {
            IDLE => "idle",
            PLANNING => "planning",
            FOLLOWING => "following",
            REACHED => "reached",
            HOLDING => "holding",
            FAILED => "failed",
            LEARNING => "learning",
            LEARNED => "learned",
            _ => "unknown",
        }
    }
}

/// Why the controller holds ([`ControllerStatus::hold`]).
pub mod hold_reason {
    /// Not holding: planning, following, at the goal, learning.
    pub const NONE: u32 = 0;
    /// No camera sees a target.
    pub const NO_GOAL: u32 = 1;
    /// A new goal is in view; its view has not held still yet.
    pub const GOAL_SETTLING: u32 = 2;
    /// A new goal is in view, but no map sees it whole.
    pub const GOAL_UNSEEN: u32 = 3;
    /// No map sees the end effector whole.
    pub const END_EFFECTOR_UNSEEN: u32 = 4;
    /// No collision-free route.
    pub const NO_ROUTE: u32 = 5;
    /// Planning failed otherwise (the controller's log has the error).
    pub const PLAN_FAILED: u32 = 6;
    /// A camera is stale ([`super::ControllerStatus::stale_cameras`] says
    /// which).
    pub const CAMERA_STALE: u32 = 7;
    /// The arm does not settle on the command (a joint limit, refused
    /// commands).
    pub const ARM_NOT_FOLLOWING: u32 = 8;
    /// The largest code.
    pub const MAX: u32 = ARM_NOT_FOLLOWING;

    /// The reason as a short phrase.
    pub fn name(code: u32) -> &'static str {
        match code {
            NONE => "none",
            NO_GOAL => "no camera sees a goal",
            GOAL_SETTLING => "waiting for the goal to settle",
            GOAL_UNSEEN => "no map sees the goal",
            END_EFFECTOR_UNSEEN => "no map sees the end effector",
            NO_ROUTE => "no collision-free route",
            PLAN_FAILED => "planning failed",
            CAMERA_STALE => "a camera is stale",
            ARM_NOT_FOLLOWING => "the arm does not follow the command",
            _ => "unknown",
        }
    }
}

/// The controller's state each cycle, to the supervisor: named fields, one
/// meaning each.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("VmControllerStatusV4")]
#[repr(C)]
pub struct ControllerStatus {
    /// Common header; `seq` is the tick answered.
    pub header: Header,
    /// Image error between end effector and goal in the active map's
    /// cameras, px; NaN when there is no goal or no sighting.
    pub error_px: f64,
    /// How long the last route took to plan, ms (0: none yet).
    pub last_plan_ms: f64,
    /// The largest joint jump at the last map changeover, rad.
    pub changeover_jump_rad: f64,
    /// Map handovers after the active map lost sight, so far.
    pub map_switches: u64,
    /// Online learning: moves measured so far.
    pub learn_moves: u64,
    /// Online learning: the number of the target it wants shown next
    /// (1-based; 0 when not learning).
    pub learn_target: u64,
    /// The tick of the `JointState` the command was computed from (a replay
    /// feeds the same one).
    pub joint_state_seq: u64,
    /// The planner's answers taken so far, this cycle's included (a replay
    /// takes them at the same cycles).
    pub routes_taken: u64,
    /// [`controller_state`].
    pub state: u32,
    /// The map in use: 1, 2, or 0 when holding.
    pub map: u32,
    /// Why it holds: [`hold_reason`].
    pub hold: u32,
    /// Cameras stale this cycle, bit `c` for camera `c + 1`.
    pub stale_cameras: u32,
    /// 1 while a route request waits for the cameras' frames (a
    /// controller on another host gets them as [`ObstacleView`]s).
    pub frames_wanted: u32,
    /// Padding, 0.
    pub reserved: u32,
}

impl ControllerStatus {
    /// The status in `state` on `map`, with no goal, plan or learning yet.
    pub fn idle(run: RunId, state: u32, map: u32) -> Self {
        Self {
            header: Header::new(run, Sender::Controller, 0, 0),
            error_px: f64::NAN,
            last_plan_ms: 0.0,
            changeover_jump_rad: 0.0,
            map_switches: 0,
            learn_moves: 0,
            learn_target: 0,
            joint_state_seq: 0,
            routes_taken: 0,
            state,
            map,
            hold: hold_reason::NONE,
            stale_cameras: 0,
            frames_wanted: 0,
            reserved: 0,
        }
    }

    /// Checks the header, the state and map codes, and the numbers (the
    /// error may be NaN: unknown).
    pub fn validate(&self) -> Result<(), Invalid> {
        check_header(&self.header)?;
        if self.state > controller_state::MAX {
            return Err(Invalid::Count("state", self.state));
        }
        if self.map > 2 {
            return Err(Invalid::Count("map", self.map));
        }
        if self.hold > hold_reason::MAX {
            return Err(Invalid::Count("hold", self.hold));
        }
        if self.stale_cameras >= 1 << NUM_CAMERAS {
            return Err(Invalid::Count("stale_cameras", self.stale_cameras));
        }
        if self.frames_wanted > 1 {
            return Err(Invalid::Count("frames_wanted", self.frames_wanted));
        }
        if self.error_px.is_infinite() || self.error_px < 0.0 {
            return Err(Invalid::NotFinite("error_px", 0));
        }
        check_finite("last_plan_ms", &[self.last_plan_ms])?;
        check_finite("changeover_jump_rad", &[self.changeover_jump_rad])
    }
}

/// The controller's command for one tick.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("VmJointCommandV2")]
#[repr(C)]
pub struct JointCommand {
    /// Common header; `seq` is the `JointState` tick it answers.
    pub header: Header,
    /// Stamps of the cycle so far.
    pub trace: Trace,
    /// Commanded joint angles, rad; entries past `n_joints` are 0.
    pub joint_rad: [f64; MAX_JOINTS],
    /// Number of joints commanded.
    pub n_joints: u32,
    /// Map used: 1, 2, or 0 when holding.
    pub map: u32,
}

impl JointCommand {
    /// All zeros, from the controller of run `run`.
    pub fn zeroed(run: RunId) -> Self {
        Self {
            header: Header::new(run, Sender::Controller, 0, 0),
            trace: Trace::default(),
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
#[type_name("VmSceneGoalV2")]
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

/// What a replay tells the controller before each recorded cycle: whether
/// the recorded controller answered the cycle's observation (it had not
/// started yet, or it was held up and took a later one), and how many of
/// the planner's answers it had taken by then, so that the replayed one
/// takes each route at the same cycle (it waits for the planner where the
/// recorded one had not had to).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("VmReplayCueV1")]
#[repr(C)]
pub struct ReplayCue {
    /// Common header; `seq` is the recorded tick.
    pub header: Header,
    /// [`ControllerStatus::routes_taken`] as recorded for the tick.
    pub routes_taken: u64,
    /// 1 when the recorded controller answered the tick's observation.
    pub answered: u32,
    /// Padding, 0.
    pub reserved: u32,
}

impl ReplayCue {
    /// Checks the header.
    pub fn validate(&self) -> Result<(), Invalid> {
        check_header(&self.header)?;
        if self.answered > 1 {
            return Err(Invalid::Count("answered", self.answered));
        }
        Ok(())
    }
}

/// Liveness, from every process at least every wait timeout. What a
/// process is doing goes in messages of its own ([`ControllerStatus`]).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("VmHeartbeatV3")]
#[repr(C)]
pub struct Heartbeat {
    /// Common header; `seq` is the last tick handled.
    pub header: Header,
    /// Time spent on the last cycle's work, ns.
    pub execution_ns: u64,
    /// Cycles handled since start.
    pub cycles: u64,
    /// Messages this process dropped since it started.
    pub dropped: Dropped,
}

impl Heartbeat {
    /// Checks the header.
    pub fn validate(&self) -> Result<(), Invalid> {
        check_header(&self.header)
    }
}

const _: () = assert!(core::mem::size_of::<Header>() == 40);
const _: () = assert!(core::mem::size_of::<Dropped>() == 24);
const _: () = assert!(core::mem::size_of::<JointState>() == 40 + 3 * 64 + 24 + 8 + 24);
const _: () = assert!(core::mem::size_of::<FrameTruth>() == 40);
const _: () = assert!(core::mem::size_of::<CameraFrame>() == 40 + 32 + 40 + FRAME_PIXELS);
const _: () = assert!(core::mem::size_of::<MarkerSighting>() == 24);
const _: () = assert!(core::mem::size_of::<Observation>() == 40 + 144 + 6 * 24 + 16);
const _: () = assert!(core::mem::size_of::<JointCommand>() == 40 + 144 + 64 + 8);
const _: () = assert!(core::mem::size_of::<SceneGoal>() == 40 + 24 + 8);
const _: () = assert!(core::mem::size_of::<Heartbeat>() == 40 + 16 + 24);
const _: () = assert!(core::mem::size_of::<ControllerStatus>() == 40 + 8 * 8 + 24);
const _: () = assert!(core::mem::size_of::<ObstacleView>() == 40 + 8 + 8 + FRAME_PIXELS / 8);
const _: () = assert!(core::mem::size_of::<ReplayCue>() == 40 + 8 + 8);
const _: () = assert!(core::mem::size_of::<Trace>() == 18 * 8);
const _: () =
    assert!(core::mem::size_of::<CycleReport>() == 40 + 144 + 2 * 64 + 8 + 24 + 24 + 16 + 8 + 8);
const _: () = assert!(core::mem::size_of::<TrackerReport>() == 40 + 48 + 8 + 16);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_have_their_expected_sizes() {
        assert_eq!(core::mem::size_of::<JointState>(), 288);
        assert_eq!(core::mem::size_of::<CameraFrame>(), 262_256);
        assert_eq!(core::mem::size_of::<Observation>(), 344);
        assert_eq!(core::mem::size_of::<JointCommand>(), 256);
        assert_eq!(core::mem::size_of::<SceneGoal>(), 72);
        assert_eq!(core::mem::size_of::<Heartbeat>(), 80);
        assert_eq!(core::mem::size_of::<ControllerStatus>(), 128);
        assert_eq!(core::mem::size_of::<ReplayCue>(), 56);
        assert_eq!(core::mem::size_of::<Trace>(), 144);
        assert_eq!(core::mem::size_of::<CycleReport>(), 400);
        assert_eq!(core::mem::size_of::<ObstacleView>(), 32_824);
        assert_eq!(core::mem::size_of::<TrackerReport>(), 112);
    }

    #[test]
    fn nan_and_foreign_commands_are_refused() {
        let mut c = JointCommand::zeroed(RunId(3));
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
    fn only_this_runs_messages_from_the_expected_sender_are_taken() {
        let run = RunId(0xfeed);
        let h = Header::new(run, Sender::Controller, 1, 1);
        assert_eq!(h.check_origin(run, Sender::Controller), Ok(()));
        assert_eq!(
            h.check_origin(RunId(0xbeef), Sender::Controller),
            Err(Foreign::OtherRun(0xfeed))
        );
        assert_eq!(
            h.check_origin(RunId::STANDALONE, Sender::Controller),
            Err(Foreign::OtherRun(0xfeed)),
            "standalone members never take a supervised run's messages"
        );
        assert_eq!(
            h.check_origin(run, Sender::Servo),
            Err(Foreign::Sender(Sender::Controller as u32))
        );
        let mut old = h;
        old.protocol = 1;
        assert_eq!(
            old.check_origin(run, Sender::Controller),
            Err(Foreign::Protocol(1))
        );
        let mut junk = h;
        junk.sender = 77;
        assert_eq!(junk.origin(run), Err(Foreign::Sender(77)));
        let mut d = Dropped::default();
        for why in [
            Foreign::OtherRun(1),
            Foreign::OtherRun(2),
            Foreign::Sender(5),
            Foreign::Protocol(1),
        ] {
            d.foreign(why);
        }
        d.invalid();
        assert_eq!(
            d,
            Dropped {
                other_run: 2,
                wrong_sender: 1,
                malformed: 2
            }
        );
        assert_eq!(d.total(), 5);
    }

    #[test]
    fn marker_codes_carry_their_coverage() {
        for base in [pixel::END_EFFECTOR_BASE, pixel::TARGET_BASE] {
            assert_eq!(pixel::marker(base, 0.001), None);
            let full = pixel::marker(base, 1.0).unwrap();
            assert_eq!(full, base + 63);
            assert_eq!(pixel::coverage(full), 1.0);
            let half = pixel::marker(base, 0.5).unwrap();
            assert!((pixel::coverage(half) - 0.5).abs() < 1.0 / 64.0);
            assert!(half >= 128, "markers have the top bit set");
        }
        const { assert!(pixel::OBSTACLE < 128 && pixel::ARM < 128) };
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
            Sender::Bridge,
        ] {
            assert_eq!(Sender::from_u32(s as u32), Some(s));
        }
        assert_eq!(Sender::from_u32(0), None);
    }
}
