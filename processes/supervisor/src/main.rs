//! `supervisor`: starts the visuo-motor process group, watches and restarts
//! its members, runs a scenario and writes the cycle-latency report. The
//! command line is in `cli.rs`; the run is [`supervisor::supervise`].

mod cli;

use cli::{Cli, Cmd};
use vm_ipc::Termination;

fn main() {
    vm_node::main("supervisor", |cli: Cli| {
        let term = Termination::install();
        let Cmd::Run(args) = cli.cmd;
        let (opts, report) = args.options()?;
        let doc = vm_node::load_document(&opts.config_path)?;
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
        Ok(())
    })
}
