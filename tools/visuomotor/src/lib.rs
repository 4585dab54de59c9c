//! The `visuomotor` tool's logic, kept out of `main.rs` so that tests and
//! benchmarks can call it directly: drawing figures, planning and
//! benchmarking. Building the cell, training and evaluation live in
//! `vm-sim` (shared with the supervisor) and are re-exported here.

pub mod bench;
pub mod cells;
pub mod figure;
pub mod group_bench;
pub mod plan;

pub use vm_sim::{eval, setup, streams, train};
