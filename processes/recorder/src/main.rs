//! `recorder`: writes a run to an MCAP file (`vm_record`). The supervisor
//! starts it with `supervisor run --record`, after the group is ready, and
//! stops it before the group.
//!
//! It is not on the cycle path. It runs under normal scheduling on the CPUs
//! the supervisor keeps for itself (never the cycle CPU), and no member
//! waits for it. It drains its subscribers every few milliseconds; each
//! holds [`vm_ipc::Qos::deep`] samples, so a drain that comes late loses the
//! oldest, never blocks a publisher.
//!
//! Three threads, each behind a bounded queue, keep a slow step from
//! delaying the drain: the receiver (the main thread) only copies; the
//! writer makes the PNGs and the MCAP records; the disk thread writes the
//! file's chunks and, after the bytes they count, the stats. What does not
//! fit a queue is dropped and counted. What it loses, and any write error
//! (a full disk), go into its stats file, rewritten every second so that
//! the report has them even when it is killed.

use clap::Parser;
use crossbeam_channel::{RecvTimeoutError, Sender, TrySendError};
use recorder::Gaps;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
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
    /// Frames the writer thread may have queued (256 KiB each): how far a
    /// slow disk or a burst of PNGs may fall behind before frames are
    /// dropped and counted.
    #[arg(long, default_value_t = 128, value_parser = clap::value_parser!(u64).range(1..=4096))]
    frame_queue: u64,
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
    /// Messages missing from the file per topic: the ticks missing between
    /// consecutive messages of a topic that has one every tick (joint
    /// state, cycle report; for frames, the kept ticks, multiples of
    /// `frame_every`), plus what was received but dropped because the
    /// writer was behind (`behind`).
    lost: BTreeMap<String, u64>,
    /// Of `lost`, the messages received but dropped because the writer
    /// thread had not caught up (its queue full).
    behind: u64,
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

/// The file's channels: the small topics, then the cameras' frames.
const CHANNELS: usize = SMALL_TOPICS.len() + NUM_CAMERAS;

/// One received message on its way to the writer thread.
enum Item {
    Js(JointState),
    Obs(Observation),
    Cmd(JointCommand),
    Status(ControllerStatus),
    Goal(SceneGoal),
    Cycle(CycleReport),
    Tracker(TrackerReport),
    /// A copy of a frame, in a box of the frame pool (the writer gives it
    /// back once written).
    Frame(Box<CameraFrame>),
}

/// A message type the receiver forwards as an [`Item`].
trait Forward: Recorded + Copy {
    fn item(self) -> Item;
}

macro_rules! forward {
    ($($t:ty => $v:ident),*) => {$(
        impl Forward for $t {
            fn item(self) -> Item {
                Item::$v(self)
            }
        }
    )*};
}
forward!(JointState => Js, Observation => Obs, JointCommand => Cmd, ControllerStatus => Status,
    SceneGoal => Goal, CycleReport => Cycle, TrackerReport => Tracker);

/// The receiver's counts, which the writer thread puts in the stats.
#[derive(Default)]
struct Counts {
    /// Ticks missing per channel (the gaps the receiver saw).
    gaps: [AtomicU64; CHANNELS],
    /// Received but dropped per channel: the writer's queue or the frame
    /// pool was empty.
    behind: [AtomicU64; CHANNELS],
    foreign: AtomicU64,
}

/// The receiving side, on the main thread: it drains the subscribers every
/// few milliseconds and hands copies to the writer. It never waits for the
/// writer (a PNG, a chunk written to a slow disk): when the writer is
/// behind, what does not fit is dropped and counted.
struct Receiver {
    run: RunId,
    frame_every: u64,
    to_writer: Sender<Item>,
    /// Empty frame boxes (allocated at the start; the writer returns them).
    free_frames: crossbeam_channel::Receiver<Box<CameraFrame>>,
    /// Where a box goes back when the writer's queue is full.
    return_frames: Sender<Box<CameraFrame>>,
    /// Frame boxes made so far, and the most there may be.
    frames_allocated: usize,
    frame_pool: usize,
    gaps: [Gaps; CHANNELS],
    counts: Arc<Counts>,
}

