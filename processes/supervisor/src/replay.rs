//! `supervisor replay FILE`: feeds a recording's frames and joint states
//! through a fresh tracker and controller, with no cameras and no servo,
//! and compares what they answer with what was recorded.
//!
//! The replay plays the servo and the three cameras. For each recorded
//! observation, in order, it:
//! 1. tells the controller (a [`ReplayCue`]) whether the recorded
//!    controller answered that observation and how many planned routes it
//!    had taken by then, so that the replayed one takes each at the same
//!    cycle, waiting for the planner where the recorded one did not;
//! 2. publishes the `JointState` the recorded controller read
//!    (`ControllerStatus::joint_state_seq`), then the frames of the
//!    cameras that were not stale in that observation (a stale camera's
//!    frame is left out, as the recorded tracker had not had it);
//! 3. waits for the tracker's observation and the controller's answer,
//!    and compares them with the recorded ones: the sightings, the stale
//!    flags and the commanded joint angles, bit for bit.
//!
//! The tracker and the controller are deterministic given these inputs,
//! so a recording is a regression test: `--compare` fails on the first
//! cycle that differs. A replay needs every frame (record with
//! `--frame-every 1`) and a run without a tracker or controller restart.

use crate::launch::spawn_child;
use std::collections::HashMap;
use std::path::PathBuf;
use std::process::Child;
use std::time::{Duration, Instant};
use vm_ipc::{now_ns, Ipc, Notify, Pub, Sub};
use vm_msgs::{
    service, CameraFrame, ControllerStatus, FrameTruth, Header, Heartbeat, JointCommand,
    JointState, Observation, ReplayCue, RunId, Sender, FRAME_SIDE_PX, NUM_CAMERAS,
};
use vm_node::BadInput;
use vm_record::{RecordedFrame, Recording};

/// What to replay.
#[derive(Clone, Debug)]
pub struct ReplayOptions {
    /// The recording.
    pub file: PathBuf,
    /// The map file (default: the recorded one, whose checksum must match).
    pub maps: Option<PathBuf>,
    /// Where the tracker and controller binaries are.
    pub bin_dir: PathBuf,
    /// iceoryx2 prefix of the replay.
    pub ipc_prefix: String,
    /// iceoryx2 root of the replay.
    pub ipc_root: Option<String>,
    /// Print progress.
    pub verbose: bool,
}

/// Where a replayed cycle first differed from the recording.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Divergence {
    /// The cycle's tick.
    pub tick: u64,
    /// Its place among the replayed observations (0-based).
    pub cycle: usize,
    /// What differed.
    pub what: String,
}

/// What the replay found.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ReplayReport {
    /// The recording.
    pub file: String,
    /// Observations replayed.
    pub observations: usize,
    /// Of those, identical to the recorded ones (sightings, stale flags).
    pub observations_equal: usize,
    /// Commands compared (the recorded controller's answers).
    pub commands: usize,
    /// Of those, identical (joint angles bit for bit, joint count, map).
    pub commands_equal: usize,
    /// Routes the replayed controller took.
    pub routes_taken: u64,
    /// Observations at the recording's end not replayed: the recorder
    /// stops before the group, so the last cycles can lack a frame.
    pub tail_not_replayed: usize,
    /// The first observation that differed.
    pub first_observation_divergence: Option<Divergence>,
    /// The first command that differed.
    pub first_command_divergence: Option<Divergence>,
    /// The first controller status whose state, hold reason or map
    /// differed (what the controller was doing, beside what it commanded).
    pub first_status_divergence: Option<Divergence>,
    /// Wall time, s.
    pub wall_s: f64,
}

impl ReplayReport {
    /// Every observation and command came out as recorded.
    pub fn identical(&self) -> bool {
        self.first_observation_divergence.is_none()
            && self.first_command_divergence.is_none()
            && self.first_status_divergence.is_none()
    }
}

