//! `supervisor`: starts the visuo-motor process group, watches and restarts
//! its members, runs a scenario and writes the cycle-latency report. The
//! command line is in `cli.rs`; the run is [`supervisor::supervise`].

mod cli;

use cli::{Cli, Cmd, ReplayArgs};
use vm_ipc::Termination;

/// Exit status of a replay that differs from its recording (`--compare`).
const DIFFERS: i32 = 3;
/// Exit status of a run that broke an error threshold (`--check`).
const CHECK_FAILED: i32 = 3;

fn replay(args: &ReplayArgs) -> anyhow::Result<()> {
    let opts = args.options()?;
    let r = supervisor::replay::replay(&opts)?;
    if let Some(path) = &args.report {
        std::fs::write(path, serde_json::to_string_pretty(&r)?)
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
    }
    vm_node::outln!(
        "replay of {}: {} of {} observations and {} of {} commands as recorded, {} routes taken ({:.1} s){}",
        r.file,
        r.observations_equal,
        r.observations,
        r.commands_equal,
        r.commands,
        r.routes_taken,
        r.wall_s,
        match r.tail_not_replayed {
            0 => String::new(),
            n => format!("; the last {n} cycle(s), recorded after a camera's last frame, not replayed"),
        }
    );
    for (what, d) in [
        ("observation", &r.first_observation_divergence),
        ("command", &r.first_command_divergence),
        ("controller status", &r.first_status_divergence),
    ] {
        if let Some(d) = d {
            vm_node::outln!(
                "first {what} that differs: tick {} (cycle {}): {}",
                d.tick,
                d.cycle,
                d.what
            );
        }
    }
    if args.compare && !r.identical() {
        vm_node::errln!("supervisor: error: the replay differs from the recording");
        std::process::exit(DIFFERS);
    }
    Ok(())
}

fn main() {
    vm_node::main("supervisor", |cli: Cli| {
        let term = Termination::install();
        let args = match cli.cmd {
            Cmd::Run(args) => *args,
            Cmd::Replay(args) => return replay(&args),
        };
        let (mut opts, report, check) = args.options()?;
        let doc = vm_node::load_document(&opts.config_path)?;
        if opts.host.is_some() || opts.split {
            opts.hosts = Some(vm_node::config_part(doc.hosts())?);
        }
        opts.check_hosts()?;
        let mut cfg = vm_node::config_part(vm_sim::Config::from_document(&doc))?;
        cfg.group = vm_node::load_group(&doc)?;
        let r = supervisor::supervise(cfg, &opts, &term)?;
        if let Some(path) = &report {
            if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)?;
            }
            std::fs::write(path, serde_json::to_string_pretty(&r)?)
                .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
        }
        supervisor::report::print_summary(&r, opts.verbose, opts.figures.as_deref());
        // After the report is written: the exit is non-zero.
        if let Some(why) = &r.failure {
            anyhow::bail!("{why}");
        }
        if let Some(why) = &r.missed {
            anyhow::bail!("{why}");
        }
        if let Some(why) = &r.figures_error {
            anyhow::bail!("the figures were not written: {why}");
        }
        if check && !r.check_failed.is_empty() {
            vm_node::errln!(
                "supervisor: error: the run fails --check: {}",
                r.check_failed.join("; ")
            );
            std::process::exit(CHECK_FAILED);
        }
        Ok(())
    })
}
