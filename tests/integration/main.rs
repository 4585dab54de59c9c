//! Integration tests: the learner against the real simulated cell.

mod learning;
mod planning;
