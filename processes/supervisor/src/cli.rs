//! The supervisor's command line.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use supervisor::RunOptions;
use vm_node::BadInput;

/// Supervisor of the visuo-motor process group: servo_sim, camera_sim ×3,
/// tracker and som_controller on iceoryx2 shared memory.
#[derive(Parser, Debug)]
#[command(version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
}

#[derive(Subcommand, Debug)]
pub enum Cmd {
    /// Start the group, run a scenario, stop the group, report.
    ///
    /// Trains the maps first if the map file does not exist. Without
    /// --duration-s a named scenario runs until its goal is reached.
    Run(Box<RunArgs>),
    /// Replay a recording through a fresh tracker and controller (no
    /// cameras, no servo) and compare their answers with the recorded ones.
    ///
    /// The recording must keep every frame: `supervisor run --record F
    /// --frame-every 1`. Exit 0 when every observation and command came
    /// out as recorded; with --compare, exit 3 at a difference, naming the
    /// first cycle that differed.
    Replay(ReplayArgs),
}

/// `supervisor replay`'s arguments.
#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    /// The MCAP file of `supervisor run --record`.
    pub file: PathBuf,
    /// Fail (exit 3) when a replayed observation or command differs from
    /// the recorded one.
    #[arg(long)]
    pub compare: bool,
    /// The map file (default: the one the run used, as recorded; its
    /// checksum must match the recorded one).
    #[arg(long)]
    pub maps: Option<PathBuf>,
    /// Write the replay's report (JSON) here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Directory of the process binaries (default: next to this one).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
    /// iceoryx2 file prefix of the replay (default: one of its own).
    #[arg(long)]
    pub ipc_prefix: Option<String>,
    /// iceoryx2 root directory of the replay.
    #[arg(long)]
    pub ipc_root: Option<String>,
    /// Print only the summary line.
    #[arg(long, short)]
    pub quiet: bool,
}

impl ReplayArgs {
    /// The replay's options.
    pub fn options(&self) -> anyhow::Result<supervisor::replay::ReplayOptions> {
        Ok(supervisor::replay::ReplayOptions {
            file: self.file.clone(),
            maps: self.maps.clone(),
            bin_dir: bin_dir(self.bin_dir.clone())?,
            ipc_prefix: self
                .ipc_prefix
                .clone()
                .unwrap_or_else(|| format!("vmreplay{}_", std::process::id())),
            ipc_root: self.ipc_root.clone(),
            verbose: !self.quiet,
        })
    }
}

fn bin_dir(given: Option<PathBuf>) -> anyhow::Result<PathBuf> {
    Ok(match given {
        Some(d) => d,
        None => std::env::current_exe()?
            .parent()
            .map(|p| p.to_path_buf())
            .unwrap_or_default(),
    })
}

