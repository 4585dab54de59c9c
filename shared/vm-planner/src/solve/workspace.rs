//! Buffers that solves take and give back, so that a planner solving one
//! problem after another reuses its memory.

use super::Potential;

/// At most this many buffers of one type are kept (a 512² full-multigrid
/// solve holds about 20 at once).
const KEEP: usize = 48;

/// Memory for [`solve_in`](super::solve_in), reused from solve to solve.
///
/// A 512 × 512 full-multigrid solve needs about 12 MB of grids: ψ, the
/// residual, the correction, right-hand side and masks of every level, and
/// the coarser problems of the first guess. Allocated afresh each time,
/// blocks that large are mapped from the kernel, faulted in page by page
/// and unmapped when freed; measured on the bench problem, that was a
/// quarter of the solve's time. A workspace keeps the buffers instead.
/// Give a finished [`Potential`] back with [`Workspace::recycle`] to reuse
/// its grid too. Any buffer taken is cleared and filled first, so results
/// do not depend on what the workspace held.
#[derive(Debug, Default)]
pub struct Workspace {
    reals: Vec<Vec<f64>>,
    flags: Vec<Vec<bool>>,
    bytes: Vec<Vec<u8>>,
}

impl Workspace {
    /// An empty workspace; it fills as solves give their buffers back.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes back a potential's grids once it is no longer needed.
    pub fn recycle(&mut self, potential: Potential) {
        let Potential { psi, kind, .. } = potential;
        self.give_reals(psi);
        self.give_bytes(kind);
    }

    /// Bytes of memory the workspace holds.
    pub fn held_bytes(&self) -> usize {
        let cap = |n: usize, size: usize| n * size;
        self.reals
            .iter()
            .map(|v| cap(v.capacity(), 8))
            .sum::<usize>()
            + self.flags.iter().map(|v| v.capacity()).sum::<usize>()
            + self.bytes.iter().map(|v| v.capacity()).sum::<usize>()
    }

    pub(crate) fn reals(&mut self, n: usize, fill: f64) -> Vec<f64> {
        take(&mut self.reals, n, fill)
    }

    pub(crate) fn flags(&mut self, n: usize, fill: bool) -> Vec<bool> {
        take(&mut self.flags, n, fill)
    }

    pub(crate) fn bytes(&mut self, n: usize, fill: u8) -> Vec<u8> {
        take(&mut self.bytes, n, fill)
    }

    pub(crate) fn give_reals(&mut self, v: Vec<f64>) {
        give(&mut self.reals, v);
    }

    pub(crate) fn give_flags(&mut self, v: Vec<bool>) {
        give(&mut self.flags, v);
    }

    pub(crate) fn give_bytes(&mut self, v: Vec<u8>) {
        give(&mut self.bytes, v);
    }
}

/// The smallest kept buffer that holds `n`, else the largest (it grows),
/// else a new one; cleared and filled with `n` copies of `fill`.
fn take<T: Clone>(pool: &mut Vec<Vec<T>>, n: usize, fill: T) -> Vec<T> {
    let fits = pool
        .iter()
        .enumerate()
        .filter(|(_, v)| v.capacity() >= n)
        .min_by_key(|(_, v)| v.capacity())
        .map(|(i, _)| i);
    let pick = fits.or_else(|| {
        pool.iter()
            .enumerate()
            .max_by_key(|(_, v)| v.capacity())
            .map(|(i, _)| i)
    });
    let mut v = pick.map_or_else(Vec::new, |i| pool.swap_remove(i));
    v.clear();
    v.resize(n, fill);
    v
}

fn give<T>(pool: &mut Vec<Vec<T>>, v: Vec<T>) {
    if v.capacity() == 0 {
        return;
    }
    if pool.len() < KEEP {
        pool.push(v);
    } else if let Some((i, _)) = pool
        .iter()
        .enumerate()
        .min_by_key(|(_, p)| p.capacity())
        .filter(|(_, p)| p.capacity() < v.capacity())
    {
        pool[i] = v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_buffer_given_back_is_reused_cleared_and_filled() {
        let mut ws = Workspace::new();
        let mut v = ws.reals(1000, 0.0);
        v.iter_mut().for_each(|x| *x = 7.0);
        let ptr = v.as_ptr();
        ws.give_reals(v);
        let w = ws.reals(500, 1.5);
        assert_eq!(w.as_ptr(), ptr, "the kept buffer is reused");
        assert_eq!(w.len(), 500);
        assert!(w.iter().all(|&x| x == 1.5));
    }

    #[test]
    fn the_smallest_buffer_that_fits_is_taken() {
        let mut ws = Workspace::new();
        let (a, b) = (ws.flags(100, false), ws.flags(10_000, false));
        let (pa, pb) = (a.as_ptr(), b.as_ptr());
        ws.give_flags(b);
        ws.give_flags(a);
        let (small, large) = (ws.flags(50, true), ws.flags(5_000, true));
        assert_eq!((small.as_ptr(), large.as_ptr()), (pa, pb));
    }

    #[test]
    fn the_pool_is_bounded() {
        let mut ws = Workspace::new();
        for n in 1..=(2 * KEEP) {
            ws.give_bytes(vec![0; n]);
        }
        assert_eq!(ws.bytes.len(), KEEP);
        // The largest are the ones kept.
        assert!(ws.bytes.iter().all(|v| v.capacity() > KEEP));
    }
}
