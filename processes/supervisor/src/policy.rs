//! Liveness and restart policy as pure functions of (state, now). The
//! process table ([`crate::group`]) gathers the inputs (heartbeat times,
//! restart times, the clock) and carries out what these decide. None of them
//! reads the clock, so each is tested on its edges.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// The restart policy: backoff doubling from `first` to `cap`, at most
/// `max` restarts within `window`, and the liveness deadlines.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Policy {
    /// First restart delay.
    pub first: Duration,
    /// Largest restart delay.
    pub cap: Duration,
    /// Most restarts within the window.
    pub max: u32,
    /// The window.
    pub window: Duration,
    /// A process silent this long is hung.
    pub heartbeat_deadline: Duration,
    /// Ready within this after (re)start.
    pub ready_timeout: Duration,
    /// SIGTERM → SIGKILL grace.
    pub grace: Duration,
    /// `SCHED_FIFO` priority of the members (0: normal scheduling).
    pub realtime_priority: i32,
    /// For this long after a (re)start the heartbeat deadline is at least
    /// this long.
    pub startup_grace: Duration,
}

impl Policy {
    /// The policy of the group's config.
    pub fn from_config(g: &vm_config::GroupConfig) -> Self {
        Self {
            first: Duration::from_millis(g.restart_backoff_ms[0]),
            cap: Duration::from_millis(g.restart_backoff_ms[1]),
            max: g.max_restarts,
            window: Duration::from_secs_f64(g.restart_window_s),
            heartbeat_deadline: Duration::from_millis(g.heartbeat_deadline_ms),
            ready_timeout: Duration::from_secs_f64(g.ready_timeout_s),
            grace: Duration::from_millis(g.stop_grace_ms),
            realtime_priority: g.realtime_priority as i32,
            startup_grace: Duration::from_millis(g.startup_grace_ms),
        }
    }
}

/// How long a member may stay silent: until ready, the ready timeout; for
/// the start-up grace after it became ready, at least the grace; else the
/// heartbeat deadline. (Just after start-up a member may stall once, while
/// its first sends clear the dead ports of a killed run.) The grace counts
/// from ready, not from the spawn: a start-up slowed by load (a debug
/// build beside a compile takes seconds) must not use it up before the
/// member's first cycle.
pub fn silence_limit(p: &Policy, ready: bool, since_ready: Duration) -> Duration {
    if !ready {
        p.ready_timeout
    } else if since_ready < p.startup_grace {
        p.heartbeat_deadline.max(p.startup_grace)
    } else {
        p.heartbeat_deadline
    }
}

/// The silence of a member that is hung now: ready since `ready_at` (its
/// start, while not ready), last heard from at `last_seen` (its
/// heartbeat's own send time). `None` while it is alive. A `last_seen`
/// after `now` (a heartbeat stamped after the supervisor read its clock) is
/// no silence.
pub fn hung(
    p: &Policy,
    ready: bool,
    ready_at: Instant,
    last_seen: Instant,
    now: Instant,
) -> Option<Duration> {
    let silent = now.saturating_duration_since(last_seen);
    let limit = silence_limit(p, ready, now.saturating_duration_since(ready_at));
    (silent > limit).then_some(silent)
}

/// What the supervisor knows of a member's liveness: when its instance
/// started, when it became ready (its first heartbeat), when it was last
/// heard from, and the longest gap between two heartbeats so far (over
/// every instance).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Liveness {
    started: Instant,
    ready_at: Option<Instant>,
    last_seen: Instant,
    max_gap: Duration,
}

impl Liveness {
    /// An instance started at `at`, not ready yet.
    pub fn new(at: Instant) -> Self {
        Self {
            started: at,
            ready_at: None,
            last_seen: at,
            max_gap: Duration::ZERO,
        }
    }

    /// A new instance started at `at` (the longest gap is kept).
    pub fn restarted(&mut self, at: Instant) {
        *self = Self {
            max_gap: self.max_gap,
            ..Self::new(at)
        };
    }

    /// A heartbeat the member sent at `sent`. One sent before this
    /// instance started (a message of the killed one, still queued) is
    /// ignored; the first one makes it ready.
    pub fn heard(&mut self, sent: Instant) {
        if sent < self.started {
            return;
        }
        match self.ready_at {
            None => {
                self.ready_at = Some(sent);
                self.last_seen = sent;
            }
            Some(_) if sent > self.last_seen => {
                self.max_gap = self.max_gap.max(sent - self.last_seen);
                self.last_seen = sent;
            }
            Some(_) => {}
        }
    }

    /// Whether it has sent a heartbeat since its start.
    pub fn ready(&self) -> bool {
        self.ready_at.is_some()
    }

    /// The longest gap between two of its heartbeats while ready.
    pub fn max_gap(&self) -> Duration {
        self.max_gap
    }

