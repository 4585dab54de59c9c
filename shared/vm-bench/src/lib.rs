//! [internal] What every benchmark prints beside its figures.
//!
//! A time means little without the machine it was measured on and that
//! machine's floor for the same kind of work: machines of one kind differ
//! by 2–5× in speed. [`machine`] names the CPU; [`FrameFloors`] times the
//! least any per-frame stage could cost on it (writing, copying and
//! scanning one 512×512 frame of bytes), so a stage's time is also given as
//! a multiple of its floor.

use std::hint::black_box;
use std::time::Instant;

/// Bytes in one frame.
pub const FRAME_BYTES: usize = 512 * 512;

/// The CPU model (from `/proc/cpuinfo`), the cores this process may use and
/// whether shared memory gets huge pages.
#[derive(Clone, Debug)]
pub struct Machine {
    pub cpu_model: String,
    pub cores: usize,
    /// The kernel's transparent huge pages for shared memory (the mode
    /// marked in `/sys/kernel/mm/transparent_hugepage/shmem_enabled`:
    /// `never`, `advise`, `within_size`, `always`, …), or `unknown`. The
    /// frames live in shared memory, so a page-table setting of the
    /// machine's belongs beside the figures (on the 2-vCPU VM it measured
    /// no clear difference: README, "Huge pages for the frames").
    pub shmem_huge_pages: String,
}

impl std::fmt::Display for Machine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}, {} cores, shared-memory huge pages {}",
            self.cpu_model, self.cores, self.shmem_huge_pages
        )
    }
}

impl Machine {
    /// `{"cpu_model": …, "cores": …, "shmem_huge_pages": …}`.
    pub fn json(&self) -> String {
        format!(
            "{{\"cpu_model\": {:?}, \"cores\": {}, \"shmem_huge_pages\": {:?}}}",
            self.cpu_model, self.cores, self.shmem_huge_pages
        )
    }
}

/// The bracketed mode of a `/sys/kernel/mm/transparent_hugepage` setting
/// (`always within_size advise [never] deny force` gives `never`).
fn marked_mode(text: &str) -> Option<&str> {
    let (_, rest) = text.split_once('[')?;
    let (mode, _) = rest.split_once(']')?;
    Some(mode)
}

/// This machine.
pub fn machine() -> Machine {
    let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    let shmem_huge_pages =
        std::fs::read_to_string("/sys/kernel/mm/transparent_hugepage/shmem_enabled")
            .ok()
            .and_then(|t| marked_mode(&t).map(str::to_string))
            .unwrap_or_else(|| "unknown".into());
    Machine {
        cpu_model,
        cores,
        shmem_huge_pages,
    }
}

/// The `q` quantile (0–1) of sorted `v`; NaN if empty.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// p50, p99 and max of `v` (sorted in place), microseconds.
#[derive(Clone, Copy, Debug)]
pub struct Summary {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl Summary {
    pub fn of(v: &mut [f64]) -> Self {
        v.sort_by(f64::total_cmp);
        Self {
            p50: quantile(v, 0.5),
            p99: quantile(v, 0.99),
            max: v.last().copied().unwrap_or(f64::NAN),
        }
    }