/// The tracker's period in a replay, µs (see where it is started).
const TRACKER_PERIOD_US: u64 = 20_000;

/// How long a replayed cycle waits for the tracker's observation.
const OBSERVATION_WAIT: Duration = Duration::from_secs(5);
/// How long it waits for the controller (planning included).
const ANSWER_WAIT: Duration = Duration::from_secs(60);

fn bad(e: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(BadInput(e.into()))
}

/// The recorded inputs and answers, indexed by cycle.
struct Indexed {
    observations: Vec<Observation>,
    /// By (tick, the cycle's `JointState` stamp).
    commands: HashMap<(u64, u64), JointCommand>,
    /// By (tick, send stamp): the same stamp as the command's.
    statuses: HashMap<(u64, u64), ControllerStatus>,
    /// By tick, in order of sending.
    states: HashMap<u64, Vec<JointState>>,
    /// By (camera, tick, the cycle's `JointState` stamp).
    frames: HashMap<(usize, u32, u64), usize>,
    /// The cycle (its `JointState` stamp) of the last frame that every
    /// camera had recorded: later observations are the recording's tail.
    complete_until_ns: u64,
    n_joints: usize,
}

impl Indexed {
    fn of(rec: &Recording) -> anyhow::Result<Self> {
        let observations = rec.messages::<Observation>()?;
        let commands: HashMap<_, _> = rec
            .messages::<JointCommand>()?
            .into_iter()
            .map(|c| ((c.header.seq, c.trace.state_sent_ns), c))
            .collect();
        let statuses = rec
            .messages::<ControllerStatus>()?
            .into_iter()
            .map(|s| ((s.header.seq, s.header.stamp_ns), s))
            .collect();
        let mut states: HashMap<u64, Vec<JointState>> = HashMap::new();
        let mut n_joints = 0;
        for js in rec.messages::<JointState>()? {
            n_joints = js.n_joints as usize;
            states.entry(js.header.seq).or_default().push(js);
        }
        let frames = rec
            .frames()
            .iter()
            .enumerate()
            .map(|(i, f)| ((f.camera, f.seq, f.state_sent_ns), i))
            .collect();
        let mut last = [0u64; NUM_CAMERAS];
        for f in rec.frames() {
            let c = f.camera - 1;
            last[c] = last[c].max(f.state_sent_ns);
        }
        let complete_until_ns = last.into_iter().min().unwrap_or(0);
        if observations.is_empty() || n_joints == 0 {
            return Err(bad("the recording holds no observations or joint states"));
        }
        Ok(Self {
            observations,
            commands,
            statuses,
            states,
            frames,
            complete_until_ns,
            n_joints,
        })
    }

    /// The `JointState` of tick `seq` sent last before `before_ns`.
    fn state(&self, seq: u64, before_ns: u64) -> Option<JointState> {
        self.states
            .get(&seq)?
            .iter()
            .filter(|js| js.header.stamp_ns <= before_ns)
            .max_by_key(|js| js.header.stamp_ns)
            .copied()
    }
}

/// The tracker and controller of the replay.
struct Members {
    children: Vec<(&'static str, Child)>,
}

impl Members {
    fn stop(&mut self) {
        for (_, c) in &mut self.children {
            crate::launch::stop_child(c, Duration::from_secs(3));
        }
        self.children.clear();
    }

