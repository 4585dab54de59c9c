//! `som_controller`: the cell's controller (`stage.rs`). It reads the
//! joint count and the `[som]`, `[planner]` and `[group]` parts of the
//! config, and links nothing of the simulator.

use clap::Parser;
use som_controller::{learn, stage};
use std::path::PathBuf;
use vm_msgs::Sender;
use vm_node::{BadInput, Node};

/// The SOM controller of the visuo-motor cell (started by the supervisor).
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// The cell's config file (the controller reads its som, planner and
    /// group sections only).
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// The trained maps.
    #[arg(long, default_value = "out/maps.vmmap")]
    maps: PathBuf,
    /// Camera (1–3) to plan one-map routes in (default: the front camera
    /// that sees both ends).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=3))]
    plan_camera: Option<u32>,
    /// Answer each observation at once without any work (the bare-chain
    /// benchmark).
    #[arg(long)]
    bare: bool,
    /// Learn online through the loop from this many targets (the supervisor
    /// shows them one by one), instead of following routes.
    #[arg(long)]
    learn: Option<usize>,
    /// With --learn: start from the maps of --maps instead of fresh ones.
    #[arg(long)]
    learn_from_maps: bool,
    /// With --learn: write the learned maps here.
    #[arg(long, default_value = "out/learned.vmmap")]
    save: PathBuf,
    /// With --learn: the learner's seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Replaying a recording (`supervisor replay`): take each planned route
    /// at the cycle the replay's cue names, waiting for the planner.
    #[arg(long, conflicts_with_all = ["learn", "bare"])]
    replay: bool,
    /// Take a map file trained on another cell (refused otherwise).
    #[arg(long)]
    allow_other_cell: bool,
    /// Plan around the obstacle views a `zenoh_bridge --views` on the
    /// cameras' host sends (this controller runs on another host, where
    /// the frames are not).
    #[arg(long, conflicts_with_all = ["learn", "replay"])]
    views: bool,
    /// Run without a supervisor (for debugging by hand): it then reads and
    /// commands only standalone members, never a supervised run.
    #[arg(long)]
    standalone: bool,
}

fn main() {
    vm_node::main("som_controller", |args: Args| {
        let run = vm_node::member_run_id("som_controller", args.standalone)?;
        let cfg = stage::Settings::load(&args.config)?;
        let Some(total) = args.learn else {
            let file = stage::load_maps(&args.maps, cfg.n, &cfg.cell, args.allow_other_cell)?;
            let node = Node::open(run, "controller", Sender::Controller)?;
            let plan_camera = args.plan_camera.map(|c| c as usize - 1);
            let mut stage = stage::RouteStage::new(
                &node,
                &cfg,
                file,
                plan_camera,
                args.bare,
                args.replay,
                args.views,
            )?;
            return vm_node::run(node, &mut stage);
        };
        if total == 0 {
            return Err(BadInput("--learn needs at least one target".into()).into());
        }
        let start = match args.learn_from_maps {
            true => {
                Some(stage::load_maps(&args.maps, cfg.n, &cfg.cell, args.allow_other_cell)?.maps)
            }
            false => None,
        };
        let setup = vm_control::LearnSetup::from_som(&cfg.som);
        let save = args.save.clone();
        let (to, from) = learn::spawn(setup, cfg.n, start, total, args.seed, save, cfg.cell);
        let lp = learn::LearnLoop::new(to, from, cfg.n);
        let node = Node::open(run, "controller", Sender::Controller)?;
        let mut stage = stage::LearnStage::new(&node, cfg.n, lp)?;
        vm_node::run(node, &mut stage)
    })
}
