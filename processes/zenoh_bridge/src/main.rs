//! `zenoh_bridge`: carries chosen iceoryx2 services of a run between two
//! hosts over Zenoh.
//!
//! `--out SERVICE` sends what is published on this host's iceoryx2 service
//! to Zenoh; `--in SERVICE` publishes on this host's service what arrives
//! from Zenoh, and notifies the service's event, as the sender on the other
//! host did on its own. Each route has a thread of its own: an outgoing one
//! wakes on the service's event (or every millisecond, for services with
//! none), an incoming one on Zenoh's arrival. Arrivals are checked
//! ([`zenoh_bridge::accept`]: size, protocol, run, fields) and what fails is
//! counted and dropped. Counts go to a stats file once a second.
//!
//! `--views` answers a controller on the other host that asks for frames
//! (its status's `frames_wanted`) with each camera's obstacle region as an
//! [`vm_msgs::ObstacleView`], one bit a pixel, made from the newest frame.
//! `--control FILE` is read every few milliseconds: `up`, `cut` (nothing
//! crosses) or `delay <µs>` (arrivals are published that much later); the
//! supervisor's link faults write it. Under a supervisor the bridge sends
//! heartbeats as [`vm_msgs::Sender::Bridge`].
//!
//! On the hot path: iceoryx2's receive and send do not allocate; Zenoh's put
//! takes its payload as a `ZBytes`, which here is a copy into a new buffer
//! (the public API has no way to lend one without Zenoh's shared memory),
//! and its arrival hands over a sample of its own.

use clap::Parser;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use vm_ipc::{Ipc, ParentWatch, Termination};
use vm_msgs::{
    service, CameraFrame, ControllerStatus, Header, JointCommand, JointState, Observation,
    ObstacleView, RunId, SceneGoal, Sender,
};
use zenoh::Wait;
use zenoh_bridge::{accept, key, Counts, CountsReport, Crossing, Link, LinkState, CROSSING};

/// Carries iceoryx2 services of a run between hosts over Zenoh.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Args {
    /// The run's config file (the arm's joint count, for the commands'
    /// checks).
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// A service to send to Zenoh (repeat for more), e.g.
    /// `visuomotor/v1/observation`.
    #[arg(long = "out", value_parser = crossing)]
    outgoing: Vec<String>,
    /// A service to publish from Zenoh (repeat for more).
    #[arg(long = "in", value_parser = crossing)]
    incoming: Vec<String>,
    /// A Zenoh endpoint to listen on, e.g. `tcp/10.0.0.1:7447` or
    /// `unixsock-stream//tmp/vm.sock` (repeat for more).
    #[arg(long, value_parser = endpoint)]
    listen: Vec<String>,
    /// A Zenoh endpoint to connect to (repeat for more).
    #[arg(long, value_parser = endpoint)]
    connect: Vec<String>,
    /// Find peers by multicast scouting too (off: only the endpoints).
    #[arg(long)]
    scout: bool,
    /// The key expressions' prefix (then the run id, then the service).
    #[arg(long, default_value = "vm")]
    key_prefix: String,
    /// Where to write the counts, once a second and at the end (JSON).
    #[arg(long)]
    stats: Option<PathBuf>,
    /// Answer a controller on the other host that asks for frames with
    /// the obstacle views of this host's cameras.
    #[arg(long)]
    views: bool,
    /// A file that sets the link: `up`, `cut` or `delay <µs>` (read every
    /// few milliseconds; absent: up).
    #[arg(long)]
    control: Option<PathBuf>,
    /// Run without a supervisor.
    #[arg(long)]
    standalone: bool,
}

/// The transports this build has.
const TRANSPORTS: [&str; 2] = ["tcp", "unixsock-stream"];

fn endpoint(s: &str) -> Result<String, String> {
    let e = zenoh::config::EndPoint::try_from(s.to_string()).map_err(|_| {
        format!("{s:?} is no endpoint: <protocol>/<address>, e.g. tcp/127.0.0.1:7447")
    })?;
    let protocol = e.protocol();
    match TRANSPORTS.contains(&protocol.as_str()) {
        true => Ok(s.to_string()),
        false => Err(format!(
            "{s:?}: transport {:?} is not built in; one of: {}",
            protocol.as_str(),
            TRANSPORTS.join(", ")
        )),
    }
}

