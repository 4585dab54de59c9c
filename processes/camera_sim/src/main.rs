//! `camera_sim --camera K`: one simulated camera of the cell. Each time the
//! servo publishes a `JointState` it publishes the frame with the tick's
//! number, rendered straight into a loaned shared-memory sample: ahead of
//! the tick when the servo published the tick's state early
//! (`group.render_ahead`), else at the tick (`stage.rs`).

use camera_sim::stage;
use clap::Parser;
use std::path::PathBuf;
use vm_msgs::Sender;
use vm_node::{config_part, Node};
use vm_world::WorldSpec;

/// A simulated camera of the visuo-motor cell (started by the supervisor).
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// Which camera: 1 and 2 look from the sides, 3 from the top.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=3))]
    camera: u32,
    /// The cell's config file.
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// Publish frames without rendering (the bare-chain benchmark).
    #[arg(long)]
    bare: bool,
    /// Run without a supervisor (for debugging by hand): it then renders
    /// only for a standalone servo, never for a supervised run.
    #[arg(long)]
    standalone: bool,
}

fn main() {
    vm_node::main("camera_sim", |args: Args| {
        let run = vm_node::member_run_id("camera_sim", args.standalone)?;
        let doc = vm_node::load_document(&args.config)?;
        let world = config_part(WorldSpec::from_document(&doc))?;
        let group = vm_node::load_group(&doc)?;
        let k = args.camera as usize;
        let sender = [Sender::Camera1, Sender::Camera2, Sender::Camera3][k - 1];
        let node = Node::open(run, &format!("camera{k}"), sender)?;
        let mut stage = stage::CameraStage::new(&node, &world, &group, k, args.bare)?;
        vm_node::run(node, &mut stage)?;
        let (ahead, at_tick) = stage.frames_sent();
        tracing::debug!(
            camera = k,
            fresh_buffers = stage.fresh_buffers(),
            ahead,
            at_tick,
            "stopped"
        );
        Ok(())
    })
}
