//! The process table: spawning in dependency order, readiness, liveness
//! (exit, heartbeat deadline), restarts and the stop sequence. The decisions
//! are [`crate::policy`]'s; this module gathers their inputs and carries
//! them out.

use crate::launch::Launch;
use crate::policy::{self, AfterLoss, Liveness, Policy, Watch};
use std::collections::VecDeque;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use vm_msgs::Sender;

/// The group's members, in start order (each depends only on those before).
pub const MEMBERS: [(&str, Sender); 6] = [
    ("servo", Sender::Servo),
    ("camera1", Sender::Camera1),
    ("camera2", Sender::Camera2),
    ("camera3", Sender::Camera3),
    ("tracker", Sender::Tracker),
    ("controller", Sender::Controller),
];

/// What happened to a member.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EventKind {
    /// It exited (or was killed by a signal).
    Exited,
    /// It was silent past its deadline and was killed.
    Hung,
    /// It was started again.
    Restarted,
    /// It failed past the restart intensity: the group stops.
    GaveUp,
    /// A fault was injected into it (`--inject`).
    Injected,
    /// The supervisor itself was held up past half the heartbeat deadline
    /// (then no member is judged on the silence it slept through).
    Stalled,
}

/// What happened to a member, for the report.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Event {
    /// Seconds since the group started.
    pub t_s: f64,
    /// The member.
    pub process: String,
    /// What happened.
    pub what: EventKind,
    /// Detail (exit status, silence).
    pub detail: String,
}

/// One member of the group.
pub struct Member {
    /// Name (`servo`, `camera1`, …).
    pub name: &'static str,
    /// Its heartbeat sender.
    pub sender: Sender,
    program: PathBuf,
    child: Option<Child>,
    /// Its heartbeats: ready, last heard, longest gap.
    pub live: Liveness,
    restarts_at: VecDeque<Instant>,
    /// Restarts so far.
    pub restarts: u32,
    restart_due: Option<Instant>,
}

fn binary(bin_dir: &Path, name: &str) -> PathBuf {
    let program = match name {
        "servo" => "servo_sim",
        "camera1" | "camera2" | "camera3" => "camera_sim",
        "tracker" => "tracker",
        "bridge" => "zenoh_bridge",
        _ => "som_controller",
    };
    bin_dir.join(program)
}

/// Sends `sig` to the process group of `pid`.
fn kill_group(pid: u32, sig: libc::c_int) {
    // SAFETY: plain syscall; a stale pid only yields ESRCH.
    unsafe {
        libc::killpg(pid as libc::pid_t, sig);
    }
}

/// The group.
pub struct Group {
    /// The members, in start order.
    pub members: Vec<Member>,
    /// What the members are started with (read at every start).
    pub launch: Launch,
    env: Vec<(String, String)>,
    policy: Policy,
    t0: Instant,
    watch: Watch,
    /// The cycle CPU's probe, when the members share one.
    probe: Option<crate::probe::CycleCpuProbe>,
    /// Since when the cycle CPU has run (silence counts from then).
    cpu_awake_since: Instant,
    /// What happened.
    pub events: Vec<Event>,
    /// The supervisor's own stalls: when each ended (s since the group was
    /// made) and how long it was, ms.
    pub stalls: Vec<(f64, f64)>,
}

