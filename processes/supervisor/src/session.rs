//! One run of the group, in four steps: [`Session::prepare`] (the
//! scenario, the maps, the start pose, the members' launch settings),
//! [`Session::start`] (the members in dependency order, each ready before
//! the next), [`Session::supervise`] (the loop: messages in, liveness,
//! faults, the scenario's goals) and [`Session::finish`] (stop, clean up,
//! the report). [`supervise`] runs them under the run lock.

use crate::faults::{Fault, FaultTracker};
use crate::goals::{GoalDriver, LearnDriver, Pass};
use crate::group::Group;
use crate::hosts::{Follower, Host, LinkEnds, LinkFault, LinkFaults};
use crate::launch::{Launch, LearnLaunch};
use crate::lock::{self, RunLock};
use crate::metrics::{DropTally, DroppedReport, Metrics};
use crate::policy::Policy;
use crate::report::{self, Outcome, RunReport};
use crate::scenario::Scenario;
use crate::setup::{ensure_maps, start_pose};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use vm_cell::MAX_JOINTS;
use vm_ipc::{IceoryxConfig, Ipc, Pub, Sub, Termination};
use vm_mapfile::MapFile;
use vm_msgs::{
    controller_state as cs, service, ControllerStatus, CycleReport, Dropped, Header, Heartbeat,
    RunId, SceneGoal, Sender, TrackerReport,
};
use vm_node::BadInput;
use vm_sim::Config;

/// What to run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The config file (handed to every process).
    pub config_path: PathBuf,
    /// Scenario name: one of the config's, `random`, or `idle`.
    pub scenario: String,
    /// Run this long; `None`: until the goal is reached (named scenarios).
    pub duration_s: Option<f64>,
    /// End the run after this long (`None`: 120 s, or for `learn` a time
    /// that follows from its targets, see [`RunOptions::run_timeout_s`]).
    pub timeout_s: Option<f64>,
    /// Give up on a goal after this long.
    pub goal_timeout_s: f64,
    /// Take a map file trained on another cell.
    pub allow_other_cell: bool,
    /// `maps` was named by the user (else it is the config's own file,
    /// retrained when stale).
    pub maps_given: bool,
    /// The map file (trained first if missing and not `bare`).
    pub maps: PathBuf,
    /// Where the process binaries are.
    pub bin_dir: PathBuf,
    /// iceoryx2 prefix of the run.
    pub ipc_prefix: String,
    /// iceoryx2 root path of the run.
    pub ipc_root: Option<String>,
    /// Every stage does no work (the bare hop chain).
    pub bare: bool,
    /// Seed of the random scenario's goals (and of training).
    pub seed: u64,
    /// Override of the config's cycle period, µs.
    pub period_us: Option<u64>,
    /// Override of the config's cycle CPU.
    pub cycle_cpu: Option<vm_config::CycleCpu>,
    /// Override of the config's idle polling.
    pub idle_poll: Option<bool>,
    /// Override of the config's rendering ahead.
    pub render_ahead: Option<bool>,
    /// Override of the config's heartbeat deadline, ms.
    pub heartbeat_deadline_ms: Option<u64>,
    /// Print progress.
    pub verbose: bool,
    /// Write the trajectory figures here.
    pub figures: Option<PathBuf>,
    /// The `learn` scenario: targets to learn from (0: the config's
    /// training.targets).
    pub learn_targets: usize,
    /// The `learn` scenario: start from the maps of `maps` instead of
    /// fresh ones.
    pub learn_from_maps: bool,
    /// The `learn` scenario: where the learned maps go.
    pub learn_save: PathBuf,
    /// Faults to inject.
    pub inject: Vec<Fault>,
    /// Record the run.
    pub record: Option<crate::record::RecordOptions>,
    /// The host this supervisor runs, when the group is on two
    /// (`--host`; `--split` runs the cell here and the control host as a
    /// child).
    pub host: Option<Host>,
    /// Run both hosts here (`--split`).
    pub split: bool,
    /// Under `--split`, the control host in a network namespace joined by
    /// a veth pair (`--netns`).
    pub netns: bool,
    /// The config's `[hosts]` (read for `--host` and `--split`).
    pub hosts: Option<vm_config::HostsConfig>,
    /// The run id, when another supervisor leads (`--run-id`).
    pub run_id: Option<RunId>,
    /// The bridge's endpoint instead of `[hosts]`'s (`--link-endpoint`).
    pub link_endpoint: Option<String>,
    /// Faults on the link between the hosts.
    pub link_faults: Vec<LinkFault>,
}

impl RunOptions {
    /// Checks the two-host options against each other (before anything
    /// is trained or started).
    pub fn check_hosts(&self) -> Result<(), BadInput> {
        let host = self.host_role();
        let bad = |e: &str| Err(BadInput(e.into()));
        if host == Some(Host::Control) && self.run_id.is_none() {
            return bad("--host control needs --run-id: the one the cell's supervisor printed");
        }
        if host != Some(Host::Control) && self.run_id.is_some() {
            return bad("--run-id is for --host control (the cell draws the run's id)");
        }
        if !self.link_faults.is_empty() && host != Some(Host::Cell) {
            return bad(
                "link faults (cut:link, delay:link) need two hosts: --split or --host cell",
            );
        }
        // Each fault goes to the supervisor of the member's host: under
        // --split the control host's are handed to it.
        let names: Vec<&str> = match (&self.hosts, host) {
            (Some(h), Some(Host::Control)) => crate::hosts::members(host, h),
            (Some(h), Some(Host::Cell)) if self.split => {
                let mut m = crate::hosts::members(host, h);
                m.extend(crate::hosts::members(Some(Host::Control), h));
                m
            }
            (Some(h), _) => crate::hosts::members(host, h),
            (None, _) => crate::group::MEMBERS.to_vec(),
        }
        .into_iter()
        .map(|m| m.0)
        .chain(["recorder"])
        .collect();
        if let Some(f) = self
            .inject
            .iter()
            .find(|f| !names.contains(&f.process.as_str()))
        {
            let e = format!(
                "--inject {}: {} does not run here; this supervisor runs {}",
                f.spec(),
                f.process,
                names.join(", ")
            );
            return Err(BadInput(e));
        }
        Ok(())
    }

