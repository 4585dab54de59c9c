//! Cycle latency and the run's figures, from the servo's cycle reports and
//! the tracker's reports.

use hdrhistogram::Histogram;
use serde::Serialize;
use vm_msgs::{ControllerStatus, CycleReport, Dropped, TrackerReport, MAX_JOINTS, NUM_CAMERAS};

/// The end effector's path for the figures: the joint angles every
/// `stride` cycles, at most [`Trail::CAP`] of them. When full, every other
/// one is dropped and the stride doubles, so a run of any length keeps its
/// whole path, more coarsely, in a fixed amount of memory (allocated once).
#[derive(Clone, Debug)]
pub struct Trail {
    poses: Vec<[f64; MAX_JOINTS]>,
    stride: u64,
}

impl Trail {
    /// Poses kept at most.
    pub const CAP: usize = 4096;

    /// A trail that keeps every `stride`-th cycle to begin with.
    pub fn new(stride: u64) -> Self {
        Self {
            poses: Vec::with_capacity(Self::CAP),
            stride: stride.max(1),
        }
    }

    /// Takes the pose of cycle `seq`, if the stride keeps that cycle.
    pub fn push(&mut self, seq: u64, pose: &[f64; MAX_JOINTS]) {
        if !seq.is_multiple_of(self.stride) {
            return;
        }
        if self.poses.len() == Self::CAP {
            let mut k = 0;
            self.poses.retain(|_| {
                k += 1;
                k % 2 == 1
            });
            self.stride *= 2;
            if !seq.is_multiple_of(self.stride) {
                return;
            }
        }
        self.poses.push(*pose);
    }

    /// The poses kept, oldest first.
    pub fn poses(&self) -> &[[f64; MAX_JOINTS]] {
        &self.poses
    }

    /// Cycles between two kept poses now.
    pub fn stride(&self) -> u64 {
        self.stride
    }
}

impl Default for Trail {
    /// Every 10th cycle to begin with.
    fn default() -> Self {
        Self::new(10)
    }
}

/// What one process dropped, for the report.
#[derive(Clone, Copy, Debug, Serialize, Default, PartialEq)]
pub struct DroppedReport {
    /// Messages of another run.
    pub other_run: u64,
    /// Messages from a sender that does not publish on that service.
    pub wrong_sender: u64,
    /// Messages of another protocol version or that failed validation.
    pub malformed: u64,
}

impl From<Dropped> for DroppedReport {
    fn from(d: Dropped) -> Self {
        Self {
            other_run: d.other_run,
            wrong_sender: d.wrong_sender,
            malformed: d.malformed,
        }
    }
}

/// A member's dropped messages summed over its restarts: a restarted member
/// counts from 0 again.
#[derive(Clone, Copy, Debug, Default)]
pub struct DropTally {
    earlier: Dropped,
    current: Dropped,
    instance: u32,
}

impl DropTally {
    /// The counts of instance `instance` (the member's restart count) are
    /// now `d`. True when this is the first time anything was dropped.
    pub fn update(&mut self, instance: u32, d: Dropped) -> bool {
        let before = self.total().total();
        if instance != self.instance {
            self.earlier = add(self.earlier, self.current);
            self.current = Dropped::default();
            self.instance = instance;
        }
        self.current = d;
        before == 0 && self.total().total() > 0
    }

    /// Everything dropped so far.
    pub fn total(&self) -> Dropped {
        add(self.earlier, self.current)
    }
}

/// Saturating: a member's counts arrive in its heartbeat and may be
/// anything a process of the same user sent.
fn add(a: Dropped, b: Dropped) -> Dropped {
    Dropped {
        other_run: a.other_run.saturating_add(b.other_run),
        wrong_sender: a.wrong_sender.saturating_add(b.wrong_sender),
        malformed: a.malformed.saturating_add(b.malformed),
    }
}

