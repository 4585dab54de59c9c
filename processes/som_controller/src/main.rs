//! `som_controller`: the cell's controller. Each `Observation` wakes it; it
//! answers with the `JointCommand` for the same tick. Routes are planned on
//! a worker thread ([`vm_control::PlannerThread`]); meanwhile, and whenever
//! the observation is not usable, the command holds.

use clap::Parser;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;
use vm_cell::{Sighting, MAX_JOINTS, NUM_CAMERAS};
use vm_control::{ControlParams, Controller, Mode, PlanJob, PlannerThread, RouteContext, Sensed};
use vm_ipc::{now_ns, BadInput, Heartbeater, Ipc, ParentWatch, Termination};
use vm_msgs::{
    controller_state as cs, pixel, service, CameraFrame, Header, JointCommand, JointState,
    Observation, Sender, FRAME_PIXELS, FRAME_SIDE_PX,
};
use vm_planner::Mask;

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
}

mod learn;

fn main() {
    vm_ipc::init_logging();
    vm_ipc::run_main("som_controller", || {
        let args: Args = vm_ipc::parse_args()?;
        run(&args)
    })
}

fn mode_code(m: Mode) -> u32 {
    match m {
        Mode::Idle => cs::IDLE,
        Mode::Planning => cs::PLANNING,
        Mode::Following => cs::FOLLOWING,
        Mode::Reached => cs::REACHED,
        Mode::Holding => cs::HOLDING,
        Mode::Failed => cs::FAILED,
    }
}