    /// Under `--split`: the faults on the control host's members (the rest
    /// are the cell's).
    fn split_faults(&self) -> (Vec<Fault>, Vec<Fault>) {
        let control: Vec<&str> = match (&self.hosts, self.split) {
            (Some(h), true) => h.control.iter().map(String::as_str).collect(),
            _ => vec![],
        };
        self.inject
            .iter()
            .cloned()
            .partition(|f| !control.contains(&f.process.as_str()))
    }

    /// The host this supervisor runs (`--split`: the cell).
    pub fn host_role(&self) -> Option<Host> {
        match self.split {
            true => Some(Host::Cell),
            false => self.host,
        }
    }

    /// The bridge's endpoint on `host`: `--link-endpoint`, else for
    /// `--split` TCP over the veth pair of `netns` (`--netns`) or a Unix
    /// socket in the run's directory, else `[hosts]`'s.
    pub fn endpoint(
        &self,
        host: Host,
        hosts: &vm_config::HostsConfig,
        netns: Option<&crate::hosts::Netns>,
    ) -> String {
        if let Some(e) = &self.link_endpoint {
            return e.clone();
        }
        if let (true, Some(n)) = (self.split, netns) {
            return format!("tcp/{}:7447", n.cell_ip);
        }
        match (self.split, host) {
            (true, _) => format!(
                "unixsock-stream/{}",
                iox2_dir(&self.ipc_prefix).join("link.sock").display()
            ),
            (false, Host::Cell) => hosts.listen.clone(),
            (false, Host::Control) => hosts.connect.clone(),
        }
    }

    /// The control host's iceoryx2 prefix under `--split`.
    pub fn follower_prefix(&self) -> String {
        format!("{}ctl_", self.ipc_prefix)
    }

    /// The control host's supervisor's arguments under `--split`.
    pub fn follower_args(&self, run: RunId, timeout_s: f64, endpoint: &str) -> Vec<String> {
        let mut a: Vec<String> = [
            "run",
            "--host",
            "control",
            "--run-id",
            &run.to_string(),
            "--config",
            &self.config_path.display().to_string(),
            "--scenario",
            &self.scenario,
            "--seed",
            &self.seed.to_string(),
            "--maps",
            &self.maps.display().to_string(),
            "--bin-dir",
            &self.bin_dir.display().to_string(),
            "--ipc-prefix",
            &self.follower_prefix(),
            "--link-endpoint",
            endpoint,
            "--timeout-s",
            &format!("{}", timeout_s + 60.0),
            "--no-figures",
            "--quiet",
        ]
        .map(String::from)
        .to_vec();
        if let Some(r) = &self.ipc_root {
            a.extend([
                "--ipc-root".into(),
                format!("{}/ctl", r.trim_end_matches('/')),
            ]);
        }
        if let Some(d) = self.duration_s {
            a.extend(["--duration-s".into(), d.to_string()]);
        }
        if let Some(p) = self.period_us {
            a.extend(["--period-us".into(), p.to_string()]);
        }
        if let Some(d) = self.heartbeat_deadline_ms {
            a.extend(["--heartbeat-deadline-ms".into(), d.to_string()]);
        }
        if let Some(p) = self.idle_poll {
            a.extend(["--idle-poll".into(), p.to_string()]);
        }
        if let Some(r) = self.render_ahead {
            a.extend(["--render-ahead".into(), r.to_string()]);
        }
        for f in self.split_faults().1 {
            a.extend(["--inject".into(), f.spec()]);
        }
        for (flag, on) in [
            ("--allow-other-cell", self.allow_other_cell),
            ("--bare", self.bare),
        ] {
            if on {
                a.push(flag.into());
            }
        }
        a
    }

    /// How the map file is taken.
    pub fn maps_policy(&self) -> crate::setup::MapsPolicy {
        use crate::setup::MapsPolicy as P;
        match (self.allow_other_cell, self.maps_given) {
            (true, _) => P::AnyCell,
            (false, true) => P::Given,
            (false, false) => P::Own,
        }
    }

    /// The run's time limit, s: `--timeout-s`, else 120 s, else for
    /// `learn` 30 s plus 50 ms per target at a 1 ms period (learning
    /// measured about 13 ms per target there).
    pub fn run_timeout_s(&self, learning: bool, targets: usize, period_us: u64) -> f64 {
        match (self.timeout_s, learning) {
            (Some(t), _) => t,
            (None, false) => 120.0,
            (None, true) => 30.0 + 0.05 * targets as f64 * period_us as f64 / 1000.0,
        }
    }
}

/// Runs the group through a scenario and returns its report. The group is
/// stopped on return, whatever happened. Another group on the same prefix
/// is bad input: nothing is started then.
pub fn supervise(cfg: Config, opts: &RunOptions, term: &Termination) -> anyhow::Result<RunReport> {
    opts.check_hosts()?;
    // Before anything starts (training included): one group per prefix.
    let _lock = RunLock::acquire(&opts.ipc_prefix, &lock::describe_run(&opts.scenario)).map_err(
        |e| match e {
            lock::LockError::Busy { .. } => anyhow::Error::new(BadInput(e.to_string())),
            lock::LockError::Io { .. } => anyhow::Error::new(e),
        },
    )?;
    let cpus = vm_ipc::cpus_allowed(0)?;
    let mut s = Session::prepare(cfg, opts)?;
    let t0 = Instant::now();
    let result = s
        .start_follower(&cpus)
        .and_then(|()| s.start())
        .and_then(|()| s.supervise(term));
    s.finish(result, t0.elapsed().as_secs_f64())
}

/// The messages the supervisor reads, and what it has learned from them.
struct Inbox {
    cycle_reports: Sub<CycleReport>,
    tracker_reports: Sub<TrackerReport>,
    heartbeats: Sub<Heartbeat>,
    statuses: Sub<ControllerStatus>,
    run: RunId,
    prefix: String,
    /// The controller's latest status.
    status: ControllerStatus,
    /// What each member dropped (in the group's order), then the supervisor.
    dropped: Vec<DropTally>,
    own: Dropped,
}

