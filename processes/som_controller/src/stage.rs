//! The controller's stages. Each `Observation` wakes it; it answers with the
//! `JointCommand` for the same tick. [`RouteStage`] follows routes planned
//! on a worker thread ([`vm_control::PlannerThread`]); meanwhile, and
//! whenever the observation is not usable, the command holds.
//! [`LearnStage`] answers every observation with the pose the online
//! learner asks for.

use crate::learn::LearnLoop;
use std::sync::Arc;
use vm_cell::{Sighting, MAX_JOINTS, NUM_CAMERAS};
use vm_control::{
    Controller, FrameHandoff, Hold, Mode, PlanJob, PlannerConfig, PlannerThread, RouteContext,
    Sensed,
};
use vm_ipc::{now_ns, Listen, Notify, Pub, Sub};
use vm_mapfile::MapFile;
use vm_msgs::{
    controller_state as cs, hold_reason as hr, pixel, service, CameraFrame, ControllerStatus,
    Header, JointCommand, JointState, MarkerSighting, Observation, ObstacleView, ReplayCue, RunId,
    Sender, FRAME_PIXELS, FRAME_SIDE_PX,
};
use vm_node::{config_part, BadInput, Node, Stage, Wake, KEEP_ALIVE_NS};
use vm_planner::Mask;
use vm_som::SomConfig;

/// The parts of the config the controller reads: the joint count, the
/// maps', the planner's and the group's. Never the arm's geometry nor the
/// cameras' poses: those parts are not even validated here.
pub struct Settings {
    /// Joints of the arm.
    pub n: usize,
    /// `[som]`.
    pub som: SomConfig,
    /// `[planner]`.
    pub planner: PlannerConfig,
    /// `[group]`.
    pub group: vm_config::GroupConfig,
    /// The cell's fingerprint (hashes of the sections, not their values:
    /// the controller checks a map file against it and learns nothing of
    /// the arm or the cameras from it).
    pub cell: vm_config::CellFingerprint,
}

impl Settings {
    /// Reads the parts from the config file at `path`.
    pub fn load(path: &std::path::Path) -> anyhow::Result<Self> {
        let doc = vm_node::load_document(path)?;
        let n = config_part(doc.n_joints())?;
        Ok(Self {
            n,
            som: config_part(SomConfig::from_document(&doc, n))?,
            planner: config_part(PlannerConfig::from_document(&doc))?,
            group: vm_node::load_group(&doc)?,
            cell: doc.cell_fingerprint(),
        })
    }
}

/// The map file at `path`, for an arm of `n` joints and trained on the
/// cell `cell` unless `other_cell` allows another (bad input otherwise).
pub fn load_maps(
    path: &std::path::Path,
    n: usize,
    cell: &vm_config::CellFingerprint,
    other_cell: bool,
) -> anyhow::Result<MapFile> {
    let file =
        MapFile::load(path).map_err(|e| BadInput(format!("map file {}: {e}", path.display())))?;
    if let (Some(why), false) = (file.other_cell(cell), other_cell) {
        return Err(BadInput(format!("map file {} {why}", path.display())).into());
    }
    if file.maps[0].n_joints() != n {
        let k = file.maps[0].n_joints();
        let e = format!(
            "map file {} is for {k} joints, the config has {n}",
            path.display()
        );
        return Err(BadInput(e).into());
    }
    Ok(file)
}

/// A status with no goal yet, for `state` (the header is stamped on
/// sending).
fn status(state: u32, map: u32) -> ControllerStatus {
    ControllerStatus::idle(RunId::STANDALONE, state, map)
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

fn hold_code(h: Hold) -> u32 {
    match h {
        Hold::None => hr::NONE,
        Hold::NoGoal => hr::NO_GOAL,
        Hold::GoalSettling => hr::GOAL_SETTLING,
        Hold::GoalUnseen => hr::GOAL_UNSEEN,
        Hold::EndEffectorUnseen => hr::END_EFFECTOR_UNSEEN,
        Hold::NoRoute => hr::NO_ROUTE,
        Hold::PlanFailed => hr::PLAN_FAILED,
        Hold::CameraStale => hr::CAMERA_STALE,
        Hold::ArmNotFollowing => hr::ARM_NOT_FOLLOWING,
    }
}

/// What the log says when the controller's state changes.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Change {
    mode: Mode,
    hold: Hold,
    stale: u32,
    map: u32,
    /// The route leads to the goal as seen partly (replanned once whole).
    partial: bool,
    /// For a hold on sight: per camera, 0 not seen, 1 partly, 2 whole;
    /// the target's and the end effector's.
    views: [[u8; NUM_CAMERAS]; 2],
}

