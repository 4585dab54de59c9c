//! [internal] The measurement interface between a learner and the cell it drives.
//!
//! This crate owns the *vocabulary* of what a real visuo-motor cell can report,
//! and nothing else: joint-angle commands go in; end-effector image coordinates
//! per camera, their visibility, and per-link clearances come out. It does not
//! know how the numbers are produced. The simulator (`vm-world`) implements
//! [`Cell`] with ground truth; the process group can implement it over shared
//! memory. The learner (`vm-som`) depends on this crate and never on the
//! simulator, so it cannot reach link lengths or camera matrices even by
//! accident.
//!
//! ```
//! use vm_cell::{Cell, Measurement, Sighting, NUM_CAMERAS};
//!
//! /// A cell whose end effector always appears at the image centre.
//! struct Still;
//! impl Cell for Still {
//!     type Error = std::convert::Infallible;
//!     fn n_joints(&self) -> usize { 4 }
//!     fn move_to(&mut self, _theta_rad: &[f64]) -> Result<Measurement, Self::Error> {
//!         let mut m = Measurement::nothing_seen(4);
//!         m.end_effector = [Some([256.0, 256.0]); NUM_CAMERAS];
//!         Ok(m)
//!     }
//! }
//! let mut cell = Still;
//! let seen = cell.move_to(&[0.0; 4]).unwrap();
//! assert_eq!(seen.end_effector[0], Some([256.0, 256.0]));
//! let _unused: Sighting = None;
//! ```
#![deny(missing_docs)]

/// Largest number of joints any arm may have. Joint vectors are stored in
/// fixed arrays of this length so that nothing on a cycle path allocates;
/// entries past the arm's joint count are zero.
pub const MAX_JOINTS: usize = 8;

/// Number of cameras in the cell: two front (side) cameras and one top camera,
/// as in the paper. Camera `k` (1-based in the paper and in the CLI) is index
/// `k - 1` here.
pub const NUM_CAMERAS: usize = 3;

/// Pixels per side of every camera image the process group exchanges. The
/// frame message has this size; a config whose cameras differ is rejected
/// at load.
pub const FRAME_SIDE_PX: usize = 512;

/// Where a marker appears in one camera image, in pixels `[u_px, v_px]`
/// (u to the right, v down, origin at the top-left pixel corner), or `None`
/// when that camera cannot see it.
pub type Sighting = Option<[f64; 2]>;

/// The image coordinates of the target marker in every camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetView {
    /// Per camera, where the target appears, if it is seen.
    pub image: [Sighting; NUM_CAMERAS],
}

/// What the cell reports after it has moved to a commanded pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    /// Joint angles the arm actually reached, in radians (its encoders).
    /// Differs from the command when the servo clamped it to a joint limit.
    /// Entries past the joint count are zero.
    pub joint_rad: [f64; MAX_JOINTS],
    /// Per camera, where the end-effector marker appears, if it is seen.
    pub end_effector: [Sighting; NUM_CAMERAS],
    /// Shortest distance from each link to any obstacle, in metres; negative
    /// when the link penetrates an obstacle (minus the depth; a simulated arm
    /// can, a real one would have stopped). Entries `n_links..` are unused.
    /// This is the `d` of the paper's Eq. (5); a real cell measures it with
    /// proximity sensing, the simulator with parry.
    pub clearance_m: [f64; MAX_JOINTS],
    /// Number of valid entries in `clearance_m`.
    pub n_links: usize,
}

impl Measurement {
    /// A measurement in which no camera sees the end effector and every link
    /// is infinitely far from any obstacle.
    pub fn nothing_seen(n_links: usize) -> Self {
        Self {
            joint_rad: [0.0; MAX_JOINTS],
            end_effector: [None; NUM_CAMERAS],
            clearance_m: [f64::INFINITY; MAX_JOINTS],
            n_links: n_links.min(MAX_JOINTS),
        }
    }

    /// The valid per-link clearances, in metres.
    pub fn clearances(&self) -> &[f64] {
        &self.clearance_m[..self.n_links]
    }
}

/// A cell the learner can drive: command joint angles, then read back what a
/// real cell could measure. Nothing here exposes the arm's geometry or the
/// cameras' calibration.
pub trait Cell {
    /// Why a move could not be carried out or measured.
    type Error;

    /// Number of joints of the arm: the only fact about the arm the learner
    /// is given.
    fn n_joints(&self) -> usize;

    /// Commands the arm to `theta_rad` (one angle per joint, radians), waits
    /// until it has settled and returns what the cell then measures. A cell
    /// may clamp the command to its joint limits; the learner only sees the
    /// outcome in the images.
    fn move_to(&mut self, theta_rad: &[f64]) -> Result<Measurement, Self::Error>;
}