/// Percentiles of one latency, µs.
#[derive(Clone, Debug, Serialize, Default)]
pub struct Percentiles {
    /// Samples.
    pub count: u64,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

/// A latency histogram in ns (1 ns to 10 s, 3 significant digits).
pub struct Latency(Histogram<u64>);

impl Default for Latency {
    fn default() -> Self {
        Self(Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("valid bounds"))
    }
}

impl Latency {
    /// Records `later − earlier` if both stamps exist and are ordered.
    pub fn span(&mut self, earlier: u64, later: u64) {
        if earlier > 0 && later >= earlier {
            let _ = self.0.record((later - earlier).max(1));
        }
    }

    /// Records a duration, ns.
    pub fn value(&mut self, ns: u64) {
        if ns > 0 {
            let _ = self.0.record(ns);
        }
    }

    /// The distribution as (value µs, share of samples at or below it),
    /// at each recorded value: the CDF.
    pub fn cdf(&self) -> Vec<(f64, f64)> {
        let h = &self.0;
        let n = h.len().max(1) as f64;
        h.iter_recorded()
            .map(|v| {
                (
                    h.highest_equivalent(v.value_iterated_to()) as f64 / 1e3,
                    v.count_since_last_iteration() as f64,
                )
            })
            .scan(0.0, |acc, (x, c)| {
                *acc += c;
                Some((x, *acc / n))
            })
            .collect()
    }

    /// The percentiles in µs.
    pub fn percentiles(&self) -> Percentiles {
        let h = &self.0;
        if h.is_empty() {
            return Percentiles::default();
        }
        let us = |v: u64| v as f64 / 1e3;
        Percentiles {
            count: h.len(),
            p50: us(h.value_at_quantile(0.5)),
            p90: us(h.value_at_quantile(0.9)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            max: us(h.max()),
            mean: h.mean() / 1e3,
        }
    }
}

/// The figures of the last second, for the status line; taken and reset
/// once a second.
#[derive(Default)]
pub struct Window {
    /// Cycles.
    pub cycles: u64,
    /// Of those, deadline misses.
    pub misses: u64,
    /// E2E latency.
    pub e2e: Latency,
    /// Each stage's work: servo, camera (each of the three), tracker,
    /// controller.
    pub exec: [Latency; 4],
}

/// The stages' names in [`Window::exec`] order.
pub const STAGES: [&str; 4] = ["servo", "camera", "tracker", "controller"];

impl Window {
    /// Empties it for the next second (the histograms keep their memory).
    pub fn reset(&mut self) {
        self.cycles = 0;
        self.misses = 0;
        self.e2e.0.reset();
        for h in &mut self.exec {
            h.0.reset();
        }
    }