fn view_codes(obs: &Observation) -> [[u8; NUM_CAMERAS]; 2] {
    let code = |s: &MarkerSighting| match (s.seen, s.partial) {
        (1, 0) => 2,
        (1, _) => 1,
        _ => 0,
    };
    [
        std::array::from_fn(|c| code(&obs.target[c])),
        std::array::from_fn(|c| code(&obs.end_effector[c])),
    ]
}

fn describe_views(v: &[[u8; NUM_CAMERAS]; 2]) -> String {
    let one = |w: &[u8; NUM_CAMERAS]| {
        let mut parts = Vec::new();
        for (name, k) in [("whole", 2), ("partly", 1), ("not", 0)] {
            let cams: Vec<String> = (0..NUM_CAMERAS)
                .filter(|&c| w[c] == k)
                .map(|c| (c + 1).to_string())
                .collect();
            if !cams.is_empty() {
                parts.push(format!("{name} by {}", cams.join("+")));
            }
        }
        parts.join(", ")
    };
    format!(
        " (goal seen {}; end effector seen {})",
        one(&v[0]),
        one(&v[1])
    )
}

/// A state is logged once it has lasted this many cycles: a frame that
/// missed its deadline holds the command for a cycle, and that is noise,
/// not news (the report counts it).
const LOG_AFTER_CYCLES: u32 = 10;

/// Logs each change of the controller's mode, hold reason or stale
/// cameras at info, on a thread of its own: the cycle thread only hands
/// the change over (a bounded channel, no allocation, never waits; a change
/// is dropped when the channel is full).
struct ChangeLog {
    tx: Option<crossbeam_channel::Sender<Change>>,
    logged: Option<Change>,
    /// A change not logged yet, and the cycles it has lasted.
    next: Option<(Change, u32)>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl ChangeLog {
    fn spawn() -> Self {
        let (tx, rx) = crossbeam_channel::bounded::<Change>(64);
        let handle = std::thread::Builder::new()
            .name("status-log".into())
            .spawn(move || {
                vm_control::normal_scheduling();
                for c in rx {
                    let stale: Vec<String> = (0..NUM_CAMERAS)
                        .filter(|k| c.stale & (1 << k) != 0)
                        .map(|k| (k + 1).to_string())
                        .collect();
                    let stale = if stale.is_empty() {
                        String::new()
                    } else {
                        format!(", stale camera(s) {}", stale.join(", "))
                    };
                    let towards = if c.partial && c.mode != Mode::Reached {
                        ", towards the goal as seen partly"
                    } else {
                        ""
                    };
                    match c.hold {
                        Hold::None => {
                            tracing::info!("{:?} (map {}){towards}{stale}", c.mode, c.map)
                        }
                        h @ (Hold::GoalUnseen | Hold::EndEffectorUnseen | Hold::NoGoal) => {
                            let v = describe_views(&c.views);
                            tracing::info!("{:?}: {}{stale}{v}", c.mode, hr::name(hold_code(h)))
                        }
                        h => tracing::info!("{:?}: {}{stale}", c.mode, hr::name(hold_code(h))),
                    }
                }
            })
            .ok();
        Self {
            tx: handle.is_some().then_some(tx),
            logged: None,
            next: None,
            handle,
        }
    }

    fn note(&mut self, c: Change) {
        if self.logged == Some(c) {
            self.next = None;
            return;
        }
        let n = match self.next {
            Some((p, n)) if p == c => n + 1,
            _ => 1,
        };
        self.next = Some((c, n));
        if n >= LOG_AFTER_CYCLES {
            self.logged = Some(c);
            self.next = None;
            if let Some(tx) = &self.tx {
                let _ = tx.try_send(c);
            }
        }
    }
}

impl Drop for ChangeLog {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// The controller's side of the cycle: take the next `Observation` (newer
/// by its JointState's stamp, as a restarted servo counts from 0), pair it
/// with the `JointState` its frames show ([`KeptStates`]), and answer with
/// the command. Only this run's tracker and servo are heard; anything else
/// is dropped and counted in the heartbeat.
struct CycleIo {
    observations: Sub<Observation>,
    wake: Listen,
    states: Sub<JointState>,
    commands: Pub<JointCommand>,
    done: Notify,
    status: Pub<ControllerStatus>,
    kept: KeptStates,
    /// The state the last observation was paired with.
    joint_state: Option<JointState>,
    n: usize,
    seq: u64,
    last_stamp: u64,
    /// Observations in a row older than `last_stamp`.
    older_in_a_row: u32,
}

/// Joint states kept to pair an observation with: 8 ticks, more than a
/// frame is late by before the controller's answer is of no use.
const KEPT_STATES: usize = 8;

/// The arm's last few joint states. An observation is answered with the
/// state its frames were drawn from (the same tick and stamp), not the
/// newest: once a cycle runs late the servo has sent the next tick's
/// state before the controller sees this tick's frames, and a settle test
/// or a correction step from the newer state and the older image mixes
/// two poses. On two hosts the state crosses ahead of the frames: 5-8 % of
/// the commands of a loaded debug run were from a newer state.
#[derive(Default)]
struct KeptStates {
    states: [Option<JointState>; KEPT_STATES],
    /// Where the next state goes; the newest is just before it.
    next: usize,
}

impl KeptStates {
    fn keep(&mut self, js: JointState) {
        self.states[self.next] = Some(js);
        self.next = (self.next + 1) % KEPT_STATES;
    }

