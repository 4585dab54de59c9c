//! The live status line: once a second on stderr, the last second's
//! cycles, misses and e2e latency, the slowest stage, what the controller
//! is doing and the restarts so far; a second past a warn threshold
//! (`group.warn_miss_ratio`, `group.warn_p99_ratio`) is flagged. Without
//! the line (`--quiet`), such a second is logged as a warning, at most
//! once every [`WARN_EVERY`]. And [`check`]: whether a whole run broke an
//! error threshold (`supervisor run --check`).

use crate::metrics::Window;
use std::time::{Duration, Instant};
use vm_config::GroupConfig;
use vm_msgs::{controller_state, ControllerStatus};

/// The quiet run's warnings come at most this often.
pub const WARN_EVERY: Duration = Duration::from_secs(10);

/// The status line's state.
pub struct StatusLine {
    t0: Instant,
    next: Instant,
    last_warned: Option<Instant>,
    period_us: f64,
    miss_warn: f64,
    p99_warn_us: f64,
    print: bool,
    /// Seconds past a warn threshold so far.
    pub warned_seconds: u64,
    /// Each second's figures, for the timeline plot (one entry a second).
    pub seconds: Vec<Second>,
}

/// One second of the run.
#[derive(Clone, Copy, Debug)]
pub struct Second {
    /// When it ended, s after the group was up.
    pub t_s: f64,
    /// Cycles.
    pub cycles: u64,
    /// Deadline misses.
    pub misses: u64,
    /// E2E p50, µs.
    pub p50_us: f64,
    /// E2E p99, µs.
    pub p99_us: f64,
}

impl Second {
    /// The figures in `w`, ended `t_s` after the group was up.
    fn of(t_s: f64, w: &Window) -> Self {
        let e = w.e2e.percentiles();
        Self {
            t_s,
            cycles: w.cycles,
            misses: w.misses,
            p50_us: e.p50,
            p99_us: e.p99,
        }
    }
}

impl StatusLine {
    /// The line of a run of `g`, printed when `print`.
    pub fn new(g: &GroupConfig, print: bool) -> Self {
        let now = Instant::now();
        Self {
            t0: now,
            next: now + Duration::from_secs(1),
            last_warned: None,
            period_us: g.period_us as f64,
            miss_warn: g.miss_ratio.warn,
            p99_warn_us: g.p99_ratio.warn * g.period_us as f64,
            print,
            warned_seconds: 0,
            seconds: Vec::new(),
        }
    }

    /// The group is up: the line's seconds count from now.
    pub fn start(&mut self, now: Instant) {
        self.t0 = now;
        self.next = now + Duration::from_secs(1);
    }

    /// The run is over: what `w` holds since the last line becomes the
    /// last (partial) second of [`Self::seconds`].
    pub fn finish(&mut self, now: Instant, w: &mut Window) {
        if w.cycles > 0 {
            self.seconds
                .push(Second::of((now - self.t0).as_secs_f64(), w));
            w.reset();
        }
    }

    /// Once a second: the line from `w` (then reset), `status` and
    /// `restarts`.
    pub fn tick(&mut self, now: Instant, w: &mut Window, status: &ControllerStatus, restarts: u32) {
        if now < self.next {
            return;
        }
        self.next = now + Duration::from_secs(1);
        if w.cycles > 0 {
            self.seconds
                .push(Second::of((now - self.t0).as_secs_f64(), w));
        }
        let line = self.line(now, w, status, restarts);
        w.reset();
        let Some((line, warn)) = line else {
            return;
        };
        if warn {
            self.warned_seconds += 1;
        }
        if self.print {
            vm_node::errln!("{line}");
        } else if warn && self.last_warned.is_none_or(|t| now - t >= WARN_EVERY) {
            self.last_warned = Some(now);
            tracing::warn!("{line}");
        }
    }

