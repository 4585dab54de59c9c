//! Pseudo-inverse and manipulability of a 4 × n image Jacobian.
//!
//! Trap in the paper (README, "Reading the paper"): the 4-D image vector of a 3-D point has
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
use nalgebra::Matrix4;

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
    let (p, m, _) = pseudo_inverse_warm(j, policy, &Matrix4::identity());
    (p, m)
}

/// [`pseudo_inverse`] from a guess of the eigenvectors of `J Jᵀ` (columns of
/// `v0`); also returns the eigenvectors found, for the next call. A learning
/// update changes J a little, so the last eigenvectors nearly diagonalise
/// the new `J Jᵀ` and one or two Jacobi sweeps finish the job.
pub fn pseudo_inverse_warm(
    j: &Jacobian,
    policy: RankPolicy,
    v0: &Matrix4<Real>,
) -> (JacobianPinv, Real, Matrix4<Real>) {
    let jjt: Matrix4<Real> = j * j.transpose();
    let (values, vectors) = jacobi_eigen(&jjt, v0);
    finish(j, policy, values, vectors)
}

/// Independent refreshes side by side in [`pseudo_inverse_warm_lanes`]:
/// one Jacobi sweep is a chain of divisions and square roots, each waiting
/// on the last, so four chains interleaved keep the CPU's units busy where
/// one leaves them idle.
pub(crate) const LANES: usize = 4;

/// [`pseudo_inverse_warm`] of `L` Jacobians at once, bit for bit the same
/// as `L` calls: every lane does the same operations in the same order as a
/// call would, and a lane whose sweeps have converged (or whose rotation a
/// call would skip) keeps its values untouched.
pub(crate) fn pseudo_inverse_warm_lanes<const L: usize>(
    j: [&Jacobian; L],
    policy: RankPolicy,
    v0: [&Matrix4<Real>; L],
) -> [(JacobianPinv, Real, Matrix4<Real>); L] {
    let jjt: [Matrix4<Real>; L] = std::array::from_fn(|l| j[l] * j[l].transpose());
    let eig = jacobi_eigen_lanes_dispatch(&jjt, &v0);
    std::array::from_fn(|l| finish(j[l], policy, eig[l].0, eig[l].1))
}

/// `(J†, manipulability, eigenvectors)` from the eigen-decomposition of
/// `J Jᵀ`.
#[inline]
fn finish(
    j: &Jacobian,
    policy: RankPolicy,
    values: nalgebra::Vector4<Real>,
    vectors: Matrix4<Real>,
) -> (JacobianPinv, Real, Matrix4<Real>) {
    let mut order = [0usize, 1, 2, 3];
    order.sort_unstable_by(|&a, &b| values[b].total_cmp(&values[a]));
    let lambda_max = values[order[0]].max(0.0);
    let floor = lambda_max * policy.relative_tolerance * policy.relative_tolerance;
    let mut inner = Matrix4::<Real>::zeros();
    let mut volume = 1.0;
    let mut kept = 0;
    for &k in order.iter().take(policy.max_rank) {
        let l = values[k];
        if !(l > floor) || l <= 0.0 {
            break;
        }
        let v = vectors.column(k);
        inner += (v * v.transpose()) / l;
        volume *= l.sqrt();
        kept += 1;
    }
    if kept < policy.max_rank {
        volume = 0.0;
    }
    (j.transpose() * inner, volume, vectors)
}