fn crossing(s: &str) -> Result<String, String> {
    match CROSSING.contains(&s) {
        true => Ok(s.to_string()),
        false => Err(format!(
            "{s:?} does not cross between hosts; one of: {}",
            CROSSING.join(", ")
        )),
    }
}

/// A route's figures, shared with the stats writer.
type Shared = Arc<Counts>;

#[derive(Serialize)]
struct Stats {
    outgoing: BTreeMap<String, CountsReport>,
    incoming: BTreeMap<String, CountsReport>,
    /// The link as the control file last set it.
    link: String,
    seconds: f64,
}

/// What a route thread shares: the counts, the link, the stop flag.
#[derive(Clone)]
struct Ctx {
    run: RunId,
    counts: Shared,
    link: Arc<Link>,
    stop: Arc<AtomicBool>,
}

fn zenoh_config(args: &Args) -> anyhow::Result<zenoh::Config> {
    let bad = |what: &str, e: zenoh::Error| vm_node::BadInput(format!("zenoh {what}: {e}"));
    let mut c = zenoh::Config::default();
    let json = |v: &[String]| serde_json::to_string(v).expect("strings");
    c.insert_json5("mode", "\"peer\"")
        .map_err(|e| bad("mode", e))?;
    c.insert_json5("listen/endpoints", &json(&args.listen))
        .map_err(|e| bad("--listen", e))?;
    c.insert_json5("connect/endpoints", &json(&args.connect))
        .map_err(|e| bad("--connect", e))?;
    // Zenoh retries a connect after 1 s at first, then slower: a link
    // back after a restart of the other bridge would stay down that long.
    // Every 20 ms at first, at most every 200 ms.
    c.insert_json5(
        "connect/retry",
        r#"{ period_init_ms: 20, period_max_ms: 200, period_increase_factor: 2 }"#,
    )
    .map_err(|e| bad("connect/retry", e))?;
    c.insert_json5(
        "scouting/multicast/enabled",
        if args.scout { "true" } else { "false" },
    )
    .map_err(|e| bad("scouting", e))?;
    Ok(c)
}

/// Sends `T` from iceoryx2 to Zenoh until `stop`.
fn outgoing<T: Crossing>(
    ipc: &Ipc,
    session: &zenoh::Session,
    key: String,
    cx: Ctx,
) -> anyhow::Result<()> {
    let sub = ipc.subscriber::<T>(T::SERVICE)?;
    let wake = match T::EVENT {
        Some(e) => Some(ipc.listener(e)?),
        None => None,
    };
    let publisher = session
        .declare_publisher(key)
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .priority(zenoh::qos::Priority::RealTime)
        .express(true)
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh publisher for {}: {e}", T::SERVICE))?;
    let mut buf = Vec::with_capacity(4 + core::mem::size_of::<T>());
    while !cx.stop.load(Ordering::Relaxed) {
        let until = vm_ipc::now_ns() + 10_000_000;
        match &wake {
            Some(l) => {
                vm_ipc::wait_event_until(l, until);
            }
            None => std::thread::sleep(Duration::from_millis(1)),
        }
        while let Ok(Some(s)) = sub.receive() {
            let m = *s.payload();
            drop(s);
            // Only this run's messages leave the host.
            if m.header().origin(cx.run).is_err() {
                continue;
            }
            if cx.link.is_cut() {
                cx.counts.cut();
                continue;
            }
            vm_record::encode(&m, &mut buf);
            match publisher.put(buf.as_slice()).wait() {
                Ok(()) => cx.counts.moved(),
                Err(_) => cx.counts.failed(),
            }
        }
    }
    Ok(())
}

/// What a delayed arrival waits in: (when due, the message).
const DELAY_QUEUE: usize = 4096;

