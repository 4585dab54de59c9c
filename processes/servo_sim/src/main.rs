//! `servo_sim`: the cell's hardware and clock master (`stage.rs`): joint
//! dynamics, ground truth and the cycle's clock. It reports every finished
//! cycle, with all its stamps, to the supervisor.

use clap::Parser;
use servo_sim::stage;
use std::path::PathBuf;
use vm_msgs::{Sender, MAX_JOINTS};
use vm_node::{config_part, BadInput, Node};
use vm_world::WorldSpec;

/// The joint servo simulator of the visuo-motor cell (started by the supervisor).
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// The cell's config file.
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// Start pose, comma-separated radians (default: all zero). A restarted
    /// servo is given the pose the arm had.
    #[arg(long, allow_hyphen_values = true)]
    start_rad: Option<String>,
    /// Publish and wait without dynamics or ground truth (the bare-chain
    /// benchmark).
    #[arg(long)]
    bare: bool,
    /// Clamp out-of-range commands to the joint limits instead of refusing
    /// them (online learning: the learner may ask beyond the limits and
    /// learns from where the arm went; NaN is still refused).
    #[arg(long)]
    clamp_commands: bool,
    /// Joint speed limit, deg/s (default: group.servo_max_velocity_degps).
    #[arg(long)]
    max_velocity_degps: Option<f64>,
    /// When a tick's command has not come by its deadline, act on the
    /// newest one computed from a state at most this old instead of holding
    /// (a controller on another host, over a link), µs; 0: only the tick's
    /// own. The cycle counts as missed either way.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=1_000_000))]
    command_max_age_us: u64,
    /// Run without a supervisor (for debugging by hand): the run id is then
    /// the standalone one, so this servo takes commands only from other
    /// standalone members, never from a supervised run.
    #[arg(long)]
    standalone: bool,
}

fn main() {
    vm_node::main("servo_sim", |args: Args| {
        let run = vm_node::member_run_id("servo_sim", args.standalone)?;
        let doc = vm_node::load_document(&args.config)?;
        let world = config_part(WorldSpec::from_document(&doc))?;
        let mut group = vm_node::load_group(&doc)?;
        let n = world.arm.joints.len();
        let start = match &args.start_rad {
            Some(t) => {
                servo_sim::parse_pose(t, n).map_err(|e| BadInput(format!("--start-rad: {e}")))?
            }
            None => [0.0; MAX_JOINTS],
        };
        if let Some(v) = args.max_velocity_degps {
            if !(v > 0.0 && v <= 36_000.0) {
                let e = format!("--max-velocity-degps {v}: must be in (0, 36000]");
                return Err(BadInput(e).into());
            }
            group.servo_max_velocity_radps = v.to_radians();
        }
        let mut hw = servo_sim::Hardware::new(&world, &group, &start[..n]);
        hw.set_clamp(args.clamp_commands);
        let node = Node::open(run, "servo", Sender::Servo)?;
        let mut stage = stage::ServoStage::new(&node, hw, n, group.period_us, args.bare)?
            .with_command_max_age(args.command_max_age_us / group.period_us);
        if group.render_ahead && !args.bare {
            stage = stage.with_ahead(&node, group.render_ahead_min_left)?;
        }
        vm_node::run(node, &mut stage)
    })
}
