//! `tracker`: finds the markers in each cycle's three frames and publishes
//! the `Observation` (`stage.rs`). It reads only the `[group]` part of the
//! config, and links neither the simulator nor the learner.

use clap::Parser;
use std::path::PathBuf;
use tracker::stage;
use vm_msgs::Sender;
use vm_node::Node;

/// The marker tracker of the visuo-motor cell (started by the supervisor).
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// The cell's config file.
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// Forward frames without looking at them (the bare-chain benchmark).
    #[arg(long)]
    bare: bool,
    /// Run without a supervisor (for debugging by hand): it then reads
    /// only standalone cameras, never a supervised run's.
    #[arg(long)]
    standalone: bool,
}

fn main() {
    vm_node::main("tracker", |args: Args| {
        let run = vm_node::member_run_id("tracker", args.standalone)?;
        let doc = vm_node::load_document(&args.config)?;
        let group = vm_node::load_group(&doc)?;
        let node = Node::open(run, "tracker", Sender::Tracker)?;
        let mut stage = stage::TrackerStage::new(&node, &group, args.bare)?;
        vm_node::run(node, &mut stage)
    })
}