    /// The state of tick `seq` sent at `stamp_ns` (as the observation's
    /// trace says), or the newest if it never came or has gone.
    fn for_tick(&self, seq: u64, stamp_ns: u64) -> Option<JointState> {
        self.states
            .iter()
            .flatten()
            .find(|js| js.header.seq == seq && js.header.stamp_ns == stamp_ns)
            .copied()
            .or(self.states[(self.next + KEPT_STATES - 1) % KEPT_STATES])
    }
}

/// Observations in a row older than the newest taken after which that one
/// is taken to have been forged or corrupt (its stamp, from the cell's
/// clock, cannot be checked against this host's when the controller runs
/// on another) and the controller follows the cycles again: 50 ms at 1 kHz.
const RESYNC_AFTER_OLDER: u32 = 50;

impl CycleIo {
    fn open(node: &Node, n: usize) -> anyhow::Result<Self> {
        let ipc = &node.ipc;
        Ok(Self {
            observations: ipc.subscriber(service::OBSERVATION)?,
            wake: ipc.listener(service::event::OBSERVATION)?,
            // Every state a late cycle may still need.
            states: ipc.subscriber_holding(service::JOINT_STATE, KEPT_STATES)?,
            commands: ipc.publisher(service::JOINT_COMMAND)?,
            done: ipc.notifier(service::event::JOINT_COMMAND)?,
            status: ipc.publisher(service::CONTROLLER_STATUS)?,
            kept: KeptStates::default(),
            joint_state: None,
            n,
            seq: 0,
            last_stamp: 0,
            older_in_a_row: 0,
        })
    }

    fn wake(&self) -> Wake<'_> {
        Wake::Event(&self.wake, now_ns() + KEEP_ALIVE_NS)
    }

    /// The new observation, when it was received, and the arm's joint
    /// state if there is one for this arm; `None` for a stale or invalid
    /// sample.
    fn take(&mut self, node: &mut Node) -> Option<(Observation, u64, Option<JointState>)> {
        let (run, dropped) = (node.run, &mut node.hb.dropped);
        let obs = vm_ipc::latest_from(&self.observations, run, Sender::Tracker, dropped)?;
        let t_in = now_ns();
        let kept = &mut self.kept;
        vm_ipc::each_from(
            &self.states,
            run,
            Sender::Servo,
            dropped,
            |js, dropped| match js.validate() {
                Ok(()) => kept.keep(js),
                Err(_) => dropped.invalid(),
            },
        );
        if obs.validate().is_err() {
            dropped.invalid();
            return None;
        }
        if obs.trace.state_sent_ns <= self.last_stamp {
            self.older_in_a_row += 1;
            if self.older_in_a_row < RESYNC_AFTER_OLDER {
                return None;
            }
            // The newest stamp was not a real cycle's: counted as the
            // malformed message it was.
            dropped.invalid();
        }
        self.older_in_a_row = 0;
        self.seq = obs.header.seq;
        self.last_stamp = obs.trace.state_sent_ns;
        self.joint_state = self.kept.for_tick(obs.header.seq, obs.trace.state_sent_ns);
        let js = self.joint_state.filter(|js| js.n_joints as usize == self.n);
        Some((obs, t_in, js))
    }

