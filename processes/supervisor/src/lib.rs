//! The supervisor: starts the process group, watches it, runs a scenario
//! and measures the cycle. The binary (`supervisor run …`) is a thin CLI
//! over [`run`].

pub mod figure;
pub mod group;
pub mod lock;
pub mod metrics;

use group::{Group, Policy, MEMBERS};
use metrics::{DropTally, DroppedReport, Metrics, Percentiles};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use vm_cell::MAX_JOINTS;
use vm_ipc::{Ipc, Termination};
use vm_mapfile::MapFile;
use vm_msgs::{
    controller_state as cs, service, CycleReport, Dropped, Header, Heartbeat, SceneGoal, Sender,
    TrackerReport,
};
use vm_sim::Config;
use vm_world::Vec3;

/// What to run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The config file (handed to every process).
    pub config_path: PathBuf,
    /// Scenario name: one of the config's, `random`, or `idle`.
    pub scenario: String,
    /// Run this long; `None`: until the goal is reached (named scenarios).
    pub duration_s: Option<f64>,
    /// Give up on a named scenario after this long.
    pub timeout_s: f64,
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
}

/// A fault to inject: a signal to a member at a time after the run starts.
#[derive(Clone, Debug, PartialEq)]
pub struct Fault {
    /// `kill` (SIGKILL), `stop` (SIGSTOP: a hang) or `term` (SIGTERM).
    pub action: String,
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
        if !["kill", "stop", "term"].contains(&action) {
            return Err(bad());
        }
        if !MEMBERS.iter().any(|m| m.0 == process) {
            return Err(format!(
                "{text:?}: unknown process {process:?}; the members are {}",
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
            action: action.into(),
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
    /// The map of the last command before the injection (0: none yet).
    pub map_before: u32,
    /// The map switched to, if there was a switch.
    pub map_after: Option<u32>,
}

/// The JSON report of a run.
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    /// Scenario.
    pub scenario: String,
    /// The bare hop chain (no work in any stage).
    pub bare: bool,
    /// Cycles since the loop closed.
    pub cycles: u64,
    /// The cycle period, µs.
    pub period_us: u64,
    /// Cycles whose command came after the next tick.
    pub deadline_misses: u64,
    /// `deadline_misses / cycles`.
    pub deadline_miss_rate: f64,
    /// JointState stamp → matching JointCommand's arrival at the servo.
    pub e2e_latency_us: Percentiles,
    /// Per hop (the latest camera for the camera hops).
    pub hops: BTreeMap<String, Percentiles>,
    /// Per stage's work (each camera's rendering counted under `camera`).
    pub execution_us: BTreeMap<String, Percentiles>,
    /// Restarts per process.
    pub restarts: BTreeMap<String, u32>,
    /// Exits, hangs and restarts, in order.
    pub events: Vec<group::Event>,
    /// Ticks with a link in an obstacle.
    pub collisions: u64,
    /// Smallest link clearance, m.
    pub min_clearance_m: f64,
    /// The (last) goal was reached.
    pub goal_reached: bool,
    /// Goals reached (the random scenario counts them).
    pub goals_reached: u32,
    /// Ground-truth image error at the end, in the last map's cameras, px.
    pub final_error_px: f64,
    /// Map changeovers while following a route.
    pub changeovers: u32,
    /// Largest joint jump at a changeover, degrees.
    pub max_joint_jump_deg_at_changeover: f64,
    /// Tracker centroid error against ground truth, whole markers, px.
    pub tracker_error_px: TrackerError,
    /// Camera-cycles marked stale, cameras 1–3.
    pub stale_frames: [u64; 3],
    /// Commanded cycles in which camera 3 (read by both maps) was stale,
    /// the cycle before commanded too.
    pub top_stale_cycles: u64,
    /// Of those, the cycles whose command moved (motion from stale data;
    /// checked here against the servo's received commands, not taken from
    /// the controller), and the largest move, degrees.
    pub moved_on_stale_top: u64,
    /// See `moved_on_stale_top`.
    pub max_motion_on_stale_top_deg: f64,
    /// Commands the servo refused.
    pub rejected_commands: u64,
    /// Wall time of the run (after start-up), s.
    pub wall_s: f64,
    /// Why the run ended (`failed` when the group was stopped by a
    /// failure; then `failure` says which).
    pub ended: String,
    /// The failure that stopped the group (a member past its restart
    /// intensity, a member that never became ready), if any.
    pub failure: Option<String>,
    /// `SCHED_FIFO` priority the members ran at (0: normal scheduling).
    pub realtime_priority: u32,
    /// Dead iceoryx2 nodes whose resources were removed (a killed earlier
    /// run's, a killed member's).
    pub dead_nodes_cleaned: usize,
    /// The injected faults and how the group coped.
    pub faults: Vec<FaultReport>,
    /// Replans with the other map after the active one lost sight.
    pub map_switches: u32,
    /// The `learn` scenario: the learned maps evaluated on test targets
    /// (ground truth), as `visuomotor eval` reports it.
    pub learned: Option<serde_json::Value>,
    /// The run id every member's messages carried (hex).
    pub run_id: String,
    /// Messages each member (and the supervisor itself) dropped: of another
    /// run, from an unexpected sender, or malformed. Summed over restarts.
    pub dropped_messages: BTreeMap<String, DroppedReport>,
}

/// Tracker accuracy.
#[derive(Clone, Debug, Serialize, Default)]
pub struct TrackerError {
    /// Samples (markers × cameras × cycles).
    pub count: u64,
    /// Mean, px.
    pub mean: f64,
    /// Median, px.
    pub p50: f64,
    /// 99th percentile, px.
    pub p99: f64,
    /// Largest, px.
    pub max: f64,
    /// Markers flagged partial.
    pub partial: u64,
}

/// The arm pose that puts the end effector at `start_m` through the maps
/// (their output plus feedback, measured with the simulator): how a scenario
/// sets the cell up before the group starts.
pub fn start_pose(
    cfg: &Config,
    file: &MapFile,
    start_m: Vec3,
) -> anyhow::Result<[f64; MAX_JOINTS]> {
    let cell = vm_sim::setup::build_cell(cfg);
    let view = vm_cell::TargetView {
        image: cell.see_point(start_m),
    };
    let (m, u) = vm_sim::eval::choose_map(&file.maps, &view)
        .ok_or_else(|| anyhow::anyhow!("no map sees the scenario's start {start_m:?}"))?;
    let out = vm_som::OutputParams { ..cfg.som.output };
    let mut ranking = vm_som::Ranking::with_capacity(file.maps[m].len());
    let mut theta = file.maps[m].output(&u, &out, &mut ranking).theta_rad;
    let n = cfg.arm.joints.len();
    for _ in 0..3 {
        let meas = cell.measure(&theta.as_slice()[..n]);
        let Some(v) = file.maps[m].input_from(&meas.end_effector) else {
            break;
        };
        theta = file.maps[m].feedback_step(&u, &theta, &v, &out, &mut ranking);
    }
    let mut pose = [0.0; MAX_JOINTS];
    pose.copy_from_slice(theta.as_slice());
    let clamped = cell.arm().clamped(&pose[..n]);
    pose[..n].copy_from_slice(&clamped[..n]);
    Ok(pose)
}

fn pose_arg(p: &[f64]) -> String {
    p.iter()
        .map(|v| format!("{v:.9}"))
        .collect::<Vec<_>>()
        .join(",")
}

/// Loads the map file, training it first if it does not exist.
pub fn ensure_maps(cfg: &Config, path: &Path, seed: u64, verbose: bool) -> anyhow::Result<MapFile> {
    if !path.exists() {
        eprintln!(
            "no map file at {}: training {} targets (seed {seed}) first",
            path.display(),
            cfg.training.targets
        );
        let bar = indicatif::ProgressBar::new(cfg.training.targets as u64);
        if !verbose {
            bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
        }
        let (file, report) = vm_sim::train::train(cfg, seed, cfg.training.targets, 30, |d| {
            bar.set_position(d as u64)
        })?;
        bar.finish_and_clear();
        if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        file.save(path)
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
        eprintln!("trained in {:.2} s -> {}", report.wall_s, path.display());
    }
    MapFile::load(path).map_err(|e| {
        anyhow::Error::new(vm_ipc::BadInput(format!(
            "map file {}: {e}",
            path.display()
        )))
    })
}

struct Goals {
    list: Vec<Vec3>,
    next: usize,
    id: u64,
    /// The controller has been seen working on the current goal.
    engaged: bool,
}

/// Runs the group through a scenario and returns its report. The group is
/// stopped on return, whatever happened.
pub fn run(mut cfg: Config, opts: &RunOptions, term: &Termination) -> anyhow::Result<RunReport> {
    // Before anything starts (training included): one group per prefix.
    let _lock = lock::RunLock::acquire(&opts.ipc_prefix, &lock::describe_run(&opts.scenario))
        .map_err(|e| match e {
            lock::LockError::Busy { .. } => anyhow::Error::new(vm_ipc::BadInput(e.to_string())),
            lock::LockError::Io { .. } => anyhow::Error::new(e),
        })?;
    let run_id = vm_ipc::draw_run_id();
    if let Some(p) = opts.period_us {
        cfg.group.period_us = p;
        if !(100..=100_000).contains(&p) {
            return Err(anyhow::Error::new(vm_ipc::BadInput(format!(
                "--period-us {p}: must be in [100, 100000]"
            ))));
        }
    }
    let named = cfg
        .scenarios
        .iter()
        .find(|s| s.name == opts.scenario)
        .cloned();
    let learning = opts.scenario == "learn" && named.is_none();
    let learn_targets = if opts.learn_targets == 0 {
        cfg.training.targets
    } else {
        opts.learn_targets
    };
    let (start, goals, plan_camera) = match (opts.scenario.as_str(), &named) {
        (_, Some(s)) => (Some(s.start_m), vec![s.goal_m], s.plan_camera),
        ("learn", None) => {
            // The targets offline training would draw for this seed.
            let (t, _) = vm_sim::train::sample_targets(
                &cfg,
                vm_sim::streams::derive(opts.seed, vm_sim::streams::TRAIN_TARGETS),
                learn_targets,
            )?;
            (None, t.iter().map(|t| t.position_m).collect(), None)
        }
        ("random", None) => {
            let n = 200;
            let (t, _) = vm_sim::train::sample_targets(
                &cfg,
                vm_sim::streams::derive(opts.seed, vm_sim::streams::EVAL_TARGETS),
                n + 1,
            )?;
            let pts: Vec<Vec3> = t.iter().map(|t| t.position_m).collect();
            (Some(pts[0]), pts[1..].to_vec(), None)
        }
        ("idle", None) => (None, vec![], None),
        (other, None) => {
            let names: Vec<&str> = cfg.scenarios.iter().map(|s| s.name.as_str()).collect();
            return Err(anyhow::Error::new(vm_ipc::BadInput(format!(
                "unknown scenario {other:?}; the config has {}, and there are \"random\", \"learn\" and \"idle\"",
                names.join(", ")
            ))));
        }
    };
    let n = cfg.arm.joints.len();
    let mut start_rad = [0.0; MAX_JOINTS];
    if !opts.bare && (!learning || opts.learn_from_maps) {
        let file = ensure_maps(&cfg, &opts.maps, opts.seed, opts.verbose)?;
        if let Some(s) = start {
            start_rad = start_pose(&cfg, &file, s)?;
        }
    }
    // A config with the period override for the children.
    let config_arg = opts.config_path.display().to_string();
    let ipc_config = vm_ipc::run_config(&opts.ipc_prefix, opts.ipc_root.as_deref())?;
    let cleaned = vm_ipc::cleanup_dead_nodes(&ipc_config);
    if cleaned > 0 {
        tracing::info!("removed the resources of {cleaned} dead node(s) of an earlier run");
    }
    let mut env = vec![
        (vm_ipc::ENV_PREFIX.to_string(), opts.ipc_prefix.clone()),
        // Restarted members get it too: the group's environment is fixed.
        (vm_ipc::ENV_RUN_ID.to_string(), run_id.to_string()),
    ];
    if let Some(r) = &opts.ipc_root {
        env.push((vm_ipc::ENV_ROOT.to_string(), r.clone()));
    }
    if let Some(p) = opts.period_us {
        env.push((vm_ipc::ENV_PERIOD_US.to_string(), p.to_string()));
    }
    let maps_arg = opts.maps.display().to_string();
    let bare = opts.bare;
    let learn_speed = cfg.group.learn_servo_max_velocity_radps.to_degrees();
    let save_arg = opts.learn_save.display().to_string();
    let seed = opts.seed;
    let from_maps = opts.learn_from_maps;
    let member_args = |name: &str| -> Vec<String> {
        let mut a = vec!["--config".to_string(), config_arg.clone()];
        match name {
            "servo" => {
                a.push("--start-rad".into());
                a.push(pose_arg(&start_rad[..n]));
                if learning {
                    a.push("--clamp-commands".into());
                    a.push("--max-velocity-degps".into());
                    a.push(format!("{learn_speed}"));
                }
            }
            "camera1" | "camera2" | "camera3" => {
                a.push("--camera".into());
                a.push(name[6..].to_string());
            }
            "controller" => {
                a.push("--maps".into());
                a.push(maps_arg.clone());
                if let Some(c) = plan_camera {
                    a.push("--plan-camera".into());
                    a.push((c + 1).to_string());
                }
                if learning {
                    a.extend(["--learn".into(), learn_targets.to_string()]);
                    a.extend([
                        "--save".into(),
                        save_arg.clone(),
                        "--seed".into(),
                        seed.to_string(),
                    ]);
                    if from_maps {
                        a.push("--learn-from-maps".into());
                    }
                }
            }
            _ => {}
        }
        if bare {
            a.push("--bare".into());
        }
        a
    };
    let g = &cfg.group;
    let g_rt = g.realtime_priority;
    let policy = Policy {
        first: Duration::from_millis(g.restart_backoff_ms[0]),
        cap: Duration::from_millis(g.restart_backoff_ms[1]),
        max: g.max_restarts,
        window: Duration::from_secs_f64(g.restart_window_s),
        heartbeat_deadline: Duration::from_millis(g.heartbeat_deadline_ms),
        ready_timeout: Duration::from_secs_f64(g.ready_timeout_s),
        grace: Duration::from_millis(g.stop_grace_ms),
        realtime_priority: g.realtime_priority as i32,
        startup_grace: Duration::from_millis(g.startup_grace_ms),
    };
    let realtime = g.realtime_priority > 0 && vm_ipc::realtime_allowed(g.realtime_priority as i32);
    if g.realtime_priority > 0 && !realtime && opts.verbose {
        eprintln!(
            "note: SCHED_FIFO priority {} is not allowed here; the members run with normal scheduling",
            g.realtime_priority
        );
    }
    if realtime {
        // Below the members, above everything else: a loaded machine must
        // not hold up the watch.
        let p = libc::sched_param {
            sched_priority: (g_rt as i32 - 1).max(1),
        };
        // SAFETY: plain syscall on the calling thread.
        // Reset on fork: the members start under normal scheduling and
        // switch to real-time themselves once their set-up is done.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO | libc::SCHED_RESET_ON_FORK, &p) };
    }
    let ipc = Ipc::with_config("supervisor", &ipc_config)?;
    let cycle_reports = ipc.subscriber::<CycleReport>(service::CYCLE_REPORT)?;
    let tracker_reports = ipc.subscriber::<TrackerReport>(service::TRACKER_REPORT)?;
    let heartbeats = ipc.subscriber::<Heartbeat>(service::HEARTBEAT)?;
    let goal_pub = ipc.publisher::<SceneGoal>(service::SCENE_GOAL)?;
    let mut group = Group::new(&opts.bin_dir, member_args, env, policy)?;
    let mut metrics = Metrics::new();
    let mut ctrl = (cs::IDLE, 0u32, [f64::NAN; 4]);
    // Per member, and the supervisor's own (last): what each dropped.
    let mut dropped = [DropTally::default(); MEMBERS.len() + 1];
    let drain = |group: &mut Group,
                 metrics: &mut Metrics,
                 ctrl: &mut (u32, u32, [f64; 4]),
                 dropped: &mut [DropTally; MEMBERS.len() + 1]| {
        let mut own = Dropped::default();
        while let Ok(Some(h)) = heartbeats.receive() {
            let sender = match h.header.origin(run_id) {
                Ok(s) => s,
                Err(why) => {
                    own.foreign(why);
                    continue;
                }
            };
            let Some(i) = group.index_of(sender as u32) else {
                own.wrong_sender += 1;
                continue;
            };
            group.heartbeat(i, h.header.stamp_ns);
            if dropped[i].update(group.members[i].restarts, h.dropped) {
                tracing::warn!(
                    "{}: drops messages not meant for it ({:?}); is another group or a stray publisher on prefix {:?}?",
                    group.members[i].name,
                    h.dropped,
                    opts.ipc_prefix
                );
            }
            if sender == Sender::Controller {
                *ctrl = (h.state, h.detail, h.values);
            }
        }
        while let Ok(Some(r)) = cycle_reports.receive() {
            match r.header.check_origin(run_id, Sender::Servo) {
                Ok(()) => metrics.cycle(&r),
                Err(why) => own.foreign(why),
            }
        }
        while let Ok(Some(r)) = tracker_reports.receive() {
            match r.header.check_origin(run_id, Sender::Tracker) {
                Ok(()) => metrics.tracker(&r),
                Err(why) => own.foreign(why),
            }
        }
        if own.total() > 0 {
            let sup = &mut dropped[MEMBERS.len()];
            let mut sum = sup.total();
            sum.other_run += own.other_run;
            sum.wrong_sender += own.wrong_sender;
            sum.malformed += own.malformed;
            if sup.update(0, sum) {
                tracing::warn!(
                    "supervisor: drops messages of another run on prefix {:?} ({own:?})",
                    opts.ipc_prefix
                );
            }
        }
    };
    let mut goals = Goals {
        list: goals,
        next: 0,
        id: 0,
        engaged: false,
    };
    let mut goals_reached = 0u32;
    let mut goal_reached = false;
    let mut changeovers = (0u32, 0.0f64);
    let mut last_map_seen = 0u32;
    let mut current: Option<Vec3> = None;
    let mut dead_nodes = cleaned;
    struct Pending {
        fault: Fault,
        done: bool,
        injected: Option<(Instant, u64, u64)>, // when, cycle, now_ns
        report: FaultReport,
    }
    let mut last_injected: Option<Instant> = None;
    // When the controller first followed a route, s after the start.
    let mut moving_since: Option<f64> = None;
    let map_cameras = cfg.som.map_cameras;
    let mut pending: Vec<Pending> = opts
        .inject
        .iter()
        .map(|f| Pending {
            fault: f.clone(),
            done: false,
            injected: None,
            report: FaultReport {
                fault: format!(
                    "{}:{}@{}{}s",
                    f.action,
                    f.process,
                    if f.moving { "moving+" } else { "" },
                    f.at_s
                ),
                injected_s: f.at_s,
                detected_after_ms: None,
                restarted_after_ms: None,
                recovered_after_ms: None,
                stale_after_cycles: None,
                map_switch_after_cycles: None,
                map_before: 0,
                map_after: None,
            },
        })
        .collect();
    let mut map_switches = 0u32;
    let mut signalled: Vec<u32> = Vec::new();
    let t_run = Instant::now();
    let result = (|| -> anyhow::Result<String> {
        for i in 0..MEMBERS.len() {
            group.spawn(i)?;
            group.wait_ready(i, |g| drain(g, &mut metrics, &mut ctrl, &mut dropped))?;
        }
        if opts.verbose {
            eprintln!(
                "group up in {:.2} s: {}",
                group.elapsed_s(),
                MEMBERS.map(|m| m.0).join(", ")
            );
        }
        let t_run = Instant::now();
        let mut reached_at: Option<Instant> = None;
        let mut last_goal_send = Instant::now() - Duration::from_secs(1);
        let mut last_node_check = Instant::now();
        loop {
            drain(&mut group, &mut metrics, &mut ctrl, &mut dropped);
            let last_pose = metrics.last_joint_rad.clone();
            group.watch(|m| {
                vm_ipc::cleanup_dead_nodes(&ipc_config);
                if m.name == "servo" {
                    if let Some(p) = &last_pose {
                        // A restarted servo comes back where the arm was.
                        if let Some(k) = m.args.iter().position(|a| a == "--start-rad") {
                            m.args[k + 1] = pose_arg(p);
                        }
                    }
                }
            })?;
            if term.requested() {
                return Ok("stopped by signal".into());
            }
            // Faults by hand: signal the member at its time, then follow it.
            let since = t_run.elapsed().as_secs_f64();
            if moving_since.is_none() && ctrl.0 == cs::FOLLOWING {
                moving_since = Some(since);
            }
            for p in pending.iter_mut().filter(|p| !p.done) {
                let i = group
                    .index_by_name(&p.fault.process)
                    .expect("checked on parse");
                let due = match (p.fault.moving, moving_since) {
                    (false, _) => since >= p.fault.at_s,
                    (true, Some(t)) => since >= t + p.fault.at_s,
                    (true, None) => false,
                };
                match p.injected {
                    None if due => {
                        // One fault per running instance: a member that is
                        // down or not ready yet gets it once it is back.
                        let pid = group
                            .pid(i)
                            .filter(|&pid| group.members[i].ready && !signalled.contains(&pid));
                        if let Some(pid) = pid {
                            signalled.push(pid);
                            let sig = match p.fault.action.as_str() {
                                "kill" => libc::SIGKILL,
                                "stop" => libc::SIGSTOP,
                                _ => libc::SIGTERM,
                            };
                            // SAFETY: plain syscall.
                            unsafe { libc::kill(pid as i32, sig) };
                            if let Some(c) = p.fault.camera() {
                                metrics.first_stale_seq[c - 1] = 0;
                            }
                            metrics.first_map_change = None;
                            p.report.map_before = metrics.last_map;
                            metrics.watch_after_ns = vm_ipc::now_ns();
                            metrics.first_cycle_after = 0;
                            let now = Instant::now();
                            p.injected = Some((now, metrics.last_seq, vm_ipc::now_ns()));
                            last_injected = Some(now);
                            p.report.injected_s = since;
                            group.events.push(group::Event {
                                t_s: group.elapsed_s(),
                                process: p.fault.process.clone(),
                                what: "injected".into(),
                                detail: p.fault.action.clone(),
                            });
                        }
                    }
                    // A later fault resets the watches this one reads.
                    Some((at, _, _)) if last_injected.is_some_and(|t| t > at) => p.done = true,
                    Some((at, cycle, at_ns)) => {
                        let t_inj = group.elapsed_s() - at.elapsed().as_secs_f64();
                        let after = |what: &str| {
                            group
                                .events
                                .iter()
                                .find(|e| {
                                    e.process == p.fault.process && e.what == what && e.t_s >= t_inj
                                })
                                .map(|e| (e.t_s - t_inj) * 1e3)
                        };
                        p.report.detected_after_ms = after("exited").or_else(|| after("hung"));
                        p.report.restarted_after_ms = after("restarted");
                        let cam = p.fault.camera();
                        if let Some(c) = cam {
                            // Counted from the first cycle that began after
                            // the kill (that one is cycle 1).
                            let s = metrics.first_stale_seq[c - 1];
                            let first = metrics.first_cycle_after;
                            if s > 0 && first > 0 && p.report.stale_after_cycles.is_none() {
                                p.report.stale_after_cycles = Some(s.saturating_sub(first) + 1);
                            }
                        }
                        // A switch can help only when the lost camera is
                        // not read by every map.
                        let switch_helps = cam
                            .is_some_and(|c| !map_cameras.iter().all(|mc| mc.contains(&(c - 1))));
                        let first = metrics.first_cycle_after.max(cycle);
                        if let (Some((m, map)), None, true) = (
                            metrics.first_map_change,
                            p.report.map_switch_after_cycles,
                            cam.is_none() || switch_helps,
                        ) {
                            p.report.map_switch_after_cycles = Some(m.saturating_sub(first) + 1);
                            p.report.map_after = Some(map);
                        }
                        if let (Some(r), None) =
                            (p.report.restarted_after_ms, p.report.recovered_after_ms)
                        {
                            let back_ns = match cam {
                                Some(c) => metrics.camera_seen_ns[c - 1],
                                None => metrics.last_closed_ns,
                            };
                            let restart_ns = at_ns + (r * 1e6) as u64;
                            if back_ns > restart_ns {
                                p.report.recovered_after_ms = Some((back_ns - at_ns) as f64 / 1e6);
                            }
                        }
                        // Followed until it is back and, for a camera whose
                        // loss a switch can help, until the map switch (a
                        // replan may hand the arm to the other map after the
                        // camera is back) or 1 s after it is back (a later
                        // switch has other causes); at most 30 s.
                        let since_ms = at.elapsed().as_secs_f64() * 1e3;
                        let switch_settled = !switch_helps
                            || p.report.map_switch_after_cycles.is_some()
                            || p.report
                                .recovered_after_ms
                                .is_some_and(|b| since_ms > b + 1e3);
                        if p.report.recovered_after_ms.is_some() && switch_settled
                            || since_ms > 30e3
                        {
                            p.done = true;
                        }
                    }
                    None => {}
                }
            }
            // Node liveness: a node whose process is gone leaves its shared
            // memory behind; remove it.
            if last_node_check.elapsed() > Duration::from_millis(250) {
                dead_nodes += vm_ipc::cleanup_dead_nodes(&ipc_config);
                last_node_check = Instant::now();
            }
            let elapsed = t_run.elapsed().as_secs_f64();
            if let Some(d) = opts.duration_s {
                if elapsed >= d {
                    return Ok("duration elapsed".into());
                }
            } else if elapsed >= opts.timeout_s {
                return Ok(format!("timeout after {:.0} s", opts.timeout_s));
            }
            if learning {
                let (state, _, values) = ctrl;
                if state == cs::LEARNED {
                    return Ok("learned".into());
                }
                if state == cs::FAILED {
                    anyhow::bail!("online learning failed in the controller (see its log)");
                }
                let k = values[3] as u64;
                if k >= 1
                    && k as usize <= goals.list.len()
                    && (k != goals.id || last_goal_send.elapsed() > Duration::from_millis(100))
                {
                    let p = goals.list[k as usize - 1];
                    let g = SceneGoal {
                        header: Header::new(run_id, Sender::Supervisor, k, vm_ipc::now_ns()),
                        goal_m: [p.x, p.y, p.z],
                        goal_id: k,
                    };
                    vm_ipc::send(&goal_pub, g);
                    if opts.verbose && k != goals.id && k.is_multiple_of(1000) {
                        eprintln!(
                            "learning: target {k} of {} at {elapsed:.0} s",
                            goals.list.len()
                        );
                    }
                    goals.id = k;
                    last_goal_send = Instant::now();
                }
                std::thread::sleep(Duration::from_micros(500));
                continue;
            }
            // The scenario: place the next goal; notice it being reached.
            if current.is_none() && goals.next < goals.list.len() {
                current = Some(goals.list[goals.next]);
                goals.next += 1;
                goals.id += 1;
                goals.engaged = false;
                goal_reached = false;
                reached_at = None;
                last_goal_send = Instant::now() - Duration::from_secs(1);
            }
            if let Some(p) = current {
                // Sent again every 100 ms, so a restarted servo gets it too.
                if last_goal_send.elapsed() > Duration::from_millis(100) {
                    let g = SceneGoal {
                        header: Header::new(run_id, Sender::Supervisor, goals.id, vm_ipc::now_ns()),
                        goal_m: [p.x, p.y, p.z],
                        goal_id: goals.id,
                    };
                    vm_ipc::send(&goal_pub, g);
                    last_goal_send = Instant::now();
                }
                let (state, map, values) = ctrl;
                if values[3].is_finite() {
                    map_switches = map_switches.max(values[3] as u32);
                }
                if state == cs::PLANNING || state == cs::FOLLOWING {
                    goals.engaged = true;
                }
                if state == cs::FOLLOWING && map != 0 {
                    if last_map_seen != 0 && map != last_map_seen {
                        changeovers.0 += 1;
                        changeovers.1 = changeovers.1.max(values[2].to_degrees());
                    }
                    last_map_seen = map;
                }
                if goals.engaged && state == cs::REACHED && reached_at.is_none() {
                    reached_at = Some(Instant::now());
                    goal_reached = true;
                    goals_reached += 1;
                    if opts.verbose {
                        eprintln!(
                            "goal {} reached at {:.2} s (image error {:.3} px)",
                            goals.id, elapsed, values[0]
                        );
                    }
                }
                if let Some(t) = reached_at {
                    // Hold a moment so the report sees the settled pose.
                    if t.elapsed() > Duration::from_millis(200) {
                        if goals.next < goals.list.len() {
                            current = None; // the next goal
                            last_map_seen = 0;
                        } else if opts.duration_s.is_none() {
                            return Ok("goal reached".into());
                        }
                    }
                }
                if state == cs::FAILED && opts.duration_s.is_none() {
                    return Ok("the controller could not plan a route".into());
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    })();
    let wall_s = t_run.elapsed().as_secs_f64();
    group.stop();
    std::thread::sleep(Duration::from_millis(5));
    drain(&mut group, &mut metrics, &mut ctrl, &mut dropped);
    let dropped_messages: BTreeMap<String, DroppedReport> = MEMBERS
        .iter()
        .map(|m| m.0)
        .chain(["supervisor"])
        .zip(dropped.iter())
        .map(|(name, t)| (name.to_string(), t.total().into()))
        .collect();
    let restarts: BTreeMap<String, u32> = group
        .members
        .iter()
        .map(|m| (m.name.to_string(), m.restarts))
        .collect();
    let events = std::mem::take(&mut group.events);
    let fault_reports: Vec<FaultReport> = pending.into_iter().map(|p| p.report).collect();
    drop(group);
    drop((cycle_reports, tracker_reports, heartbeats, goal_pub, ipc));
    vm_ipc::cleanup_dead_nodes(&ipc_config);
    vm_ipc::remove_global_segment(&ipc_config, &opts.ipc_prefix);
    // A failure still gets its report (what ran, the restarts, the events
    // up to the stop); the caller exits non-zero after writing it.
    let (ended, failure) = match result {
        Ok(e) => (e, None),
        Err(e) => ("failed".to_string(), Some(format!("{e:#}"))),
    };
    // Ground truth at the end: the end effector against the goal.
    let final_error_px = match (&metrics.last_joint_rad, current) {
        (Some(theta), Some(goal)) => {
            let cell = vm_sim::setup::build_cell(&cfg);
            // In the cameras of the map that gave the last command.
            let map = match (metrics.last_map, last_map_seen) {
                (0, 0) => 1,
                (0, m) | (m, _) => m,
            };
            // `map` is 1 or 2: the metrics take no other value.
            let cams = cfg.som.map_cameras[map.clamp(1, 2) as usize - 1];
            vm_sim::eval::true_error_px(&cell, theta, goal, cams)
        }
        _ => f64::NAN,
    };
    let te = &metrics.tracker_error;
    let tp = te.percentiles();
    let hops = [
        ("servo_to_camera", &metrics.servo_to_camera),
        ("camera_to_tracker", &metrics.camera_to_tracker),
        ("tracker_to_controller", &metrics.tracker_to_controller),
        ("controller_to_servo", &metrics.controller_to_servo),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.percentiles()))
    .collect();
    let execution_us = [
        ("servo", &metrics.exec_servo),
        ("camera", &metrics.exec_camera),
        ("tracker", &metrics.exec_tracker),
        ("controller", &metrics.exec_controller),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.percentiles()))
    .collect();
    let report = RunReport {
        scenario: opts.scenario.clone(),
        bare: opts.bare,
        cycles: metrics.cycles,
        period_us: cfg.group.period_us,
        deadline_misses: metrics.deadline_misses,
        deadline_miss_rate: metrics.deadline_misses as f64 / metrics.cycles.max(1) as f64,
        e2e_latency_us: metrics.e2e.percentiles(),
        hops,
        execution_us,
        restarts,
        events,
        collisions: metrics.collisions,
        min_clearance_m: metrics.min_clearance_m,
        goal_reached,
        goals_reached,
        final_error_px,
        changeovers: changeovers.0,
        max_joint_jump_deg_at_changeover: changeovers.1,
        tracker_error_px: TrackerError {
            count: metrics.tracker_error_count,
            mean: metrics.tracker_error_sum / metrics.tracker_error_count.max(1) as f64,
            // The histogram holds 1/1000 px (+1), read back as "µs".
            p50: tp.p50,
            p99: tp.p99,
            max: metrics.tracker_error_max,
            partial: metrics.tracker_partial,
        },
        stale_frames: metrics.stale,
        top_stale_cycles: metrics.top_stale_cycles,
        moved_on_stale_top: metrics.moved_on_stale_top,
        max_motion_on_stale_top_deg: metrics.max_motion_on_stale_top_rad.to_degrees(),
        rejected_commands: metrics.rejected_commands,
        wall_s,
        ended,
        failure,
        learned: None,
        faults: fault_reports,
        map_switches,
        dead_nodes_cleaned: dead_nodes,
        run_id: run_id.to_string(),
        dropped_messages,
        realtime_priority: if realtime { g_rt } else { 0 },
    };
    let mut report = report;
    if learning && report.ended == "learned" {
        let file = MapFile::load(&opts.learn_save).map_err(|e| {
            anyhow::anyhow!(
                "reading the learned maps {}: {e}",
                opts.learn_save.display()
            )
        })?;
        let (eval, _) = vm_sim::eval::evaluate(&cfg, &file, cfg.eval.targets, 2)?;
        report.learned = Some(serde_json::to_value(&eval)?);
    }
    if let Some(dir) = &opts.figures {
        if !learning {
            figure::trajectories(&cfg, &metrics.poses, current, dir)?;
        }
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::Fault;

    #[test]
    fn faults_parse_at_a_time_or_after_the_arm_starts_moving() {
        let f: Fault = "kill:camera1@2.0s".parse().unwrap();
        assert_eq!((f.at_s, f.moving, f.camera()), (2.0, false, Some(1)));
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
