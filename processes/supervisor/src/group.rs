//! The process table: spawning in dependency order, readiness, liveness
//! (exit, heartbeat deadline), the restart policy and the stop sequence.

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

/// The restart policy: backoff doubling from `first` to `cap`, at most
/// `max` restarts within `window`.
#[derive(Clone, Copy, Debug)]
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

/// What happened to a member, for the report.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Event {
    /// Seconds since the group started.
    pub t_s: f64,
    /// The member.
    pub process: String,
    /// What: `exited`, `hung`, `restarted`, `gave-up`.
    pub what: String,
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
    /// Arguments of the next start.
    pub args: Vec<String>,
    child: Option<Child>,
    /// Last heartbeat (or start) time.
    pub last_seen: Instant,
    /// Whether it has sent a heartbeat since its start.
    pub ready: bool,
    restarts_at: VecDeque<Instant>,
    /// Restarts so far.
    pub restarts: u32,
    restart_due: Option<Instant>,
    started: Instant,
}

fn binary(bin_dir: &Path, name: &str) -> PathBuf {
    let program = match name {
        "servo" => "servo_sim",
        "camera1" | "camera2" | "camera3" => "camera_sim",
        "tracker" => "tracker",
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
    env: Vec<(String, String)>,
    policy: Policy,
    t0: Instant,
    /// What happened.
    pub events: Vec<Event>,
}

impl Group {
    /// A group of the binaries in `bin_dir`, with per-member arguments and
    /// the environment every member gets.
    pub fn new(
        bin_dir: &Path,
        args: impl Fn(&str) -> Vec<String>,
        env: Vec<(String, String)>,
        policy: Policy,
    ) -> anyhow::Result<Self> {
        let now = Instant::now();
        let mut members = Vec::new();
        for (name, sender) in MEMBERS {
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
                args: args(name),
                child: None,
                last_seen: now,
                ready: false,
                restarts_at: VecDeque::new(),
                restarts: 0,
                restart_due: None,
                started: now,
            });
        }
        Ok(Self {
            members,
            env,
            policy,
            t0: now,
            events: Vec::new(),
        })
    }

    fn event(&mut self, process: &str, what: &str, detail: String) {
        tracing::info!("{process}: {what} {detail}");
        self.events.push(Event {
            t_s: self.t0.elapsed().as_secs_f64(),
            process: process.to_string(),
            what: what.to_string(),
            detail,
        });
    }

    /// Seconds since the group was made.
    pub fn elapsed_s(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    /// Starts member `i`.
    pub fn spawn(&mut self, i: usize) -> anyhow::Result<()> {
        let m = &mut self.members[i];
        let mut cmd = Command::new(&m.program);
        cmd.args(&m.args).stdin(Stdio::null());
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
        m.ready = false;
        m.started = Instant::now();
        m.last_seen = m.started;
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
            if sent < m.started {
                return; // from the instance before a restart
            }
            if sent > m.last_seen || !m.ready {
                m.last_seen = sent;
            }
            m.ready = true;
        }
    }

    /// Checks every member: exits, hangs and due restarts. `before_restart`
    /// runs before a member is started again (clean up its dead node, update
    /// its arguments). Returns an error when a member has used up its
    /// restarts: the group must stop.
    pub fn watch(&mut self, mut before_restart: impl FnMut(&mut Member)) -> anyhow::Result<()> {
        let now = Instant::now();
        for i in 0..self.members.len() {
            let mut lost: Option<(String, String)> = None;
            {
                let m = &mut self.members[i];
                if let Some(child) = m.child.as_mut() {
                    match child.try_wait() {
                        Ok(Some(status)) => lost = Some(("exited".into(), status.to_string())),
                        Ok(None) => {
                            let silent = now.duration_since(m.last_seen);
                            // Just after start-up a member may stall once
                            // (after a killed run, its first sends clear the
                            // dead ports iceoryx2 still lists): a longer
                            // deadline applies for the start-up grace.
                            let limit = if !m.ready {
                                self.policy.ready_timeout
                            } else if now.duration_since(m.started) < self.policy.startup_grace {
                                self.policy
                                    .heartbeat_deadline
                                    .max(self.policy.startup_grace)
                            } else {
                                self.policy.heartbeat_deadline
                            };
                            if silent > limit {
                                kill_group(child.id(), libc::SIGKILL);
                                let _ = child.wait();
                                lost = Some((
                                    "hung".into(),
                                    format!("silent for {} ms, killed", silent.as_millis()),
                                ));
                            }
                        }
                        Err(e) => lost = Some(("exited".into(), e.to_string())),
                    }
                }
            }
            if let Some((what, detail)) = lost {
                let name = self.members[i].name;
                self.members[i].child = None;
                self.event(name, &what, detail);
                let p = self.policy;
                let m = &mut self.members[i];
                while m
                    .restarts_at
                    .front()
                    .is_some_and(|t| now.duration_since(*t) > p.window)
                {
                    m.restarts_at.pop_front();
                }
                if m.restarts_at.len() as u32 >= p.max {
                    let msg = format!(
                        "{} failed {} times within {:.1} s; giving up",
                        m.name,
                        m.restarts_at.len() + 1,
                        p.window.as_secs_f64()
                    );
                    self.event(name, "gave-up", msg.clone());
                    anyhow::bail!(msg);
                }
                let k = m.restarts_at.len() as u32;
                let delay = p.first.saturating_mul(1 << k.min(16)).min(p.cap);
                m.restart_due = Some(now + delay);
            }
            let due = self.members[i].restart_due.is_some_and(|t| now >= t);
            if due {
                let m = &mut self.members[i];
                m.restart_due = None;
                m.restarts_at.push_back(now);
                m.restarts += 1;
                before_restart(m);
                self.spawn(i)?;
                let name = self.members[i].name;
                self.event(
                    name,
                    "restarted",
                    format!("restart {}", self.members[i].restarts),
                );
            }
        }
        Ok(())
    }

    /// Waits until member `i` has sent a heartbeat (`poll` drains them).
    pub fn wait_ready(&mut self, i: usize, mut poll: impl FnMut(&mut Self)) -> anyhow::Result<()> {
        let t = Instant::now();
        while !self.members[i].ready {
            poll(self);
            if let Some(c) = self.members[i].child.as_mut() {
                if let Ok(Some(status)) = c.try_wait() {
                    anyhow::bail!("{} exited during start-up: {status}", self.members[i].name);
                }
            }
            if t.elapsed() > self.policy.ready_timeout {
                anyhow::bail!(
                    "{} did not report ready within {:.1} s",
                    self.members[i].name,
                    self.policy.ready_timeout.as_secs_f64()
                );
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(())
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