impl Inbox {
    fn open(ipc: &Ipc, run: RunId, prefix: &str, members: usize) -> anyhow::Result<Self> {
        Ok(Self {
            cycle_reports: ipc.subscriber(service::CYCLE_REPORT)?,
            tracker_reports: ipc.subscriber(service::TRACKER_REPORT)?,
            heartbeats: ipc.subscriber(service::HEARTBEAT)?,
            statuses: ipc.subscriber(service::CONTROLLER_STATUS)?,
            run,
            prefix: prefix.to_string(),
            status: ControllerStatus::idle(run, cs::IDLE, 0),
            dropped: vec![DropTally::default(); members + 1],
            own: Dropped::default(),
        })
    }

    /// Takes everything that came: heartbeats into the process table, the
    /// controller's status, cycle and tracker reports into the metrics.
    /// Only this run's messages from their expected senders, and valid;
    /// the rest is counted.
    fn drain(&mut self, group: &mut Group, metrics: &mut Metrics, link: &mut Option<LinkFaults>) {
        let before = self.own;
        while let Ok(Some(sample)) = self.heartbeats.receive() {
            let h = *sample.payload();
            let sender = match h.header.origin(self.run) {
                Ok(s) => s,
                Err(why) => {
                    self.own.foreign(why);
                    continue;
                }
            };
            let Some(i) = group.index_of(sender as u32) else {
                self.own.wrong_sender = self.own.wrong_sender.saturating_add(1);
                continue;
            };
            if h.validate().is_err() {
                self.own.invalid();
                continue;
            }
            group.heartbeat(i, h.header.stamp_ns);
            if self.dropped[i].update(group.members[i].restarts, h.dropped) {
                tracing::warn!(
                    "{}: drops messages not meant for it ({:?}); is another group or a stray publisher on prefix {:?}?",
                    group.members[i].name,
                    h.dropped,
                    self.prefix
                );
            }
        }
        while let Ok(Some(s)) = self.statuses.receive() {
            match s.header.check_origin(self.run, Sender::Controller) {
                Ok(()) if s.validate().is_ok() => {
                    self.status = *s;
                    metrics.status(&s);
                }
                Ok(()) => self.own.invalid(),
                Err(why) => self.own.foreign(why),
            }
        }
        while let Ok(Some(r)) = self.cycle_reports.receive() {
            match r.header.check_origin(self.run, Sender::Servo) {
                Ok(()) if r.validate().is_ok() => {
                    metrics.cycle(&r);
                    if let Some(l) = link.as_mut() {
                        let late = r.late_command_age > 0;
                        l.cycle(r.header.stamp_ns, r.missed != 0, r.tick_late_ns, late);
                    }
                }
                Ok(()) => self.own.invalid(),
                Err(why) => self.own.foreign(why),
            }
        }
        while let Ok(Some(r)) = self.tracker_reports.receive() {
            match r.header.check_origin(self.run, Sender::Tracker) {
                Ok(()) if r.validate().is_ok() => metrics.tracker(&r),
                Ok(()) => self.own.invalid(),
                Err(why) => self.own.foreign(why),
            }
        }
        let own = self.dropped.len() - 1;
        if self.own != before && self.dropped[own].update(0, self.own) {
            tracing::warn!(
                "supervisor: drops messages not meant for this run on prefix {:?} ({:?})",
                self.prefix,
                self.own
            );
        }
    }

    /// What each member and the supervisor dropped, for the report.
    fn dropped_report(&self, group: &Group) -> BTreeMap<String, DroppedReport> {
        group
            .members
            .iter()
            .map(|m| m.name)
            .chain(["supervisor"])
            .zip(self.dropped.iter())
            .map(|(name, t)| (name.to_string(), t.total().into()))
            .collect()
    }
}

/// One run of the group.
pub struct Session<'a> {
    cfg: Config,
    opts: &'a RunOptions,
    scenario: Scenario,
    run_id: RunId,
    ipc_config: IceoryxConfig,
    node: Ipc,
    inbox: Inbox,
    goal_pub: Pub<SceneGoal>,
    group: Group,
    metrics: Metrics,
    goals: GoalDriver,
    learn: Option<LearnDriver>,
    faults: FaultTracker,
    dead_nodes: usize,
    realtime: bool,
    cycle_cpu: Option<usize>,
    members_on_cycle_cpu: usize,
    /// The PM QoS request that keeps idle CPUs polling, held for the run.
    idle_poll: Option<std::fs::File>,
    progress: u64,
    timeout_s: f64,
    /// The recorder, while it runs (`--record`).
    recorder: Option<crate::record::Recorder>,
    /// When to kill the recorder (`--inject kill:recorder@…`), s.
    kill_recorder_at_s: Option<f64>,
    /// What the recorder kept, once it has stopped.
    recording: Option<crate::record::RecordingReport>,
    /// The live status line.
    status_line: crate::status::StatusLine,
    /// The first goal, for the figures' planned route.
    first_goal: Option<vm_world::Vec3>,
    /// The camera one-map routes are planned in.
    plan_camera: Option<usize>,
    /// The link's faults (the cell host of two).
    link: Option<LinkFaults>,
    /// The bridge's stats file (on two hosts).
    bridge_stats: Option<PathBuf>,
    /// The control host's supervisor (`--split`).
    follower: Option<Follower>,
    /// Its network namespace and the veth pair to it (`--split`, where
    /// this machine allows; dropped last).
    netns: Option<crate::hosts::Netns>,
    /// The bridges' endpoint (on two hosts).
    link_endpoint: String,
}

/// The environment every member gets: the run's prefix, root, run id and
/// period override. Fixed for the run, so a restarted member keeps it.
fn member_env(opts: &RunOptions, run_id: RunId) -> Vec<(String, String)> {
    let mut env = vec![
        (vm_ipc::ENV_PREFIX.to_string(), opts.ipc_prefix.clone()),
        (vm_ipc::ENV_RUN_ID.to_string(), run_id.to_string()),
    ];
    if let Some(r) = &opts.ipc_root {
        env.push((vm_ipc::ENV_ROOT.to_string(), r.clone()));
    }
    if let Some(p) = opts.period_us {
        env.push((vm_ipc::ENV_PERIOD_US.to_string(), p.to_string()));
    }
    if let Some(r) = opts.render_ahead {
        env.push((vm_ipc::ENV_RENDER_AHEAD.to_string(), r.to_string()));
    }
    let file = iox2_dir(&opts.ipc_prefix).join("config/iceoryx2.toml");
    env.push((
        vm_ipc::ENV_IOX2_CONFIG.to_string(),
        file.display().to_string(),
    ));
    env
}

