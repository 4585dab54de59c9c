//! [internal] Self-organizing maps that turn image coordinates of a target
//! into joint angles of a redundant arm, after Han, Okada and Kondo (2005).
//!
//! Owns: the neuron model (W, J, θ, ξ_M, ξ_O), the weighted output of
//! Eq. (2)–(3) ([`Map::output`]), and the coupled learning of two maps from
//! the same trials, Eq. (8)–(24) ([`CoupledLearner`]). It knows the number of
//! joints and nothing else about the arm or the cameras: it drives a cell
//! only through [`vm_cell::Cell`], and never depends on the simulator.
//! No I/O, no clock; randomness comes in as an argument.
//!
//! ```
//! use vm_som::{InVec, Map, MapInit, OutputParams, Ranking};
//! use rand::SeedableRng;
//! let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
//! let seeds = vec![InVec::new(100.0, 100.0, 200.0, 200.0); 16];
//! let map = Map::new_random([0, 2], 4, &seeds, &MapInit::default(), &mut rng).unwrap();
//! let mut ranking = Ranking::with_capacity(map.len());
//! let out = map.output(&InVec::new(101.0, 99.0, 200.0, 201.0), &OutputParams::default(), &mut ranking);
//! assert!(out.theta_rad.iter().all(|t| t.is_finite()));
//! ```
#![deny(missing_docs)]

mod config;
mod learn;
mod linalg;
mod map;

pub use config::{validate_som, SomConfig};
pub use learn::{
    image_error_px, obstacle_term, widrow_hoff_delta, Anchor, CoupledLearner, LearnParams,
    LearnStats, Manipulability, Schedule, Schedules, StepOutcome,
};
pub use linalg::{pseudo_inverse, pseudo_inverse_warm, RankPolicy};
pub use map::{
    input_from, Map, MapError, MapInit, Neuron, Output, OutputParams, OutputRule, Ranking,
};

/// The scalar type.
pub type Real = f64;
/// A map's input: the target's pixel coordinates in its two cameras,
/// `[u_a, v_a, u_b, v_b]`.
pub type InVec = nalgebra::SVector<Real, 4>;
/// A joint vector, radians; entries past the arm's joint count are zero.
pub type JointVec = nalgebra::SVector<Real, { vm_cell::MAX_JOINTS }>;
/// Image Jacobian `d(InVec)/d(theta)`, pixels per radian.
pub type Jacobian = nalgebra::SMatrix<Real, 4, { vm_cell::MAX_JOINTS }>;
/// Pseudo-inverse of a [`Jacobian`], radians per pixel.
pub type JacobianPinv = nalgebra::SMatrix<Real, { vm_cell::MAX_JOINTS }, 4>;
