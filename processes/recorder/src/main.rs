//! `recorder`: writes a run to an MCAP file (`vm_record`). The supervisor
//! starts it with `supervisor run --record`, after the group is ready, and
//! stops it before the group.
//!
//! It is not on the cycle path. It runs under normal scheduling on the CPUs
//! the supervisor keeps for itself (never the cycle CPU), and no member
//! waits for it. It drains its subscribers every few milliseconds; each
//! holds [`vm_ipc::Qos::deep`] samples, so a drain that comes late loses the
//! oldest, never blocks a publisher. What it loses, and any write error (a
//! full disk), it counts in its stats file, which it rewrites every second
//! so that the report has them even when it is killed.

use clap::Parser;
use recorder::Gaps;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use vm_ipc::{Ipc, ParentWatch, Sub, Termination};
use vm_msgs::{
    service, CameraFrame, ControllerStatus, CycleReport, JointCommand, JointState, Observation,
    RunId, SceneGoal, TrackerReport, NUM_CAMERAS,
};
use vm_record::{Recorded, Writer, SMALL_TOPICS};

/// Records a run of the visuo-motor group (started by `supervisor run
/// --record`).
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// The run's config file (recorded in the file's metadata).
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// The map file the controller runs on (its checksum is recorded).
    #[arg(long)]
    maps: Option<PathBuf>,
    /// The MCAP file to write.
    #[arg(long)]
    out: PathBuf,
    /// Keep the camera frames of every this many cycles (default: the
    /// config's `group.record_frame_every`; 0: none, not subscribed to).
    #[arg(long)]
    frame_every: Option<u64>,
    /// Where to write the counts, once a second and at the end (JSON).
    #[arg(long)]
    stats: Option<PathBuf>,
    /// Drain the subscribers every this many ms.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=50))]
    poll_ms: u64,
    /// Extra metadata, `key=value` (the supervisor adds the scenario and
    /// the seed).
    #[arg(long = "meta", value_parser = key_value)]
    meta: Vec<(String, String)>,
    /// Run without a supervisor (record a standalone group).
    #[arg(long)]
    standalone: bool,
}

fn key_value(s: &str) -> Result<(String, String), String> {
    s.split_once('=')
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .ok_or_else(|| format!("expected key=value, got {s:?}"))
}

/// What the recorder kept and lost, per topic.
#[derive(Serialize, Default, Debug)]
struct Stats {
    /// The file.
    file: String,
    /// Frames kept every this many cycles.
    frame_every: u64,
    /// Messages written per topic.
    written: BTreeMap<String, u64>,
    /// Ticks missing between consecutive messages of a topic that has one
    /// every tick (joint state, cycle report): what the recorder lost.
    /// Frames: the kept ticks (multiples of `frame_every`) missing.
    lost: BTreeMap<String, u64>,
    /// Messages not written after a write error.
    not_written: u64,
    /// The first write error (a full disk), if any.
    write_error: Option<String>,
    /// Messages of another run or protocol on the services.
    foreign: u64,
    /// Seconds recorded.
    seconds: f64,
    /// The file was closed with its summary.
    finished: bool,
}

struct Small {
    js: Sub<JointState>,
    obs: Sub<Observation>,
    cmd: Sub<JointCommand>,
    status: Sub<ControllerStatus>,
    goal: Sub<SceneGoal>,
    cycle: Sub<CycleReport>,
    tracker: Sub<TrackerReport>,
}

struct Recorder {
    writer: Option<Writer>,
    run: RunId,
    frame_every: u64,
    stats: Stats,
    gaps: BTreeMap<&'static str, Gaps>,
    frame_gaps: [Gaps; NUM_CAMERAS],
    /// Frames taken from the subscribers, to write (kept between drains).
    pending: Vec<Box<CameraFrame>>,
}

impl Recorder {
    fn write(&mut self, f: impl FnOnce(&mut Writer) -> Result<(), vm_record::RecordError>) {
        let Some(w) = self.writer.as_mut() else {
            self.stats.not_written += 1;
            return;
        };
        if let Err(e) = f(w) {
            self.stop_writing(e);
        }
    }