    /// A member that has exited, and how.
    fn exited(&mut self) -> Option<String> {
        for (name, c) in &mut self.children {
            if let Ok(Some(s)) = c.try_wait() {
                return Some(format!("{name} exited ({s})"));
            }
        }
        None
    }
}

impl Drop for Members {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The servo's and the cameras' side, played by the replay.
struct Feeder {
    run: RunId,
    states: Pub<JointState>,
    frames: [Pub<CameraFrame>; NUM_CAMERAS],
    frame_done: Notify,
    cues: Pub<ReplayCue>,
    observations: Sub<Observation>,
    commands: Sub<JointCommand>,
    statuses: Sub<ControllerStatus>,
    heartbeats: Sub<Heartbeat>,
}

const CAMERAS: [Sender; NUM_CAMERAS] = [Sender::Camera1, Sender::Camera2, Sender::Camera3];

impl Feeder {
    fn open(ipc: &Ipc, run: RunId) -> anyhow::Result<Self> {
        Ok(Self {
            run,
            states: ipc.publisher(service::JOINT_STATE)?,
            frames: [
                ipc.publisher(service::CAMERA_FRAME[0])?,
                ipc.publisher(service::CAMERA_FRAME[1])?,
                ipc.publisher(service::CAMERA_FRAME[2])?,
            ],
            frame_done: ipc.notifier(service::event::CAMERA_FRAME)?,
            cues: ipc.publisher(service::REPLAY_CUE)?,
            observations: ipc.deep_subscriber(service::OBSERVATION)?,
            commands: ipc.deep_subscriber(service::JOINT_COMMAND)?,
            statuses: ipc.deep_subscriber(service::CONTROLLER_STATUS)?,
            heartbeats: ipc.subscriber(service::HEARTBEAT)?,
        })
    }

    fn loan_frame(
        &self,
        c: usize,
        seq: u64,
        pixels: &[u8],
    ) -> anyhow::Result<vm_ipc::Loaned<CameraFrame>> {
        let sample = self.frames[c]
            .loan_uninit()
            .map_err(|e| anyhow::anyhow!("loaning a frame: {e:?}"))?;
        // SAFETY: every field is a plain number or byte array, valid for
        // any bit pattern, and all are written below or in `send_frame`.
        let mut sample = unsafe { sample.assume_init() };
        let f = sample.payload_mut();
        f.pixels.copy_from_slice(pixels);
        f.truth = FrameTruth {
            end_effector_uv_px: [f64::NAN; 2],
            target_uv_px: [f64::NAN; 2],
            end_effector_whole: 0,
            target_whole: 0,
        };
        f.camera = c as u32 + 1;
        f.width_px = FRAME_SIDE_PX as u32;
        f.height_px = FRAME_SIDE_PX as u32;
        f.ahead_ns = 0;
        f.state_sent_ns = 0;
        f.exec_ns = 0;
        f.header = Header::new(self.run, CAMERAS[c], seq, 0);
        Ok(sample)
    }

    /// Sends camera `c`'s frame loaned by [`Self::loan_frame`], of the
    /// state sent at `state_sent_ns`.
    fn send_frame(
        &self,
        c: usize,
        mut sample: vm_ipc::Loaned<CameraFrame>,
        state_sent_ns: u64,
    ) -> anyhow::Result<()> {
        let f = sample.payload_mut();
        f.state_sent_ns = state_sent_ns;
        let t = now_ns();
        f.header.stamp_ns = t;
        f.header.input_ns = t;
        sample
            .send()
            .map_err(|e| anyhow::anyhow!("sending a frame: {e:?}"))?;
        let _ = self
            .frame_done
            .notify_with_custom_event_id(vm_ipc::camera_event(c + 1));
        Ok(())
    }

