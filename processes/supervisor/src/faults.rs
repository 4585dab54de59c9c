//! Faults injected by hand (`--inject kill:camera1@2.0s`): when each is
//! due, the signal, and what became of it (detection, restart, recovery,
//! the map switch after a lost camera).

use crate::group::{EventKind, Group, MEMBERS};
use crate::metrics::Metrics;
use serde::Serialize;
use std::time::Instant;

/// What an injected fault does to a member.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultAction {
    /// SIGKILL: the member dies.
    Kill,
    /// SIGSTOP: the member hangs.
    Stop,
    /// SIGTERM: the member is asked to stop.
    Term,
}

impl FaultAction {
    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Kill => "kill",
            Self::Stop => "stop",
            Self::Term => "term",
        }
    }

    fn signal(self) -> libc::c_int {
        match self {
            Self::Kill => libc::SIGKILL,
            Self::Stop => libc::SIGSTOP,
            Self::Term => libc::SIGTERM,
        }
    }
}

impl Fault {
    /// `kill:camera1@2.0s`, as given.
    pub fn spec(&self) -> String {
        format!(
            "{}:{}@{}{}s",
            self.action.name(),
            self.process,
            if self.moving { "moving+" } else { "" },
            self.at_s
        )
    }
}

/// A fault to inject: a signal to a member at a time after the run starts.
#[derive(Clone, Debug, PartialEq)]
pub struct Fault {
    /// What is done to the member.
    pub action: FaultAction,
    /// The member (`servo`, `camera1`…`camera3`, `tracker`, `controller`).
    pub process: String,
    /// Seconds after the group is up, or after the arm first follows a
    /// route (`moving`).
    pub at_s: f64,
    /// Count `at_s` from the first cycle the controller follows a route
    /// (`kill:camera1@moving+0.2s`): a fault meant to hit a moving arm does
    /// not depend on how long start-up and planning took.
    pub moving: bool,
}

impl Fault {
    /// The camera (1–3) the fault hits, if it hits one.
    pub fn camera(&self) -> Option<usize> {
        self.process.strip_prefix("camera")?.parse().ok()
    }
}

impl std::str::FromStr for Fault {
    type Err = String;

    /// `kill:camera1@2.0s` or `kill:camera1@moving+0.2s` (the `s` is
    /// optional).
    fn from_str(text: &str) -> Result<Self, String> {
        let bad = || {
            format!("{text:?}: expected ACTION:PROCESS@SECONDS or ACTION:PROCESS@moving+SECONDS, e.g. kill:camera1@2.0s (actions kill, stop, term)")
        };
        let (action, rest) = text.split_once(':').ok_or_else(bad)?;
        let (process, at) = rest.split_once('@').ok_or_else(bad)?;
        let action = match action {
            "kill" => FaultAction::Kill,
            "stop" => FaultAction::Stop,
            "term" => FaultAction::Term,
            _ => return Err(bad()),
        };
        let bridge = crate::hosts::BRIDGE.0;
        if !MEMBERS.iter().any(|m| m.0 == process) && process != "recorder" && process != bridge {
            return Err(format!(
                "{text:?}: unknown process {process:?}; the members are {}, the recorder (with --record) and on two hosts the bridge",
                MEMBERS.map(|m| m.0).join(", ")
            ));
        }
        let (moving, at) = match at.strip_prefix("moving+") {
            Some(rest) => (true, rest),
            None => (false, at),
        };
        let at_s: f64 = at.trim_end_matches('s').parse().map_err(|_| bad())?;
        if !(at_s >= 0.0 && at_s.is_finite()) {
            return Err(bad());
        }
        Ok(Self {
            action,
            process: process.into(),
            at_s,
            moving,
        })
    }
}

