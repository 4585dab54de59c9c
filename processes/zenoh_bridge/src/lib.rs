//! The bridge's wire format and its checks, apart from its loop
//! (`main.rs`), so that they are tested without a network.
//!
//! A message crosses as its CDR (`vm_record::encode`: the 4-byte
//! little-endian encapsulation header, then the message's bytes, which are
//! its CDR; the recording uses the same), on the key expression
//! `<prefix>/<run id>/<service>`. On arrival it is taken only if it has the
//! exact size, this protocol version, this run's id and valid fields (no
//! NaN, counts in range): what [`accept`] checks. Anything else is counted
//! by reason and dropped, never published.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;
use vm_msgs::{
    service, ControllerStatus, Invalid, JointCommand, JointState, Message, Observation,
    ObstacleView, RunId, SceneGoal, PROTOCOL_VERSION,
};
pub use vm_node::link::LinkState;

/// A message type that may cross between hosts.
pub trait Crossing: Message {
    /// Its iceoryx2 service.
    const SERVICE: &'static str;
    /// The event its receivers wait on, if any (notified after each
    /// message published on arrival).
    const EVENT: Option<&'static str>;
    /// Its own field checks (`n_joints`: the arm's, from the config).
    fn check(&self, n_joints: usize) -> Result<(), Invalid>;
}

impl Crossing for JointState {
    const SERVICE: &'static str = service::JOINT_STATE;
    const EVENT: Option<&'static str> = Some(service::event::JOINT_STATE);
    fn check(&self, _: usize) -> Result<(), Invalid> {
        self.validate()
    }
}

impl Crossing for Observation {
    const SERVICE: &'static str = service::OBSERVATION;
    const EVENT: Option<&'static str> = Some(service::event::OBSERVATION);
    fn check(&self, _: usize) -> Result<(), Invalid> {
        self.validate()
    }
}

impl Crossing for JointCommand {
    const SERVICE: &'static str = service::JOINT_COMMAND;
    const EVENT: Option<&'static str> = Some(service::event::JOINT_COMMAND);
    fn check(&self, n_joints: usize) -> Result<(), Invalid> {
        self.validate(n_joints)
    }
}

impl Crossing for SceneGoal {
    const SERVICE: &'static str = service::SCENE_GOAL;
    const EVENT: Option<&'static str> = None;
    fn check(&self, _: usize) -> Result<(), Invalid> {
        self.validate()
    }
}

impl Crossing for ControllerStatus {
    const SERVICE: &'static str = service::CONTROLLER_STATUS;
    const EVENT: Option<&'static str> = None;
    fn check(&self, _: usize) -> Result<(), Invalid> {
        self.validate()
    }
}

impl Crossing for ObstacleView {
    const SERVICE: &'static str = service::OBSTACLE_VIEW;
    const EVENT: Option<&'static str> = None;
    fn check(&self, _: usize) -> Result<(), Invalid> {
        self.validate()
    }
}

/// The services that may cross (never camera frames: a frame is 256 KiB a
/// camera a cycle; a controller on another host gets obstacle views).
pub const CROSSING: [&str; 6] = [
    JointState::SERVICE,
    Observation::SERVICE,
    JointCommand::SERVICE,
    SceneGoal::SERVICE,
    ControllerStatus::SERVICE,
    ObstacleView::SERVICE,
];

/// Why an arriving message was not taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Reject {
    /// Not the message's size (or not CDR).
    #[error("{got} bytes, not the {want} of its CDR")]
    Size {
        /// Payload bytes.
        got: usize,
        /// What the message's CDR takes.
        want: usize,
    },
    /// Another protocol version.
    #[error("protocol {0}, not {PROTOCOL_VERSION}")]
    Protocol(u32),
    /// Another run's message.
    #[error("run {0:016x}, not this one")]
    OtherRun(u64),
    /// A field out of range or not finite.
    #[error("{0}")]
    Invalid(Invalid),
}

impl Reject {
    /// Its place in [`Counts::rejected`].
    pub fn index(&self) -> usize {
        match self {
            Reject::Size { .. } => 0,
            Reject::Protocol(_) => 1,
            Reject::OtherRun(_) => 2,
            Reject::Invalid(_) => 3,
        }
    }