/// `supervisor run`'s arguments.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The cell's config.
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// A scenario of the config (one-map, one-map-top, two-map, …),
    /// `random` (a new random goal each time the last one is reached),
    /// `learn` (learn the maps online through the group) or `idle` (no
    /// goal).
    #[arg(long, default_value = "two-map")]
    scenario: String,
    /// Run this many seconds (default: until the goal is reached).
    #[arg(long)]
    duration_s: Option<f64>,
    /// End the run after this many seconds, its goal reached or not
    /// (default: 120 s; for `learn`, 30 s plus 50 ms per target at 1 kHz,
    /// about 4× what learning takes).
    #[arg(long)]
    timeout_s: Option<f64>,
    /// Give up on a goal not reached after this many seconds (the report
    /// says "timed out" and why the controller held); a goal the
    /// controller cannot reach is given up sooner, with its reason.
    #[arg(long, default_value_t = 10.0)]
    goal_timeout_s: f64,
    /// Take a map file trained on another cell (another arm, cameras,
    /// obstacles, workspace, maps or training): for learning experiments.
    /// Without it such a file is refused.
    #[arg(long)]
    allow_other_cell: bool,
    /// Write the JSON report here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// The map file. Default: the config's own, out/maps.vmmap for
    /// config/default.toml and out/<config name>.vmmap for another, trained
    /// first if missing and retrained if the config has changed since. A
    /// file named here is trained if missing, and refused if it was trained
    /// on another cell.
    #[arg(long)]
    maps: Option<PathBuf>,
    /// Write each camera's view with the end effector's path here.
    #[arg(long, default_value = "out/figures")]
    figures: PathBuf,
    /// Do not write figures.
    #[arg(long)]
    no_figures: bool,
    /// Directory of the process binaries (default: next to this one).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// iceoryx2 file prefix of the run (runs with different prefixes do
    /// not see each other).
    #[arg(long, default_value = vm_ipc::DEFAULT_PREFIX)]
    ipc_prefix: String,
    /// iceoryx2 root directory of the run.
    #[arg(long)]
    ipc_root: Option<String>,
    /// The bare hop chain: every stage answers at once without work.
    #[arg(long)]
    bare: bool,
    /// Seed of the random scenario's goals and of training.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Cycle period, µs (overrides group.period_us).
    #[arg(long)]
    period_us: Option<u64>,
    /// The CPU the members' cycle threads share: auto, off or a CPU number
    /// (overrides group.cycle_cpu).
    #[arg(long)]
    cycle_cpu: Option<vm_config::CycleCpu>,
    /// Idle CPUs poll instead of sleeping during the run: true or false
    /// (overrides group.idle_poll).
    #[arg(long)]
    idle_poll: Option<bool>,
    /// The cameras render the next tick's pose while the cycle idles and
    /// send it at the tick: true or false (overrides group.render_ahead).
    #[arg(long)]
    render_ahead: Option<bool>,
    /// A member silent this long is hung, ms (overrides
    /// group.heartbeat_deadline_ms). On a shared or virtual machine under
    /// load, members can be held up for tens of milliseconds without being
    /// hung; raise it there.
    #[arg(long)]
    heartbeat_deadline_ms: Option<u64>,
    /// Print only the report's summary line.
    #[arg(long, short)]
    quiet: bool,
    /// The `learn` scenario: learn online through the group from this
    /// many targets (default: training.targets of the config).
    #[arg(long, default_value_t = 0)]
    learn_targets: usize,
    /// The `learn` scenario: start from the maps of --maps, not fresh ones.
    #[arg(long)]
    learn_from_maps: bool,
    /// The `learn` scenario: write the learned maps here.
    #[arg(long, default_value = "out/learned.vmmap")]
    learn_save: PathBuf,
    /// Inject a fault: ACTION:PROCESS@SECONDS, e.g. kill:camera1@2.0s
    /// (actions kill, stop, term; seconds after the group is up), or
    /// ACTION:PROCESS@moving+SECONDS (seconds after the arm first
    /// follows a route).
    /// Repeatable; each appears in the report with its detection,
    /// restart and recovery times. On two hosts the link takes
    /// cut:link@SECONDS+MILLISms (nothing crosses for that long) and
    /// delay:link@SECONDS+MILLISms (from then on, one direction that much
    /// slower).
    #[arg(long, value_parser = inject)]
    inject: Vec<Injected>,
    /// Run one host of a group split over two (see the config's
    /// `[hosts]`): `cell` leads the run (the scenario, the report) and
    /// prints the run id that `control` is started with.
    #[arg(long, value_enum, conflicts_with = "split")]
    host: Option<supervisor::hosts::Host>,
    /// Run both hosts of the split here: this supervisor runs the cell,
    /// and starts the control host's as a child, linked over Zenoh (a
    /// Unix socket unless --link-endpoint names another endpoint).
    #[arg(long)]
    split: bool,
    /// With --split: the control host in a network namespace of its own,
    /// joined to this one by a veth pair, the bridges on TCP over it (link
    /// faults then take the pair down, or delay it by tc netem where the
    /// kernel has it). Needs root and `ip`; otherwise, and by default, the
    /// hosts share a Unix socket.
    #[arg(long, requires = "split")]
    netns: bool,
    /// The run id the cell's supervisor printed (`--host control`).
    #[arg(long, value_parser = run_id)]
    run_id: Option<vm_msgs::RunId>,
    /// The bridge's endpoint instead of `[hosts]`'s: the cell listens on
    /// it, the control host connects to it (e.g. tcp/127.0.0.1:7447).
    #[arg(long)]
    link_endpoint: Option<String>,
    /// Record the run to this MCAP file (Foxglove opens it; `supervisor
    /// replay` replays it): every small message each cycle, the camera
    /// frames every --frame-every cycles. The recorder is off the cycle
    /// path; what it cannot keep it drops, and the report counts it.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Exit 3 when the run breaks an error threshold of [group]
    /// (error_miss_ratio: deadline misses; error_p99_ratio: the e2e p99 as
    /// a share of the period), for CI. The report lists what it broke.
    #[arg(long)]
    check: bool,
    /// With --record: keep the camera frames of every this many cycles
    /// (default: group.record_frame_every; 1 for a replay; 0 for none).
    #[arg(long, requires = "record")]
    frame_every: Option<u64>,
}