/// Eigen-decomposition of a symmetric 4 × 4 matrix by cyclic Jacobi
/// rotations, starting from the orthonormal guess `v0`: returns the
/// eigenvalues and the eigenvectors (columns), in no particular order.
/// Sweeps until the off-diagonal part is below 1e-15 of the diagonal (at
/// most 30 sweeps; a 4 × 4 from identity needs about 5, from a good guess 1–2).
fn jacobi_eigen(a: &Matrix4<Real>, v0: &Matrix4<Real>) -> (nalgebra::Vector4<Real>, Matrix4<Real>) {
    let mut v = *v0;
    let mut b = v.transpose() * a * v;
    for _ in 0..30 {
        let mut off = 0.0;
        let mut diag = 0.0;
        for p in 0..4 {
            diag += b[(p, p)] * b[(p, p)];
            for q in (p + 1)..4 {
                off += b[(p, q)] * b[(p, q)];
            }
        }
        if off <= 1e-30 * diag || off == 0.0 {
            break;
        }
        for p in 0..3 {
            for q in (p + 1)..4 {
                let bpq = b[(p, q)];
                if bpq == 0.0 {
                    continue;
                }
                let theta = (b[(q, q)] - b[(p, p)]) / (2.0 * bpq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..4 {
                    let (bkp, bkq) = (b[(k, p)], b[(k, q)]);
                    b[(k, p)] = c * bkp - s * bkq;
                    b[(k, q)] = s * bkp + c * bkq;
                }
                for k in 0..4 {
                    let (bpk, bqk) = (b[(p, k)], b[(q, k)]);
                    b[(p, k)] = c * bpk - s * bqk;
                    b[(q, k)] = s * bpk + c * bqk;
                }
                for k in 0..4 {
                    let (vkp, vkq) = (v[(k, p)], v[(k, q)]);
                    v[(k, p)] = c * vkp - s * vkq;
                    v[(k, q)] = s * vkp + c * vkq;
                }
            }
        }
    }
    (b.diagonal(), v)
}

/// [`jacobi_eigen_lanes`] compiled for AVX where the CPU has it (four f64
/// lanes to an instruction, not two), else for the baseline x86-64. AVX
/// without FMA: Rust never fuses a multiply and an add on its own, so both
/// give the same bits.
fn jacobi_eigen_lanes_dispatch<const L: usize>(
    a: &[Matrix4<Real>; L],
    v0: &[&Matrix4<Real>; L],
) -> [(nalgebra::Vector4<Real>, Matrix4<Real>); L] {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        #[target_feature(enable = "avx")]
        fn with_avx<const L: usize>(
            a: &[Matrix4<Real>; L],
            v0: &[&Matrix4<Real>; L],
        ) -> [(nalgebra::Vector4<Real>, Matrix4<Real>); L] {
            jacobi_eigen_lanes(a, v0)
        }
        // SAFETY: the CPU has AVX, checked just above.
        return unsafe { with_avx(a, v0) };
    }
    jacobi_eigen_lanes(a, v0)
}