    /// The names of [`Counts::rejected`]'s entries.
    pub const NAMES: [&'static str; 4] = ["size", "protocol", "other_run", "invalid"];
}

/// The bytes after the CDR encapsulation header.
const CDR_HEADER: usize = 4;

/// The message in `payload`, if it is one to take: the exact size, this
/// protocol, run `run`, and fields that pass the type's checks.
pub fn accept<T: Crossing>(payload: &[u8], run: RunId, n_joints: usize) -> Result<T, Reject> {
    let want = CDR_HEADER + core::mem::size_of::<T>();
    let msg: T = vm_record::decode(payload).ok_or(Reject::Size {
        got: payload.len(),
        want,
    })?;
    let h = msg.header();
    if h.protocol != PROTOCOL_VERSION {
        return Err(Reject::Protocol(h.protocol));
    }
    if h.run_id != run.0 {
        return Err(Reject::OtherRun(h.run_id));
    }
    msg.check(n_joints).map_err(Reject::Invalid)?;
    Ok(msg)
}

/// The key expression of `service` for run `run` under `prefix`.
pub fn key(prefix: &str, run: RunId, service: &str) -> String {
    format!("{}/{run}/{service}", prefix.trim_end_matches('/'))
}

/// What one route moved, for the stats: counters its thread bumps without
/// a lock, read by the stats writer.
#[derive(Debug, Default)]
pub struct Counts {
    moved: AtomicU64,
    rejected: [AtomicU64; 4],
    failed: AtomicU64,
    cut: AtomicU64,
    first_rejection: OnceLock<String>,
}

impl Counts {
    /// One message sent on.
    pub fn moved(&self) {
        self.moved.fetch_add(1, Ordering::Relaxed);
    }

    /// One send that failed.
    pub fn failed(&self) {
        self.failed.fetch_add(1, Ordering::Relaxed);
    }

    /// One message dropped because the link is cut ([`Link`]).
    pub fn cut(&self) {
        self.cut.fetch_add(1, Ordering::Relaxed);
    }

    /// One arrival rejected; true for the first (the caller logs it).
    pub fn rejected(&self, why: &Reject) -> bool {
        self.rejected[why.index()].fetch_add(1, Ordering::Relaxed);
        self.first_rejection.get().is_none() && self.first_rejection.set(why.to_string()).is_ok()
    }

    /// The figures so far.
    pub fn snapshot(&self) -> CountsReport {
        CountsReport {
            moved: self.moved.load(Ordering::Relaxed),
            rejected: std::array::from_fn(|i| self.rejected[i].load(Ordering::Relaxed)),
            failed: self.failed.load(Ordering::Relaxed),
            cut: self.cut.load(Ordering::Relaxed),
            first_rejection: self.first_rejection.get().cloned(),
        }
    }
}

/// What one route moved, as the stats file has it.
#[derive(Debug, Default, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CountsReport {
    /// Messages sent on (to Zenoh, or to iceoryx2 on arrival).
    pub moved: u64,
    /// Arrivals dropped, by reason ([`Reject::NAMES`]).
    pub rejected: [u64; 4],
    /// Sends that failed (a full iceoryx2 pool, a closed Zenoh session).
    pub failed: u64,
    /// Messages dropped while the link was cut (`--control`).
    #[serde(default)]
    pub cut: u64,
    /// The first rejection's reason, for the log and the report.
    pub first_rejection: Option<String>,
}

/// The link as the bridge's control file sets it (`--control`): up, cut
/// (nothing crosses either way) or up with an added delay on arrivals. The
/// supervisor's `cut:link` and `delay:link` faults write the file.
#[derive(Debug, Default)]
pub struct Link {
    /// u64::MAX: cut; otherwise the delay added to each arrival, ns.
    state: AtomicU64,
}

impl Link {
    /// Sets the state.
    pub fn set(&self, s: LinkState) {
        let v = match s {
            LinkState::Up => 0,
            LinkState::Cut => u64::MAX,
            LinkState::Delay(us) => us.saturating_mul(1000).min(u64::MAX - 1),
        };
        self.state.store(v, Ordering::Relaxed);
    }

    /// Whether nothing crosses.
    #[inline]
    pub fn is_cut(&self) -> bool {
        self.state.load(Ordering::Relaxed) == u64::MAX
    }