    /// Sends the command for `obs` (from map `status.map`), then `status`
    /// and a heartbeat.
    fn answer(
        &mut self,
        node: &mut Node,
        obs: &Observation,
        t_in: u64,
        joint_rad: [f64; MAX_JOINTS],
        mut status: ControllerStatus,
    ) {
        let mut cmd = JointCommand::zeroed(node.run);
        cmd.trace = obs.trace;
        cmd.trace.controller_in_ns = t_in;
        cmd.n_joints = self.n as u32;
        cmd.joint_rad[..self.n].copy_from_slice(&joint_rad[..self.n]);
        cmd.map = status.map;
        let t_out = now_ns();
        cmd.trace.controller_sent_ns = t_out;
        cmd.trace.controller_exec_ns = t_out - t_in;
        cmd.header = Header::new(node.run, Sender::Controller, self.seq, t_out);
        cmd.header.input_ns = t_in;
        if vm_ipc::send(&self.commands, cmd) {
            let _ = self.done.notify();
        }
        status.joint_state_seq = self.joint_state.map_or(0, |js| js.header.seq);
        // Stamped as the command it describes: no second clock read.
        status.header = Header::new(node.run, Sender::Controller, self.seq, t_out);
        vm_ipc::send(&self.status, status);
        node.hb.cycle();
        node.hb.beat(self.seq, t_out - t_in);
    }
}

const CAMERAS: [Sender; NUM_CAMERAS] = [Sender::Camera1, Sender::Camera2, Sender::Camera3];

/// Where the planner's frames come from.
enum FrameSource {
    /// The cameras' own services, on this host.
    Local([Sub<CameraFrame>; NUM_CAMERAS]),
    /// Obstacle views from the cell host's bridge (`--views`): the
    /// controller runs on another host, where frames never come.
    Views(Box<Views>),
}

/// The obstacle views that came for the waiting request.
struct Views {
    sub: Sub<ObstacleView>,
    /// The newest view of each camera (boxes made once).
    got: [Box<ObstacleView>; NUM_CAMERAS],
    /// Whether `got[c]` came for the waiting request and is not used yet.
    fresh: [bool; NUM_CAMERAS],
    /// Cameras whose view the planner has had (it keeps their obstacle
    /// region).
    ever: [bool; NUM_CAMERAS],
    /// The tick since which the request waits: older views are not for it.
    since: Option<u64>,
}

impl Views {
    fn new(sub: Sub<ObstacleView>) -> Self {
        Self {
            sub,
            got: std::array::from_fn(|_| Box::new(ObstacleView::empty())),
            fresh: [false; NUM_CAMERAS],
            ever: [false; NUM_CAMERAS],
            since: None,
        }
    }

    /// Whether the planner can go: every camera's view came, or an earlier
    /// one's region is still there. (The views of one request come one by
    /// one; taking some before all are in would spend them.)
    fn complete(&self) -> bool {
        (0..NUM_CAMERAS).all(|c| self.fresh[c] || self.ever[c])
    }