impl Receiver {
    fn forward(&mut self, channel: usize, item: Item) {
        match self.to_writer.try_send(item) {
            Ok(()) => {}
            Err(TrySendError::Full(item)) => {
                self.counts.behind[channel].fetch_add(1, Relaxed);
                if let Item::Frame(b) = item {
                    // Back to the pool (unbounded, it holds every box).
                    let _ = self.return_frames.send(b);
                }
            }
            Err(TrySendError::Disconnected(_)) => {}
        }
    }

    fn drain<T: Forward>(&mut self, sub: &Sub<T>, per_tick: bool) {
        while let Ok(Some(s)) = sub.receive() {
            let m = *s.payload();
            drop(s);
            if m.header().origin(self.run).is_err() {
                self.counts.foreign.fetch_add(1, Relaxed);
                continue;
            }
            if per_tick {
                let g = &mut self.gaps[T::INDEX];
                let before = g.lost;
                g.note(m.header().seq, 1);
                self.counts.gaps[T::INDEX].fetch_add(g.lost - before, Relaxed);
            }
            self.forward(T::INDEX, m.item());
        }
    }

    /// Copies the frames to keep out of every camera's subscriber, so the
    /// samples go back to the cameras' pools at once.
    fn drain_frames(&mut self, subs: &[Sub<CameraFrame>; NUM_CAMERAS]) {
        for (c, sub) in subs.iter().enumerate() {
            let channel = SMALL_TOPICS.len() + c;
            while let Ok(Some(s)) = sub.receive() {
                let f = s.payload();
                if f.header.origin(self.run).is_err() || f.validate().is_err() {
                    self.counts.foreign.fetch_add(1, Relaxed);
                    continue;
                }
                if f.header.seq % self.frame_every != 0 {
                    continue;
                }
                let g = &mut self.gaps[channel];
                let before = g.lost;
                g.note(f.header.seq, self.frame_every);
                self.counts.gaps[channel].fetch_add(g.lost - before, Relaxed);
                let b = match self.free_frames.try_recv() {
                    Ok(mut b) => {
                        *b = *f;
                        b
                    }
                    Err(_) if self.frames_allocated < self.frame_pool => {
                        self.frames_allocated += 1;
                        Box::new(*f)
                    }
                    Err(_) => {
                        self.counts.behind[channel].fetch_add(1, Relaxed);
                        continue;
                    }
                };
                drop(s);
                self.forward(channel, Item::Frame(b));
            }
        }
    }
}

/// What the writer thread hands the disk thread, in order.
enum Block {
    /// The file's next bytes.
    Data(Vec<u8>),
    /// The stats as of the bytes before them (written once those are).
    Stats(String),
}

/// The writer's sink: the file's bytes, in blocks to the disk thread. A
/// full queue (the disk far behind) makes the writer wait, and then the
/// receiver drops frames; a write error the disk thread met fails the next
/// write here.
struct DiskSink {
    buf: Vec<u8>,
    to_disk: Sender<Block>,
    error: Arc<Mutex<Option<String>>>,
}

/// A block's size: a chunk's.
const BLOCK: usize = 1 << 20;

impl DiskSink {
    fn send(&mut self) -> std::io::Result<()> {
        if let Some(e) = self
            .error
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .as_ref()
        {
            return Err(std::io::Error::other(e.clone()));
        }
        if !self.buf.is_empty() {
            let block = std::mem::replace(&mut self.buf, Vec::with_capacity(BLOCK));
            self.to_disk
                .send(Block::Data(block))
                .map_err(|_| std::io::Error::other("the disk thread is gone"))?;
        }
        Ok(())
    }
}

impl std::io::Write for DiskSink {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        self.buf.extend_from_slice(bytes);
        if self.buf.len() >= BLOCK {
            self.send()?;
        }
        Ok(bytes.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.send()
    }
}