/// The CPU's model name (for the plots' titles).
fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines().find_map(|l| {
                l.strip_prefix("model name")
                    .map(|r| r.trim_start_matches([' ', '\t', ':']).to_string())
            })
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// Where the run's iceoryx2 config file goes: `<this>/config/iceoryx2.toml`,
/// which `iox2` reads when started in `<this>`.
pub fn iox2_dir(prefix: &str) -> PathBuf {
    std::env::temp_dir().join("vm-iox2").join(prefix)
}

/// Puts the supervisor itself under `SCHED_FIFO`, one below the members,
/// where allowed; whether the members may run real-time.
fn enter_realtime(g: &vm_config::GroupConfig, verbose: bool) -> bool {
    let prio = g.realtime_priority as i32;
    let allowed = prio > 0 && vm_ipc::realtime_allowed(prio);
    if prio > 0 && !allowed && verbose {
        vm_node::errln!(
            "note: SCHED_FIFO priority {prio} is not allowed here; the members run with normal scheduling"
        );
    }
    if allowed {
        // Below the members, above everything else: a loaded machine must
        // not hold up the watch. Reset on fork: the members start under
        // normal scheduling and switch to real-time themselves once their
        // set-up is done.
        let p = libc::sched_param {
            sched_priority: (prio - 1).max(1),
        };
        // SAFETY: plain syscall on the calling thread.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO | libc::SCHED_RESET_ON_FORK, &p) };
    }
    allowed
}

/// The CPU the members' cycle threads share, if any (see
/// `group.cycle_cpu`). A CPU this process may not use is bad input.
fn cycle_cpu(choice: vm_config::CycleCpu) -> anyhow::Result<Option<usize>> {
    use vm_config::CycleCpu;
    let allowed = vm_ipc::cpus_allowed(0)?;
    Ok(match choice {
        CycleCpu::Off => None,
        CycleCpu::Auto => allowed.last().copied().filter(|_| allowed.len() >= 2),
        CycleCpu::Cpu(c) if allowed.contains(&c) => Some(c),
        CycleCpu::Cpu(c) => {
            let list: Vec<String> = allowed.iter().map(|c| c.to_string()).collect();
            let e = format!(
                "group.cycle_cpu = {c}: this process may run on CPU(s) {} only",
                list.join(", ")
            );
            return Err(BadInput(e).into());
        }
    })
}

/// Asks the kernel to keep idle CPUs polling instead of sleeping: a CPU
/// latency request of 0 µs, which holds while the returned file stays open
/// (and goes with this process, however it ends). `None` where it may not
/// (not root), with a note when `verbose`.
fn hold_idle_poll(verbose: bool) -> Option<std::fs::File> {
    use std::io::Write;
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
        .and_then(|mut f| f.write_all(&0i32.to_ne_bytes()).map(|()| f));
    match f {
        Ok(f) => Some(f),
        Err(e) => {
            if verbose {
                vm_node::errln!("note: idle CPUs sleep during the run (/dev/cpu_dma_latency: {e})");
            }
            None
        }
    }
}

/// Moves the supervisor off the cycle CPU onto the others it may use (the
/// members start there, so their set-up stays off it too).
fn leave_cycle_cpu(cpu: usize) -> anyhow::Result<()> {
    let rest: Vec<usize> = vm_ipc::cpus_allowed(0)?
        .into_iter()
        .filter(|&a| a != cpu)
        .collect();
    if !rest.is_empty() {
        vm_ipc::pin_to(&rest)?;
    }
    Ok(())
}