    /// Takes the views that came since the request began to wait.
    fn drain(&mut self, run: RunId, dropped: &mut vm_msgs::Dropped, since: u64) {
        if self.since != Some(since) {
            self.since = Some(since);
            self.fresh = [false; NUM_CAMERAS];
        }
        while let Ok(Some(s)) = self.sub.receive() {
            let v = s.payload();
            match v.header.check_origin(run, Sender::Bridge) {
                Ok(()) if v.validate().is_ok() => {
                    let c = v.camera as usize - 1;
                    if v.header.seq >= since {
                        *self.got[c] = *v;
                        self.fresh[c] = true;
                    }
                    tracing::debug!(
                        "view of camera {} tick {} (waiting since {since})",
                        c + 1,
                        v.header.seq
                    );
                }
                Ok(()) => dropped.invalid(),
                Err(why) => dropped.foreign(why),
            }
        }
    }
}

/// Following routes planned in image space.
pub struct RouteStage {
    io: CycleIo,
    frames: FrameSource,
    /// The tick at which the waiting request began to wait.
    waiting_since: u64,
    planner: PlannerThread,
    controller: Controller,
    handoff: FrameHandoff,
    last_plan_ms: f64,
    /// The planner's answers taken so far.
    routes_taken: u64,
    /// Replaying a recording: the cues that say when to take each answer.
    replay: Option<Sub<ReplayCue>>,
    bare: bool,
    log: ChangeLog,
}

/// How long a replayed cycle waits for the planner's answer it must take.
const REPLAY_ROUTE_WAIT: std::time::Duration = std::time::Duration::from_secs(30);

impl RouteStage {
    /// The controller of the maps in `file`; `plan_camera` (0-based) pins
    /// one-map routes to a camera; `bare` answers at once without work;
    /// `replay` takes the planner's answers when a replay's cues say (and
    /// waits for them), not when they come; `views` plans around the
    /// obstacle views a bridge brings instead of local frames.
    pub fn new(
        node: &Node,
        cfg: &Settings,
        file: MapFile,
        plan_camera: Option<usize>,
        bare: bool,
        replay: bool,
        views: bool,
    ) -> anyhow::Result<Self> {
        let params = vm_control::control_params(&cfg.som, &cfg.planner, &cfg.group);
        let cams = [file.maps[0].cameras(), file.maps[1].cameras()];
        let maps = Arc::new(file.maps);
        let side = FRAME_SIDE_PX;
        let masks = std::array::from_fn(|_| Mask::new(side, side));
        let ctx = RouteContext::new(masks, cams, &file.database, cfg.planner.margin_px);
        let rp = cfg.planner.route_params(cfg.som.output);
        let planner =
            PlannerThread::spawn(maps.clone(), ctx, rp, side, pixel::OBSTACLE, plan_camera);
        let ipc = &node.ipc;
        Ok(Self {
            io: CycleIo::open(node, cfg.n)?,
            frames: match views {
                true => FrameSource::Views(Box::new(Views::new(
                    ipc.subscriber(service::OBSTACLE_VIEW)?,
                ))),
                false => FrameSource::Local([
                    ipc.subscriber(service::CAMERA_FRAME[0])?,
                    ipc.subscriber(service::CAMERA_FRAME[1])?,
                    ipc.subscriber(service::CAMERA_FRAME[2])?,
                ]),
            },
            waiting_since: 0,
            planner,
            controller: Controller::new(maps, cfg.n, params),
            handoff: FrameHandoff::new(FRAME_PIXELS),
            last_plan_ms: 0.0,
            routes_taken: 0,
            replay: match replay {
                true => Some(ipc.subscriber(service::REPLAY_CUE)?),
                false => None,
            },
            bare,
            log: ChangeLog::spawn(),
        })
    }

    /// Takes the planner's answers, if any are ready (never waits).
    fn take_routes(&mut self) {
        while let Ok(d) = self.planner.done.try_recv() {
            self.take_route(d);
        }
    }

    /// Replaying: the cue for tick `seq` (the replay sends it before the
    /// tick's frames, and waits for this tick's answer before the next).
    fn replay_cue(&mut self, node: &mut Node, seq: u64) -> anyhow::Result<Option<ReplayCue>> {
        let Some(cues) = &self.replay else {
            return Ok(None);
        };
        let (run, dropped) = (node.run, &mut node.hb.dropped);
        let cue = vm_ipc::latest_from(cues, run, Sender::Supervisor, dropped)
            .filter(|c| c.validate().is_ok() && c.header.seq == seq)
            .ok_or_else(|| anyhow::anyhow!("replay: no cue for tick {seq}"))?;
        Ok(Some(cue))
    }

    /// Replaying: takes the planner's answers until `taken` are, waiting
    /// for each (off the real-time path: a replay has no deadline).
    fn take_routes_until(&mut self, seq: u64, taken: u64) -> anyhow::Result<()> {
        while self.routes_taken < taken {
            match self.planner.done.recv_timeout(REPLAY_ROUTE_WAIT) {
                Ok(d) => self.take_route(d),
                Err(_) => anyhow::bail!(
                    "replay: tick {seq} had taken {taken} routes, the planner gave {} in {} s",
                    self.routes_taken,
                    REPLAY_ROUTE_WAIT.as_secs()
                ),
            }
        }
        Ok(())
    }