/// The disk thread: writes the blocks to the file and the stats file after
/// the bytes they count. It stops writing at the first error (a full disk),
/// which the writer then meets.
fn write_to_disk(
    mut file: std::fs::File,
    blocks: crossbeam_channel::Receiver<Block>,
    stats_path: Option<PathBuf>,
    error: Arc<Mutex<Option<String>>>,
) {
    use std::io::Write;
    let mut failed = false;
    for block in blocks {
        match block {
            Block::Data(bytes) if !failed => {
                if let Err(e) = file.write_all(&bytes) {
                    failed = true;
                    *error.lock().unwrap_or_else(|p| p.into_inner()) = Some(e.to_string());
                }
            }
            Block::Data(_) => {}
            Block::Stats(text) => {
                if let Some(p) = &stats_path {
                    vm_node::write_stats_file(p, &text)
                }
            }
        }
    }
}

/// The writing side, on its own thread: PNGs and the MCAP records.
struct FileWriter {
    writer: Option<Writer>,
    stats: Stats,
    to_disk: Sender<Block>,
    counts: Arc<Counts>,
    /// Where written frame boxes go back to.
    free_frames: Sender<Box<CameraFrame>>,
}

impl FileWriter {
    fn write(&mut self, item: Item) {
        let r = match self.writer.as_mut() {
            None => {
                self.stats.not_written += 1;
                Ok(())
            }
            Some(w) => match &item {
                Item::Js(m) => w.message(m),
                Item::Obs(m) => w.message(m),
                Item::Cmd(m) => w.message(m),
                Item::Status(m) => w.message(m),
                Item::Goal(m) => w.message(m),
                Item::Cycle(m) => w.message(m),
                Item::Tracker(m) => w.message(m),
                Item::Frame(f) => w.frame(f),
            },
        };
        if let Err(e) = r {
            self.stop_writing(e);
        }
        if let Item::Frame(b) = item {
            let _ = self.free_frames.send(b);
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
            for (i, n) in w.written.iter().enumerate() {
                self.stats.written.insert(channel_topic(i).into(), *n);
            }
        }
    }

    fn fill_stats(&mut self, t0: Instant) {
        self.count_written();
        let mut behind = 0;
        for i in 0..CHANNELS {
            let b = self.counts.behind[i].load(Relaxed);
            behind += b;
            let lost = self.counts.gaps[i].load(Relaxed) + b;
            self.stats.lost.insert(channel_topic(i).into(), lost);
        }
        self.stats.behind = behind;
        self.stats.foreign = self.counts.foreign.load(Relaxed);
        self.stats.seconds = t0.elapsed().as_secs_f64();
    }

    /// Writes until the receiver hangs up, flushing and rewriting the stats
    /// once a second; then closes the file.
    fn run(mut self, items: crossbeam_channel::Receiver<Item>, t0: Instant) -> Stats {
        let mut next_stats = t0 + Duration::from_secs(1);
        loop {
            match items.recv_deadline(next_stats) {
                Ok(item) => self.write(item),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            let now = Instant::now();
            if now >= next_stats {
                if let Some(Err(e)) = self.writer.as_mut().map(|w| w.flush()) {
                    self.stop_writing(e);
                }
                self.fill_stats(t0);
                self.send_stats();
                next_stats = now + Duration::from_secs(1);
            }
        }
        self.fill_stats(t0);
        if let Some(w) = self.writer.take() {
            match w.finish() {
                Ok(()) => self.stats.finished = true,
                Err(e) => self.stats.write_error = Some(e.to_string()),
            }
        }
        self.stats
    }

    fn send_stats(&self) {
        if let Ok(text) = serde_json::to_string_pretty(&self.stats) {
            let _ = self.to_disk.send(Block::Stats(text));
        }
    }
}

/// Channel `i`'s topic (the service's name).
fn channel_topic(i: usize) -> &'static str {
    match i.checked_sub(SMALL_TOPICS.len()) {
        None => SMALL_TOPICS[i],
        Some(c) => service::CAMERA_FRAME[c],
    }
}