impl<'a> Session<'a> {
    /// Everything before the first member starts: the scenario and its
    /// goals, the maps (trained if missing), the start pose, the ports.
    pub fn prepare(mut cfg: Config, opts: &'a RunOptions) -> anyhow::Result<Self> {
        if let Some(p) = opts.period_us {
            if !(100..=100_000).contains(&p) {
                return Err(BadInput(format!("--period-us {p}: must be in [100, 100000]")).into());
            }
            cfg.group.period_us = p;
        }
        if let Some(r) = opts.render_ahead {
            cfg.group.render_ahead = r;
        }
        if let Some(d) = opts.heartbeat_deadline_ms {
            if !(5..=60_000).contains(&d) {
                let e = format!("--heartbeat-deadline-ms {d}: must be in [5, 60000]");
                return Err(BadInput(e).into());
            }
            cfg.group.heartbeat_deadline_ms = d;
        }
        let scenario = Scenario::resolve(&opts.scenario, &cfg)?;
        let cycle_cpu = cycle_cpu(opts.cycle_cpu.unwrap_or(cfg.group.cycle_cpu))?;
        let learning = scenario.is_learning();
        let host = opts.host_role();
        if host.is_some() && learning {
            let e = "learning runs on one host: --host and --split take route scenarios";
            return Err(BadInput(e.into()).into());
        }
        if host.is_some() && opts.hosts.is_none() {
            anyhow::bail!("--host and --split need the config's [hosts]");
        }
        let learn_targets = match opts.learn_targets {
            0 => cfg.training.targets,
            k => k,
        };
        let random_goals = crate::scenario::random_goals(opts.duration_s);
        let plan = scenario.plan(&cfg, opts.seed, learn_targets, random_goals)?;
        let n = cfg.arm.joints.len();
        let mut start_rad = [0.0; MAX_JOINTS];
        if !opts.bare && (!learning || opts.learn_from_maps) {
            let file = ensure_maps(
                &cfg,
                &opts.maps,
                opts.seed,
                opts.verbose,
                opts.maps_policy(),
            )?;
            if let Some(s) = plan.start_m {
                start_rad = start_pose(&cfg, &file, s)?;
            }
        }
        let run_id = opts.run_id.unwrap_or_else(vm_ipc::draw_run_id);
        let ipc_config = vm_ipc::run_config(&opts.ipc_prefix, opts.ipc_root.as_deref())?;
        // The run's iceoryx2 config as a file: iceoryx2's tools read it, and
        // every member loads it (so iceoryx2 no longer warns it has none).
        let iox2_dir = iox2_dir(&opts.ipc_prefix);
        let iox2_file =
            vm_ipc::write_config_file(&iox2_dir, &opts.ipc_prefix, opts.ipc_root.as_deref())
                .map_err(|e| anyhow::anyhow!("writing {}: {e}", iox2_dir.display()))?;
        std::env::set_var(vm_ipc::ENV_IOX2_CONFIG, &iox2_file);
        vm_ipc::load_config_file();
        let cleaned = vm_ipc::cleanup_dead_nodes(&ipc_config);
        if cleaned > 0 {
            tracing::info!("removed the resources of {cleaned} dead node(s) of an earlier run");
        }
        let link_control = iox2_dir.join("link.control");
        let bridge_stats = iox2_dir.join("bridge.json");
        // --split --netns: the control host in a network namespace where
        // this machine allows it (root, `ip`), else on a Unix socket here.
        let netns = match (opts.split && opts.netns, opts.link_endpoint.is_some()) {
            (true, false) => match crate::hosts::Netns::create(std::process::id()) {
                Ok(n) => Some(n),
                Err(e) => {
                    if opts.verbose {
                        vm_node::errln!("note: no network namespace for the control host ({e}); its link is a Unix socket");
                    }
                    tracing::info!("no network namespace for the control host: {e}");
                    None
                }
            },
            _ => None,
        };
        let mut link_endpoint = String::new();
        let bridge = match (host, &opts.hosts) {
            (Some(h), Some(hosts)) => {
                crate::hosts::LinkState::Up
                    .write(&link_control)
                    .map_err(|e| anyhow::anyhow!("writing {}: {e}", link_control.display()))?;
                link_endpoint = opts.endpoint(h, hosts, netns.as_ref());
                let ends = LinkEnds {
                    endpoint: link_endpoint.clone(),
                    scout: hosts.scout,
                };
                crate::hosts::bridge_args(h, &ends, &link_control, &bridge_stats)
            }
            _ => vec![],
        };
        let launch = Launch {
            config: opts.config_path.display().to_string(),
            maps: opts.maps.display().to_string(),
            start_rad: start_rad[..n].to_vec(),
            bare: opts.bare,
            plan_camera: plan.plan_camera,
            allow_other_cell: opts.allow_other_cell,
            command_max_age_us: match (host, &opts.hosts) {
                (Some(Host::Cell), Some(h)) => h.command_max_age_us,
                _ => 0,
            },
            views: host == Some(Host::Control),
            bridge,
            learn: learning.then(|| LearnLaunch {
                targets: learn_targets,
                save: opts.learn_save.display().to_string(),
                seed: opts.seed,
                from_maps: opts.learn_from_maps,
                servo_max_velocity_degps: cfg.group.learn_servo_max_velocity_radps.to_degrees(),
            }),
        };
        let realtime = enter_realtime(&cfg.group, opts.verbose);
        let idle_poll = opts
            .idle_poll
            .unwrap_or(cfg.group.idle_poll)
            .then(|| hold_idle_poll(opts.verbose))
            .flatten();
        let mut env = member_env(opts, run_id);
        if let Some(c) = cycle_cpu {
            leave_cycle_cpu(c)?;
            env.push((vm_ipc::ENV_CYCLE_CPU.to_string(), c.to_string()));
        }
        let node = Ipc::with_config("supervisor", &ipc_config)?;
        let names = match (&opts.hosts, host) {
            (Some(h), Some(_)) => crate::hosts::members(host, h),
            _ => crate::group::MEMBERS.to_vec(),
        };
        let inbox = Inbox::open(&node, run_id, &opts.ipc_prefix, names.len())?;
        let goal_pub = node.publisher::<SceneGoal>(service::SCENE_GOAL)?;
        let policy = Policy::from_config(&cfg.group);
        let mut group = Group::new(&opts.bin_dir, &names, launch, env, policy)?;
        if let Some(c) = cycle_cpu {
            // One above the members, so that a member that hangs at its
            // own priority does not hold the probe too.
            let prio = if realtime {
                cfg.group.realtime_priority as i32 + 1
            } else {
                0
            };
            group.probe_cycle_cpu(c, prio.min(99))?;
        }
        let first_goal = (!learning).then(|| plan.goals.first().copied()).flatten();
        let plan_camera = plan.plan_camera;
        let (goals, learn) = match learning {
            true => (
                GoalDriver::new(vec![], false, Duration::MAX),
                Some(LearnDriver::new(plan.goals)),
            ),
            false => {
                let timeout = Duration::from_secs_f64(opts.goal_timeout_s);
                let seen = crate::setup::seen_whole_by_a_map(&cfg, &plan.goals);
                let d = GoalDriver::new(plan.goals, opts.duration_s.is_none(), timeout)
                    .with_visibility(seen);
                (d, None)
            }
        };
        let timeout_s = opts.run_timeout_s(learning, learn_targets, cfg.group.period_us);

        let (on_recorder, on_members): (Vec<Fault>, Vec<Fault>) = opts
            .split_faults()
            .0
            .into_iter()
            .partition(|f| f.process == "recorder");
        let kill_recorder_at_s = match on_recorder.as_slice() {
            [] => None,
            [f] if opts.record.is_some() && f.action == crate::FaultAction::Kill && !f.moving => {
                Some(f.at_s)
            }
            _ => {
                let e = "--inject on the recorder: one kill:recorder@SECONDS, with --record";
                return Err(BadInput(e.into()).into());
            }
        };
        let faults = FaultTracker::new(&on_members, cfg.som.map_cameras);
        let status_line = crate::status::StatusLine::new(&cfg.group, opts.verbose);
        Ok(Self {
            cfg,
            opts,
            scenario,
            run_id,
            ipc_config,
            node,
            inbox,
            goal_pub,
            group,
            metrics: Metrics::new(),
            goals,
            learn,
            faults,
            dead_nodes: cleaned,
            realtime,
            cycle_cpu,
            members_on_cycle_cpu: 0,
            idle_poll,
            progress: 0,
            timeout_s,
            recorder: None,
            kill_recorder_at_s,
            recording: None,
            status_line,
            first_goal,
            plan_camera,
            link: (host == Some(Host::Cell))
                .then(|| LinkFaults::new(&opts.link_faults, link_control)),
            bridge_stats: host.map(|_| bridge_stats),
            follower: None,
            netns,
            link_endpoint,
        })
    }