    /// After a write error: the counts so far are kept, the file is
    /// dropped without its summary (a reader reads it up to its last whole
    /// chunk), and what comes next is counted as not written.
    fn stop_writing(&mut self, e: vm_record::RecordError) {
        tracing::error!(
            "recording stops: {e}; the loop goes on, and the report counts what was not written"
        );
        self.count_written();
        self.stats.write_error = Some(e.to_string());
        self.stats.not_written += 1;
        self.writer = None;
    }

    fn count_written(&mut self) {
        if let Some(w) = &self.writer {
            for (i, t) in SMALL_TOPICS.iter().enumerate() {
                self.stats.written.insert(t.to_string(), w.written[i]);
            }
            for c in 0..NUM_CAMERAS {
                let n = w.written[SMALL_TOPICS.len() + c];
                self.stats
                    .written
                    .insert(service::CAMERA_FRAME[c].into(), n);
            }
        }
    }

    fn drain<T: Recorded>(&mut self, sub: &Sub<T>, per_tick: bool) {
        while let Ok(Some(s)) = sub.receive() {
            let m = *s.payload();
            drop(s);
            if m.header().origin(self.run).is_err() {
                self.stats.foreign += 1;
                continue;
            }
            if per_tick {
                self.gaps
                    .entry(T::TOPIC)
                    .or_default()
                    .note(m.header().seq, 1);
            }
            self.write(|w| w.message(&m));
        }
    }

    /// Takes the frames to keep from every camera's subscriber first (a
    /// copy each, so the samples go back to the cameras' pools at once and
    /// no camera's few-deep buffer overflows while another's PNG is made),
    /// then writes them.
    fn drain_frames(&mut self, subs: &[Sub<CameraFrame>; NUM_CAMERAS]) {
        let mut kept = 0;
        for (c, sub) in subs.iter().enumerate() {
            while let Ok(Some(s)) = sub.receive() {
                let f = s.payload();
                if f.header.origin(self.run).is_err() || f.validate().is_err() {
                    self.stats.foreign += 1;
                    continue;
                }
                if f.header.seq % self.frame_every != 0 {
                    continue;
                }
                self.frame_gaps[c].note(f.header.seq, self.frame_every);
                if kept == self.pending.len() {
                    self.pending.push(Box::new(*f));
                } else {
                    *self.pending[kept] = *f;
                }
                kept += 1;
            }
        }
        for k in 0..kept {
            let Some(w) = self.writer.as_mut() else {
                self.stats.not_written += 1;
                continue;
            };
            if let Err(e) = w.frame(&self.pending[k]) {
                self.stop_writing(e);
            }
        }
    }

    fn fill_stats(&mut self, t0: Instant) {
        self.count_written();
        for (t, g) in &self.gaps {
            self.stats.lost.insert(t.to_string(), g.lost);
        }
        for c in 0..NUM_CAMERAS {
            let lost = self.frame_gaps[c].lost;
            self.stats
                .lost
                .insert(service::CAMERA_FRAME[c].into(), lost);
        }
        self.stats.seconds = t0.elapsed().as_secs_f64();
    }
}

fn write_stats(path: &Option<PathBuf>, stats: &Stats) {
    let Some(path) = path else { return };
    let tmp = path.with_extension("json.tmp");
    if let Ok(text) = serde_json::to_string_pretty(stats) {
        if std::fs::write(&tmp, text).is_ok() {
            let _ = std::fs::rename(&tmp, path);
        }
    }
}