/// Publishes `T` from Zenoh on iceoryx2 until `stop`. Each arrival is
/// checked and published in Zenoh's own callback, on the thread that read
/// it from the link (a thread-safe iceoryx2 node's ports: no hand-over to
/// another thread, whose wake-up would add to every crossing). With a delay
/// set, the arrival goes instead to this thread's queue, which publishes it
/// when due (and keeps the order: while anything waits there, every
/// arrival queues behind it).
fn incoming<T: Crossing + Send + Sync>(
    session: &zenoh::Session,
    key: String,
    n_joints: usize,
    cx: Ctx,
) -> anyhow::Result<()> {
    let ipc = vm_ipc::SharedIpc::shared_from_env("zenoh_bridge")?;
    let publisher = Arc::new(ipc.publisher::<T>(T::SERVICE)?);
    let notify = match T::EVENT {
        Some(e) => Some(Arc::new(ipc.notifier(e)?)),
        None => None,
    };
    let publish = {
        let (publisher, notify, counts) = (publisher.clone(), notify.clone(), cx.counts.clone());
        move |m: T| {
            if vm_ipc::send(&publisher, m) {
                counts.moved();
                if let Some(n) = &notify {
                    let _ = n.notify();
                }
            } else {
                counts.failed();
            }
        }
    };
    let (queue, delayed) = crossbeam_channel::bounded::<(u64, T)>(DELAY_QUEUE);
    let waiting = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let on_arrival = {
        let (cx, publish, waiting) = (cx.clone(), publish.clone(), waiting.clone());
        move |sample: zenoh::sample::Sample| {
            if cx.link.is_cut() {
                cx.counts.cut();
                return;
            }
            let payload = sample.payload().to_bytes();
            match accept::<T>(&payload, cx.run, n_joints) {
                Ok(m) => match cx.link.delay_ns() {
                    0 if waiting.load(Ordering::Acquire) == 0 => publish(m),
                    d => {
                        waiting.fetch_add(1, Ordering::AcqRel);
                        if queue.try_send((vm_ipc::now_ns() + d, m)).is_err() {
                            waiting.fetch_sub(1, Ordering::AcqRel);
                            cx.counts.failed();
                        }
                    }
                },
                Err(r) => {
                    if cx.counts.rejected(&r) {
                        tracing::warn!("{}: dropped an arrival: {r}", T::SERVICE);
                    }
                }
            }
        }
    };
    let sub = session
        .declare_subscriber(key)
        .callback(on_arrival)
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh subscriber for {}: {e}", T::SERVICE))?;
    while !cx.stop.load(Ordering::Relaxed) {
        let Ok((due, m)) = delayed.recv_timeout(Duration::from_millis(10)) else {
            continue;
        };
        let now = vm_ipc::now_ns();
        if due > now {
            std::thread::sleep(Duration::from_nanos(due - now));
        }
        match cx.link.is_cut() {
            true => cx.counts.cut(),
            false => publish(m),
        }
        waiting.fetch_sub(1, Ordering::AcqRel);
    }
    // No callback after this: the ports it holds go with this thread.
    let _ = sub.undeclare().wait();
    Ok(())
}

/// How often the views thread looks for frames and requests.
const VIEWS_POLL: Duration = Duration::from_millis(1);
/// How long a request that is still open waits before the views go again
/// (one set crossing was lost, or came before the controller could take
/// it).
const VIEWS_AGAIN: Duration = Duration::from_millis(50);

/// Answers the controller's frame requests (`ControllerStatus::
/// frames_wanted`, as it arrives on this host) with each camera's newest
/// frame as an obstacle view, until `stop`. Holds one frame sample a
/// camera (the newest), so the frames are never copied but when sent.
fn views(ipc: &Ipc, session: &zenoh::Session, key: String, cx: Ctx) -> anyhow::Result<()> {
    let frames: [vm_ipc::Sub<CameraFrame>; 3] = [
        ipc.subscriber(service::CAMERA_FRAME[0])?,
        ipc.subscriber(service::CAMERA_FRAME[1])?,
        ipc.subscriber(service::CAMERA_FRAME[2])?,
    ];
    let statuses = ipc.subscriber::<ControllerStatus>(service::CONTROLLER_STATUS)?;
    let publisher = session
        .declare_publisher(key)
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh publisher for {}: {e}", service::OBSTACLE_VIEW))?;
    let mut newest: [Option<_>; 3] = [None, None, None];
    let mut view: Box<ObstacleView> = Box::new(ObstacleView::empty());
    let mut buf = Vec::with_capacity(4 + core::mem::size_of::<ObstacleView>());
    let mut last_sent: Option<Instant> = None;
    while !cx.stop.load(Ordering::Relaxed) {
        std::thread::sleep(VIEWS_POLL);
        for (c, sub) in frames.iter().enumerate() {
            while let Ok(Some(s)) = sub.receive() {
                let f = s.payload();
                let own = f.header.origin(cx.run).is_ok() && f.validate().is_ok();
                if own && f.camera as usize == c + 1 {
                    newest[c] = Some(s);
                }
            }
        }
        let mut wanted = false;
        while let Ok(Some(s)) = statuses.receive() {
            if s.header.check_origin(cx.run, Sender::Controller).is_ok() {
                wanted = s.frames_wanted == 1;
            }
        }
        let due = last_sent.is_none_or(|t| t.elapsed() >= VIEWS_AGAIN);
        if !wanted || !due {
            continue;
        }
        if cx.link.is_cut() {
            cx.counts.cut();
            continue;
        }
        for s in newest.iter().flatten() {
            let f = s.payload();
            *view = ObstacleView::of_frame(
                Header::new(cx.run, Sender::Bridge, f.header.seq, vm_ipc::now_ns()),
                f,
            );
            vm_record::encode(view.as_ref(), &mut buf);
            match publisher.put(buf.as_slice()).wait() {
                Ok(()) => cx.counts.moved(),
                Err(_) => cx.counts.failed(),
            }
        }
        tracing::debug!(
            "views of ticks {:?} sent",
            newest
                .each_ref()
                .map(|s| s.as_ref().map(|s| s.payload().header.seq))
        );
        last_sent = Some(Instant::now());
    }
    Ok(())
}