fn write_stats(path: &Option<PathBuf>, stats: &Stats) {
    if let Ok(text) = serde_json::to_string_pretty(stats) {
        if let Some(p) = path {
            vm_node::write_stats_file(p, &text);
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
        let file = std::fs::File::create(&args.out)
            .map_err(|e| vm_node::BadInput(format!("{}: {e}", args.out.display())))?;
        // The file's bytes go to a disk thread through a queue of up to 64
        // chunks (64 MiB), so a disk that stalls (dirty-page throttling,
        // a slow volume) holds up neither the receiver nor the writer.
        let (to_disk, blocks) = crossbeam_channel::bounded(64);
        let disk_error = Arc::new(Mutex::new(None));
        let sink = DiskSink {
            buf: Vec::with_capacity(BLOCK),
            to_disk: to_disk.clone(),
            error: disk_error.clone(),
        };
        let writer = Writer::to_sink(Box::new(sink), meta)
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
        // The writer thread's queue, for about a second of small messages
        // at 1 kHz, and its pool of up to `frame_queue` frames (256 KiB
        // each, allocated as first needed).
        let (free_tx, free_rx) = crossbeam_channel::unbounded();
        let (items_tx, items_rx) = crossbeam_channel::bounded(8192 + args.frame_queue as usize);
        let counts = Arc::new(Counts::default());
        let mut rx = Receiver {
            run,
            frame_every,
            to_writer: items_tx,
            free_frames: free_rx,
            return_frames: free_tx.clone(),
            frames_allocated: 0,
            frame_pool: args.frame_queue as usize,
            gaps: [Gaps::default(); CHANNELS],
            counts: counts.clone(),
        };
        let file_writer = FileWriter {
            writer: Some(writer),
            stats: Stats {
                file: args.out.display().to_string(),
                frame_every,
                ..Stats::default()
            },
            to_disk,
            counts,
            free_frames: free_tx,
        };
        // Ready: the subscribers are open (the supervisor waits for this
        // file before it starts the members).
        write_stats(&args.stats, &file_writer.stats);
        tracing::info!(
            "recording to {} (frames every {frame_every} cycles)",
            args.out.display()
        );
        let t0 = Instant::now();
        let disk = {
            let (path, error) = (args.stats.clone(), disk_error.clone());
            std::thread::Builder::new()
                .name("disk".into())
                .spawn(move || write_to_disk(file, blocks, path, error))
                .map_err(|e| anyhow::anyhow!("disk thread: {e}"))?
        };
        let writing = std::thread::Builder::new()
            .name("writer".into())
            .spawn(move || file_writer.run(items_rx, t0))
            .map_err(|e| anyhow::anyhow!("writer thread: {e}"))?;
        // The receiver wakes every few ms for a moment's copying; a little
        // ahead of the writer and of the other normal processes, where the
        // user may raise priority (still SCHED_OTHER; ignored otherwise).
        // SAFETY: plain syscall on this thread.
        unsafe { libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, -5) };
        let poll = Duration::from_millis(args.poll_ms);
        loop {
            let stop = term.requested() || parent.orphaned();
            // The frames first: their buffers are the shallowest (the
            // small messages' hold 64 cycles); then the per-tick messages,
            // which a replay needs whole.
            if let Some(f) = &frames {
                rx.drain_frames(f);
            }
            rx.drain(&small.js, true);
            rx.drain(&small.cycle, true);
            rx.drain(&small.obs, false);
            rx.drain(&small.cmd, false);
            rx.drain(&small.status, false);
            rx.drain(&small.tracker, false);
            rx.drain(&small.goal, false);
            if stop {
                break;
            }
            std::thread::sleep(poll);
        }
        // Hanging up ends the writer once it has written the queue.
        drop(rx);
        let mut stats = writing
            .join()
            .map_err(|_| anyhow::anyhow!("the writer thread panicked"))?;
        // The writer's end hung up the disk thread's queue: once it has
        // written the rest, the final stats say whether all reached the file.
        disk.join()
            .map_err(|_| anyhow::anyhow!("the disk thread panicked"))?;
        // The disk's error is the cause (the writer's is MCAP's wrapper).
        if let Some(e) = disk_error.lock().unwrap_or_else(|p| p.into_inner()).take() {
            stats.finished = false;
            stats.write_error = Some(e);
        }
        write_stats(&args.stats, &stats);
        tracing::info!(
            "recorded {} ({:.1} s){}",
            args.out.display(),
            stats.seconds,
            match &stats.write_error {
                Some(e) => format!(", stopped early: {e}"),
                None => String::new(),
            }
        );
        Ok(())
    })
}