    /// The stage whose median work was the longest, and that median, µs.
    pub fn slowest_stage(&self) -> Option<(&'static str, f64)> {
        (0..STAGES.len())
            .filter(|&i| !self.exec[i].0.is_empty())
            .map(|i| (STAGES[i], self.exec[i].percentiles().p50))
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }
}

/// Everything measured over the run.
#[derive(Default)]
pub struct Metrics {
    /// The last second's figures (the status line).
    pub window: Window,
    /// Cycles since the loop closed.
    pub cycles: u64,
    /// Cycles whose command missed its deadline.
    pub deadline_misses: u64,
    /// Runs of consecutive missed cycles (a stall shows as one long run,
    /// a slow chain as many short ones).
    pub miss_runs: u64,
    /// The longest run of consecutive missed cycles.
    pub longest_miss_run: u64,
    miss_run: u64,
    /// JointState stamp → JointCommand arrival.
    pub e2e: Latency,
    /// servo → camera (the latest of the three).
    pub servo_to_camera: Latency,
    /// camera (the latest) → tracker.
    pub camera_to_tracker: Latency,
    /// tracker → controller.
    pub tracker_to_controller: Latency,
    /// controller → servo.
    pub controller_to_servo: Latency,
    /// Execution time per stage.
    pub exec_servo: Latency,
    /// How late the servo woke for each cycle's tick.
    pub tick_late: Latency,
    /// Each camera's work on the cycle, from the tick's state to its send
    /// (a render, or only the send of a frame rendered ahead).
    pub exec_camera: Latency,
    /// Each frame's rendering done ahead of its tick.
    pub exec_camera_ahead: Latency,
    /// Frames the tracker had in time that were rendered ahead, and at
    /// their tick.
    pub frames_ahead: u64,
    pub frames_at_tick: u64,
    /// Tracker.
    pub exec_tracker: Latency,
    /// Controller.
    pub exec_controller: Latency,
    /// Ticks in collision.
    pub collisions: u64,
    /// Smallest link clearance, m.
    pub min_clearance_m: f64,
    /// Commands refused by the servo (the latest count it reported).
    pub rejected_commands: u64,
    /// Missed cycles in which the servo acted on a late command.
    pub late_commands: u64,
    /// The oldest late command it acted on, ticks.
    pub late_command_age_max: u32,
    /// Commands the controller computed from the joint state of a tick
    /// other than the one its frames show.
    pub states_of_other_ticks: u64,
    /// Tracker error against ground truth, whole markers, px.
    pub tracker_error_sum: f64,
    /// Number of error samples.
    pub tracker_error_count: u64,
    /// Largest tracker error, px.
    pub tracker_error_max: f64,
    /// Tracker error histogram, in 1/1000 px.
    pub tracker_error: Latency,
    /// Partial markers flagged.
    pub tracker_partial: u64,
    /// Camera-cycles marked stale, per camera.
    pub stale: [u64; NUM_CAMERAS],
    /// The last reported joint angles (entries past the arm's joints 0).
    pub last_joint_rad: Option<[f64; MAX_JOINTS]>,
    /// The end-effector path for the figures.
    pub poses: Trail,
    /// The latest cycle reported.
    pub last_seq: u64,
    /// When the loop last closed (a command reached the servo), ns.
    pub last_closed_ns: u64,
    /// When each camera last delivered a frame the loop used, ns.
    pub camera_seen_ns: [u64; NUM_CAMERAS],
    /// Watch for the first cycle whose `JointState` was sent after this
    /// instant, ns (0: not watching).
    pub watch_after_ns: u64,
    /// That cycle (0: not yet).
    pub first_cycle_after: u64,
    /// The map of the last command (0: holding or none yet).
    pub last_map: u32,
    /// After a servo's restart: the time it was started again (monotonic
    /// ns), and the pose of its first cycle once one came.
    pub first_pose_after: Option<(u64, Option<[f64; MAX_JOINTS]>)>,
    /// The maps that commanded, in order, at most [`MAPS_USED`].
    pub maps_used: Vec<u32>,
    /// The first cycle whose command came from another map than the one
    /// before, since it was last reset, that map, and [`Self::commands_after`]
    /// then.
    pub first_map_change: Option<(u64, u32, u64)>,
    /// Cycles since `first_cycle_after` whose command came in time.
    pub commands_after: u64,
    /// The first cycle each camera was stale in since it was last reset
    /// (0: none).
    pub first_stale_seq: [u64; NUM_CAMERAS],
    /// Commanded cycles in which the top camera (which both maps read) was
    /// stale, and the cycle before was commanded too.
    pub top_stale_cycles: u64,
    /// Of those, the cycles whose command differed from the one before:
    /// motion from stale data (should be 0), and the largest change, rad.
    pub moved_on_stale_top: u64,
    /// See `moved_on_stale_top`.
    pub max_motion_on_stale_top_rad: f64,
    /// The last command the servo received, and its cycle.
    last_command: Option<(u64, [f64; vm_msgs::MAX_JOINTS])>,
    /// Recent cycles' stale masks (tracker) and command changes (servo),
    /// by `seq % RING`; the two streams arrive in either order.
    stale_ring: [(u64, u32); RING],
    change_ring: [(u64, f64); RING],
    started: bool,
}

const RING: usize = 32;

/// At most this many entries in [`Metrics::maps_used`].
pub const MAPS_USED: usize = 64;

impl Metrics {
    /// A fresh set.
    pub fn new() -> Self {
        Self {
            min_clearance_m: f64::INFINITY,
            stale_ring: [(u64::MAX, 0); RING],
            change_ring: [(u64::MAX, 0.0); RING],
            ..Default::default()
        }
    }