    /// Its silence, if it is hung at `now` under `p` ([`hung`]), with the
    /// start-up grace counted from when it became ready. Silence is counted
    /// only from `awake_since`, when the supervisor last resumed after a
    /// stall of its own ([`Watch`]): what it slept through is no evidence.
    pub fn hung(&self, p: &Policy, now: Instant, awake_since: Instant) -> Option<Duration> {
        let since = self.ready_at.unwrap_or(self.started);
        hung(p, self.ready(), since, self.last_seen.max(awake_since), now)
    }
}

/// The supervisor's own liveness: when its watch last ran, and since when
/// it has been awake. A supervisor held up for longer than half a
/// heartbeat deadline (a virtual machine's vCPUs descheduled, every
/// real-time task throttled) wakes to find every member silent, though
/// they were held up with it: on a shared 2-vCPU VM under load, whole-VM
/// stalls of 17-919 ms were measured, and the supervisor killed all six
/// members after one of them. After such a stall, each member gets a full
/// deadline from the supervisor's wake-up to be heard again.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Watch {
    last_pass: Option<Instant>,
    awake_since: Instant,
    /// The time between the last two passes.
    last_gap: Duration,
}

impl Watch {
    /// A watch made at `now`, before its first pass.
    pub fn new(now: Instant) -> Self {
        Self {
            last_pass: None,
            awake_since: now,
            last_gap: Duration::ZERO,
        }
    }

    /// A pass of the watch at `now`; the stall it ended, if it was held up
    /// past half the deadline since the pass before (the first pass, after
    /// the start-up, ends none).
    pub fn pass(&mut self, p: &Policy, now: Instant) -> Option<Duration> {
        let gap = now.saturating_duration_since(self.last_pass.unwrap_or(now));
        self.last_pass = Some(now);
        self.last_gap = gap;
        (gap > p.heartbeat_deadline / 2).then(|| {
            self.awake_since = now;
            gap
        })
    }

    /// Since when silence counts.
    pub fn awake_since(&self) -> Instant {
        self.awake_since
    }

    /// The time between the last two passes: how late a verdict of this
    /// pass may be, the supervisor's hold-ups below a stall included.
    pub fn last_gap(&self) -> Duration {
        self.last_gap
    }
}

/// What to do about a member that was just lost.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AfterLoss {
    /// Start it again after this delay.
    RestartAfter(Duration),
    /// It failed this many times within the window: stop the group.
    GiveUp {
        /// Failures within the window, this one included.
        failures: usize,
    },
}