    /// The line, and whether it is past a warn threshold; `None` before
    /// the loop has closed.
    fn line(
        &self,
        now: Instant,
        w: &Window,
        status: &ControllerStatus,
        restarts: u32,
    ) -> Option<(String, bool)> {
        if w.cycles == 0 {
            return None;
        }
        let e = w.e2e.percentiles();
        let ratio = w.misses as f64 / w.cycles as f64;
        let mut flags = String::new();
        if ratio > self.miss_warn {
            flags += &format!(
                "  WARN misses {:.2} % > {:.2} %",
                ratio * 100.0,
                self.miss_warn * 100.0
            );
        }
        if e.p99 > self.p99_warn_us {
            flags += &format!("  WARN p99 {:.0} µs > {:.0} µs", e.p99, self.p99_warn_us);
        }
        let slowest = w
            .slowest_stage()
            .map_or(String::new(), |(s, us)| format!(", slowest {s} {us:.0} µs"));
        let map = match status.map {
            0 => String::new(),
            m => format!(" on map {m}"),
        };
        let hold = match status.hold {
            0 => String::new(),
            h => format!(" ({})", vm_msgs::hold_reason::name(h)),
        };
        let line = format!(
            "[{:5.0} s] {} cycles, {} missed; e2e p50 {:.0} p99 {:.0} max {:.0} µs (period {:.0}){slowest}; controller {}{map}{hold}; restarts {restarts}{flags}",
            (now - self.t0).as_secs_f64(),
            w.cycles,
            w.misses,
            e.p50,
            e.p99,
            e.max,
            self.period_us,
            controller_state::name(status.state),
        );
        Some((line, !flags.is_empty()))
    }
}

/// What a whole run broke of the error thresholds (empty: nothing).
pub fn check(miss_ratio: f64, e2e_p99_us: f64, g: &GroupConfig) -> Vec<String> {
    let mut out = Vec::new();
    if miss_ratio > g.miss_ratio.error {
        out.push(format!(
            "deadline misses {:.3} % > group.error_miss_ratio {:.3} %",
            miss_ratio * 100.0,
            g.miss_ratio.error * 100.0
        ));
    }
    let p99_max = g.p99_ratio.error * g.period_us as f64;
    if e2e_p99_us > p99_max {
        out.push(format!(
            "e2e p99 {e2e_p99_us:.0} µs > group.error_p99_ratio {} × the {} µs period ({p99_max:.0} µs)",
            g.p99_ratio.error, g.period_us
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use vm_msgs::RunId;

    fn group() -> GroupConfig {
        let raw = vm_config::raw::RawGroup::default();
        GroupConfig::validate(&raw).unwrap()
    }

    #[test]
    fn a_second_past_a_threshold_is_flagged_and_the_window_starts_over() {
        let g = group();
        let mut line = StatusLine::new(&g, false);
        let mut w = Window::default();
        let st = ControllerStatus::idle(RunId(1), controller_state::FOLLOWING, 2);
        for k in 0..1000u64 {
            w.cycles += 1;
            w.misses += u64::from(k < 5);
            w.e2e.value(200_000 + k);
            w.exec[1].value(30_000);
            w.exec[2].value(20_000);
        }
        let (text, warn) = line.line(line.t0, &w, &st, 1).unwrap();
        assert!(warn, "{text}");
        assert!(text.contains("1000 cycles, 5 missed"), "{text}");
        assert!(text.contains("slowest camera 30 µs"), "{text}");
        assert!(text.contains("controller following on map 2"), "{text}");
        assert!(text.contains("WARN misses 0.50 % > 0.10 %"), "{text}");
        assert!(!text.contains("WARN p99"), "{text}");
        line.tick(line.next, &mut w, &st, 1);
        assert_eq!((line.warned_seconds, w.cycles), (1, 0));
        assert!(
            line.line(line.t0, &w, &st, 1).is_none(),
            "empty after reset"
        );
    }

    #[test]
    fn a_run_fails_the_check_past_an_error_threshold_only() {
        let g = group();
        assert!(check(0.005, 500.0, &g).is_empty());
        let f = check(0.02, 990.0, &g);
        assert_eq!(f.len(), 2, "{f:?}");
        assert!(
            f[0].contains("2.000 % > group.error_miss_ratio 1.000 %"),
            "{f:?}"
        );
        assert!(
            f[1].contains("990 µs > group.error_p99_ratio 0.95"),
            "{f:?}"
        );
    }
}