    pub fn json(&self) -> String {
        format!(
            "{{\"p50_us\": {:.3}, \"p99_us\": {:.3}, \"max_us\": {:.3}}}",
            self.p50, self.p99, self.max
        )
    }
}

/// The machine's floors for one frame, p50 microseconds over many repeats
/// of a frame that stays in cache (as a camera's and the tracker's do).
#[derive(Clone, Copy, Debug)]
pub struct FrameFloors {
    /// Filling one frame with a byte.
    pub memset_us: f64,
    /// Copying one frame.
    pub memcpy_us: f64,
    /// Reading one frame for any byte with its top bit set, sixteen bytes
    /// at a time (SSE2; eight at a time elsewhere).
    pub scan_us: f64,
}

impl FrameFloors {
    /// Times each over `repeats` frames (the first tenth warms up).
    pub fn measure(repeats: usize) -> Self {
        let mut a = vec![0u8; FRAME_BYTES];
        let b = vec![3u8; FRAME_BYTES];
        let time = |f: &mut dyn FnMut()| {
            let mut t = Vec::with_capacity(repeats);
            for i in 0..repeats + repeats / 10 {
                let t0 = Instant::now();
                f();
                if i >= repeats / 10 {
                    t.push(t0.elapsed().as_nanos() as f64 / 1e3);
                }
            }
            Summary::of(&mut t).p50
        };
        let mut v = 0u8;
        let memset_us = time(&mut || {
            v = v.wrapping_add(1);
            black_box(&mut a[..]).fill(v);
        });
        let memcpy_us = time(&mut || black_box(&mut a[..]).copy_from_slice(black_box(&b[..])));
        let mut hits = 0;
        let scan_us = time(&mut || hits += scan_top_bits(black_box(&b[..])) as usize);
        black_box(hits);
        Self {
            memset_us,
            memcpy_us,
            scan_us,
        }
    }

    pub fn json(&self) -> String {
        format!(
            "{{\"memset_us\": {:.3}, \"memcpy_us\": {:.3}, \"scan_us\": {:.3}}}",
            self.memset_us, self.memcpy_us, self.scan_us
        )
    }

    pub fn line(&self) -> String {
        format!(
            "floor per frame (p50): memset {:.2} µs, memcpy {:.2} µs, SIMD scan {:.2} µs",
            self.memset_us, self.memcpy_us, self.scan_us
        )
    }
}

/// How many 64-byte blocks of `v` hold a byte with its top bit set.
pub fn scan_top_bits(v: &[u8]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        let mut n = 0;
        for c in v.chunks_exact(64) {
            // SAFETY: SSE2 is part of x86-64; the loads are unaligned ones
            // of 16 bytes each inside the 64-byte chunk.
            let m = unsafe {
                let p = c.as_ptr() as *const __m128i;
                let o = _mm_or_si128(
                    _mm_or_si128(_mm_loadu_si128(p), _mm_loadu_si128(p.add(1))),
                    _mm_or_si128(_mm_loadu_si128(p.add(2)), _mm_loadu_si128(p.add(3))),
                );
                _mm_movemask_epi8(o)
            };
            n += (m != 0) as u32;
        }
        n
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        v.chunks_exact(64)
            .filter(|c| {
                c.chunks_exact(8)
                    .any(|w| u64::from_ne_bytes(w.try_into().unwrap()) & 0x8080_8080_8080_8080 != 0)
            })
            .count() as u32
    }
}

/// Writes `v` back and drops it from every cache level (x86-64's `clflush`
/// of each line), so the next read of it comes from memory, as a frame
/// another process drew long before does. Elsewhere it reads through
/// 8 MiB of other memory instead, which pushes `v` out of most caches.
pub fn evict(v: &[u8]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        for i in (0..v.len()).step_by(64) {
            // SAFETY: SSE2 is part of x86-64; the address is inside `v`.
            unsafe { _mm_clflush(v.as_ptr().add(i)) };
        }
        // SAFETY: as above.
        unsafe { _mm_mfence() };
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        thread_local!(static OTHER: Vec<u8> = vec![1; 8 << 20]);
        let s = OTHER.with(|o| o.iter().step_by(64).map(|&b| b as u64).sum::<u64>());
        std::hint::black_box((s, v.len()));
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_marked_huge_page_mode_is_read_from_the_kernels_line() {
        let f = super::marked_mode;
        assert_eq!(
            f("always within_size advise [never] deny force\n"),
            Some("never")
        );
        assert_eq!(f("[always] madvise never"), Some("always"));
        assert_eq!(f("always madvise never"), None);
        assert_eq!(f(""), None);
    }
}