    /// The next message on `sub` from `from` that `pick` takes, waiting up
    /// to `wait`; the members are checked for an exit meanwhile.
    fn wait_for<T: vm_msgs::Message>(
        &self,
        sub: &Sub<T>,
        from: Sender,
        wait: Duration,
        members: &mut Members,
        what: &str,
        mut pick: impl FnMut(&T) -> bool,
    ) -> anyhow::Result<T> {
        let until = Instant::now() + wait;
        loop {
            while let Ok(Some(s)) = sub.receive() {
                let m = *s.payload();
                if m.header().check_origin(self.run, from).is_ok() && pick(&m) {
                    return Ok(m);
                }
            }
            if let Some(e) = members.exited() {
                anyhow::bail!("{e} while waiting for {what}");
            }
            if Instant::now() > until {
                anyhow::bail!("no {what} within {:.0} s", wait.as_secs_f64());
            }
            std::thread::sleep(Duration::from_micros(50));
        }
    }
}

fn same_sighting(a: &vm_msgs::MarkerSighting, b: &vm_msgs::MarkerSighting) -> bool {
    a.seen == b.seen
        && a.partial == b.partial
        && (a.seen == 0 || a.uv_px.map(f64::to_bits) == b.uv_px.map(f64::to_bits))
}

fn observation_difference(rec: &Observation, got: &Observation) -> Option<String> {
    if rec.stale != got.stale {
        return Some(format!(
            "stale cameras {:?}, replayed {:?}",
            rec.stale, got.stale
        ));
    }
    for c in 0..NUM_CAMERAS {
        for (name, r, g) in [
            ("end effector", &rec.end_effector[c], &got.end_effector[c]),
            ("target", &rec.target[c], &got.target[c]),
        ] {
            if !same_sighting(r, g) {
                return Some(format!(
                    "camera {}: {name} recorded {:?} (seen {}, partial {}), replayed {:?} (seen {}, partial {})",
                    c + 1, r.uv_px, r.seen, r.partial, g.uv_px, g.seen, g.partial
                ));
            }
        }
    }
    None
}

fn command_difference(rec: &JointCommand, got: &JointCommand, n: usize) -> Option<String> {
    if rec.n_joints != got.n_joints || rec.map != got.map {
        return Some(format!(
            "map {} with {} joints, replayed map {} with {} joints",
            rec.map, rec.n_joints, got.map, got.n_joints
        ));
    }
    let j = (0..n).find(|&j| rec.joint_rad[j].to_bits() != got.joint_rad[j].to_bits())?;
    Some(format!(
        "joint {} recorded {:.17} rad, replayed {:.17} rad (Δ {:.3e})",
        j + 1,
        rec.joint_rad[j],
        got.joint_rad[j],
        got.joint_rad[j] - rec.joint_rad[j]
    ))
}

/// Replays `opts.file`; see the module's documentation.
pub fn replay(opts: &ReplayOptions) -> anyhow::Result<ReplayReport> {
    let t0 = Instant::now();
    let rec =
        Recording::open(&opts.file).map_err(|e| bad(format!("{}: {e}", opts.file.display())))?;
    let md = &rec.metadata;
    let get = |k: &str| md.get(k).map(String::as_str);
    if md.is_empty() {
        return Err(bad(format!(
            "{} is not a recording of `supervisor run --record` (no run metadata{})",
            opts.file.display(),
            rec.truncated
                .as_ref()
                .map_or(String::new(), |t| format!("; reading stopped: {t}"))
        )));
    }
    if get("protocol") != Some(&vm_msgs::PROTOCOL_VERSION.to_string()) {
        return Err(bad(format!(
            "{} was recorded with protocol {}, this build speaks {}",
            opts.file.display(),
            get("protocol").unwrap_or("?"),
            vm_msgs::PROTOCOL_VERSION
        )));
    }
    if get("frame_every") != Some("1") {
        return Err(bad(format!(
            "{} keeps frames every {} cycles (0: none); a replay needs every frame (record with --frame-every 1)",
            opts.file.display(),
            get("frame_every").unwrap_or("?")
        )));
    }
    if get("learn") == Some("true") || get("bare") == Some("true") {
        return Err(bad(
            "a replay follows routes: this recording is of online learning or of the bare chain",
        ));
    }
    let config_text = get("config").ok_or_else(|| bad("the recording has no config"))?;
    let maps = match (&opts.maps, get("maps_path")) {
        (Some(m), _) => m.clone(),
        (None, Some(m)) => PathBuf::from(m),
        (None, None) => return Err(bad("the recording names no map file: pass --maps")),
    };
    let bytes =
        std::fs::read(&maps).map_err(|e| bad(format!("map file {}: {e}", maps.display())))?;
    let sum = format!("{:016x}", vm_record::fnv1a64(&bytes));
    if let Some(want) = get("maps_fnv1a64").filter(|w| *w != sum) {
        return Err(bad(format!(
            "map file {} has checksum {sum}, the recorded run's had {want}: not the maps it ran on",
            maps.display()
        )));
    }
    let idx = Indexed::of(&rec)?;
    if let Some(why) = &rec.truncated {
        tracing::warn!("the recording ends early ({why}); replaying what it holds");
    }

    let dir = std::env::temp_dir().join(format!("vm-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let config = dir.join("config.toml");
    std::fs::write(&config, config_text)?;
    let run = vm_ipc::draw_run_id();
    let mut env = vec![
        (vm_ipc::ENV_PREFIX.to_string(), opts.ipc_prefix.clone()),
        (vm_ipc::ENV_RUN_ID.to_string(), run.to_string()),
    ];
    if let Some(r) = &opts.ipc_root {
        env.push((vm_ipc::ENV_ROOT.to_string(), r.clone()));
    }
    if let Some(p) = get("period_us") {
        env.push((vm_ipc::ENV_PERIOD_US.to_string(), p.to_string()));
    }
    let ipc_config = vm_ipc::run_config(&opts.ipc_prefix, opts.ipc_root.as_deref())?;
    let iox2_dir = crate::session::iox2_dir(&opts.ipc_prefix);
    let iox2_file =
        vm_ipc::write_config_file(&iox2_dir, &opts.ipc_prefix, opts.ipc_root.as_deref())?;
    std::env::set_var(vm_ipc::ENV_IOX2_CONFIG, &iox2_file);
    vm_ipc::load_config_file();
    env.push((
        vm_ipc::ENV_IOX2_CONFIG.to_string(),
        iox2_file.display().to_string(),
    ));
    let result = (|| {
        let ipc = Ipc::with_config("replay", &ipc_config)?;
        let feeder = Feeder::open(&ipc, run)?;
        let cfg_arg = config.display().to_string();
        let mut ctl_args = vec![
            "--config".to_string(),
            cfg_arg.clone(),
            "--maps".into(),
            maps.display().to_string(),
            "--replay".into(),
        ];
        if let Some(c) = get("plan_camera") {
            ctl_args.extend(["--plan-camera".into(), c.to_string()]);
        }
        if get("allow_other_cell") == Some("true") {
            ctl_args.push("--allow-other-cell".into());
        }
        let mut members = Members {
            children: Vec::new(),
        };
        // The tracker's frame deadline is the one thing in it that counts
        // wall-clock time: a loaded machine must not make a camera stale
        // that was not in the recording, so its period here is 20 ms (a
        // 12 ms deadline at the default ratio). It reads the period for
        // nothing else. A camera stale in the recording costs a deadline.
        let mut tracker_env = env.clone();
        tracker_env.retain(|(k, _)| k != vm_ipc::ENV_PERIOD_US);
        tracker_env.push((
            vm_ipc::ENV_PERIOD_US.to_string(),
            TRACKER_PERIOD_US.to_string(),
        ));
        // And it waits for every camera: which ones it waited for in the
        // run depended on when late frames came, which is not replayed.
        let tracker = spawn_child(
            &opts.bin_dir.join("tracker"),
            &["--config".into(), cfg_arg, "--wait-for-every-camera".into()],
            &tracker_env,
        )?;
        members.children.push(("tracker", tracker));
        let ctl = spawn_child(&opts.bin_dir.join("som_controller"), &ctl_args, &env)?;
        members.children.push(("controller", ctl));
        // Ready: each member's first heartbeat.
        let mut ready = [false; 2];
        let until = Instant::now() + Duration::from_secs(60);
        while !ready.iter().all(|&r| r) {
            while let Ok(Some(s)) = feeder.heartbeats.receive() {
                match s.payload().header.origin(run) {
                    Ok(Sender::Tracker) => ready[0] = true,
                    Ok(Sender::Controller) => ready[1] = true,
                    _ => {}
                }
            }
            if let Some(e) = members.exited() {
                anyhow::bail!("{e} before it was ready");
            }
            if Instant::now() > until {
                anyhow::bail!("the tracker and the controller were not ready within 60 s");
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let r = feed(&rec, &idx, &feeder, &mut members, opts);
        members.stop();
        r
    })();
    vm_ipc::cleanup_dead_nodes(&ipc_config);
    vm_ipc::remove_global_segment(&ipc_config, &opts.ipc_prefix);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&iox2_dir);
    let mut report = result?;
    report.wall_s = t0.elapsed().as_secs_f64();
    Ok(report)
}

fn feed(
    rec: &Recording,
    idx: &Indexed,
    feeder: &Feeder,
    members: &mut Members,
    opts: &ReplayOptions,
) -> anyhow::Result<ReplayReport> {
    let mut report = ReplayReport {
        file: opts.file.display().to_string(),
        observations: 0,
        observations_equal: 0,
        commands: 0,
        commands_equal: 0,
        routes_taken: 0,
        tail_not_replayed: 0,
        first_observation_divergence: None,
        first_command_divergence: None,
        first_status_divergence: None,
        wall_s: 0.0,
    };
    match feed_into(&mut report, rec, idx, feeder, members, opts) {
        Ok(()) => Ok(report),
        Err(e) => {
            let first = [
                &report.first_observation_divergence,
                &report.first_status_divergence,
                &report.first_command_divergence,
            ]
            .into_iter()
            .flatten()
            .min_by_key(|d| d.cycle)
            .map(|d| {
                format!(
                    " (the first difference before it: tick {}: {})",
                    d.tick, d.what
                )
            })
            .unwrap_or_default();
            Err(e.context(format!(
                "after {} observations and {} commands{first}",
                report.observations, report.commands
            )))
        }
    }
}

fn feed_into(
    report: &mut ReplayReport,
    rec: &Recording,
    idx: &Indexed,
    feeder: &Feeder,
    members: &mut Members,
    opts: &ReplayOptions,
) -> anyhow::Result<()> {
    let n = idx.n_joints;
    let total = idx.observations.len();
    let mut last_routes = 0u64;
    let mut next_note = Instant::now() + Duration::from_secs(2);
    for (i, obs) in idx.observations.iter().enumerate() {
        if obs.trace.state_sent_ns > idx.complete_until_ns {
            report.tail_not_replayed = total - i;
            break;
        }
        let tick = obs.header.seq;
        let stamp_key = obs.trace.state_sent_ns;
        let cmd = idx.commands.get(&(tick, stamp_key));
        let status = match cmd {
            Some(c) => Some(
                *idx.statuses
                    .get(&(c.header.seq, c.header.stamp_ns))
                    .ok_or_else(|| {
                        bad(format!(
                            "tick {tick}: the controller's status was not recorded (the recorder lost it)"
                        ))
                    })?,
            ),
            None => None,
        };
        if let Some(s) = &status {
            if s.routes_taken < last_routes {
                tracing::warn!(
                    "tick {tick}: the recorded controller restarted; the replay stops here"
                );
                break;
            }
            last_routes = s.routes_taken;
        }
        let cue = ReplayCue {
            header: Header::new(feeder.run, Sender::Supervisor, tick, now_ns()),
            routes_taken: last_routes,
            answered: cmd.is_some() as u32,
            reserved: 0,
        };
        vm_ipc::send(&feeder.cues, cue);
        // The joint state the recorded controller read, else the tick's.
        let js = match (cmd, status) {
            (Some(c), Some(s)) => idx.state(s.joint_state_seq, c.header.input_ns),
            _ => idx.state(tick, stamp_key),
        };
        let Some(mut js) = js.or_else(|| idx.state(tick, u64::MAX)) else {
            return Err(bad(format!(
                "tick {tick}: its joint state was not recorded"
            )));
        };
        // The frames are decoded and copied into their samples before the
        // cycle's stamp, and sent together right after it: the tracker's
        // frame deadline counts from the stamp, as from the servo's send,
        // and a feeder held up between two frames' copies (a loaded
        // machine) must not make the second camera stale.
        let mut loaned = Vec::with_capacity(NUM_CAMERAS);
        for c in 0..NUM_CAMERAS {
            if obs.stale[c] != 0 {
                continue;
            }
            let key = (c + 1, tick as u32, stamp_key);
            let Some(&k) = idx.frames.get(&key) else {
                return Err(bad(format!(
                    "tick {tick}: camera {}'s frame was not recorded (the recorder lost it)",
                    c + 1
                )));
            };
            let f: &RecordedFrame = &rec.frames()[k];
            loaned.push((c, feeder.loan_frame(c, tick, &f.pixels()?)?));
        }
        let stamp = now_ns();
        js.header = Header::new(feeder.run, Sender::Servo, js.header.seq, stamp);
        vm_ipc::send(&feeder.states, js);
        for (c, sample) in loaned {
            feeder.send_frame(c, sample, stamp)?;
        }
        let got = feeder.wait_for(
            &feeder.observations,
            Sender::Tracker,
            OBSERVATION_WAIT,
            members,
            &format!("the tracker's observation of tick {tick}"),
            |o| o.header.seq == tick && o.trace.state_sent_ns == stamp,
        )?;
        report.observations += 1;
        match observation_difference(obs, &got) {
            None => report.observations_equal += 1,
            Some(what) if report.first_observation_divergence.is_none() => {
                report.first_observation_divergence = Some(Divergence {
                    tick,
                    cycle: i,
                    what,
                })
            }
            Some(_) => {}
        }
        match cmd {
            Some(c) => {
                let got = feeder.wait_for(
                    &feeder.commands,
                    Sender::Controller,
                    ANSWER_WAIT,
                    members,
                    &format!("the controller's command for tick {tick}"),
                    |g| g.header.seq == tick && g.trace.state_sent_ns == stamp,
                )?;
                report.commands += 1;
                let st = feeder.wait_for(
                    &feeder.statuses,
                    Sender::Controller,
                    ANSWER_WAIT,
                    members,
                    &format!("the controller's status for tick {tick}"),
                    |s| s.header.seq == tick && s.header.stamp_ns == got.header.stamp_ns,
                )?;
                let rs = status.expect("a status with every recorded command");
                let (a, b) = ((rs.state, rs.hold, rs.map), (st.state, st.hold, st.map));
                if a != b && report.first_status_divergence.is_none() {
                    report.first_status_divergence = Some(Divergence {
                        tick,
                        cycle: i,
                        what: format!("(state, hold, map) recorded {a:?}, replayed {b:?}"),
                    });
                }
                match command_difference(c, &got, n) {
                    None => report.commands_equal += 1,
                    Some(what) if report.first_command_divergence.is_none() => {
                        report.first_command_divergence = Some(Divergence {
                            tick,
                            cycle: i,
                            what,
                        })
                    }
                    Some(_) => {}
                }
            }
            None => {
                feeder.wait_for(
                    &feeder.statuses,
                    Sender::Controller,
                    ANSWER_WAIT,
                    members,
                    &format!("the controller's status for tick {tick}"),
                    |s| s.header.seq == tick,
                )?;
            }
        }
        report.routes_taken = last_routes;
        if opts.verbose && Instant::now() >= next_note {
            vm_node::errln!("replay: {} of {total} cycles", i + 1);
            next_note = Instant::now() + Duration::from_secs(2);
        }
    }
    Ok(())
}