/// What became of an injected fault.
#[derive(Clone, Debug, Serialize)]
pub struct FaultReport {
    /// `kill:camera1@2.0s`.
    pub fault: String,
    /// When it was injected, s after the group was up.
    pub injected_s: f64,
    /// How long until the supervisor noticed (exit or missed heartbeats), ms.
    pub detected_after_ms: Option<f64>,
    /// How long until the member was started again, ms.
    pub restarted_after_ms: Option<f64>,
    /// How long until it was back in the loop (a camera's frames used
    /// again, or the loop closed again), ms.
    pub recovered_after_ms: Option<f64>,
    /// For a camera: the first cycle the tracker marked it stale, counting
    /// the first cycle that began after the injection as 1.
    pub stale_after_cycles: Option<u64>,
    /// Cycles from the injection to the first command from the other map
    /// (the switch after a lost camera, planning included), if any.
    pub map_switch_after_cycles: Option<u64>,
    /// The same counted in the cycles whose command came in time (the
    /// first such after the injection is 1): which of the controller's
    /// answers was the other map's first, whatever the machine's load made
    /// of the cycles in between.
    pub map_switch_after_commands: Option<u64>,
    /// The map of the last command before the injection (0: none yet).
    pub map_before: u32,
    /// The map switched to, if there was a switch.
    pub map_after: Option<u32>,
    /// How long the supervisor itself stood still (a stalled machine)
    /// between the injection and the restart, ms: the restart's time
    /// includes it.
    pub supervisor_stalled_ms: f64,
    /// For the servo: the largest joint difference between the arm's last
    /// pose before the fault and the restarted servo's first, degrees (a
    /// servo restarted at its default pose would jump tens of degrees).
    pub servo_pose_jump_deg: Option<f64>,
}

struct Pending {
    fault: Fault,
    done: bool,
    /// When, at which cycle, and at which `now_ns` it was injected.
    injected: Option<(Instant, u64, u64)>,
    /// The arm's last pose before the injection.
    pose_before: Option<[f64; vm_msgs::MAX_JOINTS]>,
    report: FaultReport,
}

/// The faults of a run: injects each when due, then follows it until the
/// member is back (and, for a camera, until the map switch settled).
pub struct FaultTracker {
    pending: Vec<Pending>,
    last_injected: Option<Instant>,
    /// When the controller first followed a route, s after the start.
    moving_since: Option<f64>,
    signalled: Vec<u32>,
    map_cameras: [[usize; 2]; 2],
}

impl FaultTracker {
    /// The tracker of `faults`, for maps reading `map_cameras`.
    pub fn new(faults: &[Fault], map_cameras: [[usize; 2]; 2]) -> Self {
        let pending = faults
            .iter()
            .map(|f| Pending {
                fault: f.clone(),
                done: false,
                injected: None,
                pose_before: None,
                report: FaultReport {
                    fault: f.spec(),
                    injected_s: f.at_s,
                    detected_after_ms: None,
                    restarted_after_ms: None,
                    recovered_after_ms: None,
                    stale_after_cycles: None,
                    map_switch_after_cycles: None,
                    map_switch_after_commands: None,
                    map_before: 0,
                    map_after: None,
                    servo_pose_jump_deg: None,
                    supervisor_stalled_ms: 0.0,
                },
            })
            .collect();
        Self {
            pending,
            last_injected: None,
            moving_since: None,
            signalled: Vec::new(),
            map_cameras,
        }
    }

    /// One pass, `since` s after the run started; `following`: the
    /// controller follows a route now.
    pub fn step(&mut self, since: f64, following: bool, group: &mut Group, metrics: &mut Metrics) {
        if self.moving_since.is_none() && following {
            self.moving_since = Some(since);
        }
        for k in 0..self.pending.len() {
            if self.pending[k].done {
                continue;
            }
            match self.pending[k].injected {
                None => self.inject_if_due(k, since, group, metrics),
                // A later fault resets the watches this one reads.
                Some((at, _, _)) if self.last_injected.is_some_and(|t| t > at) => {
                    self.pending[k].done = true
                }
                Some(_) => self.follow(k, group, metrics),
            }
        }
    }