/// Starts the route of `service` in direction `out` on a thread of its own
/// (`service` None: the views).
fn route(
    service: Option<&str>,
    out: bool,
    session: &zenoh::Session,
    prefix: &str,
    n_joints: usize,
    cx: Ctx,
) -> std::io::Result<std::thread::JoinHandle<anyhow::Result<()>>> {
    let name = service.unwrap_or(service::OBSTACLE_VIEW).to_string();
    let (session, k) = (session.clone(), key(prefix, cx.run, &name));
    let thread_name = match service {
        None => "views".to_string(),
        Some(_) => format!(
            "{}-{}",
            if out { "out" } else { "in" },
            name.rsplit('/').next().unwrap_or("")
        ),
    };
    let views = service.is_none();
    std::thread::Builder::new()
        .name(thread_name)
        .spawn(move || {
            // Each thread has its own node: iceoryx2's ports stay on the thread
            // that made them (an incoming route's, thread-safe, are used on
            // Zenoh's).
            let ipc = || Ipc::from_env("zenoh_bridge");
            if views {
                return self::views(&ipc()?, &session, k, cx);
            }
            macro_rules! go {
                ($t:ty) => {
                    match out {
                        true => outgoing::<$t>(&ipc()?, &session, k, cx),
                        false => incoming::<$t>(&session, k, n_joints, cx),
                    }
                };
            }
            match name.as_str() {
                s if s == JointState::SERVICE => go!(JointState),
                s if s == Observation::SERVICE => go!(Observation),
                s if s == JointCommand::SERVICE => go!(JointCommand),
                s if s == SceneGoal::SERVICE => go!(SceneGoal),
                s if s == ControllerStatus::SERVICE => go!(ControllerStatus),
                s if s == ObstacleView::SERVICE => go!(ObstacleView),
                s => anyhow::bail!("{s} does not cross"),
            }
        })
}

/// Reads the control file into `link` when it changed; says what it set.
fn read_control(path: &Option<PathBuf>, link: &Link, last: &mut Option<String>) {
    let Some(path) = path else { return };
    let Ok(text) = std::fs::read_to_string(path) else {
        return;
    };
    if last.as_deref() == Some(text.as_str()) {
        return;
    }
    match LinkState::parse(&text) {
        Ok(s) => {
            link.set(s);
            tracing::info!("link: {}", s.text().trim());
        }
        Err(e) => tracing::warn!("{}: {e}; the link stays as it was", path.display()),
    }
    *last = Some(text);
}

fn write_stats(path: &Option<PathBuf>, stats: &Stats) {
    if let (Some(path), Ok(text)) = (path, serde_json::to_string_pretty(stats)) {
        vm_node::write_stats_file(path, &text);
    }
}

/// How often the main thread beats, reads the control file and checks
/// its routes.
const TICK: Duration = Duration::from_millis(5);

