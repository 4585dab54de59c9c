//! A probe of the cycle CPU: a thread of the supervisor on the CPU the
//! members' cycles share, one real-time priority above them, that wakes
//! every few milliseconds. The members all run there, so when something
//! holds that CPU (a hypervisor that deschedules the vCPU, a task above
//! them) all six fall silent at once, though none of them hangs; the
//! probe, held with them, tells the watch so. Silence then counts from
//! when the probe runs again, as it does after a stall of the supervisor
//! itself ([`crate::policy::Watch`]). A member that hangs on its own (a
//! stop signal, a loop at the members' priority) does not hold the probe,
//! which runs above it: that one is still found hung.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

struct Shared {
    /// `vm_ipc::now_ns` of the probe's last wake-up.
    last_ns: AtomicU64,
    stop: AtomicBool,
}

/// The probe's thread, stopped when dropped.
pub struct CycleCpuProbe {
    shared: Arc<Shared>,
    every: Duration,
    /// When [`CycleCpuProbe::check`] first found it held, while it is.
    held_since: Option<Instant>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl CycleCpuProbe {
    /// Starts the probe on `cpu`, waking every `every`, under `SCHED_FIFO`
    /// at `priority` if that is above 0 and allowed.
    pub fn start(cpu: usize, priority: i32, every: Duration) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            last_ns: AtomicU64::new(vm_ipc::now_ns()),
            stop: AtomicBool::new(false),
        });
        let s = Arc::clone(&shared);
        let handle = std::thread::Builder::new()
            .name("cycle-cpu-probe".into())
            .spawn(move || {
                let _ = vm_ipc::pin_to(&[cpu]);
                if priority > 0 {
                    let p = libc::sched_param {
                        sched_priority: priority,
                    };
                    // SAFETY: plain syscall on the calling thread.
                    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) };
                }
                let step = every.as_nanos() as u64;
                let mut next = vm_ipc::now_ns();
                while !s.stop.load(Ordering::Relaxed) {
                    next += step;
                    vm_ipc::sleep_until_ns(next);
                    let now = vm_ipc::now_ns();
                    s.last_ns.store(now, Ordering::Relaxed);
                    next = next.max(now);
                }
            })?;
        Ok(Self {
            shared,
            every,
            held_since: None,
            handle: Some(handle),
        })
    }

    /// Whether the cycle CPU is held now: the probe has not woken for
    /// `limit` (at least four of its periods). When it was held and runs
    /// again, about how long it was held.
    pub fn check(&mut self, now: Instant, limit: Duration) -> ProbeState {
        let last = self.shared.last_ns.load(Ordering::Relaxed);
        let age = Duration::from_nanos(vm_ipc::now_ns().saturating_sub(last));
        let limit = limit.max(4 * self.every);
        if age > limit {
            self.held_since.get_or_insert(now);
            return ProbeState::Held;
        }
        match self.held_since.take() {
            Some(t) => ProbeState::Released(now.saturating_duration_since(t) + limit),
            None => ProbeState::Running,
        }
    }
}

/// What the probe says of the cycle CPU.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ProbeState {
    /// It runs.
    Running,
    /// Something holds it now: the members' silence is no evidence.
    Held,
    /// It runs again after being held about this long.
    Released(Duration),
}

impl Drop for CycleCpuProbe {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_probe_tells_a_held_cpu_and_its_release() {
        let cpu = vm_ipc::cpus_allowed(0).unwrap()[0];
        let every = Duration::from_millis(2);
        let limit = Duration::from_millis(20);
        let mut p = CycleCpuProbe::start(cpu, 0, every).unwrap();
        std::thread::sleep(Duration::from_millis(10));
        assert_eq!(p.check(Instant::now(), limit), ProbeState::Running);
        // The probe stops waking, as it would on a CPU something holds.
        p.shared.stop.store(true, Ordering::Relaxed);
        p.handle.take().unwrap().join().unwrap();
        std::thread::sleep(Duration::from_millis(30));
        assert_eq!(p.check(Instant::now(), limit), ProbeState::Held);
        std::thread::sleep(Duration::from_millis(10));
        assert_eq!(p.check(Instant::now(), limit), ProbeState::Held);
        // It wakes again.
        p.shared.last_ns.store(vm_ipc::now_ns(), Ordering::Relaxed);
        match p.check(Instant::now(), limit) {
            ProbeState::Released(d) => assert!(d >= Duration::from_millis(30), "{d:?}"),
            other => panic!("{other:?}"),
        }
        assert_eq!(p.check(Instant::now(), limit), ProbeState::Running);
    }
}
