//! `servo_sim`: the cell's hardware and clock master. Every period (an
//! absolute-deadline sleep, so lateness does not accumulate) it applies the
//! command of the last tick, publishes `JointState` k and wakes the
//! cameras; then it waits for `JointCommand` k until the next deadline. A
//! command that has not come by then is a deadline miss: the servo holds.
//! It reports every finished cycle, with all its stamps, to the supervisor.

use clap::Parser;
use std::path::PathBuf;
use vm_ipc::{now_ns, BadInput, Heartbeater, Ipc, ParentWatch, Termination};
use vm_msgs::{
    service, CycleReport, Header, JointCommand, JointState, SceneGoal, Sender, Trace, MAX_JOINTS,
};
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
    /// Run without a supervisor (for debugging by hand): the run id is then
    /// the standalone one, so this servo takes commands only from other
    /// standalone members, never from a supervised run.
    #[arg(long)]
    standalone: bool,
}

fn main() {
    vm_ipc::init_logging();
    vm_ipc::run_main("servo_sim", || {
        let args: Args = vm_ipc::parse_args()?;
        run(&args)
    })
}

fn run(args: &Args) -> anyhow::Result<()> {
    let run = vm_ipc::member_run_id("servo_sim", args.standalone)?;
    let doc = vm_ipc::load_document(&args.config)?;
    let world = vm_ipc::config_part(WorldSpec::from_document(&doc))?;
    let mut group = vm_ipc::load_group(&doc)?;
    let n = world.arm.joints.len();
    let start = match &args.start_rad {
        Some(t) => servo_sim::parse_pose(t, n)
            .map_err(|e| anyhow::Error::new(BadInput(format!("--start-rad: {e}"))))?,
        None => [0.0; MAX_JOINTS],
    };
    let term = Termination::install();
    let mut parent = ParentWatch::new();
    if let Some(v) = args.max_velocity_degps {
        if !(v > 0.0 && v <= 36_000.0) {
            return Err(
                BadInput(format!("--max-velocity-degps {v}: must be in (0, 36000]")).into(),
            );
        }
        group.servo_max_velocity_radps = v.to_radians();
    }
    let mut hw = servo_sim::Hardware::new(&world, &group, &start[..n]);
    hw.set_clamp(args.clamp_commands);
    let ipc = Ipc::from_env("servo")?;
    let states = ipc.publisher::<JointState>(service::JOINT_STATE)?;
    let wake = ipc.notifier(service::event::JOINT_STATE)?;
    let commands = ipc.subscriber::<JointCommand>(service::JOINT_COMMAND)?;
    let command_came = ipc.listener(service::event::JOINT_COMMAND)?;
    let goals = ipc.subscriber::<SceneGoal>(service::SCENE_GOAL)?;
    let reports = ipc.publisher::<CycleReport>(service::CYCLE_REPORT)?;
    let mut hb = Heartbeater::new(&ipc, run, Sender::Servo)?;
    let period_ns = group.period_us * 1000;
    let mut engaged = false; // the loop has closed once: misses count from then
    let mut last_cmd: Option<(JointCommand, u64)> = None;
    let mut seq = 0u64;
    let mut deadline = now_ns() + period_ns;
    let mut exec_ns = 0u64;
    let mut last_state: Option<JointState> = None;
    let mut precomputed: Option<(JointState, u64)> = None;
    let mut pre_ns = 0u64;
    vm_ipc::enter_realtime();
    hb.beat(0, 0);
    while !term.requested() && !parent.orphaned() {
        vm_ipc::sleep_until_ns(deadline);
        let t_tick = now_ns();
        // Skip whole periods that were lost (a preempted process), counting
        // none of them twice.
        while deadline + period_ns <= t_tick {
            deadline += period_ns;
        }
        deadline += period_ns;
        if let Some(g) = vm_ipc::latest_from(&goals, run, Sender::Supervisor, &mut hb.dropped) {
            match g.validate() {
                Ok(()) => hw.set_goal(g.goal_m, g.goal_id),
                Err(_) => hb.dropped.invalid(),
            }
        }
        // The command answering the last tick, if it came in time.
        let answered = last_cmd.filter(|(c, _)| c.header.seq == seq);
        // Report the cycle that just closed.
        if let Some(prev) = &last_state {
            let mut trace = answered.map_or(Trace::default(), |(c, t_in)| {
                let mut t = c.trace;
                t.command_in_ns = t_in;
                t
            });
            trace.state_sent_ns = prev.header.stamp_ns;
            trace.servo_exec_ns = exec_ns;
            let clear = prev.clearance_m[..n]
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            let report = CycleReport {
                header: Header::new(run, Sender::Servo, seq, t_tick),
                trace,
                joint_rad: prev.joint_rad,
                command_rad: answered.map_or([0.0; MAX_JOINTS], |(c, _)| c.joint_rad),
                min_clearance_m: clear,
                goal_m: prev.goal_m,
                goal_id: prev.goal_id,
                rejected_commands: prev.rejected_commands,
                deadline_misses: prev.deadline_misses,
                collision: prev.collision,
                missed: (engaged && answered.is_none()) as u32,
                n_joints: n as u32,
                // A refused command's map may be anything: none then.
                map: answered
                    .filter(|(c, _)| c.validate(n).is_ok())
                    .map_or(0, |(c, _)| c.map),
            };
            vm_ipc::send(&reports, report);
        }
        engaged |= answered.is_some();
        seq += 1;
        // The state was computed ahead when the command came in time (the
        // next tick's state depends on nothing else); else it is computed now.
        let mut js = match precomputed.take() {
            Some((s, _)) if !args.bare && answered.is_some() => s,
            _ if args.bare => last_state.unwrap_or_else(|| hw.tick(None, false, seq)),
            _ => {
                pre_ns = 0;
                hw.tick(answered.as_ref().map(|(c, _)| c), engaged, seq)
            }
        };
        js.header = Header::new(run, Sender::Servo, seq, 0);
        let (goal_m, goal_id) = hw.goal();
        js.goal_m = goal_m;
        js.goal_id = goal_id;
        let t_sent = now_ns();
        exec_ns = t_sent - t_tick + pre_ns;
        js.header.stamp_ns = t_sent;
        vm_ipc::send(&states, js);
        let _ = wake.notify();
        last_state = Some(js);
        // Wait for this tick's command until the next deadline. Only this
        // run's controller commands; anything else on the service (another
        // group on the same prefix, a stray publisher) is dropped and
        // counted. A malformed command of this run is counted as dropped
        // and does not end the wait: a valid one for the tick still wins,
        // and if none comes the malformed one is refused (counted in
        // `rejected_commands`, the arm holds).
        loop {
            let now = now_ns();
            if now >= deadline {
                break;
            }
            if vm_ipc::wait_event_until(&command_came, deadline) {
                let t_in = now_ns();
                let mut got = false;
                while let Ok(Some(c)) = commands.receive() {
                    if let Err(why) = c.header.check_origin(run, Sender::Controller) {
                        hb.dropped.foreign(why);
                        continue;
                    }
                    if c.header.seq != seq {
                        continue;
                    }
                    let valid = c.validate(n).is_ok();
                    if !valid {
                        hb.dropped.invalid();
                    }
                    if !got {
                        // A malformed one stays only as the tick's fallback.
                        last_cmd = Some((*c, t_in));
                        got = valid;
                    }
                }
                if got {
                    if !args.bare {
                        let t = now_ns();
                        let c = last_cmd.expect("just set").0;
                        precomputed = Some((hw.tick(Some(&c), true, seq + 1), seq + 1));
                        pre_ns = now_ns() - t;
                    }
                    break;
                }
            }
        }
        hb.cycle();
        hb.beat(seq, exec_ns);
    }
    Ok(())
}
