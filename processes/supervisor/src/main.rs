//! `supervisor`: starts the visuo-motor process group, watches and restarts
//! its members, runs a scenario and writes the cycle-latency report.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use supervisor::{supervise, RunOptions};
use vm_ipc::{BadInput, Termination};

/// Supervisor of the visuo-motor process group: servo_sim, camera_sim ×3,
/// tracker and som_controller on iceoryx2 shared memory.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Start the group, run a scenario, stop the group, report.
    ///
    /// Trains the maps first if the map file does not exist. Without
    /// --duration-s a named scenario runs until its goal is reached.
    Run {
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
        /// Give up on reaching the goal after this many seconds.
        #[arg(long, default_value_t = 120.0)]
        timeout_s: f64,
        /// Write the JSON report here.
        #[arg(long)]
        report: Option<PathBuf>,
        /// The map file (trained first if missing).
        #[arg(long, default_value = "out/maps.vmmap")]
        maps: PathBuf,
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
        /// restart and recovery times.
        #[arg(long)]
        inject: Vec<supervisor::Fault>,
    },
}

fn main() {
    vm_ipc::init_logging();
    vm_ipc::run_main("supervisor", || {
        let cli: Cli = vm_ipc::parse_args()?;
        let term = Termination::install();
        match cli.cmd {
            Cmd::Run {
                config,
                scenario,
                duration_s,
                timeout_s,
                report,
                maps,
                figures,
                no_figures,
                bin_dir,
                ipc_prefix,
                ipc_root,
                bare,
                seed,
                period_us,
                quiet,
                learn_targets,
                learn_from_maps,
                learn_save,
                inject,
            } => {
                if let Some(d) = duration_s {
                    if !(d > 0.0 && d.is_finite()) {
                        return Err(BadInput(format!(
                            "--duration-s {d}: must be a positive number of seconds"
                        ))
                        .into());
                    }
                }
                let doc = vm_ipc::load_document(&config)?;
                let mut cfg = vm_ipc::config_part(vm_sim::Config::from_document(&doc))?;
                cfg.group = vm_ipc::load_group(&doc)?;
                let bin_dir = match bin_dir {
                    Some(d) => d,
                    None => std::env::current_exe()?
                        .parent()
                        .map(|p| p.to_path_buf())
                        .unwrap_or_default(),
                };
                let opts = RunOptions {
                    config_path: config,
                    scenario,
                    duration_s,
                    timeout_s,
                    maps,
                    bin_dir,
                    ipc_prefix,
                    ipc_root,
                    bare,
                    seed,
                    period_us,
                    verbose: !quiet,
                    figures: (!no_figures && !bare).then_some(figures),
                    learn_targets,
                    learn_from_maps,
                    learn_save,
                    inject,
                };
                let r = supervise(cfg, &opts, &term)?;
                if let Some(path) = &report {
                    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
                        std::fs::create_dir_all(dir)?;
                    }
                    std::fs::write(path, serde_json::to_string_pretty(&r)?)
                        .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
                }
                let e = &r.e2e_latency_us;
                println!(
                    "{}{}: {} ({:.1} s), {} cycles at {} µs, {} deadline misses ({:.3} %), e2e p50 {:.0} µs p99 {:.0} µs max {:.0} µs, {} collisions, min clearance {:.1} mm, goal reached: {} ({} goals), final error {:.3} px, restarts {}",
                    r.scenario,
                    if r.bare { " (bare chain)" } else { "" },
                    r.ended,
                    r.wall_s,
                    r.cycles,
                    r.period_us,
                    r.deadline_misses,
                    100.0 * r.deadline_miss_rate,
                    e.p50,
                    e.p99,
                    e.max,
                    r.collisions,
                    r.min_clearance_m * 1e3,
                    r.goal_reached,
                    r.goals_reached,
                    r.final_error_px,
                    r.restarts.values().sum::<u32>(),
                );
                for f in &r.faults {
                    let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.0} ms"));
                    println!(
                        "fault {}: detected after {}, restarted after {}, back after {}{}{}",
                        f.fault,
                        ms(f.detected_after_ms),
                        ms(f.restarted_after_ms),
                        ms(f.recovered_after_ms),
                        f.stale_after_cycles
                            .map_or(String::new(), |c| format!(", stale after {c} cycle(s)")),
                        match (f.map_switch_after_cycles, f.map_after) {
                            (Some(c), Some(m)) =>
                                format!(", map {} to map {m} after {c} cycle(s)", f.map_before),
                            _ => String::new(),
                        }
                    );
                }
                let drops: Vec<String> = r
                    .dropped_messages
                    .iter()
                    .filter(|(_, d)| d.other_run + d.wrong_sender + d.malformed > 0)
                    .map(|(k, d)| format!("{k} {}/{}/{}", d.other_run, d.wrong_sender, d.malformed))
                    .collect();
                if !drops.is_empty() {
                    println!(
                        "dropped messages (another run / unexpected sender / malformed): {}",
                        drops.join(", ")
                    );
                }
                if r.map_switches > 0 {
                    println!("map switches after a lost camera: {}", r.map_switches);
                }
                if r.top_stale_cycles > 0 {
                    println!(
                        "camera 3 stale in {} commanded cycles; the command moved in {} of them (largest {:.4}°)",
                        r.top_stale_cycles, r.moved_on_stale_top, r.max_motion_on_stale_top_deg
                    );
                }
                if let Some(l) = &r.learned {
                    println!(
                        "learned online: mean error {:.3} px over {} test targets, {} colliding poses",
                        l["mean_error_px"].as_f64().unwrap_or(f64::NAN),
                        l["targets"],
                        l["colliding_poses"]
                    );
                }
                if let Some(why) = &r.failure {
                    // After the report is written: the exit is non-zero.
                    anyhow::bail!("{why}");
                }
                if !quiet && !r.bare {
                    println!(
                        "tracker error {:.4} px mean, {:.4} px max over {} markers; changeovers {} (largest jump {:.2}°)",
                        r.tracker_error_px.mean,
                        r.tracker_error_px.max,
                        r.tracker_error_px.count,
                        r.changeovers,
                        r.max_joint_jump_deg_at_changeover
                    );
                    if let Some(f) = &opts.figures {
                        println!("figures: {}/camera{{1,2,3}}-run.png", f.display());
                    }
                }
                Ok(())
            }
        }
    })
}
