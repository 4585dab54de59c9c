//! The supervisor: starts the process group, watches it, runs a scenario
//! and measures the cycle. The binary (`supervisor run …`) is a thin CLI
//! over [`supervise`].
//!
//! The parts: the run lock ([`lock`]), the scenario ([`scenario`]), the
//! maps and start pose ([`setup`]), the members' launch settings
//! ([`launch`]), the process table ([`group`]) with its liveness and restart
//! policy as pure functions ([`policy`]), the goal driver ([`goals`]), the
//! faults ([`faults`]), the metrics ([`metrics`]), the report ([`report`]),
//! the recorder ([`record`]), the replay of a recording ([`replay`]), the
//! live status line and the run's check ([`status`]) and the run that ties
//! them together ([`session`]).

pub mod faults;
pub mod figure;
pub mod goals;
pub mod group;
pub mod hosts;
pub mod launch;
pub mod lock;
pub mod metrics;
pub mod plots;
pub mod policy;
pub mod probe;
pub mod record;
pub mod replay;
pub mod report;
pub mod scenario;
pub mod session;
pub mod setup;
pub mod status;

pub use faults::{Fault, FaultAction, FaultReport};
pub use report::RunReport;
pub use session::{supervise, RunOptions};
pub use setup::{ensure_maps, start_pose};