    /// A cycle whose stale mask and command change are both known.
    fn judge(&mut self, mask: u32, change_rad: f64) {
        let top = NUM_CAMERAS - 1;
        if (mask >> top) & 1 == 1 {
            self.top_stale_cycles += 1;
            if change_rad > 0.0 {
                self.moved_on_stale_top += 1;
                self.max_motion_on_stale_top_rad = self.max_motion_on_stale_top_rad.max(change_rad);
            }
        }
    }

    /// Takes one cycle report.
    pub fn cycle(&mut self, r: &CycleReport) {
        let n = (r.n_joints as usize).min(vm_msgs::MAX_JOINTS);
        let t = &r.trace;
        self.collisions += r.collision as u64;
        self.min_clearance_m = self.min_clearance_m.min(r.min_clearance_m);
        self.rejected_commands = r.rejected_commands;
        if r.late_command_age > 0 {
            self.late_commands += 1;
            self.late_command_age_max = self.late_command_age_max.max(r.late_command_age);
        }
        let mut pose = [0.0; MAX_JOINTS];
        pose[..n].copy_from_slice(&r.joint_rad[..n]);
        self.poses.push(r.header.seq, &pose);
        self.last_joint_rad = Some(pose);
        if let Some((after_ns, first @ None)) = &mut self.first_pose_after {
            if t.state_sent_ns > *after_ns {
                *first = Some(pose);
            }
        }
        self.last_seq = r.header.seq;
        if self.watch_after_ns > 0
            && self.first_cycle_after == 0
            && t.state_sent_ns > self.watch_after_ns
        {
            self.first_cycle_after = r.header.seq;
        }
        if self.first_cycle_after != 0 && r.missed == 0 {
            self.commands_after += 1;
        }
        // The servo reports only a valid command's map (1 or 2); anything
        // else is taken as none.
        if (1..=2).contains(&r.map) {
            if self.last_map != 0 && r.map != self.last_map && self.first_map_change.is_none() {
                self.first_map_change = Some((r.header.seq, r.map, self.commands_after));
            }
            if self.maps_used.last() != Some(&r.map) && self.maps_used.len() < MAPS_USED {
                self.maps_used.push(r.map);
            }
            self.last_map = r.map;
        }
        if t.command_in_ns > 0 {
            self.last_closed_ns = t.command_in_ns;
            let cmd = r.command_rad;
            // Against the command of the cycle before only: after a missed
            // command the change would span two of the controller's steps,
            // one of them made from fresh data.
            if let Some((_, last)) = self.last_command.filter(|(s, _)| s + 1 == r.header.seq) {
                let change = (0..n).map(|j| (cmd[j] - last[j]).abs()).fold(0.0, f64::max);
                let k = (r.header.seq as usize) % RING;
                if self.stale_ring[k].0 == r.header.seq {
                    self.judge(self.stale_ring[k].1, change);
                } else {
                    self.change_ring[k] = (r.header.seq, change);
                }
            }
            self.last_command = Some((r.header.seq, cmd));
        }
        for c in 0..NUM_CAMERAS {
            if t.camera_sent_ns[c] > 0 {
                self.camera_seen_ns[c] = t.camera_sent_ns[c];
            }
        }
        if t.command_in_ns > 0 {
            self.started = true;
        }
        if !self.started {
            return;
        }
        self.cycles += 1;
        self.deadline_misses += r.missed as u64;
        self.window.cycles += 1;
        self.window.misses += r.missed as u64;
        self.window.exec[0].value(t.servo_exec_ns);
        if r.missed != 0 {
            self.miss_run += 1;
            self.miss_runs += u64::from(self.miss_run == 1);
            self.longest_miss_run = self.longest_miss_run.max(self.miss_run);
        } else {
            self.miss_run = 0;
        }
        self.exec_servo.value(t.servo_exec_ns);
        self.tick_late.value(r.tick_late_ns.max(1));
        if t.command_in_ns == 0 {
            return;
        }
        self.e2e.span(t.state_sent_ns, t.command_in_ns);
        self.window.e2e.span(t.state_sent_ns, t.command_in_ns);
        let cam_in = t.camera_in_ns.iter().copied().max().unwrap_or(0);
        let cam_sent = t.camera_sent_ns.iter().copied().max().unwrap_or(0);
        if t.camera_in_ns.iter().all(|&v| v > 0) {
            self.servo_to_camera.span(t.state_sent_ns, cam_in);
            self.camera_to_tracker.span(cam_sent, t.tracker_in_ns);
        }
        self.tracker_to_controller
            .span(t.tracker_sent_ns, t.controller_in_ns);
        self.controller_to_servo
            .span(t.controller_sent_ns, t.command_in_ns);
        for &e in &t.camera_exec_ns {
            self.exec_camera.value(e);
            self.window.exec[1].value(e);
        }
        self.exec_tracker.value(t.tracker_exec_ns);
        self.exec_controller.value(t.controller_exec_ns);
        self.window.exec[2].value(t.tracker_exec_ns);
        self.window.exec[3].value(t.controller_exec_ns);
    }

