//! The process's own life: termination as a flag, the parent watch, the
//! child's set-up between fork and exec, and real-time scheduling.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

pub(crate) static TERMINATE: AtomicBool = AtomicBool::new(false);
static SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_terminate(sig: libc::c_int) {
    SIGNAL.store(sig, Ordering::Relaxed);
    TERMINATE.store(true, Ordering::Relaxed);
}

/// SIGTERM, SIGINT (Ctrl-C) and SIGHUP (the terminal or the SSH session
/// closed), turned into a flag the cycle loop polls. SIGHUP's default
/// action ended a supervisor on the spot: no report, and the run's shared
/// memory left behind.
pub struct Termination;

impl Termination {
    /// Installs the handlers.
    pub fn install() -> Self {
        // SAFETY: the handler only stores to atomics, which is
        // async-signal-safe.
        unsafe {
            let mut sa: libc::sigaction = core::mem::zeroed();
            sa.sa_sigaction = on_terminate as *const () as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            for sig in [libc::SIGTERM, libc::SIGINT, libc::SIGHUP] {
                libc::sigaction(sig, &sa, core::ptr::null_mut());
            }
        }
        Self
    }

    /// True once a termination signal has come.
    #[inline]
    pub fn requested(&self) -> bool {
        TERMINATE.load(Ordering::Relaxed)
    }

    /// The name of the (last) termination signal that came, if any.
    pub fn signal(&self) -> Option<&'static str> {
        match SIGNAL.load(Ordering::Relaxed) {
            0 => None,
            libc::SIGTERM => Some("SIGTERM"),
            libc::SIGINT => Some("SIGINT"),
            libc::SIGHUP => Some("SIGHUP"),
            _ => Some("a signal"),
        }
    }
}

/// Notices when the process that started us is gone (the supervisor was
/// killed), as a second line behind `PR_SET_PDEATHSIG`. Asks the kernel only
/// on every 64th call, so a cycle loop that polls it makes no syscall per
/// cycle for it (at 1 kHz an orphan notices within 64 ms).
pub struct ParentWatch {
    parent: libc::pid_t,
    calls: u32,
}

impl ParentWatch {
    /// Remembers the current parent.
    pub fn new() -> Self {
        // SAFETY: getppid cannot fail.
        Self {
            parent: unsafe { libc::getppid() },
            calls: 0,
        }
    }

    /// True when our parent is no longer the one we started with.
    #[inline]
    pub fn orphaned(&mut self) -> bool {
        self.calls = self.calls.wrapping_add(1);
        // SAFETY: getppid cannot fail.
        self.calls.is_multiple_of(64) && unsafe { libc::getppid() != self.parent }
    }
}

impl Default for ParentWatch {
    fn default() -> Self {
        Self::new()
    }
}

/// For a child about to `exec`: its own process group (so a stop signal
/// reaches all it runs) and SIGKILL when the parent dies. To be called
/// between fork and exec only.
///
/// # Safety
/// Only async-signal-safe calls are made; call it from `pre_exec`.
pub unsafe fn child_pre_exec() -> std::io::Result<()> {
    // SAFETY: all calls are async-signal-safe syscalls.
    unsafe {
        if libc::setpgid(0, 0) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        if libc::prctl(
            libc::PR_SET_PDEATHSIG,
            libc::SIGKILL as libc::c_ulong,
            0,
            0,
            0,
        ) != 0
        {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// Whether this process may use `SCHED_FIFO` at `priority` (tried on a
/// short-lived thread, so the caller's own policy is unchanged).
pub fn realtime_allowed(priority: i32) -> bool {
    std::thread::spawn(move || {
        let p = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: plain syscall on the calling thread (0 = self).
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) == 0 }
    })
    .join()
    .unwrap_or(false)
}

/// Environment variable with the `SCHED_FIFO` priority the members should
/// run their cycle at (absent or 0: normal scheduling).
pub const ENV_RT_PRIORITY: &str = "VM_RT_PRIORITY";

/// Environment variable with the CPU the members' cycle threads share
/// (absent: where the scheduler puts them).
pub const ENV_CYCLE_CPU: &str = "VM_CYCLE_CPU";

/// The CPUs thread `tid` may run on (0: the calling thread), ascending.
pub fn cpus_allowed(tid: libc::pid_t) -> std::io::Result<Vec<usize>> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; the size is its own.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: a valid out-pointer of the given size.
    if unsafe { libc::sched_getaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &mut set) }
        != 0
    {
        return Err(std::io::Error::last_os_error());
    }
    let n = 8 * std::mem::size_of::<libc::cpu_set_t>();
    // SAFETY: CPU_ISSET reads the set within its size.
    Ok((0..n)
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect())
}

