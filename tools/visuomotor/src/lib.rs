//! The `visuomotor` tool's logic, kept out of `main.rs` so that tests and
//! benchmarks can call it directly: building the simulated cell from config,
//! training the two maps, evaluating them, drawing figures and benchmarking.
//!
//! The trainer reaches the world only through [`vm_cell::Cell`]; the
//! evaluator uses ground truth, as metrics may.

pub mod bench;
pub mod eval;
pub mod figure;
pub mod group_bench;
pub mod plan;
pub mod setup;
pub mod train;

/// Seed streams are derived from the user's seed with these tags, so that
/// training targets, test targets and learner noise never share a stream.
pub use vm_control::streams;
