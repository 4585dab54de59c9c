//! [internal] Path planning in image space with a Laplace potential
//! (Section 3.2 of the paper).
//!
//! Owns: obstacle masks in pixel space and their inflation ([`Mask`]), the
//! harmonic potential on a grid and three solvers for it ([`solve`]: the
//! paper's Gauss–Seidel, SOR with the optimal ω, multigrid), the bilinear
//! interpolation of Eq. (28) and the steepest descent of Eq. (29)–(30)
//! ([`Potential::descend`]), and the matching of two image paths through the
//! example-target database ([`mid_targets`], [`choose_middle`]), which
//! replaces camera calibration. It knows pixels only, not cameras or the arm;
//! it does no I/O and reads no clock.
//!
//! ## Precision
//!
//! The paper sets obstacles and the image border to 1 and the goal to 0 and
//! descends Φ. Far from the goal a harmonic function is exponentially flat:
//! Φ = 1 − ε with ε far below f64's 1e-16, so Φ itself can no longer tell
//! the way. We store the same field as ψ = 1 − Φ (goal 1, walls 0) and
//! *ascend* it. ψ is tiny there rather than 1 minus tiny, so f64 keeps its
//! relative precision down to about 1e-300. The solvers stop on a residual
//! measured *relative to ψ*, so even cells at 1e-30 are solved to a few
//! digits, which is what the descent needs (it only uses the gradient's
//! direction). That is the point of log-space solving (Wray et al.,
//! IROS 2016) without its cost per cell.
//!
//! ```
//! use vm_planner::{Mask, Problem, SolveParams, Solver, solve};
//! // A 64 × 64 image with a wall in the middle and a gap at the bottom.
//! let mut mask = Mask::new(64, 64);
//! for y in 0..50 { mask.set(32, y, true); }
//! let problem = Problem::new(mask, [56.0, 10.0]).unwrap();
//! let (psi, _) = solve(&problem, Solver::Multigrid, &SolveParams::default()).unwrap();
//! let path = psi.descend([8.0, 10.0], 1.0, 10_000).unwrap();
//! assert!(path.points.iter().all(|p| !problem.mask().get(p[0] as usize, p[1] as usize)));
//! ```
#![deny(missing_docs)]

mod combine;
mod descend;
mod mask;
mod solve;

pub use combine::{
    choose_middle, complete_view, examples_for, mid_targets, Examples, MidTargetSpacing,
};
pub use descend::{Path, PlanError};
pub use mask::Mask;
pub use solve::{solve, Potential, Problem, SolveError, SolveParams, SolveStats, Solver};