fn main() {
    vm_node::main("zenoh_bridge", |args: Args| {
        let run = vm_node::member_run_id("zenoh_bridge", args.standalone)?;
        let doc = vm_node::load_document(&args.config)?;
        vm_node::load_group(&doc)?;
        let n_joints = vm_node::config_part(doc.n_joints())?;
        if args.outgoing.is_empty() && args.incoming.is_empty() && !args.views {
            let e = "nothing to carry: give --out, --in or --views";
            return Err(vm_node::BadInput(e.into()).into());
        }
        if let Some(s) = args.outgoing.iter().find(|s| args.incoming.contains(s)) {
            return Err(vm_node::BadInput(format!("{s} both --out and --in")).into());
        }
        if args.views && args.incoming.iter().any(|s| s == service::OBSTACLE_VIEW) {
            let e = format!(
                "--views sends {} out: not also --in",
                service::OBSTACLE_VIEW
            );
            return Err(vm_node::BadInput(e).into());
        }
        let term = Termination::install();
        let mut parent = ParentWatch::new();
        // Before Zenoh starts its threads, which inherit it.
        vm_ipc::enter_realtime_inherited();
        vm_ipc::exact_timers();
        let session = zenoh::open(zenoh_config(&args)?)
            .wait()
            .map_err(|e| anyhow::anyhow!("zenoh session: {e}"))?;
        let stop = Arc::new(AtomicBool::new(false));
        let link = Arc::new(Link::default());
        let mut last_control = None;
        read_control(&args.control, &link, &mut last_control);
        let mut threads = Vec::new();
        let mut shared: Vec<(bool, String, Shared)> = Vec::new();
        let mut routes: Vec<(bool, Option<&str>)> = Vec::new();
        routes.extend(args.outgoing.iter().map(|s| (true, Some(s.as_str()))));
        routes.extend(args.incoming.iter().map(|s| (false, Some(s.as_str()))));
        if args.views {
            routes.push((true, None));
        }
        for (out, s) in routes {
            let cx = Ctx {
                run,
                counts: Shared::default(),
                link: link.clone(),
                stop: stop.clone(),
            };
            let name = s.unwrap_or(service::OBSTACLE_VIEW).to_string();
            shared.push((out, name, cx.counts.clone()));
            threads.push(
                route(s, out, &session, &args.key_prefix, n_joints, cx)
                    .map_err(|e| anyhow::anyhow!("route thread: {e}"))?,
            );
        }
        tracing::info!(
            "bridging run {run}: out {:?}, in {:?}{}; listening on {:?}, connecting to {:?}",
            args.outgoing,
            args.incoming,
            if args.views { ", views out" } else { "" },
            args.listen,
            args.connect
        );
        // Under a supervisor: ready, then alive every few milliseconds.
        let ipc = Ipc::from_env("zenoh_bridge")?;
        let mut hb = (!args.standalone)
            .then(|| vm_ipc::Heartbeater::new(&ipc, run, Sender::Bridge))
            .transpose()?;
        let t0 = Instant::now();
        let stats = |t0: Instant| {
            let mut s = Stats {
                outgoing: BTreeMap::new(),
                incoming: BTreeMap::new(),
                link: match (link.is_cut(), link.delay_ns()) {
                    (true, _) => "cut".into(),
                    (false, 0) => "up".into(),
                    (false, d) => format!("delay {} µs", d / 1000),
                },
                seconds: t0.elapsed().as_secs_f64(),
            };
            for (out, name, c) in &shared {
                match out {
                    true => s.outgoing.insert(name.clone(), c.snapshot()),
                    false => s.incoming.insert(name.clone(), c.snapshot()),
                };
            }
            s
        };
        write_stats(&args.stats, &stats(t0));
        if let Some(hb) = hb.as_mut() {
            hb.beat(0, 0);
        }
        let mut last_stats = Instant::now();
        while !(term.requested() || parent.orphaned()) {
            if threads.iter().any(|t| t.is_finished()) {
                break;
            }
            std::thread::sleep(TICK);
            read_control(&args.control, &link, &mut last_control);
            if let Some(hb) = hb.as_mut() {
                hb.cycle();
                hb.beat(0, 0);
            }
            if last_stats.elapsed() >= Duration::from_secs(1) {
                write_stats(&args.stats, &stats(t0));
                last_stats = Instant::now();
            }
        }
        stop.store(true, Ordering::Relaxed);
        let mut failed = None;
        for t in threads {
            match t.join() {
                Ok(Ok(())) => {}
                Ok(Err(e)) => failed = failed.or(Some(e)),
                Err(_) => failed = failed.or(Some(anyhow::anyhow!("a route thread panicked"))),
            }
        }
        write_stats(&args.stats, &stats(t0));
        drop(hb);
        let _ = session.close().wait();
        match failed {
            Some(e) => Err(e),
            None => Ok(()),
        }
    })
}
