//! The paper's relaxation solvers: lexicographic Gauss–Seidel (Eq. 27) and
//! red–black successive over-relaxation.

use super::{neighbour_sum, FREE};

/// Eq. (27): one lexicographic Gauss–Seidel sweep; fixed cells stay put and
/// the ring outside the image reads as 0 (the border wall).
pub(super) fn sweep_lexicographic(u: &mut [f64], kind: &[u8], w: usize, h: usize) {
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if kind[i] == FREE {
                u[i] = 0.25 * neighbour_sum(u, w, h, x, y);
            }
        }
    }
}

/// One colour of a red–black SOR sweep.
pub(super) fn sweep_red_black(
    u: &mut [f64],
    kind: &[u8],
    w: usize,
    h: usize,
    omega: f64,
    colour: usize,
) {
    for y in 0..h {
        let start = (y + colour) % 2;
        for x in (start..w).step_by(2) {
            let i = y * w + x;
            if kind[i] == FREE {
                let gs = 0.25 * neighbour_sum(u, w, h, x, y);
                u[i] += omega * (gs - u[i]);
            }
        }
    }
}