/// A fault on a member or on the link.
#[derive(Clone, Debug)]
pub enum Injected {
    Member(supervisor::Fault),
    Link(supervisor::hosts::LinkFault),
}

fn inject(s: &str) -> Result<Injected, String> {
    match supervisor::hosts::LinkFault::is_link(s) {
        true => s.parse().map(Injected::Link),
        false => s.parse().map(Injected::Member),
    }
}

fn run_id(s: &str) -> Result<vm_msgs::RunId, String> {
    u64::from_str_radix(s, 16)
        .ok()
        .filter(|&v| v != 0)
        .map(vm_msgs::RunId)
        .ok_or_else(|| format!("{s:?} is no run id: the hex number the cell's supervisor printed"))
}

impl RunArgs {
    /// The run's options, the report path, and the config file; bad
    /// values are bad input.
    pub fn options(self) -> anyhow::Result<(RunOptions, Option<PathBuf>, bool)> {
        for (name, v) in [
            ("--duration-s", self.duration_s),
            ("--timeout-s", self.timeout_s),
            ("--goal-timeout-s", Some(self.goal_timeout_s)),
        ] {
            if let Some(d) = v.filter(|d| !(*d > 0.0 && d.is_finite())) {
                let e = format!("{name} {d}: must be a positive number of seconds");
                return Err(BadInput(e).into());
            }
        }
        let bin_dir = bin_dir(self.bin_dir)?;
        let opts = RunOptions {
            config_path: self.config.clone(),
            scenario: self.scenario,
            duration_s: self.duration_s,
            timeout_s: self.timeout_s,
            goal_timeout_s: self.goal_timeout_s,
            allow_other_cell: self.allow_other_cell,
            maps_given: self.maps.is_some(),
            maps: self
                .maps
                .unwrap_or_else(|| supervisor::setup::own_maps_path(&self.config)),
            bin_dir,
            ipc_prefix: self.ipc_prefix,
            ipc_root: self.ipc_root,
            bare: self.bare,
            seed: self.seed,
            period_us: self.period_us,
            cycle_cpu: self.cycle_cpu,
            idle_poll: self.idle_poll,
            render_ahead: self.render_ahead,
            heartbeat_deadline_ms: self.heartbeat_deadline_ms,
            verbose: !self.quiet,
            figures: (!self.no_figures && !self.bare).then_some(self.figures),
            learn_targets: self.learn_targets,
            learn_from_maps: self.learn_from_maps,
            learn_save: self.learn_save,
            inject: self
                .inject
                .iter()
                .filter_map(|f| match f {
                    Injected::Member(m) => Some(m.clone()),
                    Injected::Link(_) => None,
                })
                .collect(),
            link_faults: self
                .inject
                .iter()
                .filter_map(|f| match f {
                    Injected::Link(l) => Some(l.clone()),
                    Injected::Member(_) => None,
                })
                .collect(),
            host: self.host,
            split: self.split,
            netns: self.netns,
            hosts: None,
            run_id: self.run_id,
            link_endpoint: self.link_endpoint,
            record: self.record.map(|out| supervisor::record::RecordOptions {
                out,
                frame_every: self.frame_every,
            }),
        };
        if let Some(r) = &self.report {
            supervisor::report::check_writable_file(r)
                .map_err(|e| BadInput(format!("--report {e}")))?;
        }
        if let Some(f) = &opts.figures {
            supervisor::report::check_writable_dir(f)
                .map_err(|e| BadInput(format!("--figures {e}")))?;
        }
        Ok((opts, self.report, self.check))
    }
}
