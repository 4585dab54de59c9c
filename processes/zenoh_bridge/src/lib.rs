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

use vm_msgs::{
    service, ControllerStatus, Invalid, JointCommand, JointState, Observation, RunId, SceneGoal,
    PROTOCOL_VERSION,
};
use vm_record::Recorded;

/// A message type that may cross between hosts.
pub trait Crossing: Recorded {
    /// The event its receivers wait on, if any (notified after each
    /// message published on arrival).
    const EVENT: Option<&'static str>;
    /// Its own field checks (`n_joints`: the arm's, from the config).
    fn check(&self, n_joints: usize) -> Result<(), Invalid>;
}

impl Crossing for JointState {
    const EVENT: Option<&'static str> = Some(service::event::JOINT_STATE);
    fn check(&self, _: usize) -> Result<(), Invalid> {
        self.validate()
    }
}

impl Crossing for Observation {
    const EVENT: Option<&'static str> = Some(service::event::OBSERVATION);
    fn check(&self, _: usize) -> Result<(), Invalid> {
        self.validate()
    }
}

impl Crossing for JointCommand {
    const EVENT: Option<&'static str> = Some(service::event::JOINT_COMMAND);
    fn check(&self, n_joints: usize) -> Result<(), Invalid> {
        self.validate(n_joints)
    }
}

impl Crossing for SceneGoal {
    const EVENT: Option<&'static str> = None;
    fn check(&self, _: usize) -> Result<(), Invalid> {
        self.validate()
    }
}

impl Crossing for ControllerStatus {
    const EVENT: Option<&'static str> = None;
    fn check(&self, _: usize) -> Result<(), Invalid> {
        self.validate()
    }
}

/// The services that may cross (never camera frames: a frame is 256 KiB a
/// camera a cycle).
pub const CROSSING: [&str; 5] = [
    JointState::TOPIC,
    Observation::TOPIC,
    JointCommand::TOPIC,
    SceneGoal::TOPIC,
    ControllerStatus::TOPIC,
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

/// What one route moved, for the stats.
#[derive(Debug, Default, Clone, serde::Serialize)]
pub struct Counts {
    /// Messages sent on (to Zenoh, or to iceoryx2 on arrival).
    pub moved: u64,
    /// Arrivals dropped, by reason ([`Reject::NAMES`]).
    pub rejected: [u64; 4],
    /// Sends that failed (a full iceoryx2 pool, a closed Zenoh session).
    pub failed: u64,
    /// The first rejection's reason, for the log and the report.
    pub first_rejection: Option<String>,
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

    fn cdr<T: Recorded>(m: &T) -> Vec<u8> {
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
    fn keys_are_scoped_by_run() {
        assert_eq!(
            key("vm/", RUN, service::OBSERVATION),
            format!("vm/{RUN}/{}", service::OBSERVATION)
        );
    }
}
