//! `som_controller`: the cell's controller. Each `Observation` wakes it; it
//! answers with the `JointCommand` for the same tick. Routes are planned on
//! a worker thread ([`vm_control::PlannerThread`]); meanwhile, and whenever
//! the observation is not usable, the command holds.

use clap::Parser;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;
use vm_cell::{Sighting, MAX_JOINTS, NUM_CAMERAS};
use vm_control::{Controller, Mode, PlanJob, PlannerConfig, PlannerThread, RouteContext, Sensed};
use vm_ipc::{now_ns, BadInput, Heartbeater, Ipc, ParentWatch, Termination};
use vm_msgs::{
    controller_state as cs, pixel, service, CameraFrame, ControllerStatus, Header, JointCommand,
    JointState, Observation, RunId, Sender, FRAME_PIXELS, FRAME_SIDE_PX,
};
use vm_planner::Mask;
use vm_som::SomConfig;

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
    /// Run without a supervisor (for debugging by hand): it then reads and
    /// commands only standalone members, never a supervised run.
    #[arg(long)]
    standalone: bool,
}

mod learn;

fn main() {
    vm_ipc::init_logging();
    vm_ipc::run_main("som_controller", || {
        let args: Args = vm_ipc::parse_args()?;
        run(&args)
    })
}

/// The controller's side of the cycle: wait for the next `Observation`
/// (newer by its JointState's stamp, as a restarted servo counts from 0),
/// pair it with the latest `JointState`, and answer with the command. Only
/// this run's tracker and servo are heard; anything else is dropped and
/// counted in the heartbeat.
struct CycleIo {
    run: RunId,
    observations: vm_ipc::Sub<Observation>,
    wake: vm_ipc::Listen,
    states: vm_ipc::Sub<JointState>,
    commands: vm_ipc::Pub<JointCommand>,
    done: vm_ipc::Notify,
    status: vm_ipc::Pub<ControllerStatus>,
    hb: Heartbeater,
    joint_state: Option<JointState>,
    n: usize,
    seq: u64,
    last_stamp: u64,
}

impl CycleIo {
    fn open(ipc: &Ipc, run: RunId, n: usize) -> anyhow::Result<Self> {
        Ok(Self {
            run,
            observations: ipc.subscriber::<Observation>(service::OBSERVATION)?,
            wake: ipc.listener(service::event::OBSERVATION)?,
            states: ipc.subscriber::<JointState>(service::JOINT_STATE)?,
            commands: ipc.publisher::<JointCommand>(service::JOINT_COMMAND)?,
            done: ipc.notifier(service::event::JOINT_COMMAND)?,
            status: ipc.publisher::<ControllerStatus>(service::CONTROLLER_STATUS)?,
            hb: Heartbeater::new(ipc, run, Sender::Controller)?,
            joint_state: None,
            n,
            seq: 0,
            last_stamp: 0,
        })
    }

    /// The next observation, when it was received, and the arm's joint
    /// state if there is one for this arm; `None` after a quiet 5 ms (a
    /// keep-alive heartbeat went out) or for a stale or invalid sample.
    fn next(&mut self) -> Option<(Observation, u64, Option<JointState>)> {
        if !vm_ipc::wait_event(&self.wake, Duration::from_millis(5)) {
            self.hb.keep_alive(self.seq, 5_000_000);
            return None;
        }
        let dropped = &mut self.hb.dropped;
        let obs = vm_ipc::latest_from(&self.observations, self.run, Sender::Tracker, dropped)?;
        let t_in = now_ns();
        if let Some(js) = vm_ipc::latest_from(&self.states, self.run, Sender::Servo, dropped) {
            match js.validate() {
                Ok(()) => self.joint_state = Some(js),
                Err(_) => dropped.invalid(),
            }
        }
        if obs.validate().is_err() {
            dropped.invalid();
            return None;
        }
        if obs.trace.state_sent_ns <= self.last_stamp {
            return None;
        }
        self.seq = obs.header.seq;
        self.last_stamp = obs.trace.state_sent_ns;
        let js = self.joint_state.filter(|js| js.n_joints as usize == self.n);
        Some((obs, t_in, js))
    }

