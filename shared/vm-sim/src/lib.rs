//! [internal] Simulation tasks on the world's ground truth, shared by the
//! `visuomotor` tool and the supervisor: the simulated cell built from a
//! config ([`setup`]), target sampling and training the two maps through the
//! cell ([`train`]), and evaluating them against ground truth ([`eval`]).
//!
//! Owns no learning rule and no world model of its own: those are
//! `vm-som`'s and `vm-world`'s. The trainer reaches the world only through
//! [`vm_cell::Cell`]; the evaluator uses ground truth, as metrics may. No
//! process of the controller's side links this crate.
//!
//! ```no_run
//! let cfg = vm_sim::Config::load("config/default.toml").unwrap();
//! let (file, report) = vm_sim::train::train(&cfg, 1, 1_000, 1, |_| {}).unwrap();
//! let (eval, _) = vm_sim::eval::evaluate(&cfg, &file, 80, 2).unwrap();
//! println!("{} targets, mean error {:.3} px", report.targets, eval.mean_error_px);
//! ```

mod config;
pub mod eval;
pub mod setup;
pub mod train;

pub use config::{Config, EvalConfig, Scenario, TrainingConfig};

/// Seed streams are derived from the user's seed with these tags, so that
/// training targets, test targets and learner noise never share a stream.
pub use vm_control::streams;