fn run(args: &Args) -> anyhow::Result<()> {
    let cfg = vm_ipc::load_config(&args.config)?;
    if let Some(total) = args.learn {
        return run_learning(args, &cfg, total);
    }
    let file = vm_mapfile::MapFile::load(&args.maps).map_err(|e| {
        anyhow::Error::new(BadInput(format!("map file {}: {e}", args.maps.display())))
    })?;
    let n = cfg.arm.joints.len();
    if file.maps[0].n_joints() != n {
        return Err(anyhow::Error::new(BadInput(format!(
            "map file {} is for {} joints, the config has {n}",
            args.maps.display(),
            file.maps[0].n_joints()
        ))));
    }
    let term = Termination::install();
    let parent = ParentWatch::new();
    let period_s = cfg.group.period_us as f64 * 1e-6;
    let params = ControlParams {
        output: cfg.som.output,
        feedback_steps: cfg.planner.feedback_steps,
        reach_tolerance_px: cfg.planner.reach_tolerance_px,
        max_step_rad: cfg.group.controller_max_joint_speed_radps * period_s,
        settle_rad: cfg.group.controller_settle_rad,
        goal_change_px: cfg.group.goal_change_px,
    };
    let cams = [file.maps[0].cameras(), file.maps[1].cameras()];
    let maps = Arc::new(file.maps);
    let side = FRAME_SIDE_PX;
    let ctx = RouteContext::new(
        std::array::from_fn(|_| Mask::new(side, side)),
        cams,
        &file.database,
        cfg.planner.margin_px,
    );
    let rp = vm_control::RouteParams {
        margin_px: cfg.planner.margin_px,
        step_px: cfg.planner.step_px,
        relative_tolerance: cfg.planner.relative_tolerance,
        max_iterations: cfg.planner.max_iterations,
        mid_target_spacing_px: cfg.planner.mid_target_spacing_px,
    };
    let planner = PlannerThread::spawn(
        maps.clone(),
        ctx,
        rp,
        side,
        pixel::OBSTACLE,
        args.plan_camera.map(|c| c as usize - 1),
    );
    let mut controller = Controller::new(maps, n, params);
    let mut frame_buf: Option<vm_control::Frames> =
        Some(Box::new(std::array::from_fn(|_| vec![0u8; FRAME_PIXELS])));

    let ipc = Ipc::from_env("controller")?;
    let observations = ipc.subscriber::<Observation>(service::OBSERVATION)?;
    let wake = ipc.listener(service::event::OBSERVATION)?;
    let states = ipc.subscriber::<JointState>(service::JOINT_STATE)?;
    let frames: Vec<_> = (0..NUM_CAMERAS)
        .map(|c| ipc.subscriber::<CameraFrame>(service::CAMERA_FRAME[c]))
        .collect::<Result<_, _>>()?;
    let commands = ipc.publisher::<JointCommand>(service::JOINT_COMMAND)?;
    let done = ipc.notifier(service::event::JOINT_COMMAND)?;
    let mut hb = Heartbeater::new(&ipc, Sender::Controller)?;
    let mut joint_state: Option<JointState> = None;
    let mut last_plan_ms = 0.0;
    let mut seq = 0u64;
    let mut last_stamp = 0u64;
    vm_ipc::enter_realtime();
    hb.beat(0, 0, cs::IDLE, 0, [f64::NAN; 4]);
    while !term.requested() && !parent.orphaned() {
        if !vm_ipc::wait_event(&wake, Duration::from_millis(5)) {
            hb.keep_alive(seq, 5_000_000);
            continue;
        }
        let Some(obs) = vm_ipc::latest(&observations) else {
            continue;
        };
        let t_in = now_ns();
        if let Some(js) = vm_ipc::latest(&states) {
            joint_state = Some(js);
        }
        // Newer by the JointState's stamp (a restarted servo counts from 0).
        if obs.validate().is_err() || obs.trace.state_sent_ns <= last_stamp {
            continue;
        }
        seq = obs.header.seq;
        last_stamp = obs.trace.state_sent_ns;
        let mut cmd = JointCommand::zeroed();
        cmd.trace = obs.trace;
        cmd.trace.controller_in_ns = t_in;
        cmd.n_joints = n as u32;
        let mut state = cs::IDLE;
        let mut error_px = f64::NAN;
        if args.bare {
            if let Some(js) = &joint_state {
                cmd.joint_rad = js.joint_rad;
            }
        } else {
            let Some(js) = joint_state.filter(|js| js.n_joints as usize == n) else {
                continue; // no joint angles yet: nothing safe to command
            };
            // A planner answer, if one is ready (never waits).
            while let Ok(d) = planner.done.try_recv() {
                last_plan_ms = d.ms;
                if let Err(e) = &d.result {
                    tracing::warn!("planning failed: {e}");
                }
                if let Some(f) = d.frames {
                    frame_buf = Some(f);
                }
                if let Some(old) = controller.on_route(d.id, d.result.map_err(|_| ())) {
                    let _ = planner.jobs.try_send(PlanJob::Drop(old));
                }
            }
            let usable = |c: usize, s: &vm_msgs::MarkerSighting| -> Sighting {
                if obs.stale[c] != 0 {
                    None
                } else {
                    s.whole()
                }
            };
            let sensed = Sensed {
                end_effector: std::array::from_fn(|c| usable(c, &obs.end_effector[c])),
                target: std::array::from_fn(|c| usable(c, &obs.target[c])),
                joint_rad: js.joint_rad,
            };
            let step = controller.step(&sensed);
            if let Some(request) = step.request {
                // Hand the frames of this cycle to the planner for the
                // obstacle regions (a copy into recycled buffers).
                let mut fresh = [false; NUM_CAMERAS];
                let frames_out = frame_buf.take().map(|mut buf| {
                    for c in 0..NUM_CAMERAS {
                        let mut newest = None;
                        while let Ok(Some(s)) = frames[c].receive() {
                            newest = Some(s);
                        }
                        if let Some(s) = newest {
                            buf[c].copy_from_slice(&s.payload().pixels);
                            fresh[c] = true;
                        }
                    }
                    (buf, fresh)
                });
                let _ = planner.jobs.try_send(PlanJob::Plan {
                    request,
                    frames: frames_out,
                });
            }
            cmd.joint_rad = step.joint_rad;
            cmd.map = step.map;
            state = mode_code(step.mode);
            error_px = step.error_px;
        }
        for v in cmd.joint_rad.iter_mut().skip(n).take(MAX_JOINTS - n) {
            *v = 0.0;
        }
        let t_out = now_ns();
        cmd.trace.controller_sent_ns = t_out;
        cmd.trace.controller_exec_ns = t_out - t_in;
        cmd.header = Header::new(Sender::Controller, seq, t_out);
        cmd.header.input_ns = t_in;
        if vm_ipc::send(&commands, cmd) {
            let _ = done.notify();
        }
        hb.cycle();
        hb.beat(
            seq,
            t_out - t_in,
            state,
            cmd.map,
            [
                error_px,
                last_plan_ms,
                controller.last_changeover_jump_rad(),
                controller.map_switches() as f64,
            ],
        );
    }
    Ok(())
}

