//! Pseudo-inverse and manipulability of a 4 × n image Jacobian.
//!
//! Trap in the paper (see DESIGN.md): the 4-D image vector of a 3-D point has
//! only 3 degrees of freedom, so the true image Jacobian has rank 3 and
//! `det(J Jᵀ)` of Eq. (4) is identically zero. We therefore work on the
//! eigen-decomposition of the 4 × 4 matrix `J Jᵀ` (cheap whatever n is),
//! keep its `rank` largest eigenvalues, and
//! - build `J† = Jᵀ Σ_k v_k v_kᵀ / λ_k` over the kept eigenpairs (a truncated
//!   pseudo-inverse: the discarded direction is image noise and learning
//!   error, inverting it would amplify that by 1/σ_min), and
//! - measure manipulability as `Π_k sqrt(λ_k) = Π_k σ_k` over the kept ones:
//!   the product of the three largest singular values, the volume of the
//!   velocity ellipsoid in the 3-D subspace the images actually span.

use crate::{Jacobian, JacobianPinv, Real};
use nalgebra::{Matrix4, SymmetricEigen};

/// How many singular directions of J to keep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RankPolicy {
    /// Largest rank kept (3 for two cameras watching a 3-D point).
    pub max_rank: usize,
    /// Singular values below `relative_tolerance × σ_max` are dropped too.
    pub relative_tolerance: Real,
}

impl Default for RankPolicy {
    fn default() -> Self {
        Self {
            max_rank: 3,
            relative_tolerance: 1e-6,
        }
    }
}

/// Returns `(J†, manipulability)` of `j` under `policy`. A zero Jacobian
/// gives a zero pseudo-inverse and zero manipulability.
pub fn pseudo_inverse(j: &Jacobian, policy: RankPolicy) -> (JacobianPinv, Real) {
    let jjt: Matrix4<Real> = j * j.transpose();
    let eig = SymmetricEigen::new(jjt);
    let mut order = [0usize, 1, 2, 3];
    order.sort_unstable_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let lambda_max = eig.eigenvalues[order[0]].max(0.0);
    let floor = lambda_max * policy.relative_tolerance * policy.relative_tolerance;
    let mut inner = Matrix4::<Real>::zeros();
    let mut volume = 1.0;
    let mut kept = 0;
    for &k in order.iter().take(policy.max_rank) {
        let l = eig.eigenvalues[k];
        if !(l > floor) || l <= 0.0 {
            break;
        }
        let v = eig.eigenvectors.column(k);
        inner += (v * v.transpose()) / l;
        volume *= l.sqrt();
        kept += 1;
    }
    if kept < policy.max_rank {
        volume = 0.0;
    }
    (j.transpose() * inner, volume)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rank_three_jacobian_gets_a_true_pseudo_inverse() {
        // Columns: three independent image directions and one null direction
        // (column 3 = column 0 + column 1), as a 4-joint arm seen by two
        // cameras has.
        let mut j = Jacobian::zeros();
        let c0 = nalgebra::Vector4::new(100.0, 10.0, 30.0, -20.0);
        let c1 = nalgebra::Vector4::new(-5.0, 80.0, 10.0, 40.0);
        let c2 = nalgebra::Vector4::new(20.0, -30.0, 90.0, 5.0);
        j.set_column(0, &c0);
        j.set_column(1, &c1);
        j.set_column(2, &c2);
        j.set_column(3, &(c0 + c1));
        let (p, vol) = pseudo_inverse(&j, RankPolicy::default());
        // Moore–Penrose conditions J J† J = J and J† J J† = J†.
        assert!((j * p * j - j).norm() < 1e-9 * j.norm());
        assert!((p * j * p - p).norm() < 1e-9 * p.norm());
        // Manipulability: product of the three non-zero singular values.
        let sv = j.svd(false, false).singular_values;
        let mut s: Vec<f64> = sv.iter().copied().collect();
        s.sort_by(|a, b| b.total_cmp(a));
        assert!(
            (vol - s[0] * s[1] * s[2]).abs() < 1e-6 * vol,
            "{vol} vs {s:?}"
        );
        // det(J Jᵀ) of the paper's Eq. (4) vanishes for this J.
        assert!((j * j.transpose()).determinant().abs() < 1e-6 * vol * vol);
    }

    #[test]
    fn zero_jacobian_is_harmless() {
        let (p, vol) = pseudo_inverse(&Jacobian::zeros(), RankPolicy::default());
        assert_eq!(p, JacobianPinv::zeros());
        assert_eq!(vol, 0.0);
    }
}
