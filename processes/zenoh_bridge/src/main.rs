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
//! On the hot path: iceoryx2's receive and send do not allocate; Zenoh's put
//! takes its payload as a `ZBytes`, which here is a copy into a new buffer
//! (the public API has no way to lend one without Zenoh's shared memory),
//! and its arrival hands over a sample of its own.

use clap::Parser;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use vm_ipc::{Ipc, ParentWatch, Termination};
use vm_msgs::{ControllerStatus, JointCommand, JointState, Observation, RunId, SceneGoal};
use vm_record::Recorded;
use zenoh::Wait;
use zenoh_bridge::{accept, key, Counts, Crossing, Reject, CROSSING};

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
type Shared = Arc<Mutex<Counts>>;

#[derive(Serialize)]
struct Stats {
    outgoing: BTreeMap<String, Counts>,
    incoming: BTreeMap<String, Counts>,
    seconds: f64,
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
    run: RunId,
    counts: Shared,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<()> {
    let sub = ipc.subscriber::<T>(T::TOPIC)?;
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
        .map_err(|e| anyhow::anyhow!("zenoh publisher for {}: {e}", T::TOPIC))?;
    let mut buf = Vec::with_capacity(4 + core::mem::size_of::<T>());
    while !stop.load(Ordering::Relaxed) {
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
            if m.header().origin(run).is_err() {
                continue;
            }
            vm_record::encode(&m, &mut buf);
            let sent = publisher.put(buf.as_slice()).wait().is_ok();
            let mut c = counts.lock().unwrap_or_else(|p| p.into_inner());
            match sent {
                true => c.moved += 1,
                false => c.failed += 1,
            }
        }
    }
    Ok(())
}

/// Publishes `T` from Zenoh on iceoryx2 until `stop`.
fn incoming<T: Crossing>(
    ipc: &Ipc,
    session: &zenoh::Session,
    key: String,
    run: RunId,
    n_joints: usize,
    counts: Shared,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<()> {
    let publisher = ipc.publisher::<T>(T::TOPIC)?;
    let notify = match T::EVENT {
        Some(e) => Some(ipc.notifier(e)?),
        None => None,
    };
    let sub = session
        .declare_subscriber(key)
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh subscriber for {}: {e}", T::TOPIC))?;
    while !stop.load(Ordering::Relaxed) {
        let sample = match sub.recv_timeout(Duration::from_millis(10)) {
            Ok(Some(s)) => s,
            Ok(None) => continue,
            Err(_) => break,
        };
        let payload = sample.payload().to_bytes();
        let got: Result<T, Reject> = accept(&payload, run, n_joints);
        let mut c = counts.lock().unwrap_or_else(|p| p.into_inner());
        match got {
            Ok(m) => {
                if vm_ipc::send(&publisher, m) {
                    c.moved += 1;
                    if let Some(n) = &notify {
                        let _ = n.notify();
                    }
                } else {
                    c.failed += 1;
                }
            }
            Err(r) => {
                c.rejected[r.index()] += 1;
                if c.first_rejection.is_none() {
                    tracing::warn!("{}: dropped an arrival: {r}", T::TOPIC);
                    c.first_rejection = Some(r.to_string());
                }
            }
        }
    }
    Ok(())
}

/// Starts the route of `service` in direction `out` on a thread of its own.
#[allow(clippy::too_many_arguments)]
fn route(
    service: &str,
    out: bool,
    session: &zenoh::Session,
    prefix: &str,
    run: RunId,
    n_joints: usize,
    counts: Shared,
    stop: Arc<AtomicBool>,
) -> std::io::Result<std::thread::JoinHandle<anyhow::Result<()>>> {
    let (session, k, name) = (
        session.clone(),
        key(prefix, run, service),
        service.to_string(),
    );
    let thread_name = format!(
        "{}-{}",
        if out { "out" } else { "in" },
        name.rsplit('/').next().unwrap_or("")
    );
    std::thread::Builder::new()
        .name(thread_name)
        .spawn(move || {
            // Each thread has its own node: iceoryx2's ports stay on the thread
            // that made them.
            let ipc = Ipc::from_env("zenoh_bridge")?;
            macro_rules! go {
                ($t:ty) => {
                    match out {
                        true => outgoing::<$t>(&ipc, &session, k, run, counts, stop),
                        false => incoming::<$t>(&ipc, &session, k, run, n_joints, counts, stop),
                    }
                };
            }
            match name.as_str() {
                s if s == JointState::TOPIC => go!(JointState),
                s if s == Observation::TOPIC => go!(Observation),
                s if s == JointCommand::TOPIC => go!(JointCommand),
                s if s == SceneGoal::TOPIC => go!(SceneGoal),
                s if s == ControllerStatus::TOPIC => go!(ControllerStatus),
                s => anyhow::bail!("{s} does not cross"),
            }
        })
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
    vm_node::main("zenoh_bridge", |args: Args| {
        let run = vm_node::member_run_id("zenoh_bridge", args.standalone)?;
        let doc = vm_node::load_document(&args.config)?;
        vm_node::load_group(&doc)?;
        let n_joints = vm_node::config_part(doc.n_joints())?;
        if args.outgoing.is_empty() && args.incoming.is_empty() {
            return Err(vm_node::BadInput("nothing to carry: give --out or --in".into()).into());
        }
        if let Some(s) = args.outgoing.iter().find(|s| args.incoming.contains(s)) {
            return Err(vm_node::BadInput(format!("{s} both --out and --in")).into());
        }
        let term = Termination::install();
        let mut parent = ParentWatch::new();
        let session = zenoh::open(zenoh_config(&args)?)
            .wait()
            .map_err(|e| anyhow::anyhow!("zenoh session: {e}"))?;
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        let mut shared: Vec<(bool, String, Shared)> = Vec::new();
        for (out, list) in [(true, &args.outgoing), (false, &args.incoming)] {
            for s in list {
                let counts = Shared::default();
                shared.push((out, s.clone(), counts.clone()));
                threads.push(
                    route(
                        s,
                        out,
                        &session,
                        &args.key_prefix,
                        run,
                        n_joints,
                        counts,
                        stop.clone(),
                    )
                    .map_err(|e| anyhow::anyhow!("route thread: {e}"))?,
                );
            }
        }
        tracing::info!(
            "bridging run {run}: out {:?}, in {:?}; listening on {:?}, connecting to {:?}",
            args.outgoing,
            args.incoming,
            args.listen,
            args.connect
        );
        let t0 = Instant::now();
        let stats = |t0: Instant| {
            let mut s = Stats {
                outgoing: BTreeMap::new(),
                incoming: BTreeMap::new(),
                seconds: t0.elapsed().as_secs_f64(),
            };
            for (out, name, c) in &shared {
                let c = c.lock().unwrap_or_else(|p| p.into_inner()).clone();
                match out {
                    true => s.outgoing.insert(name.clone(), c),
                    false => s.incoming.insert(name.clone(), c),
                };
            }
            s
        };
        write_stats(&args.stats, &stats(t0));
        while !(term.requested() || parent.orphaned()) {
            if threads.iter().any(|t| t.is_finished()) {
                break;
            }
            std::thread::sleep(Duration::from_millis(200));
            write_stats(&args.stats, &stats(t0));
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
        let _ = session.close().wait();
        match failed {
            Some(e) => Err(e),
            None => Ok(()),
        }
    })
}