/// `--learn`: the cycle thread answers every observation with the pose the
/// learner thread asked for.
fn run_learning(args: &Args, cfg: &vm_config::Config, total: usize) -> anyhow::Result<()> {
    if total == 0 {
        return Err(BadInput("--learn needs at least one target".into()).into());
    }
    let n = cfg.arm.joints.len();
    let start = if args.learn_from_maps {
        let file = vm_mapfile::MapFile::load(&args.maps).map_err(|e| {
            anyhow::Error::new(BadInput(format!("map file {}: {e}", args.maps.display())))
        })?;
        Some(file.maps)
    } else {
        None
    };
    let setup = vm_control::LearnSetup {
        neurons: cfg.som.neurons,
        map_cameras: cfg.som.map_cameras,
        init: cfg.som.init,
        learn: cfg.som.learn,
    };
    let term = Termination::install();
    let parent = ParentWatch::new();
    let (to, from) = learn::spawn(setup, n, start, total, args.seed, args.save.clone());
    let mut lp = learn::LearnLoop::new(to, from, n);
    let ipc = Ipc::from_env("controller")?;
    let observations = ipc.subscriber::<Observation>(service::OBSERVATION)?;
    let wake = ipc.listener(service::event::OBSERVATION)?;
    let states = ipc.subscriber::<JointState>(service::JOINT_STATE)?;
    let commands = ipc.publisher::<JointCommand>(service::JOINT_COMMAND)?;
    let done = ipc.notifier(service::event::JOINT_COMMAND)?;
    let mut hb = Heartbeater::new(&ipc, Sender::Controller)?;
    let mut joint_state: Option<JointState> = None;
    let mut seq = 0u64;
    let mut last_stamp = 0u64;
    vm_ipc::enter_realtime();
    hb.beat(0, 0, cs::LEARNING, 0, [0.0; 4]);
    while !term.requested() && !parent.orphaned() {
        if !vm_ipc::wait_event(&wake, Duration::from_millis(5)) {
            hb.keep_alive(seq, 5_000_000);
            continue;
        }
        let Some(obs) = vm_ipc::latest(&observations) else {
            continue;
        };
        let t_in = now_ns();
        if let Some(js) = vm_ipc::latest(&states) {
            joint_state = Some(js);
        }
        // Newer by the JointState's stamp (a restarted servo counts from 0).
        if obs.validate().is_err() || obs.trace.state_sent_ns <= last_stamp {
            continue;
        }
        seq = obs.header.seq;
        last_stamp = obs.trace.state_sent_ns;
        let Some(js) = joint_state.filter(|js| js.n_joints as usize == n) else {
            continue;
        };
        let mut cmd = JointCommand::zeroed();
        cmd.trace = obs.trace;
        cmd.trace.controller_in_ns = t_in;
        cmd.n_joints = n as u32;
        cmd.joint_rad = lp.step(&obs, &js);
        let t_out = now_ns();
        cmd.trace.controller_sent_ns = t_out;
        cmd.trace.controller_exec_ns = t_out - t_in;
        cmd.header = Header::new(Sender::Controller, seq, t_out);
        cmd.header.input_ns = t_in;
        if vm_ipc::send(&commands, cmd) {
            let _ = done.notify();
        }
        let state = match &lp.finished {
            None => cs::LEARNING,
            Some(Ok(_)) => cs::LEARNED,
            Some(Err(_)) => cs::FAILED,
        };
        if let Some(Err(e)) = &lp.finished {
            tracing::error!("online learning failed: {e}");
        }
        hb.cycle();
        hb.beat(
            seq,
            t_out - t_in,
            state,
            0,
            [lp.moves as f64, 0.0, 0.0, lp.wanted() as f64],
        );
    }
    Ok(())
}