    fn inject_if_due(&mut self, k: usize, since: f64, group: &mut Group, metrics: &mut Metrics) {
        let p = &mut self.pending[k];
        let due = match (p.fault.moving, self.moving_since) {
            (false, _) => since >= p.fault.at_s,
            (true, Some(t)) => since >= t + p.fault.at_s,
            (true, None) => false,
        };
        let Some(i) = group.index_by_name(&p.fault.process).filter(|_| due) else {
            return;
        };
        // One fault per running instance: a member that is down or not
        // ready yet gets it once it is back.
        let signalled = &self.signalled;
        let Some(pid) = group
            .pid(i)
            .filter(|&pid| group.members[i].live.ready() && !signalled.contains(&pid))
        else {
            return;
        };
        self.signalled.push(pid);
        // SAFETY: plain syscall.
        unsafe { libc::kill(pid as i32, p.fault.action.signal()) };
        if let Some(c) = p.fault.camera() {
            metrics.first_stale_seq[c - 1] = 0;
        }
        metrics.first_map_change = None;
        p.report.map_before = metrics.last_map;
        p.pose_before = metrics.last_joint_rad;
        metrics.first_pose_after = None;
        metrics.watch_after_ns = vm_ipc::now_ns();
        metrics.first_cycle_after = 0;
        metrics.commands_after = 0;
        let now = Instant::now();
        p.injected = Some((now, metrics.last_seq, vm_ipc::now_ns()));
        self.last_injected = Some(now);
        p.report.injected_s = since;
        let (process, action) = (p.fault.process.clone(), p.fault.action.name());
        group.event(&process, EventKind::Injected, action.to_string());
    }

    fn follow(&mut self, k: usize, group: &Group, metrics: &mut Metrics) {
        let map_cameras = self.map_cameras;
        let p = &mut self.pending[k];
        let Some((at, cycle, at_ns)) = p.injected else {
            return;
        };
        let t_inj = group.elapsed_s() - at.elapsed().as_secs_f64();
        let after = |what: EventKind| {
            group
                .events
                .iter()
                .find(|e| e.process == p.fault.process && e.what == what && e.t_s >= t_inj)
                .map(|e| (e.t_s - t_inj) * 1e3)
        };
        let r = &mut p.report;
        r.detected_after_ms = after(EventKind::Exited).or_else(|| after(EventKind::Hung));
        r.restarted_after_ms = after(EventKind::Restarted);
        let until = r
            .restarted_after_ms
            .map_or(f64::INFINITY, |ms| t_inj + ms * 1e-3);
        r.supervisor_stalled_ms = stalled_within(&group.stalls, t_inj, until);
        let cam = p.fault.camera();
        if let Some(c) = cam {
            // Counted from the first cycle that began after the kill (that
            // one is cycle 1).
            let s = metrics.first_stale_seq[c - 1];
            let first = metrics.first_cycle_after;
            if s > 0 && first > 0 && r.stale_after_cycles.is_none() {
                r.stale_after_cycles = Some(s.saturating_sub(first) + 1);
            }
        }
        // A switch can help only when the lost camera is not read by every
        // map.
        let switch_helps = cam.is_some_and(|c| !map_cameras.iter().all(|mc| mc.contains(&(c - 1))));
        let first = metrics.first_cycle_after.max(cycle);
        if let (Some((m, map, commands)), None, true) = (
            metrics.first_map_change,
            r.map_switch_after_cycles,
            cam.is_none() || switch_helps,
        ) {
            r.map_switch_after_cycles = Some(m.saturating_sub(first) + 1);
            r.map_switch_after_commands = Some(commands);
            r.map_after = Some(map);
        }
        if let (true, Some(restart)) = (p.fault.process == "servo", r.restarted_after_ms) {
            match metrics.first_pose_after {
                None => metrics.first_pose_after = Some((at_ns + (restart * 1e6) as u64, None)),
                Some((_, Some(after))) if r.servo_pose_jump_deg.is_none() => {
                    let before = p.pose_before.unwrap_or(after);
                    let jump = before.iter().zip(&after).map(|(a, b)| (a - b).abs());
                    r.servo_pose_jump_deg = Some(jump.fold(0.0, f64::max).to_degrees());
                }
                Some(_) => {}
            }
        }
        if let (Some(restart), None) = (r.restarted_after_ms, r.recovered_after_ms) {
            let back_ns = match cam {
                Some(c) => metrics.camera_seen_ns[c - 1],
                None => metrics.last_closed_ns,
            };
            let restart_ns = at_ns + (restart * 1e6) as u64;
            if back_ns > restart_ns {
                r.recovered_after_ms = Some((back_ns - at_ns) as f64 / 1e6);
            }
        }
        // Followed until it is back and, for a camera whose loss a switch
        // can help, until the map switch (a replan may hand the arm to the
        // other map after the camera is back) or 1 s after it is back (a
        // later switch has other causes); at most 30 s.
        let since_ms = at.elapsed().as_secs_f64() * 1e3;
        let switch_settled = !switch_helps
            || r.map_switch_after_cycles.is_some()
            || r.recovered_after_ms.is_some_and(|b| since_ms > b + 1e3);
        let pose_known = p.fault.process != "servo" || r.servo_pose_jump_deg.is_some();
        if r.recovered_after_ms.is_some() && switch_settled && pose_known || since_ms > 30e3 {
            p.done = true;
        }
    }