    /// Sends the command for `obs` (from map `status.map`), then `status`
    /// and a heartbeat.
    fn answer(
        &mut self,
        obs: &Observation,
        t_in: u64,
        joint_rad: [f64; MAX_JOINTS],
        mut status: ControllerStatus,
    ) {
        let map = status.map;
        let mut cmd = JointCommand::zeroed(self.run);
        cmd.trace = obs.trace;
        cmd.trace.controller_in_ns = t_in;
        cmd.n_joints = self.n as u32;
        cmd.joint_rad[..self.n].copy_from_slice(&joint_rad[..self.n]);
        cmd.map = map;
        let t_out = now_ns();
        cmd.trace.controller_sent_ns = t_out;
        cmd.trace.controller_exec_ns = t_out - t_in;
        cmd.header = Header::new(self.run, Sender::Controller, self.seq, t_out);
        cmd.header.input_ns = t_in;
        if vm_ipc::send(&self.commands, cmd) {
            let _ = self.done.notify();
        }
        status.header = Header::new(self.run, Sender::Controller, self.seq, now_ns());
        vm_ipc::send(&self.status, status);
        self.hb.cycle();
        self.hb.beat(self.seq, t_out - t_in);
    }
}

/// A status with no goal yet, for `state`.
fn status(state: u32, map: u32) -> ControllerStatus {
    ControllerStatus {
        header: Header::new(RunId::STANDALONE, Sender::Controller, 0, 0),
        error_px: f64::NAN,
        last_plan_ms: 0.0,
        changeover_jump_rad: 0.0,
        map_switches: 0,
        learn_moves: 0,
        learn_target: 0,
        state,
        map,
    }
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

/// The parts of the config the controller reads: the joint count, the
/// maps', the planner's and the group's. Never the arm's geometry nor the
/// cameras' poses: those parts are not even validated here.
struct Settings {
    n: usize,
    som: SomConfig,
    planner: PlannerConfig,
    group: vm_config::GroupConfig,
}

impl Settings {
    fn load(path: &std::path::Path) -> anyhow::Result<Self> {
        let doc = vm_ipc::load_document(path)?;
        let n = vm_ipc::config_part(doc.n_joints())?;
        Ok(Self {
            n,
            som: vm_ipc::config_part(SomConfig::from_document(&doc, n))?,
            planner: vm_ipc::config_part(PlannerConfig::from_document(&doc))?,
            group: vm_ipc::load_group(&doc)?,
        })
    }
}

fn run(args: &Args) -> anyhow::Result<()> {
    let run = vm_ipc::member_run_id("som_controller", args.standalone)?;
    let cfg = Settings::load(&args.config)?;
    if let Some(total) = args.learn {
        return run_learning(args, &cfg, run, total);
    }
    let file = vm_mapfile::MapFile::load(&args.maps).map_err(|e| {
        anyhow::Error::new(BadInput(format!("map file {}: {e}", args.maps.display())))
    })?;
    let n = cfg.n;
    if file.maps[0].n_joints() != n {
        return Err(anyhow::Error::new(BadInput(format!(
            "map file {} is for {} joints, the config has {n}",
            args.maps.display(),
            file.maps[0].n_joints()
        ))));
    }
    let term = Termination::install();
    let mut parent = ParentWatch::new();
    let params = vm_control::control_params(&cfg.som, &cfg.planner, &cfg.group);
    let cams = [file.maps[0].cameras(), file.maps[1].cameras()];
    let maps = Arc::new(file.maps);
    let side = FRAME_SIDE_PX;
    let ctx = RouteContext::new(
        std::array::from_fn(|_| Mask::new(side, side)),
        cams,
        &file.database,
        cfg.planner.margin_px,
    );
    let rp = cfg.planner.route_params();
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
    let mut io = CycleIo::open(&ipc, run, n)?;
    let camera_sender = [Sender::Camera1, Sender::Camera2, Sender::Camera3];
    let frames: Vec<_> = (0..NUM_CAMERAS)
        .map(|c| ipc.subscriber::<CameraFrame>(service::CAMERA_FRAME[c]))
        .collect::<Result<_, _>>()?;
    let mut last_plan_ms = 0.0;
    let mut waiting: Option<vm_control::RouteRequest> = None;
    let mut have_mask = [false; NUM_CAMERAS];
    vm_ipc::enter_realtime();
    io.hb.beat(0, 0);
    while !term.requested() && !parent.orphaned() {
        let Some((obs, t_in, joint_state)) = io.next() else {
            continue;
        };
        let (joint_rad, map, state, error_px) = if args.bare {
            let Some(js) = joint_state else {
                continue;
            };
            (js.joint_rad, 0, cs::IDLE, f64::NAN)
        } else {
            let Some(js) = joint_state else {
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
                fresh: obs.stale.map(|s| s == 0),
            };
            let step = controller.step(&sensed);
            if let Some(request) = step.request {
                waiting = Some(request);
            }
            // Hand the request to the planner with this cycle's frames for
            // the obstacle regions (a copy into recycled buffers). A camera
            // that has never delivered a frame (a restarted controller's
            // first cycles) would leave its obstacle region empty: then the
            // request waits, the command holding, until every camera has
            // given one.
            let handed = match waiting {
                Some(_) => frame_buf.take(),
                None => None,
            };
            if let (Some(request), Some(mut buf)) = (waiting, handed) {
                let mut fresh = [false; NUM_CAMERAS];
                for c in 0..NUM_CAMERAS {
                    let mut newest = None;
                    while let Ok(Some(s)) = frames[c].receive() {
                        let f = s.payload();
                        match f.header.check_origin(run, camera_sender[c]) {
                            Ok(()) if f.validate().is_ok() && f.camera as usize == c + 1 => {
                                newest = Some(s)
                            }
                            Ok(()) => io.hb.dropped.invalid(),
                            Err(why) => io.hb.dropped.foreign(why),
                        }
                    }
                    if let Some(s) = newest {
                        buf[c].copy_from_slice(&s.payload().pixels);
                        fresh[c] = true;
                    }
                }
                if (0..NUM_CAMERAS).all(|c| fresh[c] || have_mask[c]) {
                    for c in 0..NUM_CAMERAS {
                        have_mask[c] |= fresh[c];
                    }
                    waiting = None;
                    let _ = planner.jobs.try_send(PlanJob::Plan {
                        request,
                        frames: Some((buf, fresh)),
                    });
                } else {
                    frame_buf = Some(buf);
                }
            }
            (
                step.joint_rad,
                step.map,
                mode_code(step.mode),
                step.error_px,
            )
        };
        let s = ControllerStatus {
            error_px: if error_px.is_finite() {
                error_px
            } else {
                f64::NAN
            },
            last_plan_ms,
            changeover_jump_rad: controller.last_changeover_jump_rad(),
            map_switches: controller.map_switches() as u64,
            ..status(state, map)
        };
        io.answer(&obs, t_in, joint_rad, s);
    }
    Ok(())
}

/// `--learn`: the cycle thread answers every observation with the pose the
/// learner thread asked for.
fn run_learning(args: &Args, cfg: &Settings, run: RunId, total: usize) -> anyhow::Result<()> {
    if total == 0 {
        return Err(BadInput("--learn needs at least one target".into()).into());
    }
    let n = cfg.n;
    let start = if args.learn_from_maps {
        let file = vm_mapfile::MapFile::load(&args.maps).map_err(|e| {
            anyhow::Error::new(BadInput(format!("map file {}: {e}", args.maps.display())))
        })?;
        Some(file.maps)
    } else {
        None
    };
    let setup = vm_control::LearnSetup::from_som(&cfg.som);
    let term = Termination::install();
    let mut parent = ParentWatch::new();
    let (to, from) = learn::spawn(setup, n, start, total, args.seed, args.save.clone());
    let mut lp = learn::LearnLoop::new(to, from, n);
    let ipc = Ipc::from_env("controller")?;
    let mut io = CycleIo::open(&ipc, run, n)?;
    vm_ipc::enter_realtime();
    let mut reported = false;
    io.hb.beat(0, 0);
    while !term.requested() && !parent.orphaned() {
        let Some((obs, t_in, Some(js))) = io.next() else {
            continue;
        };
        let joint_rad = lp.step(&obs, &js);
        let state = match &lp.finished {
            None => cs::LEARNING,
            Some(Ok(_)) => cs::LEARNED,
            Some(Err(_)) => cs::FAILED,
        };
        if let (Some(Err(e)), false) = (&lp.finished, reported) {
            tracing::error!("online learning failed: {e}");
            reported = true;
        }
        let s = ControllerStatus {
            learn_moves: lp.moves,
            learn_target: lp.wanted(),
            ..status(state, 0)
        };
        io.answer(&obs, t_in, joint_rad, s);
    }
    Ok(())
}