    /// Takes one answer of the planner.
    fn take_route(&mut self, d: vm_control::PlanDone) {
        self.routes_taken += 1;
        self.last_plan_ms = d.ms;
        if let Some(f) = d.frames {
            self.handoff.returned(f);
        }
        // The planner thread has logged the error; the cycle takes its
        // kind.
        if let Some(old) = self.controller.on_route(d.id, d.result.map_err(|e| e.why)) {
            let _ = self.planner.jobs.try_send(PlanJob::Drop(old));
        }
    }

    /// Hands a waiting route request to the planner with the frames the
    /// tracker saw for `obs` (a copy into the recycled buffers). A camera
    /// stale for `obs` gives none, even when its frame came late: which
    /// frames the planner sees then depends only on the observations, so a
    /// replay of them plans the same routes.
    fn hand_off(&mut self, node: &mut Node, obs: &Observation) {
        if !self.handoff.waiting() {
            return;
        }
        let (run, dropped) = (node.run, &mut node.hb.dropped);
        let job = match &mut self.frames {
            FrameSource::Local(frames) => self.handoff.offer(|c, buf| {
                let mut this_tick = None;
                while let Ok(Some(s)) = frames[c].receive() {
                    let f = s.payload();
                    match f.header.check_origin(run, CAMERAS[c]) {
                        Ok(()) if f.validate().is_ok() && f.camera as usize == c + 1 => {
                            if f.header.seq == obs.header.seq
                                && f.state_sent_ns == obs.trace.state_sent_ns
                            {
                                this_tick = Some(s)
                            }
                        }
                        Ok(()) => dropped.invalid(),
                        Err(why) => dropped.foreign(why),
                    }
                }
                match this_tick {
                    Some(s) if obs.stale[c] == 0 => {
                        buf.copy_from_slice(&s.payload().pixels);
                        true
                    }
                    _ => false,
                }
            }),
            FrameSource::Views(v) => {
                v.drain(run, dropped, self.waiting_since);
                if !v.complete() {
                    return;
                }
                self.handoff.offer(|c, buf| match v.fresh[c] {
                    true => {
                        v.got[c].unpack_into(buf);
                        v.fresh[c] = false;
                        v.ever[c] = true;
                        true
                    }
                    false => false,
                })
            }
        };
        if let Some(job) = job {
            let _ = self.planner.jobs.try_send(job);
        }
    }
}

impl Stage for RouteStage {
    fn wake(&self) -> Wake<'_> {
        self.io.wake()
    }

    fn step(&mut self, node: &mut Node, event: bool) -> anyhow::Result<()> {
        if !event {
            return Ok(());
        }
        // No joint angles yet: nothing safe to command.
        let Some((obs, t_in, Some(js))) = self.io.take(node) else {
            return Ok(());
        };
        if self.bare {
            self.io
                .answer(node, &obs, t_in, js.joint_rad, status(cs::IDLE, 0));
            return Ok(());
        }
        match self.replay_cue(node, obs.header.seq)? {
            // The recorded controller did not answer this observation: say
            // it was seen (a status, no command) and change nothing.
            Some(cue) if cue.answered == 0 => {
                let mut s = status(cs::IDLE, 0);
                s.header = Header::new(node.run, Sender::Controller, obs.header.seq, now_ns());
                vm_ipc::send(&self.io.status, s);
                return Ok(());
            }
            Some(cue) => self.take_routes_until(obs.header.seq, cue.routes_taken)?,
            None => self.take_routes(),
        }
        let usable = |c: usize, s: &MarkerSighting| -> Sighting {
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
            target_any: std::array::from_fn(|c| {
                if obs.stale[c] != 0 {
                    None
                } else {
                    obs.target[c].any()
                }
            }),
        };
        let step = self.controller.step(&sensed);
        if let Some(request) = step.request {
            if !self.handoff.waiting() {
                self.waiting_since = obs.header.seq;
            }
            self.handoff.request(request);
        }
        self.hand_off(node, &obs);
        let s = ControllerStatus {
            routes_taken: self.routes_taken,
            error_px: if step.error_px.is_finite() {
                step.error_px
            } else {
                f64::NAN
            },
            last_plan_ms: self.last_plan_ms,
            changeover_jump_rad: self.controller.last_changeover_jump_rad(),
            map_switches: self.controller.map_switches(),
            hold: hold_code(step.hold),
            stale_cameras: (0..NUM_CAMERAS)
                .filter(|&c| obs.stale[c] != 0)
                .fold(0, |m, c| m | 1 << c),
            frames_wanted: self.handoff.waiting() as u32,
            ..status(mode_code(step.mode), step.map)
        };
        self.log.note(Change {
            mode: step.mode,
            hold: step.hold,
            stale: if step.hold == Hold::CameraStale {
                s.stale_cameras
            } else {
                0
            },
            map: step.map,
            partial: self.controller.goal_partial(),
            views: match step.hold {
                Hold::GoalUnseen | Hold::EndEffectorUnseen | Hold::NoGoal => view_codes(&obs),
                _ => [[0; NUM_CAMERAS]; 2],
            },
        });
        self.io.answer(node, &obs, t_in, step.joint_rad, s);
        Ok(())
    }
}

