//! The clock, absolute-deadline sleep, and waits for events that end on
//! time.

use crate::ports::Listen;
use crate::process::TERMINATE;
use core::time::Duration;
use iceoryx2::prelude::*;
use std::sync::atomic::Ordering;

/// Waits up to `timeout` for an event; true when one (or more) came. The
/// events themselves are drained: the data is in the samples. See
/// [`wait_event_until`].
pub fn wait_event(listener: &Listen, timeout: Duration) -> bool {
    let ns = u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX / 2);
    wait_event_until(listener, now_ns().saturating_add(ns))
}

/// Waits for an event until `deadline_ns` ([`now_ns`]'s clock); true when
/// one (or more) came, drained like [`wait_event`].
///
/// iceoryx2's own `Listener::timed_wait` cannot be used for deadlines: it
/// sets `SO_RCVTIMEO` on the listener's socket, which the kernel counts in
/// jiffies, and on this machine any timeout under a few milliseconds came
/// back after 8 ms (`cargo run --release -p vm-ipc --example timed_wait`).
/// Here the socket is polled with `ppoll`, whose timeout is a
/// high-resolution timer, and the events are then taken without blocking.
pub fn wait_event_until(listener: &Listen, deadline_ns: u64) -> bool {
    let mut any = false;
    // SAFETY: the descriptor stays owned by the listener, which outlives
    // this call; it is only polled.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    // Take the events before polling, every time: a notifier sends a
    // datagram only when the listener's state is not "notified" already,
    // and a datagram can be taken while that state stays set, so a pending
    // event does not always leave the socket readable. After a `try_wait`
    // that found nothing, the next notification sends one.
    loop {
        if listener.try_wait(|_| any = true).is_err() {
            // Should not happen; do not spin on it until the deadline.
            sleep_until_ns(deadline_ns);
            return false;
        }
        if any {
            return true;
        }
        let now = now_ns();
        if now >= deadline_ns {
            return false;
        }
        let left = deadline_ns - now;
        let ts = libc::timespec {
            tv_sec: (left / 1_000_000_000) as libc::time_t,
            tv_nsec: (left % 1_000_000_000) as libc::c_long,
        };
        let mut pfd = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd, a valid timeout, no signal mask.
        let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, core::ptr::null()) };
        if r == 0 {
            // Timed out; anything that came in the meantime still counts.
            let _ = listener.try_wait(|_| any = true);
            return any;
        }
        if r > 0 && pfd.revents & (libc::POLLERR | libc::POLLHUP | libc::POLLNVAL) != 0 {
            // A socket that cannot be waited on: do not spin; sleep out the
            // deadline and take what came.
            sleep_until_ns(deadline_ns);
            let _ = listener.try_wait(|_| any = true);
            return any;
        }
        // Readable, or interrupted by a signal: take the events (a datagram
        // without a new event id is possible; then wait on).
    }
}

/// `CLOCK_MONOTONIC` now, ns.
#[inline]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid out-pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// How far ahead of this host's clock a stamp made on this host may read
/// and still be taken: none can, as it was made before it was read; the
/// slack only bounds what a forged one can do (100 ms of cycles ignored).
pub const FUTURE_SLACK_NS: u64 = 100_000_000;

/// Whether `stamp_ns`, a [`now_ns`] stamp made on this host, lies ahead of
/// `now` by more than [`FUTURE_SLACK_NS`]: a corrupt or forged message. A
/// stage that orders its cycles by stamp drops it, else every real cycle
/// after it would look old.
#[inline]
pub fn from_the_future(stamp_ns: u64, now: u64) -> bool {
    stamp_ns > now.saturating_add(FUTURE_SLACK_NS)
}

/// Sleeps until `CLOCK_MONOTONIC` reads `deadline_ns` (an absolute deadline,
/// so lateness does not accumulate); returns at once if it has passed.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid pointers; TIMER_ABSTIME sleeps to the given instant.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            return;
        }
        if TERMINATE.load(Ordering::Relaxed) {
            return;
        }
    }
}