    /// The delay added to arrivals, ns (0 when up or cut).
    #[inline]
    pub fn delay_ns(&self) -> u64 {
        match self.state.load(Ordering::Relaxed) {
            u64::MAX => 0,
            d => d,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vm_msgs::{Header, Sender};

    const RUN: RunId = RunId(0xa1);

    fn command(n: usize) -> JointCommand {
        let mut c = JointCommand::zeroed(RUN);
        c.header = Header::new(RUN, Sender::Controller, 7, 123);
        c.n_joints = n as u32;
        c
    }

    fn cdr<T: Message>(m: &T) -> Vec<u8> {
        let mut out = Vec::new();
        vm_record::encode(m, &mut out);
        out
    }

    #[test]
    fn a_good_message_round_trips_bit_for_bit() {
        let mut c = command(4);
        c.joint_rad[2] = 0.25;
        let got: JointCommand = accept(&cdr(&c), RUN, 4).unwrap();
        assert_eq!(cdr(&got), cdr(&c));
    }

    #[test]
    fn a_wrong_size_is_rejected() {
        let mut b = cdr(&command(4));
        b.pop();
        let e = accept::<JointCommand>(&b, RUN, 4).unwrap_err();
        assert!(matches!(e, Reject::Size { .. }), "{e}");
        b.extend_from_slice(&[0, 0]);
        assert!(matches!(
            accept::<JointCommand>(&b, RUN, 4),
            Err(Reject::Size { .. })
        ));
        // Another type's CDR of another size.
        let g: SceneGoal = unsafe { core::mem::zeroed() };
        assert!(matches!(
            accept::<JointCommand>(&cdr(&g), RUN, 4),
            Err(Reject::Size { .. })
        ));
        assert!(matches!(
            accept::<JointCommand>(&[], RUN, 4),
            Err(Reject::Size { .. })
        ));
    }

    #[test]
    fn a_wrong_version_or_run_is_rejected() {
        let mut c = command(4);
        c.header.protocol = PROTOCOL_VERSION + 1;
        assert_eq!(
            accept::<JointCommand>(&cdr(&c), RUN, 4).unwrap_err(),
            Reject::Protocol(PROTOCOL_VERSION + 1)
        );
        let c = command(4);
        assert_eq!(
            accept::<JointCommand>(&cdr(&c), RunId(0xb2), 4).unwrap_err(),
            Reject::OtherRun(0xa1)
        );
    }

    #[test]
    fn a_nan_or_a_count_out_of_range_is_rejected() {
        let mut c = command(4);
        c.joint_rad[1] = f64::NAN;
        let e = accept::<JointCommand>(&cdr(&c), RUN, 4).unwrap_err();
        assert!(matches!(e, Reject::Invalid(_)), "{e}");
        // The arm has four joints; a command for five is not for it.
        let c = command(5);
        assert!(matches!(
            accept::<JointCommand>(&cdr(&c), RUN, 4),
            Err(Reject::Invalid(_))
        ));
        let mut g: SceneGoal = unsafe { core::mem::zeroed() };
        g.header = Header::new(RUN, Sender::Supervisor, 1, 1);
        g.goal_m[0] = f64::INFINITY;
        assert!(matches!(
            accept::<SceneGoal>(&cdr(&g), RUN, 4),
            Err(Reject::Invalid(_))
        ));
    }

    #[test]
    fn the_link_is_up_cut_or_delayed() {
        // The control file's text: vm_node::link's tests.
        let l = Link::default();
        assert!(!l.is_cut() && l.delay_ns() == 0);
        l.set(LinkState::Delay(5000));
        assert_eq!(l.delay_ns(), 5_000_000);
        l.set(LinkState::Cut);
        assert!(l.is_cut() && l.delay_ns() == 0);
    }

    #[test]
    fn an_obstacle_view_crosses_and_a_bad_count_does_not() {
        let mut f: vm_msgs::CameraFrame = unsafe { core::mem::zeroed() };
        f.camera = 2;
        f.pixels[9] = vm_msgs::pixel::OBSTACLE;
        f.pixels[100] = vm_msgs::pixel::OBSTACLE;
        f.pixels[101] = vm_msgs::pixel::ARM;
        let v = ObstacleView::of_frame(Header::new(RUN, Sender::Bridge, 3, 4), &f);
        assert_eq!(v.count, 2);
        let got: ObstacleView = accept(&cdr(&v), RUN, 4).unwrap();
        let mut px = vec![7u8; vm_msgs::FRAME_PIXELS];
        got.unpack_into(&mut px);
        let set: Vec<usize> = (0..px.len()).filter(|&i| px[i] != 0).collect();
        assert_eq!(set, [9, 100]);
        assert!(px.iter().all(|&p| p == 0 || p == vm_msgs::pixel::OBSTACLE));
        let mut bad = v;
        bad.count = 3;
        assert!(matches!(
            accept::<ObstacleView>(&cdr(&bad), RUN, 4),
            Err(Reject::Invalid(_))
        ));
    }

    #[test]
    fn keys_are_scoped_by_run() {
        assert_eq!(
            key("vm/", RUN, service::OBSERVATION),
            format!("vm/{RUN}/{}", service::OBSERVATION)
        );
    }
}