    /// `--split`: starts the control host's supervisor, on the CPUs this
    /// process had before it left the cycle CPU (`cpus`).
    fn start_follower(&mut self, cpus: &[usize]) -> anyhow::Result<()> {
        if !self.opts.split {
            return Ok(());
        }
        let args = self
            .opts
            .follower_args(self.run_id, self.timeout_s, &self.link_endpoint);
        let report = iox2_dir(&self.opts.ipc_prefix).join("control-report.json");
        if self.opts.verbose {
            vm_node::errln!(
                "split: the control host's supervisor runs as prefix {}",
                self.opts.follower_prefix()
            );
        }
        if let (true, Some(n)) = (self.opts.verbose, &self.netns) {
            vm_node::errln!(
                "split: the control host in network namespace {} ({} ↔ {})",
                n.name,
                n.cell_ip,
                n.control_ip
            );
        }
        self.follower = Some(Follower::start(&args, report, cpus, self.netns.as_ref())?);
        Ok(())
    }

    /// Starts the recorder (`--record`) and waits until its subscribers are
    /// open (it writes its stats file then), so that it has the run from
    /// the first tick: a replay needs the tracker's and the controller's
    /// inputs from their start.
    fn start_recorder(&mut self) -> anyhow::Result<()> {
        let Some(rec) = &self.opts.record else {
            return Ok(());
        };
        let l = &self.group.launch;
        let mut meta = vec![
            ("scenario".to_string(), self.opts.scenario.clone()),
            ("seed".to_string(), self.opts.seed.to_string()),
            (
                "allow_other_cell".to_string(),
                l.allow_other_cell.to_string(),
            ),
            ("bare".to_string(), l.bare.to_string()),
            ("learn".to_string(), l.learn.is_some().to_string()),
        ];
        if let Some(c) = l.plan_camera {
            meta.push(("plan_camera".to_string(), (c + 1).to_string()));
        }
        let maps = (!self.opts.bare).then_some(self.opts.maps.as_path());
        let r = crate::record::Recorder::start(
            &self.opts.bin_dir,
            &member_env(self.opts, self.run_id),
            &self.opts.config_path,
            maps,
            rec,
            &meta,
            self.kill_recorder_at_s,
        )?;
        let since = Instant::now();
        let timeout = Duration::from_secs_f64(self.cfg.group.ready_timeout_s);
        self.recorder = Some(r);
        while !self.recorder.as_ref().is_some_and(|r| r.ready()) {
            if let Some(r) = self.recorder.as_mut() {
                r.watch();
                if let Some(died) = r.died() {
                    anyhow::bail!("the recorder exited before it was ready ({died})");
                }
            }
            if since.elapsed() > timeout {
                anyhow::bail!(
                    "the recorder was not ready within {:.1} s",
                    timeout.as_secs_f64()
                );
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        if self.opts.verbose {
            vm_node::errln!("recording to {}", rec.out.display());
        }
        Ok(())
    }

    /// Starts the recorder if asked, then the members in dependency order,
    /// each ready before the next.
    pub fn start(&mut self) -> anyhow::Result<()> {
        self.start_recorder()?;
        for i in 0..self.group.members.len() {
            self.group.spawn(i)?;
            let since = Instant::now();
            loop {
                self.inbox
                    .drain(&mut self.group, &mut self.metrics, &mut self.link);
                if self.group.check_ready(i, since)? {
                    break;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        if self.opts.host_role() == Some(Host::Cell) {
            self.await_controller()?;
        }
        // Each member moved onto the cycle CPU before it reported ready.
        self.members_on_cycle_cpu = (0..self.group.members.len())
            .filter_map(|i| self.group.pid(i))
            .filter(|&pid| {
                self.cycle_cpu.is_some()
                    && vm_ipc::cpus_allowed(pid as libc::pid_t).ok()
                        == self.cycle_cpu.map(|c| vec![c])
            })
            .count();
        if let Some(r) = self.recorder.as_mut() {
            r.group_up();
        }
        self.status_line.start(Instant::now());
        if self.opts.verbose {
            let on = self
                .cycle_cpu
                .map_or(String::new(), |c| format!("; cycles on CPU {c}"));
            vm_node::errln!(
                "group up in {:.2} s: {}{on}",
                self.group.elapsed_s(),
                self.group
                    .members
                    .iter()
                    .map(|m| m.name)
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            vm_node::errln!(
                "iceoryx2's tools see this run from {}: cd there, then `iox2 node list` or `iox2 service list`",
                iox2_dir(&self.opts.ipc_prefix).display()
            );
        }
        Ok(())
    }

    /// The cell of two hosts: waits until the controller on the other host
    /// answers (its status comes over the link), so that the scenario's
    /// clock starts with the loop closed. The members are watched meanwhile.
    fn await_controller(&mut self) -> anyhow::Result<()> {
        let since = Instant::now();
        let timeout = Duration::from_secs_f64(self.cfg.group.ready_timeout_s + 20.0);
        if self.opts.verbose {
            vm_node::errln!(
                "run {}: waiting for the controller on the other host (start it with --host control --run-id {})",
                self.run_id, self.run_id
            );
        }
        while self.inbox.status.header.stamp_ns == 0 {
            self.inbox
                .drain(&mut self.group, &mut self.metrics, &mut self.link);
            self.group.watch(|_, _| {})?;
            if let Some(f) = self.follower.as_mut() {
                if let Some(st) = f.exited() {
                    anyhow::bail!("the control host's supervisor exited ({st}) before its controller answered");
                }
            }
            if since.elapsed() > timeout {
                anyhow::bail!(
                    "no status from the controller over the link within {:.0} s (is the control host's supervisor running, with run id {}?)",
                    timeout.as_secs_f64(),
                    self.run_id
                );
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        tracing::info!(
            "the controller on the other host answered {:.2} s after the cell was up",
            since.elapsed().as_secs_f64()
        );
        Ok(())
    }

    /// The loop until the scenario ends, its time is up, a signal comes or
    /// the group fails; returns why it ended.
    pub fn supervise(&mut self, term: &Termination) -> anyhow::Result<String> {
        let t_run = Instant::now();
        let mut last_node_check = Instant::now();
        let n = self.cfg.arm.joints.len();
        let role = self.opts.host_role();
        loop {
            self.inbox
                .drain(&mut self.group, &mut self.metrics, &mut self.link);
            let pose = self.metrics.last_joint_rad;
            let ipc_config = &self.ipc_config;
            self.group.watch(|who, launch| {
                vm_ipc::cleanup_dead_nodes(ipc_config);
                // A restarted servo comes back where the arm was.
                if let (Sender::Servo, Some(p)) = (who, pose) {
                    launch.start_rad = p[..n].to_vec();
                }
            })?;
            if term.requested() {
                let sig = term.signal().unwrap_or("a signal");
                return Ok(format!("stopped by signal ({sig})"));
            }
            if let Some(r) = self.recorder.as_mut() {
                r.watch();
            }
            let restarts = self.group.members.iter().map(|m| m.restarts).sum();
            self.status_line.tick(
                Instant::now(),
                &mut self.metrics.window,
                &self.inbox.status,
                restarts,
            );
            let since = t_run.elapsed().as_secs_f64();
            let following = self.inbox.status.state == cs::FOLLOWING;
            self.faults
                .step(since, following, &mut self.group, &mut self.metrics);
            let elapsed = self.group.elapsed_s();
            if let Some(l) = self.link.as_mut() {
                l.step(
                    since,
                    following,
                    self.metrics.collisions,
                    elapsed,
                    self.netns.as_ref(),
                );
            }
            if let Some(f) = self.follower.as_mut() {
                if let Some(st) = f.exited() {
                    anyhow::bail!("the control host's supervisor exited ({st})");
                }
            }
            // The control host follows the cell: it ends when stopped, or
            // at its time limit, never on the scenario's clock.
            if role == Some(Host::Control) {
                if since >= self.timeout_s {
                    return Ok(format!("timeout after {:.0} s", self.timeout_s));
                }
                std::thread::sleep(Duration::from_millis(2));
                continue;
            }
            // A node whose process is gone leaves its shared memory behind.
            if last_node_check.elapsed() > Duration::from_millis(250) {
                self.dead_nodes += vm_ipc::cleanup_dead_nodes(&self.ipc_config);
                last_node_check = Instant::now();
            }
            match self.opts.duration_s {
                Some(d) if since >= d => return Ok("duration elapsed".into()),
                None if since >= self.timeout_s => {
                    return Ok(format!("timeout after {:.0} s", self.timeout_s))
                }
                _ => {}
            }
            let now = Instant::now();
            let pass = match &mut self.learn {
                Some(l) => l.step(now, &self.inbox.status)?,
                None => {
                    self.goals.collisions = self.metrics.collisions;
                    self.goals.step(now, &self.inbox.status)
                }
            };
            if let Some(why) = self.carry_out(pass, since) {
                return Ok(why);
            }
            let nap = if self.learn.is_some() { 500 } else { 2_000 };
            std::thread::sleep(Duration::from_micros(nap));
        }
    }

    /// Sends the goal the pass asks for and says what happened.
    fn carry_out(&mut self, pass: Pass, since: f64) -> Option<String> {
        if let Some(g) = pass.show {
            let goal = SceneGoal {
                header: Header::new(self.run_id, Sender::Supervisor, g.id, vm_ipc::now_ns()),
                goal_m: [g.goal_m.x, g.goal_m.y, g.goal_m.z],
                goal_id: g.id,
            };
            vm_ipc::send(&self.goal_pub, goal);
            if let Some(l) = self.learn.as_ref().filter(|_| self.opts.verbose) {
                if g.id != self.progress && g.id.is_multiple_of(1000) {
                    vm_node::errln!("learning: target {} of {} at {since:.0} s", g.id, l.len());
                }
            }
            self.progress = g.id;
        }
        if let (Some((id, err)), true) = (pass.reached, self.opts.verbose) {
            vm_node::errln!("goal {id} reached at {since:.2} s (image error {err:.3} px)");
        }
        if let Some(r) = &pass.given_up {
            let (what, why) = (r.outcome_phrase(), r.reason.unwrap_or("?"));
            tracing::info!("goal {} {what} after {:.2} s: {why}", r.id, r.for_s);
            if self.opts.verbose {
                vm_node::errln!("goal {} {what} at {since:.2} s: {why}", r.id);
            }
        }
        pass.ended
    }

    /// Stops the group, cleans up the run's shared memory and builds the
    /// report (a failure gets one too, with `ended = failed`).
    pub fn finish(
        mut self,
        result: anyhow::Result<String>,
        wall_s: f64,
    ) -> anyhow::Result<RunReport> {
        // The recorder first, so that it has the run to its last cycle and
        // closes its file before the members go.
        if let Some(r) = self.recorder.take() {
            self.recording = Some(r.stop(Duration::from_secs(10)));
        }
        self.group.stop();
        let control_host = self.follower.take().map(|f| {
            let grace =
                Duration::from_millis(self.cfg.group.stop_grace_ms) * 4 + Duration::from_secs(5);
            f.stop(grace)
        });
        std::thread::sleep(Duration::from_millis(5));
        self.inbox
            .drain(&mut self.group, &mut self.metrics, &mut self.link);
        let bridge = self
            .bridge_stats
            .as_ref()
            .and_then(|p| std::fs::read_to_string(p).ok())
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
        self.status_line
            .finish(Instant::now(), &mut self.metrics.window);
        let restarts = self
            .group
            .members
            .iter()
            .map(|m| (m.name.to_string(), m.restarts))
            .collect();
        let heartbeat_gap_ms = self
            .group
            .members
            .iter()
            .map(|m| (m.name.to_string(), m.live.max_gap().as_secs_f64() * 1e3))
            .collect();
        self.goals.collisions = self.metrics.collisions;
        self.goals.finish(Instant::now());
        let events = std::mem::take(&mut self.group.events);
        let dropped_messages = self.inbox.dropped_report(&self.group);
        let members: Vec<String> = self.group.members.iter().map(|m| m.name.into()).collect();
        let Self {
            cfg,
            opts,
            scenario,
            run_id,
            ipc_config,
            node,
            inbox,
            goal_pub,
            group,
            metrics,
            goals,
            faults,
            dead_nodes,
            realtime,
            cycle_cpu,
            members_on_cycle_cpu,
            idle_poll,
            recording,
            status_line,
            first_goal,
            plan_camera,
            link,
            link_endpoint,
            ..
        } = self;
        let start_rad = group.launch.start_rad.clone();
        drop(group);
        drop((inbox, goal_pub, node));
        vm_ipc::cleanup_dead_nodes(&ipc_config);
        vm_ipc::remove_global_segment(&ipc_config, &opts.ipc_prefix);
        let _ = std::fs::remove_dir_all(iox2_dir(&opts.ipc_prefix));
        let (ended, failure) = match result {
            Ok(e) => (e, None),
            Err(e) => ("failed".to_string(), Some(format!("{e:#}"))),
        };
        let outcome = Outcome {
            scenario: opts.scenario.clone(),
            bare: opts.bare,
            period_us: cfg.group.period_us,
            restarts,
            events,
            final_error_px: final_error_px(&cfg, &metrics, &goals),
            wall_s,
            ended,
            failure,
            realtime_priority: if realtime {
                cfg.group.realtime_priority
            } else {
                0
            },
            cycle_cpu,
            members_on_cycle_cpu,
            idle_poll: idle_poll.is_some(),
            render_ahead: cfg.group.render_ahead && !opts.bare,
            dead_nodes_cleaned: dead_nodes,
            faults: faults.reports(),
            run_id: run_id.to_string(),
            dropped_messages,
            heartbeat_deadline_ms: cfg.group.heartbeat_deadline_ms as f64,
            heartbeat_gap_ms,
        };
        let mut report = report::build(outcome, &metrics, &goals);
        report.recording = recording;
        report.host = opts.host_role();
        report.members = members;
        report.bridge = bridge;
        report.link_endpoint = (!link_endpoint.is_empty()).then_some(link_endpoint);
        report.link_faults = link.map_or(vec![], |l| l.reports(metrics.collisions));
        match control_host {
            Some(Ok(r)) => report.control_host = Some(crate::hosts::control_summary(&r)),
            Some(Err(e)) => {
                tracing::warn!("{e}");
                report.control_host = Some(serde_json::json!({ "error": e }));
            }
            None => {}
        }
        report.seconds_past_warn = status_line.warned_seconds;
        report.check_failed = crate::status::check(
            report.deadline_miss_rate,
            report.e2e_latency_us.p99,
            &cfg.group,
        );
        report.missed = match &scenario {
            _ if report.failure.is_some() || opts.bare => None,
            _ if report.host == Some(Host::Control) => None,
            Scenario::Named(_) if !report.goal_reached => {
                Some(format!("the goal was not reached ({})", report.ended))
            }
            Scenario::Random if report.goals_timed_out > 0 => Some(format!(
                "{} goal(s) timed out without a reason to give up on them",
                report.goals_timed_out
            )),
            Scenario::Learn if report.ended != "learned" => {
                Some(format!("learning did not finish ({})", report.ended))
            }
            _ => None,
        };
        if scenario.is_learning() && report.ended == "learned" {
            let file = MapFile::load(&opts.learn_save).map_err(|e| {
                anyhow::anyhow!(
                    "reading the learned maps {}: {e}",
                    opts.learn_save.display()
                )
            })?;
            let (eval, _) = vm_sim::eval::evaluate(&cfg, &file, cfg.eval.targets, 2)?;
            report.learned = Some(serde_json::to_value(&eval)?);
            let targets = file.training_targets.max(1) as f64;
            report.learn_collisions_per_1000_targets =
                Some(report.collisions as f64 * 1000.0 / targets);
        }
        // A figure that cannot be written (a full disk, a directory made
        // read-only during the run) costs the figures, not the report.
        let figures = || -> anyhow::Result<()> {
            if let (Some(dir), false) = (&opts.figures, scenario.is_learning()) {
                let planned = match (first_goal, MapFile::load(&opts.maps)) {
                    (Some(g), Ok(file)) => {
                        let cams = [file.maps[0].cameras(), file.maps[1].cameras()];
                        crate::figure::plan_first_goal(&cfg, &file, &start_rad, g, plan_camera)
                            .map(|p| (p, cams))
                    }
                    _ => None,
                };
                let plan = planned.as_ref().map(|(p, c)| (p, *c));
                crate::figure::trajectories(
                    &cfg,
                    metrics.poses.poses(),
                    goals.current(),
                    plan,
                    dir,
                )?;
            }
            if let Some(dir) = &opts.figures {
                std::fs::create_dir_all(dir)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
                let title = format!(
                    "{}: {} cycles at {} µs, {} misses — {}",
                    opts.scenario,
                    report.cycles,
                    cfg.group.period_us,
                    report.deadline_misses,
                    cpu_model()
                );
                crate::plots::latency(&metrics, cfg.group.period_us, &title, dir)?;
                crate::plots::timeline(&status_line.seconds, cfg.group.period_us, &title, dir)?;
            }
            Ok(())
        };
        if let Err(e) = figures() {
            let dir = opts.figures.as_deref().unwrap_or(std::path::Path::new(""));
            let e = format!("{}: {e:#}", dir.display());
            tracing::warn!("the figures were not written: {e}");
            report.figures_error = Some(e);
        }
        Ok(report)
    }
}

/// Ground truth at the end: the end effector against the goal, in the
/// cameras of the map that gave the last command.
fn final_error_px(cfg: &Config, metrics: &Metrics, goals: &GoalDriver) -> f64 {
    let (Some(theta), Some(goal)) = (metrics.last_joint_rad, goals.current()) else {
        return f64::NAN;
    };
    let cell = vm_sim::setup::build_cell(cfg);
    // `map` is 1 or 2: the metrics and the driver take no other value.
    let map = match (metrics.last_map, goals.last_map()) {
        (0, 0) => 1,
        (0, m) | (m, _) => m,
    };
    let cams = cfg.som.map_cameras[map.clamp(1, 2) as usize - 1];
    let n = cfg.arm.joints.len();
    vm_sim::eval::true_error_px(&cell, &theta[..n], goal, cams)
}