impl Group {
    /// A group of `names` (in start order), the binaries in `bin_dir`,
    /// started with `launch` and the environment every member gets.
    pub fn new(
        bin_dir: &Path,
        names: &[(&'static str, Sender)],
        launch: Launch,
        env: Vec<(String, String)>,
        policy: Policy,
    ) -> anyhow::Result<Self> {
        let now = Instant::now();
        let mut members = Vec::new();
        for &(name, sender) in names {
            let program = binary(bin_dir, name);
            anyhow::ensure!(
                program.exists(),
                "{} is missing (build the workspace first: cargo build --release)",
                program.display()
            );
            members.push(Member {
                name,
                sender,
                program,
                child: None,
                live: Liveness::new(now),
                restarts_at: VecDeque::new(),
                restarts: 0,
                restart_due: None,
            });
        }
        Ok(Self {
            members,
            launch,
            env,
            policy,
            t0: now,
            watch: Watch::new(now),
            probe: None,
            cpu_awake_since: now,
            events: Vec::new(),
            stalls: Vec::new(),
        })
    }

    /// Watches the cycle CPU the members share with a probe (see
    /// [`crate::probe`]) at `priority`, one above the members' (0: normal
    /// scheduling).
    pub fn probe_cycle_cpu(&mut self, cpu: usize, priority: i32) -> anyhow::Result<()> {
        let every = (self.policy.heartbeat_deadline / 10).max(Duration::from_millis(1));
        self.probe = Some(crate::probe::CycleCpuProbe::start(cpu, priority, every)?);
        Ok(())
    }

    /// Records what happened to `process`.
    pub fn event(&mut self, process: &str, what: EventKind, detail: String) {
        tracing::info!("{process}: {what:?} {detail}");
        self.events.push(Event {
            t_s: self.t0.elapsed().as_secs_f64(),
            process: process.to_string(),
            what,
            detail,
        });
    }

    /// Seconds since the group was made.
    pub fn elapsed_s(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    /// Starts member `i`.
    pub fn spawn(&mut self, i: usize) -> anyhow::Result<()> {
        let args = self.launch.args(self.members[i].sender);
        let m = &mut self.members[i];
        let mut cmd = Command::new(&m.program);
        cmd.args(&args).stdin(Stdio::null());
        for (k, v) in &self.env {
            cmd.env(k, v);
        }
        cmd.env(
            vm_ipc::ENV_RT_PRIORITY,
            self.policy.realtime_priority.to_string(),
        );
        // SAFETY: child_pre_exec makes only async-signal-safe calls.
        unsafe {
            cmd.pre_exec(|| vm_ipc::child_pre_exec());
        }
        let child = cmd
            .spawn()
            .map_err(|e| anyhow::anyhow!("starting {}: {e}", m.program.display()))?;
        m.child = Some(child);
        m.live.restarted(Instant::now());
        Ok(())
    }

    /// The pid of member `i`, if running.
    pub fn pid(&self, i: usize) -> Option<u32> {
        self.members[i].child.as_ref().map(|c| c.id())
    }

    /// Index of the member with heartbeat sender `s`.
    pub fn index_of(&self, s: u32) -> Option<usize> {
        self.members.iter().position(|m| m.sender as u32 == s)
    }

    /// Index of the member called `name`.
    pub fn index_by_name(&self, name: &str) -> Option<usize> {
        self.members.iter().position(|m| m.name == name)
    }

    /// A heartbeat from member `i`, sent at `stamp_ns` (monotonic clock).
    /// Silence is measured from when the member sent it, not from when the
    /// supervisor read it, so a supervisor that was itself held up does not
    /// blame its members.
    pub fn heartbeat(&mut self, i: usize, stamp_ns: u64) {
        let m = &mut self.members[i];
        if m.child.is_some() {
            let age = Duration::from_nanos(vm_ipc::now_ns().saturating_sub(stamp_ns));
            let sent = Instant::now().checked_sub(age).unwrap_or_else(Instant::now);
            m.live.heard(sent);
        }
    }

    /// Checks every member: exits, hangs and due restarts. `before_restart`
    /// runs before a member is started again (clean up its dead node, set
    /// the servo's start pose in the launch settings). Returns an error when
    /// a member has used up its restarts: the group must stop.
    pub fn watch(
        &mut self,
        mut before_restart: impl FnMut(Sender, &mut Launch),
    ) -> anyhow::Result<()> {
        let now = Instant::now();
        if let Some(stall) = self.watch.pass(&self.policy, now) {
            let ms = stall.as_millis();
            if self.stalls.len() < 1024 {
                self.stalls
                    .push((self.elapsed_s(), stall.as_secs_f64() * 1e3));
            }
            // While no member is ready only the ready timeout counts.
            if self.members.iter().any(|m| m.live.ready()) {
                self.event(
                    "supervisor",
                    EventKind::Stalled,
                    format!("held up {ms} ms; silence counts from now"),
                );
            }
        }
        if let Some(probe) = &mut self.probe {
            use crate::probe::ProbeState;
            match probe.check(now, self.policy.heartbeat_deadline / 2) {
                ProbeState::Running => {}
                // Every member is held with it: no silence counts.
                ProbeState::Held => self.cpu_awake_since = now,
                ProbeState::Released(held) => {
                    self.cpu_awake_since = now;
                    if self.members.iter().any(|m| m.live.ready()) {
                        let ms = held.as_millis();
                        self.event(
                            "cycle-cpu",
                            EventKind::Stalled,
                            format!("held up about {ms} ms; silence counts from now"),
                        );
                    }
                }
            }
        }
        for i in 0..self.members.len() {
            if let Some((what, detail)) = self.check(i, now) {
                self.lost(i, what, detail, now)?;
            }
            if let Some(due) = self.members[i].restart_due.filter(|&t| now >= t) {
                let m = &mut self.members[i];
                m.restart_due = None;
                m.restarts_at.push_back(now);
                m.restarts += 1;
                let late = now.saturating_duration_since(due);
                let t = Instant::now();
                before_restart(m.sender, &mut self.launch);
                let prepared = t.elapsed();
                self.spawn(i)?;
                let spawned = t.elapsed() - prepared;
                // Where a slow restart spent its time.
                let detail = format!(
                    "restart {} ({} ms after it was due, clean-up {} ms, spawn {} ms)",
                    self.members[i].restarts,
                    late.as_millis(),
                    prepared.as_millis(),
                    spawned.as_millis()
                );
                self.event(self.members[i].name, EventKind::Restarted, detail);
            }
        }
        Ok(())
    }

    /// Whether member `i` is lost now: exited, or hung (then it is killed).
    fn check(&mut self, i: usize, now: Instant) -> Option<(EventKind, String)> {
        let p = self.policy;
        let m = &mut self.members[i];
        let child = m.child.as_mut()?;
        let lost = match child.try_wait() {
            Ok(Some(status)) => (EventKind::Exited, status.to_string()),
            Err(e) => (EventKind::Exited, e.to_string()),
            Ok(None) => {
                let awake = self.watch.awake_since().max(self.cpu_awake_since);
                let silent = m.live.hung(&p, now, awake)?;
                kill_group(child.id(), libc::SIGKILL);
                let _ = child.wait();
                // The pass before this one bounds how late the verdict
                // is: the watch runs every 2 ms unless held up.
                let detail = format!(
                    "silent for {} ms, killed; the watch's pass before was {} ms earlier",
                    silent.as_millis(),
                    self.watch.last_gap().as_millis()
                );
                (EventKind::Hung, detail)
            }
        };
        m.child = None;
        Some(lost)
    }

    /// Member `i` was lost: schedule its restart, or give up.
    fn lost(
        &mut self,
        i: usize,
        what: EventKind,
        detail: String,
        now: Instant,
    ) -> anyhow::Result<()> {
        let name = self.members[i].name;
        self.event(name, what, detail);
        let p = self.policy;
        let m = &mut self.members[i];
        match policy::after_loss(&p, &mut m.restarts_at, now) {
            AfterLoss::RestartAfter(delay) => {
                m.restart_due = Some(now + delay);
                Ok(())
            }
            AfterLoss::GiveUp { failures } => {
                let msg = format!(
                    "{name} failed {failures} times within {:.1} s; giving up",
                    p.window.as_secs_f64()
                );
                self.event(name, EventKind::GaveUp, msg.clone());
                anyhow::bail!(msg)
            }
        }
    }

    /// Whether member `i`, started at `since`, has reported ready; an
    /// error when it exited or did not report within the ready timeout.
    pub fn check_ready(&mut self, i: usize, since: Instant) -> anyhow::Result<bool> {
        if self.members[i].live.ready() {
            return Ok(true);
        }
        if let Some(c) = self.members[i].child.as_mut() {
            if let Ok(Some(status)) = c.try_wait() {
                anyhow::bail!("{} exited during start-up: {status}", self.members[i].name);
            }
        }
        if since.elapsed() > self.policy.ready_timeout {
            anyhow::bail!(
                "{} did not report ready within {:.1} s",
                self.members[i].name,
                self.policy.ready_timeout.as_secs_f64()
            );
        }
        Ok(false)
    }

    /// Stops every member: SIGTERM to each process group, the grace period,
    /// then SIGKILL; reaps them all.
    pub fn stop(&mut self) {
        for m in self.members.iter().rev() {
            if let Some(c) = &m.child {
                kill_group(c.id(), libc::SIGTERM);
            }
        }
        let t = Instant::now();
        loop {
            let mut alive = false;
            for m in &mut self.members {
                if let Some(c) = m.child.as_mut() {
                    match c.try_wait() {
                        Ok(Some(_)) | Err(_) => m.child = None,
                        Ok(None) => alive = true,
                    }
                }
            }
            if !alive {
                break;
            }
            if t.elapsed() > self.policy.grace {
                for m in &mut self.members {
                    if let Some(mut c) = m.child.take() {
                        kill_group(c.id(), libc::SIGKILL);
                        let _ = c.wait();
                        tracing::warn!("{} ignored SIGTERM; killed", m.name);
                    }
                }
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for Group {
    fn drop(&mut self) {
        for m in &mut self.members {
            if let Some(mut c) = m.child.take() {
                kill_group(c.id(), libc::SIGKILL);
                let _ = c.wait();
            }
        }
    }
}
