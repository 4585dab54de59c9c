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
    /// Wait for every camera's frame until the frame deadline, even a
    /// camera that has been silent for cycles (`supervisor replay` runs it
    /// so: it never sends the frames of cameras stale in the recording).
    #[arg(long)]
    wait_for_every_camera: bool,
}

fn main() {
    vm_node::main("tracker", |args: Args| {
        let run = vm_node::member_run_id("tracker", args.standalone)?;
        let doc = vm_node::load_document(&args.config)?;
        let group = vm_node::load_group(&doc)?;
        let node = Node::open(run, "tracker", Sender::Tracker)?;
        let mut stage = stage::TrackerStage::new(&node, &group, args.bare)?;
        if args.wait_for_every_camera {
            stage = stage.wait_for_every_camera();
        }
        vm_node::run(node, &mut stage)
    })
}
