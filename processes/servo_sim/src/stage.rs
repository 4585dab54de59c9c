//! The servo's stage, the cell's clock master. Every period (an
//! absolute-deadline sleep, so lateness does not accumulate) it reports the
//! cycle that closed, applies the command of the last tick, publishes
//! `JointState` k and wakes the cameras; then it waits for `JointCommand` k
//! until the next deadline. A command that has not come by then is a
//! deadline miss: the servo holds, or, given a command age
//! ([`ServoStage::with_command_max_age`]), acts on the newest command that
//! came late but was computed at most that many ticks ago.
//!
//! The next tick's state depends on nothing but the command, so it is
//! computed when the command comes; with [`ServoStage::with_ahead`] it is
//! also published then, on [`service::JOINT_STATE_AHEAD`], for the cameras
//! to render while the cycle idles, if enough of the period is left for
//! that (else they render at the tick, which costs less in all: one wake-up
//! a camera instead of two).

use crate::Hardware;
use vm_ipc::{now_ns, Listen, Notify, Pub, Sub};
use vm_msgs::{
    service, CycleReport, Header, JointCommand, JointState, SceneGoal, Sender, Trace, MAX_JOINTS,
};
use vm_node::{Node, Stage, Wake};

/// The servo of the cell.
pub struct ServoStage {
    hw: Hardware,
    states: Pub<JointState>,
    /// The next tick's state, published when its command came with at
    /// least this much of the period left, ns.
    ahead: Option<(Pub<JointState>, u64)>,
    wake: Notify,
    commands: Sub<JointCommand>,
    command_came: Listen,
    goals: Sub<SceneGoal>,
    reports: Pub<CycleReport>,
    n: usize,
    bare: bool,
    period_ns: u64,
    deadline: u64,
    seq: u64,
    /// The loop has closed once: misses count from then.
    engaged: bool,
    last_cmd: Option<(JointCommand, u64)>,
    /// The newest command for an earlier tick that came late.
    late_cmd: Option<JointCommand>,
    /// How many ticks old a late command may be to be acted on (0: none).
    max_age_ticks: u64,
    last_state: Option<JointState>,
    /// The next tick's state, computed when its command came.
    precomputed: Option<JointState>,
    pre_ns: u64,
    exec_ns: u64,
    /// How late the tick that opened the current cycle woke, ns.
    tick_late_ns: u64,
}

impl ServoStage {
    /// The servo of `hw`, ticking every `period_us`.
    pub fn new(
        node: &Node,
        hw: Hardware,
        n: usize,
        period_us: u64,
        bare: bool,
    ) -> anyhow::Result<Self> {
        let ipc = &node.ipc;
        let period_ns = period_us * 1000;
        Ok(Self {
            hw,
            states: ipc.publisher(service::JOINT_STATE)?,
            ahead: None,
            wake: ipc.notifier(service::event::JOINT_STATE)?,
            commands: ipc.subscriber(service::JOINT_COMMAND)?,
            command_came: ipc.listener(service::event::JOINT_COMMAND)?,
            goals: ipc.subscriber(service::SCENE_GOAL)?,
            reports: ipc.publisher(service::CYCLE_REPORT)?,
            n,
            bare,
            period_ns,
            deadline: now_ns() + period_ns,
            seq: 0,
            engaged: false,
            last_cmd: None,
            late_cmd: None,
            max_age_ticks: 0,
            last_state: None,
            precomputed: None,
            pre_ns: 0,
            exec_ns: 0,
            tick_late_ns: 0,
        })
    }

    /// Acts on late commands computed at most `ticks` ago (see the module).
    pub fn with_command_max_age(mut self, ticks: u64) -> Self {
        self.max_age_ticks = ticks;
        self
    }

    /// Publishes each next tick's state as soon as it is known (when the
    /// tick's command came in time with at least `min_left` of the period
    /// left, a share), for the cameras to render ahead.
    pub fn with_ahead(mut self, node: &Node, min_left: f64) -> anyhow::Result<Self> {
        let p = node.ipc.publisher(service::JOINT_STATE_AHEAD)?;
        self.ahead = Some((p, (min_left * self.period_ns as f64) as u64));
        Ok(self)
    }

    /// Reports the cycle that just closed, with the command that answered
    /// it (if any).
    fn report(
        &self,
        node: &Node,
        t_tick: u64,
        answered: Option<(JointCommand, u64)>,
        late: Option<&JointCommand>,
    ) {
        let Some(prev) = &self.last_state else {
            return;
        };
        let n = self.n;
        let mut trace = answered.map_or(Trace::default(), |(c, t_in)| {
            let mut t = c.trace;
            t.command_in_ns = t_in;
            t
        });
        trace.state_sent_ns = prev.header.stamp_ns;
        trace.servo_exec_ns = self.exec_ns;
        let clear = prev.clearance_m[..n]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let report = CycleReport {
            header: Header::new(node.run, Sender::Servo, self.seq, t_tick),
            trace,
            joint_rad: prev.joint_rad,
            command_rad: answered.map_or([0.0; MAX_JOINTS], |(c, _)| c.joint_rad),
            min_clearance_m: clear,
            goal_m: prev.goal_m,
            goal_id: prev.goal_id,
            rejected_commands: prev.rejected_commands,
            deadline_misses: prev.deadline_misses,
            collision: prev.collision,
            missed: (self.engaged && answered.is_none()) as u32,
            n_joints: n as u32,
            // A refused command's map may be anything: none then.
            map: answered
                .filter(|(c, _)| c.validate(n).is_ok())
                .map_or(0, |(c, _)| c.map),
            tick_late_ns: self.tick_late_ns,
            late_command_age: late.map_or(0, |c| self.seq.saturating_sub(c.header.seq) as u32),
            reserved: 0,
        };
        vm_ipc::send(&self.reports, report);
    }