/// [`jacobi_eigen`] of `L` matrices at once, lane by lane the same
/// operations in the same order, so the same bits. Entries are kept
/// `[row][column][lane]`, so that each step is one operation on all lanes.
// Index loops over lanes and entries are the point here: each is one
// operation on every lane.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn jacobi_eigen_lanes<const L: usize>(
    a: &[Matrix4<Real>; L],
    v0: &[&Matrix4<Real>; L],
) -> [(nalgebra::Vector4<Real>, Matrix4<Real>); L] {
    let mut b = [[[0.0; L]; 4]; 4];
    let mut v = [[[0.0; L]; 4]; 4];
    for l in 0..L {
        let bl = v0[l].transpose() * a[l] * v0[l];
        for r in 0..4 {
            for c in 0..4 {
                b[r][c][l] = bl[(r, c)];
                v[r][c][l] = v0[l][(r, c)];
            }
        }
    }
    // Lanes still sweeping.
    let mut active = [true; L];
    for _ in 0..30 {
        for l in 0..L {
            if !active[l] {
                continue;
            }
            let mut off = 0.0;
            let mut diag = 0.0;
            for p in 0..4 {
                diag += b[p][p][l] * b[p][p][l];
                for q in (p + 1)..4 {
                    off += b[p][q][l] * b[p][q][l];
                }
            }
            if off <= 1e-30 * diag || off == 0.0 {
                active[l] = false;
            }
        }
        if !active.contains(&true) {
            break;
        }
        for p in 0..3 {
            for q in (p + 1)..4 {
                // A lane rotates where a call would: still sweeping, and
                // b_pq not zero. Elsewhere c and s are computed and unused.
                // All ones where the lane rotates, zeros where it keeps its
                // values: a bitwise select, which vectorises where a branch
                // on a bool would not.
                let mut keep = [0u64; L];
                let mut c = [0.0; L];
                let mut s = [0.0; L];
                for l in 0..L {
                    let bpq = b[p][q][l];
                    keep[l] = if active[l] && bpq != 0.0 { !0 } else { 0 };
                    let theta = (b[q][q][l] - b[p][p][l]) / (2.0 * bpq);
                    let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                    c[l] = 1.0 / (t * t + 1.0).sqrt();
                    s[l] = t * c[l];
                }
                let rotate = |x: &mut [Real; L], y: &mut [Real; L]| {
                    for l in 0..L {
                        let (xp, yq) = (x[l], y[l]);
                        let (nx, ny) = (c[l] * xp - s[l] * yq, s[l] * xp + c[l] * yq);
                        let m = keep[l];
                        x[l] = Real::from_bits((nx.to_bits() & m) | (xp.to_bits() & !m));
                        y[l] = Real::from_bits((ny.to_bits() & m) | (yq.to_bits() & !m));
                    }
                };
                for k in 0..4 {
                    let [x, y] = b[k].get_disjoint_mut([p, q]).expect("p < q");
                    rotate(x, y);
                }
                for k in 0..4 {
                    let mut x = b[p][k];
                    let mut y = b[q][k];
                    rotate(&mut x, &mut y);
                    b[p][k] = x;
                    b[q][k] = y;
                }
                for row in v.iter_mut() {
                    let [x, y] = row.get_disjoint_mut([p, q]).expect("p < q");
                    rotate(x, y);
                }
            }
        }
    }
    std::array::from_fn(|l| {
        (
            nalgebra::Vector4::from_fn(|r, _| b[r][r][l]),
            Matrix4::from_fn(|r, c| v[r][c][l]),
        )
    })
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
    fn warm_start_gives_the_same_pseudo_inverse() {
        let mut j = Jacobian::zeros();
        for (k, c) in [
            [100.0, 10.0, 30.0, -20.0],
            [-5.0, 80.0, 10.0, 40.0],
            [20.0, -30.0, 90.0, 5.0],
            [7.0, 3.0, -2.0, 60.0],
        ]
        .iter()
        .enumerate()
        {
            j.set_column(k, &nalgebra::Vector4::from_column_slice(c));
        }
        let (p_cold, m_cold) = pseudo_inverse(&j, RankPolicy::default());
        let (_, _, v) = pseudo_inverse_warm(&j, RankPolicy::default(), &Matrix4::identity());
        // A small learning-sized change, then a warm start from the old vectors.
        let mut j2 = j;
        j2[(1, 2)] += 0.5;
        let (p_warm, m_warm, _) = pseudo_inverse_warm(&j2, RankPolicy::default(), &v);
        let (p_ref, m_ref) = pseudo_inverse(&j2, RankPolicy::default());
        assert!((p_warm - p_ref).norm() < 1e-12 * p_ref.norm());
        assert!((m_warm - m_ref).abs() < 1e-9 * m_ref);
        assert!((p_cold - p_ref).norm() > 0.0);
        assert!(m_cold > 0.0);
    }

    /// Bits of everything a refresh returns, NaN included.
    fn bits(r: &(JacobianPinv, Real, Matrix4<Real>)) -> Vec<u64> {
        r.0.iter()
            .chain(std::iter::once(&r.1))
            .chain(r.2.iter())
            .map(|x| x.to_bits())
            .collect()
    }

    #[test]
    fn lanes_give_the_same_bits_as_one_call_each() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let policy = RankPolicy::default();
        for round in 0..200 {
            let mut j: [Jacobian; LANES] =
                std::array::from_fn(|_| Jacobian::from_fn(|_, _| rng.random_range(-100.0..100.0)));
            let mut v0: [Matrix4<Real>; LANES] = std::array::from_fn(|_| Matrix4::identity());
            // Warm starts from a nearby J, as in learning, so lanes converge
            // after different numbers of sweeps.
            for l in 0..LANES {
                let mut near = j[l];
                near[(l % 4, (l + round) % 4)] += rng.random_range(-5.0..5.0);
                v0[l] = pseudo_inverse_warm(&near, policy, &Matrix4::identity()).2;
            }
            // One lane in every few: a zero J (no rotation at all), a NaN,
            // a rank-deficient J, an already diagonal J Jᵀ.
            match round % 5 {
                0 => j[round % LANES] = Jacobian::zeros(),
                1 => j[round % LANES][(2, 1)] = Real::NAN,
                2 => {
                    let c = j[1].column(0).into_owned();
                    j[1].set_column(3, &c);
                }
                3 => {
                    j[0] = Jacobian::from_fn(
                        |r, c| if r == c { [3.0, 2.0, 1.0, 0.5][r] } else { 0.0 },
                    );
                    v0[0] = Matrix4::identity();
                }
                _ => {}
            }
            let lanes = pseudo_inverse_warm_lanes::<LANES>(
                std::array::from_fn(|l| &j[l]),
                policy,
                std::array::from_fn(|l| &v0[l]),
            );
            // And the baseline build of the sweeps, which the dispatch
            // skips on a CPU with AVX.
            let jjt: [Matrix4<Real>; LANES] = std::array::from_fn(|l| j[l] * j[l].transpose());
            let base = jacobi_eigen_lanes(&jjt, &std::array::from_fn(|l| &v0[l]));
            for l in 0..LANES {
                let one = pseudo_inverse_warm(&j[l], policy, &v0[l]);
                assert_eq!(bits(&lanes[l]), bits(&one), "round {round}, lane {l}");
                let (values, vectors) = jacobi_eigen(&jjt[l], &v0[l]);
                let same = |a: &[Real], b: &[Real]| {
                    a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
                };
                assert!(
                    same(base[l].0.as_slice(), values.as_slice()),
                    "round {round}, lane {l}"
                );
                assert!(
                    same(base[l].1.as_slice(), vectors.as_slice()),
                    "round {round}, lane {l}"
                );
            }
        }
    }

    #[test]
    fn zero_jacobian_is_harmless() {
        let (p, vol) = pseudo_inverse(&Jacobian::zeros(), RankPolicy::default());
        assert_eq!(p, JacobianPinv::zeros());
        assert_eq!(vol, 0.0);
    }
}