/// Restricts the calling thread (threads it starts later inherit it) to
/// `cpus`.
pub fn pin_to(cpus: &[usize]) -> std::io::Result<()> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let n = 8 * std::mem::size_of::<libc::cpu_set_t>();
    for &c in cpus.iter().filter(|&&c| c < n) {
        // SAFETY: c is within the set.
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // SAFETY: a valid set of the given size, for the calling thread.
    if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Moves the calling thread onto the CPU the supervisor named in
/// [`ENV_CYCLE_CPU`], as each member does just before its loop: its `Some`
/// (or the error of a CPU it may not use), `None` if none was named. Only
/// the calling thread moves: threads started before (a planner, a log
/// writer) keep the CPUs the member was started on, off the cycle CPU.
pub fn enter_cycle_cpu() -> Option<Result<usize, (usize, std::io::Error)>> {
    let cpu = std::env::var(ENV_CYCLE_CPU).ok()?.parse::<usize>().ok()?;
    Some(pin_to(&[cpu]).map(|()| cpu).map_err(|e| (cpu, e)))
}

/// Switches the calling thread to `SCHED_FIFO` at the priority the
/// supervisor handed down, if any and if allowed: called by each member
/// just before its cycle loop, so that start-up work (ray casting the
/// scene, loading maps) does not hold a core against the running members.
/// Returns whether it now runs real-time.
pub fn enter_realtime() -> bool {
    // Reset on fork: threads started later (a planner) run normally.
    set_fifo(libc::SCHED_FIFO | libc::SCHED_RESET_ON_FORK)
}

/// As [`enter_realtime`], but the threads the caller starts afterwards
/// inherit the policy: for a process whose work is done by a library's
/// threads (the bridge's Zenoh runtime), which would otherwise wait behind
/// every normal task on their CPU.
pub fn enter_realtime_inherited() -> bool {
    set_fifo(libc::SCHED_FIFO)
}

/// `policy` at the priority the supervisor named ([`ENV_RT_PRIORITY`]), if
/// it named one.
fn set_fifo(policy: libc::c_int) -> bool {
    let prio: i32 = std::env::var(ENV_RT_PRIORITY)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    if prio <= 0 {
        return false;
    }
    let p = libc::sched_param {
        sched_priority: prio,
    };
    // SAFETY: plain syscall on the calling thread.
    unsafe { libc::sched_setscheduler(0, policy, &p) == 0 }
}

/// Lets the calling thread's timers (its sleeps and waits with a deadline)
/// expire on time: a thread under normal scheduling has 50 µs of timer
/// slack by default, which the kernel may add to each of them so as to
/// batch wake-ups. Real-time threads have none; this makes a member that
/// may not run real-time as punctual.
pub fn exact_timers() {
    // SAFETY: plain prctl on the calling thread; 1 ns is the least slack.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
}

/// Keeps the memory the process frees for its next allocations instead of
/// handing it back to the kernel: no `malloc` block gets a mapping of its
/// own, and the heap is never trimmed (the usual setting for real-time
/// programs). A buffer freed and asked for again, such as the planner's
/// grids from one solve to the next, then comes back without page faults
/// (`visuomotor bench-plan`, about 28 solves, made 25,326 page faults with
/// glibc's defaults and 4,240 with this). What it costs: the process keeps its peak
/// heap. glibc only; elsewhere it does nothing. Call it first thing in
/// `main`, before the large allocations.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes glibc's allocation policy; it is called
    // before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_TRIM_THRESHOLD, -1);
    }
}