fn main() {
    vm_node::main("recorder", |args: Args| {
        let run = vm_node::member_run_id("recorder", args.standalone)?;
        // Never real-time, whatever the parent was.
        let p = libc::sched_param { sched_priority: 0 };
        // SAFETY: plain syscall on this process.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &p) };
        let config_text = std::fs::read_to_string(&args.config)
            .map_err(|e| vm_node::BadInput(format!("config {}: {e}", args.config.display())))?;
        let doc = vm_node::load_document(&args.config)?;
        let group = vm_node::load_group(&doc)?;
        let frame_every = args.frame_every.unwrap_or(group.record_frame_every);
        let mut meta = BTreeMap::new();
        meta.insert("config".to_string(), config_text);
        meta.insert("config_path".into(), args.config.display().to_string());
        meta.insert("run_id".into(), run.to_string());
        meta.insert("period_us".into(), group.period_us.to_string());
        meta.insert("frame_every".into(), frame_every.to_string());
        if let Some(m) = &args.maps {
            let bytes = std::fs::read(m)
                .map_err(|e| vm_node::BadInput(format!("map file {}: {e}", m.display())))?;
            meta.insert("maps_path".into(), m.display().to_string());
            meta.insert(
                "maps_fnv1a64".into(),
                format!("{:016x}", vm_record::fnv1a64(&bytes)),
            );
        }
        meta.extend(args.meta.iter().cloned());
        if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| vm_node::BadInput(format!("{}: {e}", dir.display())))?;
        }
        let writer = Writer::create(&args.out, meta)
            .map_err(|e| vm_node::BadInput(format!("{}: {e}", args.out.display())))?;
        let term = Termination::install();
        let mut parent = ParentWatch::new();
        let ipc = Ipc::from_env("recorder")?;
        let small = Small {
            js: ipc.deep_subscriber(service::JOINT_STATE)?,
            obs: ipc.deep_subscriber(service::OBSERVATION)?,
            cmd: ipc.deep_subscriber(service::JOINT_COMMAND)?,
            status: ipc.deep_subscriber(service::CONTROLLER_STATUS)?,
            goal: ipc.deep_subscriber(service::SCENE_GOAL)?,
            cycle: ipc.deep_subscriber(service::CYCLE_REPORT)?,
            tracker: ipc.deep_subscriber(service::TRACKER_REPORT)?,
        };
        // A subscriber holds samples of the cameras' pools until it drains
        // them; with no frames kept, none is opened.
        let frames: Option<[Sub<CameraFrame>; NUM_CAMERAS]> = match frame_every {
            0 => None,
            _ => Some([
                ipc.deep_subscriber(service::CAMERA_FRAME[0])?,
                ipc.deep_subscriber(service::CAMERA_FRAME[1])?,
                ipc.deep_subscriber(service::CAMERA_FRAME[2])?,
            ]),
        };
        let mut rec = Recorder {
            writer: Some(writer),
            run,
            frame_every,
            stats: Stats {
                file: args.out.display().to_string(),
                frame_every,
                ..Stats::default()
            },
            gaps: BTreeMap::new(),
            frame_gaps: [Gaps::default(); NUM_CAMERAS],
            pending: Vec::new(),
        };
        // Ready: the subscribers are open (the supervisor waits for this
        // file before it starts the members).
        write_stats(&args.stats, &rec.stats);
        tracing::info!(
            "recording to {} (frames every {frame_every} cycles)",
            args.out.display()
        );
        let t0 = Instant::now();
        let mut next_stats = t0 + Duration::from_secs(1);
        let poll = Duration::from_millis(args.poll_ms);
        loop {
            let stop = term.requested() || parent.orphaned();
            // The frames first: their buffers are the shallowest (the
            // small messages' hold 64 cycles); then the per-tick messages,
            // which a replay needs whole.
            if let Some(f) = &frames {
                rec.drain_frames(f);
            }
            rec.drain(&small.js, true);
            rec.drain(&small.cycle, true);
            rec.drain(&small.obs, false);
            rec.drain(&small.cmd, false);
            rec.drain(&small.status, false);
            rec.drain(&small.tracker, false);
            rec.drain(&small.goal, false);
            if stop {
                break;
            }
            let now = Instant::now();
            if now >= next_stats {
                if let Some(Err(e)) = rec.writer.as_mut().map(|w| w.flush()) {
                    rec.stop_writing(e);
                }
                rec.fill_stats(t0);
                write_stats(&args.stats, &rec.stats);
                next_stats = now + Duration::from_secs(1);
            }
            std::thread::sleep(poll);
        }
        rec.fill_stats(t0);
        if let Some(w) = rec.writer.take() {
            match w.finish() {
                Ok(()) => rec.stats.finished = true,
                Err(e) => rec.stats.write_error = Some(e.to_string()),
            }
        }
        write_stats(&args.stats, &rec.stats);
        tracing::info!(
            "recorded {} ({:.1} s){}",
            args.out.display(),
            rec.stats.seconds,
            match &rec.stats.write_error {
                Some(e) => format!(", stopped early: {e}"),
                None => String::new(),
            }
        );
        Ok(())
    })
}
