//! [internal] The uncalibrated controller, without any IPC: route planning
//! in image space ([`route`]), the cycle step ([`Controller`]) and the
//! planner thread that keeps planning off the cycle thread
//! ([`PlannerThread`]).
//!
//! Depends on the maps, the planner and the image sightings only: it knows
//! the number of joints and nothing else of the arm or the cameras.
#![deny(missing_docs)]

mod config;
mod controller;
mod handoff;
pub mod learn;
/// Seeds of the random streams, derived from one user seed, so that
/// training, evaluation and online learning draw the same sequences.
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
pub mod route;
mod worker;

pub use config::{control_params, validate_planner, PlannerConfig};
pub use controller::{ControlParams, Controller, Hold, Mode, RouteRequest, Sensed, Step};
pub use handoff::FrameHandoff;
pub use learn::{learn_stream, LearnSetup};
pub use route::{plan_route, Failure, Leg, Route, RouteContext, RouteError, RouteParams};
pub use worker::{mask_from_codes, normal_scheduling, Frames, PlanDone, PlanJob, PlannerThread};