    /// Waits for this tick's command until the next deadline. Only this
    /// run's controller commands; anything else on the service (another
    /// group on the same prefix, a stray publisher) is dropped and counted.
    /// A malformed command of this run is counted as dropped and does not
    /// end the wait: a valid one for the tick still wins, and if none comes
    /// the malformed one is refused (counted in `rejected_commands`, the arm
    /// holds).
    fn await_command(&mut self, node: &mut Node) {
        let (n, seq) = (self.n, self.seq);
        while now_ns() < self.deadline {
            if !vm_ipc::wait_event_until(&self.command_came, self.deadline) {
                continue;
            }
            let t_in = now_ns();
            let mut got = false;
            while let Ok(Some(c)) = self.commands.receive() {
                if let Err(why) = c.header.check_origin(node.run, Sender::Controller) {
                    node.hb.dropped.foreign(why);
                    continue;
                }
                if c.header.seq != seq {
                    // Late: kept (the newest valid one) if young enough.
                    let age = seq.saturating_sub(c.header.seq);
                    let newer = self.late_cmd.is_none_or(|l| c.header.seq > l.header.seq);
                    if c.header.seq < seq && age <= self.max_age_ticks && newer {
                        if c.validate(n).is_ok() {
                            self.late_cmd = Some(*c);
                        } else {
                            node.hb.dropped.invalid();
                        }
                    }
                    continue;
                }
                let valid = c.validate(n).is_ok();
                if !valid {
                    node.hb.dropped.invalid();
                }
                if !got {
                    // A malformed one stays only as the tick's fallback.
                    self.last_cmd = Some((*c, t_in));
                    got = valid;
                }
            }
            if got {
                if !self.bare {
                    let t = now_ns();
                    let c = self.last_cmd.expect("just set").0;
                    let next = self.hw.tick(Some(&c), true, seq + 1);
                    self.precomputed = Some(next);
                    let now = now_ns();
                    self.pre_ns = now - t;
                    let left = self.deadline.saturating_sub(now);
                    if let Some((ahead, _)) = self.ahead.as_ref().filter(|a| left >= a.1) {
                        // What the tick will publish, unless a new goal
                        // comes first (the cameras then render at the tick).
                        let mut a = next;
                        a.header = Header::new(node.run, Sender::Servo, seq + 1, now);
                        (a.goal_m, a.goal_id) = self.hw.goal();
                        if vm_ipc::send(ahead, a) {
                            let _ = self.wake.notify();
                        }
                    }
                }
                return;
            }
        }
    }
}

impl Stage for ServoStage {
    fn wake(&self) -> Wake<'_> {
        Wake::At(self.deadline)
    }

    fn step(&mut self, node: &mut Node, _event: bool) -> anyhow::Result<()> {
        let t_tick = now_ns();
        // How late this wake-up is: the machine's share (timer, scheduler,
        // a host that held the CPU), which the deadline does not move for.
        let late = t_tick.saturating_sub(self.deadline);
        // Skip whole periods that were lost (a preempted process), counting
        // none of them twice.
        while self.deadline + self.period_ns <= t_tick {
            self.deadline += self.period_ns;
        }
        self.deadline += self.period_ns;
        let goal = vm_ipc::latest_from(
            &self.goals,
            node.run,
            Sender::Supervisor,
            &mut node.hb.dropped,
        );
        if let Some(g) = goal {
            match g.validate() {
                Ok(()) => self.hw.set_goal(g.goal_m, g.goal_id),
                Err(_) => node.hb.dropped.invalid(),
            }
        }
        // The command answering the last tick, if it came in time.
        let answered = self.last_cmd.filter(|(c, _)| c.header.seq == self.seq);
        // None came in time: the newest late one, if still young enough
        // for the tick now closing (never one older).
        let late_cmd = match answered {
            Some(_) => None,
            None => self
                .late_cmd
                .filter(|c| self.seq.saturating_sub(c.header.seq) <= self.max_age_ticks),
        };
        self.late_cmd = None;
        self.report(node, t_tick, answered, late_cmd.as_ref());
        self.tick_late_ns = late;
        self.engaged |= answered.is_some() || late_cmd.is_some();
        self.seq += 1;
        let seq = self.seq;
        // The state was computed ahead when the command came in time (the
        // next tick's state depends on nothing else); else it is computed now.
        let mut js = match self.precomputed.take() {
            Some(s) if !self.bare && answered.is_some() => s,
            _ if self.bare => self
                .last_state
                .unwrap_or_else(|| self.hw.tick(None, false, seq)),
            _ => {
                self.pre_ns = 0;
                let cmd = answered.as_ref().map(|(c, _)| c).or(late_cmd.as_ref());
                self.hw.tick(cmd, self.engaged, seq)
            }
        };
        js.header = Header::new(node.run, Sender::Servo, seq, 0);
        (js.goal_m, js.goal_id) = self.hw.goal();
        let t_sent = now_ns();
        self.exec_ns = t_sent - t_tick + self.pre_ns;
        js.header.stamp_ns = t_sent;
        vm_ipc::send(&self.states, js);
        let _ = self.wake.notify();
        self.last_state = Some(js);
        self.await_command(node);
        node.hb.cycle();
        node.hb.beat(seq, self.exec_ns);
        Ok(())
    }
}