/// Learning online: every observation is answered with the pose the
/// learner thread asked for.
pub struct LearnStage {
    io: CycleIo,
    learn: LearnLoop,
    reported: bool,
}

impl LearnStage {
    /// The cycle side of `learn`.
    pub fn new(node: &Node, n: usize, learn: LearnLoop) -> anyhow::Result<Self> {
        Ok(Self {
            io: CycleIo::open(node, n)?,
            learn,
            reported: false,
        })
    }
}

impl Stage for LearnStage {
    fn wake(&self) -> Wake<'_> {
        self.io.wake()
    }

    fn step(&mut self, node: &mut Node, event: bool) -> anyhow::Result<()> {
        if !event {
            return Ok(());
        }
        let Some((obs, t_in, Some(js))) = self.io.take(node) else {
            return Ok(());
        };
        let lp = &mut self.learn;
        let joint_rad = lp.step(&obs, &js);
        let state = match &lp.finished {
            None => cs::LEARNING,
            Some(Ok(_)) => cs::LEARNED,
            Some(Err(_)) => cs::FAILED,
        };
        if let (Some(Err(e)), false) = (&lp.finished, self.reported) {
            tracing::error!("online learning failed: {e}");
            self.reported = true;
        }
        let s = ControllerStatus {
            learn_moves: lp.moves,
            learn_target: lp.wanted(),
            ..status(state, 0)
        };
        self.io.answer(node, &obs, t_in, joint_rad, s);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(seq: u64, stamp_ns: u64, angle: f64) -> JointState {
        JointState {
            header: Header::new(vm_msgs::RunId(1), Sender::Servo, seq, stamp_ns),
            joint_rad: [angle; vm_msgs::MAX_JOINTS],
            joint_velocity_radps: [0.0; vm_msgs::MAX_JOINTS],
            clearance_m: [f64::INFINITY; vm_msgs::MAX_JOINTS],
            goal_m: [0.0; 3],
            n_joints: 4,
            collision: 0,
            rejected_commands: 0,
            deadline_misses: 0,
            goal_id: 0,
        }
    }

    #[test]
    fn an_observation_is_paired_with_the_state_its_frames_show() {
        let mut k = KeptStates::default();
        assert!(k.for_tick(1, 1_000).is_none());
        for t in 1..=5 {
            k.keep(state(t, t * 1_000, t as f64));
        }
        // Frames of tick 3 answered after ticks 4 and 5 were sent.
        assert_eq!(k.for_tick(3, 3_000).unwrap().joint_rad[0], 3.0);
        // A restarted servo counts from 0 again: tick 3 of the new one is
        // not tick 3 of the old one (its stamp is later).
        k.keep(state(3, 9_000, 30.0));
        assert_eq!(k.for_tick(3, 9_000).unwrap().joint_rad[0], 30.0);
        assert_eq!(k.for_tick(3, 3_000).unwrap().joint_rad[0], 3.0);
        // A tick whose state never came, or has gone: the newest.
        assert_eq!(k.for_tick(7, 7_000).unwrap().joint_rad[0], 30.0);
        for t in 10..10 + KEPT_STATES as u64 {
            k.keep(state(t, t * 1_000, t as f64));
        }
        assert_eq!(k.for_tick(1, 1_000).unwrap().joint_rad[0], 17.0);
        assert_eq!(k.for_tick(10, 10_000).unwrap().joint_rad[0], 10.0);
    }
}
