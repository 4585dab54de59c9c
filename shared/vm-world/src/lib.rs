//! [internal] The simulated robot cell and its ground truth.
//!
//! Owns everything a real cell would *be* rather than *measure*: the arm's
//! kinematic chain ([`Arm`]), pinhole cameras ([`Camera`]), obstacles as parry
//! shapes ([`Scene`]), the target sampler ([`TargetSampler`]), the joint
//! servo ([`Servo`]: velocity and joint limits, command checks) and
//! [`SimCell`], which answers the learner's [`vm_cell::Cell`] calls from all
//! of these. It also owns the world's part of the config ([`WorldSpec`]).
//!
//! It does not learn, plan or do I/O, and reads no clock. Nothing in the
//! learner or the controller may depend on this crate: ground truth is for
//! simulation, metrics and safety checks only.
//!
//! ```
//! use vm_world::{Arm, ArmSpec, JointSpec, Vec3};
//! let arm = Arm::new(ArmSpec {
//!     base_m: Vec3::ZERO,
//!     joints: vec![JointSpec {
//!         axis: Vec3::Y,
//!         link_m: Vec3::new(0.0, 0.0, 1.0),
//!         link_radius_m: 0.05,
//!         limits_rad: [-3.0, 3.0],
//!     }],
//! });
//! let mut points = [Vec3::ZERO; vm_cell::MAX_JOINTS + 1];
//! arm.forward_kinematics(&[std::f64::consts::FRAC_PI_2], &mut points);
//! assert!((points[1] - Vec3::X).length() < 1e-12);
//! ```
#![deny(missing_docs)]

mod arm;
mod camera;
mod cell;
mod sampler;
mod scene;
mod servo;
mod spec;

pub use arm::{Arm, ArmSpec, JointSpec};
pub use camera::{Camera, CameraSpec};
pub use cell::SimCell;
pub use sampler::{SampleCounts, SampledTarget, SamplerSpec, TargetSampler};
pub use scene::{ObstacleSpec, Scene};
pub use servo::{Refusal, Servo, ServoTick, TickInput};
pub use spec::{validate_world, WorldSpec};

/// The scalar type of the simulator.
pub type Real = f64;
/// 3-D vector, metres unless named otherwise (the type parry uses).
pub type Vec3 = parry3d_f64::math::Vector;
/// 3×3 matrix.
pub type Mat3 = parry3d_f64::math::Matrix;