    /// Takes one controller status.
    pub fn status(&mut self, s: &ControllerStatus) {
        if s.joint_state_seq != 0 && s.joint_state_seq != s.header.seq {
            self.states_of_other_ticks += 1;
        }
    }

    /// Takes one tracker report.
    pub fn tracker(&mut self, r: &TrackerReport) {
        for &e in &r.error_px {
            if e.is_finite() {
                self.tracker_error_sum += e;
                self.tracker_error_count += 1;
                self.tracker_error_max = self.tracker_error_max.max(e);
                self.tracker_error.value((e * 1e3) as u64 + 1);
            }
        }
        self.tracker_partial += r.partial as u64;
        for c in 0..NUM_CAMERAS {
            if (r.stale_mask >> c) & 1 == 1 {
                continue;
            }
            match r.ahead_ns[c] {
                0 => self.frames_at_tick += 1,
                a => {
                    self.frames_ahead += 1;
                    self.exec_camera_ahead.value(a as u64);
                }
            }
        }
        let k = (r.header.seq as usize) % RING;
        if self.change_ring[k].0 == r.header.seq {
            self.judge(r.stale_mask, self.change_ring[k].1);
            self.change_ring[k].0 = u64::MAX;
        } else {
            self.stale_ring[k] = (r.header.seq, r.stale_mask);
        }
        for c in 0..NUM_CAMERAS {
            let stale = (r.stale_mask >> c) & 1 == 1;
            self.stale[c] += stale as u64;
            if stale && self.first_stale_seq[c] == 0 {
                self.first_stale_seq[c] = r.header.seq;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn d(other_run: u64, malformed: u64) -> Dropped {
        Dropped {
            other_run,
            wrong_sender: 0,
            malformed,
        }
    }

    #[test]
    fn the_trail_keeps_the_whole_path_in_fixed_memory() {
        let mut t = Trail::new(10);
        let cap = t.poses.capacity();
        // Ten minutes at 1 kHz.
        for seq in 0..600_000u64 {
            let mut p = [0.0; MAX_JOINTS];
            p[0] = seq as f64;
            t.push(seq, &p);
        }
        assert!(t.poses().len() <= Trail::CAP);
        assert!(t.poses().len() > Trail::CAP / 2, "{}", t.poses().len());
        assert_eq!(t.poses.capacity(), cap, "never grown");
        // Evenly spaced from the start to near the end.
        let s = t.stride() as f64;
        assert_eq!(t.poses()[0][0], 0.0);
        for w in t.poses().windows(2) {
            assert_eq!(w[1][0] - w[0][0], s);
        }
        assert!(t.poses().last().unwrap()[0] > 600_000.0 - s - 1.0);
    }

    #[test]
    fn dropped_messages_add_up_over_a_members_restarts() {
        let mut t = DropTally::default();
        assert!(!t.update(0, d(0, 0)), "nothing dropped yet");
        assert!(t.update(0, d(5, 1)), "the first drop is news");
        assert!(!t.update(0, d(7, 1)), "more of the same is not");
        // Restarted: the new instance counts from 0.
        t.update(1, d(2, 0));
        assert_eq!(t.total(), d(9, 1));
        t.update(1, d(3, 0));
        assert_eq!(t.total(), d(10, 1));
    }
}