    /// What became of each fault.
    pub fn reports(self) -> Vec<FaultReport> {
        self.pending.into_iter().map(|p| p.report).collect()
    }
}

/// How many ms of the supervisor's `stalls` (each when it ended, s, and
/// how long it was, ms) lay between `from` and `until` (s). A stall is
/// recorded when the supervisor's next pass finds it, so one that held up
/// a restart itself ends just after that restart: the part before it
/// counts.
fn stalled_within(stalls: &[(f64, f64)], from: f64, until: f64) -> f64 {
    stalls
        .iter()
        .map(|&(end, ms)| {
            let start = end - ms * 1e-3;
            ((end.min(until) - start.max(from)) * 1e3).max(0.0)
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::stalled_within;

    #[test]
    fn a_stall_counts_for_the_part_that_held_up_the_restart() {
        // As a CI run had it: camera 1 killed at 0.7185 s and restarted at
        // 1.1029 s, the supervisor held up 366 ms, found at 1.1085 s.
        let ms = stalled_within(&[(1.1085, 366.0)], 0.7185, 1.1029);
        assert!((ms - 360.4).abs() < 0.01, "{ms}");
        // Wholly before, wholly after, and not yet restarted.
        assert_eq!(stalled_within(&[(0.5, 100.0)], 0.7185, 1.1029), 0.0);
        assert_eq!(stalled_within(&[(2.0, 100.0)], 0.7185, 1.1029), 0.0);
        let open = stalled_within(&[(1.0, 100.0), (3.0, 50.0)], 0.7185, f64::INFINITY);
        assert!((open - 150.0).abs() < 1e-9, "{open}");
    }

    use super::{Fault, FaultAction};

    #[test]
    fn faults_parse_at_a_time_or_after_the_arm_starts_moving() {
        let f: Fault = "kill:camera1@2.0s".parse().unwrap();
        assert_eq!((f.at_s, f.moving, f.camera()), (2.0, false, Some(1)));
        assert_eq!(f.action, FaultAction::Kill);
        assert_eq!(f.spec(), "kill:camera1@2s");
        let f: Fault = "stop:tracker@moving+0.25".parse().unwrap();
        assert_eq!((f.at_s, f.moving, f.camera()), (0.25, true, None));
        for bad in [
            "kill:camera1@moving",
            "kill:camera1@-1s",
            "kill:camera9@1s",
            "nap:servo@1s",
        ] {
            assert!(bad.parse::<Fault>().is_err(), "{bad} was taken");
        }
    }
}
