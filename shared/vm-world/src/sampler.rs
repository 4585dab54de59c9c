use crate::{SimCell, Vec3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use vm_cell::{TargetView, MAX_JOINTS};

/// Where targets may be drawn from, and what makes one acceptable.
#[derive(Clone, Debug, PartialEq)]
pub struct SamplerSpec {
    /// Lower corner of the workspace box, world metres.
    pub min_m: Vec3,
    /// Upper corner of the workspace box, world metres.
    pub max_m: Vec3,
    /// A target must be at least this far from every obstacle, metres.
    pub obstacle_margin_m: f64,
    /// The arm must reach the target with every link at least this far from
    /// the obstacles, metres (checked by inverse kinematics on ground truth).
    pub pose_clearance_m: f64,
    /// Random starting poses tried by that inverse-kinematics check.
    pub ik_seeds: usize,
    /// Draws before the sampler gives up on finding one acceptable target.
    pub max_draws_per_target: usize,
}

/// An accepted target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampledTarget {
    /// World position, metres.
    pub position_m: Vec3,
    /// How the cameras see it.
    pub view: TargetView,
    /// A collision-free pose that reaches it (ground truth; never given to
    /// the learner).
    pub witness_rad: [f64; MAX_JOINTS],
}

/// Why drawn targets were rejected. `accepted` plus the rest is `drawn`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SampleCounts {
    /// Points drawn from the workspace box.
    pub drawn: u64,
    /// Closer to an obstacle than the margin.
    pub too_close_to_obstacle: u64,
    /// Camera 3 (top) does not see it.
    pub unseen_by_top: u64,
    /// Neither front camera sees it.
    pub unseen_by_front: u64,
    /// No collision-free pose of the arm reaches it.
    pub no_collision_free_pose: u64,
    /// Kept.
    pub accepted: u64,
}

/// The sampler could not find an acceptable target.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("no acceptable target in {draws} draws from the workspace box; check [workspace] against the arm's reach, the cameras and the obstacles")]
pub struct NoTargetError {
    /// How many points were drawn.
    pub draws: usize,
}

/// Draws targets uniformly from the workspace box and keeps those the paper's
/// setting allows: seen by the top camera and at least one front camera,
/// clear of the obstacles, and reachable by a collision-free pose.
pub struct TargetSampler {
    spec: SamplerSpec,
    rng: Pcg64Mcg,
    counts: SampleCounts,
}

impl TargetSampler {
    /// A sampler with its own seeded random stream.
    pub fn new(spec: SamplerSpec, seed: u64) -> Self {
        Self {
            spec,
            rng: Pcg64Mcg::seed_from_u64(seed),
            counts: SampleCounts::default(),
        }
    }

    /// What has been drawn and rejected so far.
    pub fn counts(&self) -> SampleCounts {
        self.counts
    }

    /// Draws until a target is accepted.
    pub fn sample(&mut self, cell: &SimCell) -> Result<SampledTarget, NoTargetError> {
        for _ in 0..self.spec.max_draws_per_target {
            let (lo, hi) = (self.spec.min_m, self.spec.max_m);
            let p = Vec3::new(
                self.rng.random_range(lo.x..=hi.x),
                self.rng.random_range(lo.y..=hi.y),
                self.rng.random_range(lo.z..=hi.z),
            );
            self.counts.drawn += 1;
            if cell.scene().point_clearance_m(p) < self.spec.obstacle_margin_m {
                self.counts.too_close_to_obstacle += 1;
                continue;
            }
            let view = cell.target_view(p);
            if view.image[2].is_none() {
                self.counts.unseen_by_top += 1;
                continue;
            }
            if view.image[0].is_none() && view.image[1].is_none() {
                self.counts.unseen_by_front += 1;
                continue;
            }
            match self.collision_free_pose(cell, p) {
                Some(witness_rad) => {
                    self.counts.accepted += 1;
                    return Ok(SampledTarget {
                        position_m: p,
                        view,
                        witness_rad,
                    });
                }
                None => self.counts.no_collision_free_pose += 1,
            }
        }
        Err(NoTargetError {
            draws: self.spec.max_draws_per_target,
        })
    }

    /// Damped-least-squares inverse kinematics from random seeds, keeping the
    /// first solution whose links all clear the obstacles by the required
    /// margin. Ground truth: for the sampler only.
    fn collision_free_pose(&mut self, cell: &SimCell, p: Vec3) -> Option<[f64; MAX_JOINTS]> {
        let arm = cell.arm();
        let n = arm.n_joints();
        for _ in 0..self.spec.ik_seeds {
            let mut theta = [0.0; MAX_JOINTS];
            for (t, j) in theta.iter_mut().zip(&arm.spec().joints) {
                *t = self.rng.random_range(j.limits_rad[0]..=j.limits_rad[1]);
            }
            if solve_position_ik(cell, p, &mut theta[..n])
                && cell.clears_m(&theta[..n], self.spec.pose_clearance_m)
            {
                return Some(theta);
            }
        }
        None
    }
}

/// Moves `theta` (in place) until the end effector is within 0.1 mm of `p`;
/// returns whether it got there. Damped least squares, clamped to limits.
pub(crate) fn solve_position_ik(cell: &SimCell, p: Vec3, theta: &mut [f64]) -> bool {
    const DAMPING_M2: f64 = 1e-4;
    let arm = cell.arm();
    let n = arm.n_joints();
    let mut cols = [Vec3::ZERO; MAX_JOINTS];
    for _ in 0..100 {
        // One pass of the chain gives the end effector and J.
        let e = p - arm.position_jacobian(theta, &mut cols);
        if e.length() < 1e-4 {
            return true;
        }
        // J Jᵀ + μ I (3×3), then Δθ = Jᵀ (J Jᵀ + μ I)⁻¹ e.
        let mut jjt = crate::Mat3::from_diagonal(Vec3::splat(DAMPING_M2));
        for c in &cols[..n] {
            jjt += crate::Mat3::from_cols(*c * c.x, *c * c.y, *c * c.z);
        }
        let y = jjt.inverse() * e;
        for i in 0..n {
            theta[i] += cols[i].dot(y);
        }
        arm.clamp_to_limits(theta);
    }
    false
}
