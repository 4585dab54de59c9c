//! The `visuomotor` tool's logic, kept out of `main.rs` so that tests and
//! benchmarks can call it directly: building the simulated cell from config,
//! training the two maps, evaluating them, drawing figures and benchmarking.
//!
//! The trainer reaches the world only through [`vm_cell::Cell`]; the
//! evaluator uses ground truth, as metrics may.

pub mod bench;
pub mod eval;
pub mod figure;
pub mod plan;
pub mod setup;
pub mod train;

/// Seed streams are derived from the user's seed with these tags, so that
/// training targets, test targets and learner noise never share a stream.
pub mod streams {
    /// Training targets.
    pub const TRAIN_TARGETS: u64 = 0x7472_6169_6e00_0001;
    /// The learner's own randomness (initialisation, commander choice, exploration).
    pub const LEARNER: u64 = 0x6c65_6172_6e00_0002;
    /// Test targets.
    pub const EVAL_TARGETS: u64 = 0x6576_616c_0000_0003;

    /// The seed of stream `tag` for user seed `seed`.
    pub fn derive(seed: u64, tag: u64) -> u64 {
        // SplitMix64 finaliser: nearby seeds give unrelated streams.
        let mut z = seed ^ tag;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}