/// The decision for a member lost at `now`, whose earlier restarts were at
/// `restarts` (oldest first). Restarts older than the window are dropped
/// from `restarts` first; one exactly a window old still counts.
pub fn after_loss(p: &Policy, restarts: &mut VecDeque<Instant>, now: Instant) -> AfterLoss {
    while restarts
        .front()
        .is_some_and(|t| now.saturating_duration_since(*t) > p.window)
    {
        restarts.pop_front();
    }
    if restarts.len() as u32 >= p.max {
        return AfterLoss::GiveUp {
            failures: restarts.len() + 1,
        };
    }
    let k = restarts.len() as u32;
    AfterLoss::RestartAfter(p.first.saturating_mul(1 << k.min(16)).min(p.cap))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy() -> Policy {
        Policy {
            first: Duration::from_millis(20),
            cap: Duration::from_millis(100),
            max: 3,
            window: Duration::from_secs(10),
            heartbeat_deadline: Duration::from_millis(30),
            ready_timeout: Duration::from_secs(5),
            grace: Duration::from_millis(500),
            realtime_priority: 0,
            startup_grace: Duration::from_millis(300),
        }
    }

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn a_member_is_hung_only_past_its_deadline() {
        let p = policy();
        let t0 = Instant::now();
        let started = t0;
        let now = t0 + 1000 * MS; // long past the start-up grace
                                  // Exactly at the deadline is not yet hung; one tick later it is.
        assert_eq!(hung(&p, true, started, now - 30 * MS, now), None);
        assert_eq!(hung(&p, true, started, now - 31 * MS, now), Some(31 * MS));
        // A heartbeat stamped after `now` is no silence.
        assert_eq!(hung(&p, true, started, now + 5 * MS, now), None);
    }

    #[test]
    fn start_up_has_the_longer_grace_and_readiness_the_ready_timeout() {
        let p = policy();
        let t0 = Instant::now();
        // 200 ms after ready, silent 100 ms: within the 300 ms grace.
        assert_eq!(hung(&p, true, t0, t0 + 100 * MS, t0 + 200 * MS), None);
        // At 300 ms the grace is over: 100 ms silent is hung.
        assert_eq!(
            hung(&p, true, t0, t0 + 200 * MS, t0 + 300 * MS),
            Some(100 * MS)
        );
        // Not ready yet: only the ready timeout counts.
        assert_eq!(hung(&p, false, t0, t0, t0 + 4_999 * MS), None);
        assert!(hung(&p, false, t0, t0, t0 + 5_001 * MS).is_some());
        assert_eq!(silence_limit(&p, true, Duration::ZERO), 300 * MS);
    }

    #[test]
    fn the_start_up_grace_counts_from_ready_not_from_the_spawn() {
        // A debug build on a loaded machine: ready 2 s after the spawn,
        // then one stall of 100 ms within its first 300 ms of cycles.
        let p = policy();
        let t0 = Instant::now();
        let mut m = Liveness::new(t0);
        assert!(!m.ready());
        assert_eq!(m.hung(&p, t0 + 1_999 * MS, t0), None, "not ready yet");
        m.heard(t0 + 2_000 * MS);
        assert!(m.ready());
        assert_eq!(m.hung(&p, t0 + 2_100 * MS, t0), None, "within the grace");
        m.heard(t0 + 2_150 * MS);
        assert_eq!(m.max_gap(), 150 * MS);
        // Past the grace the plain deadline holds.
        m.heard(t0 + 2_400 * MS);
        assert_eq!(m.hung(&p, t0 + 2_430 * MS, t0), None);
        assert_eq!(m.hung(&p, t0 + 2_431 * MS, t0), Some(31 * MS));
        // A heartbeat of the killed instance does not make the new one
        // ready; the longest gap is kept over instances.
        m.restarted(t0 + 3_000 * MS);
        m.heard(t0 + 2_999 * MS);
        assert!(!m.ready());
        assert_eq!(m.max_gap(), 250 * MS);
    }

    #[test]
    fn silence_the_supervisor_slept_through_is_no_evidence() {
        let p = policy();
        let t0 = Instant::now();
        let mut m = Liveness::new(t0);
        m.heard(t0);
        m.heard(t0 + 1_000 * MS);
        let mut w = Watch::new(t0);
        assert_eq!(
            w.pass(&p, t0 + 1_000 * MS),
            None,
            "the first pass follows the start-up"
        );
        // Passes 2 ms apart: no stall, silence counts.
        for k in 1..=5 {
            assert_eq!(w.pass(&p, t0 + (1_000 + 2 * k) * MS), None);
        }
        // The whole machine stops for 900 ms, the supervisor with it. It
        // wakes first: the member is 900 ms silent, but not hung.
        let wake = t0 + 1_910 * MS;
        assert_eq!(w.pass(&p, wake), Some(900 * MS));
        assert_eq!(m.hung(&p, wake, w.awake_since()), None);
        // Heard again in time: alive.
        m.heard(wake + 3 * MS);
        assert_eq!(m.hung(&p, wake + 20 * MS, w.awake_since()), None);
        // A member that stays silent a full deadline after the wake-up is
        // hung (counted from the wake-up, not from its last heartbeat).
        let mut dead = Liveness::new(t0);
        dead.heard(t0 + 1_000 * MS);
        assert_eq!(dead.hung(&p, wake + 30 * MS, w.awake_since()), None);
        assert_eq!(
            dead.hung(&p, wake + 31 * MS, w.awake_since()),
            Some(31 * MS)
        );
        // Without the rule, the wake-up would have killed both.
        assert!(dead.hung(&p, wake, t0).is_some());
    }

    #[test]
    fn restarts_back_off_and_give_up_past_the_intensity() {
        let p = policy();
        let t0 = Instant::now();
        let mut r = VecDeque::new();
        assert_eq!(after_loss(&p, &mut r, t0), AfterLoss::RestartAfter(20 * MS));
        r.push_back(t0);
        assert_eq!(after_loss(&p, &mut r, t0), AfterLoss::RestartAfter(40 * MS));
        r.push_back(t0 + MS);
        assert_eq!(after_loss(&p, &mut r, t0), AfterLoss::RestartAfter(80 * MS));
        r.push_back(t0 + 2 * MS);
        // The fourth loss within 10 s: give up.
        assert_eq!(
            after_loss(&p, &mut r, t0 + 3 * MS),
            AfterLoss::GiveUp { failures: 4 }
        );
        // A restart exactly one window old still counts...
        let at_edge = t0 + 10_000 * MS;
        assert_eq!(
            after_loss(&p, &mut r.clone(), at_edge),
            AfterLoss::GiveUp { failures: 4 }
        );
        // ...one tick older does not: the oldest drops out.
        assert_eq!(
            after_loss(&p, &mut r, at_edge + MS),
            AfterLoss::RestartAfter(80 * MS)
        );
        assert_eq!(r.len(), 2);
    }

    #[test]
    fn the_backoff_stops_at_its_cap_and_never_overflows() {
        let mut p = policy();
        p.max = 1000;
        let t0 = Instant::now();
        let mut r: VecDeque<Instant> = (0..40).map(|_| t0).collect();
        assert_eq!(
            after_loss(&p, &mut r, t0),
            AfterLoss::RestartAfter(100 * MS)
        );
        p.cap = Duration::MAX;
        assert!(matches!(
            after_loss(&p, &mut r, t0),
            AfterLoss::RestartAfter(_)
        ));
    }
}
