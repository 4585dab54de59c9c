//! `tracker`: finds the markers in each cycle's three frames and publishes
//! the `Observation`. A camera whose frame for the cycle has not arrived
//! `frame_deadline_ratio` of the period after the servo sent the `JointState` is marked stale
//! for that cycle.

use clap::Parser;
use std::path::PathBuf;
use tracker::{MarkerTracker, TrackParams};
use vm_ipc::{now_ns, Heartbeater, Ipc, ParentWatch, Termination};
use vm_msgs::{
    service, CameraFrame, Header, MarkerSighting, Observation, Sender, Trace, TrackerReport,
    NUM_CAMERAS,
};

/// The marker tracker of the visuo-motor cell (started by the supervisor).
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// The cell's config file.
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// Forward frames without looking at them (the bare-chain benchmark).
    #[arg(long)]
    bare: bool,
    /// Run without a supervisor (for debugging by hand): it then reads
    /// only standalone cameras, never a supervised run's.
    #[arg(long)]
    standalone: bool,
}

fn main() {
    vm_ipc::init_logging();
    vm_ipc::run_main("tracker", || {
        let args: Args = vm_ipc::parse_args()?;
        run(&args)
    })
}

struct Cycle {
    seq: u64,
    stamp: u64,
    deadline_ns: u64,
    have: [bool; NUM_CAMERAS],
    obs: Observation,
    report: TrackerReport,
    exec_ns: u64,
}

/// Publishes a cycle's observation and report; returns its seq and stamp.
fn publish(
    mut k: Cycle,
    observations: &vm_ipc::Pub<Observation>,
    reports: &vm_ipc::Pub<TrackerReport>,
    done: &vm_ipc::Notify,
    hb: &mut Heartbeater,
) -> (u64, u64) {
    let t_out = now_ns();
    let run = hb.run();
    k.obs.header = Header::new(run, Sender::Tracker, k.seq, t_out);
    k.obs.header.input_ns = k.obs.trace.tracker_in_ns;
    k.obs.trace.tracker_sent_ns = t_out;
    k.obs.trace.tracker_exec_ns = k.exec_ns;
    if vm_ipc::send(observations, k.obs) {
        let _ = done.notify();
    }
    k.report.header = Header::new(run, Sender::Tracker, k.seq, t_out);
    k.report.stale_mask = (0..NUM_CAMERAS)
        .filter(|&c| !k.have[c])
        .fold(0, |m, c| m | (1 << c));
    vm_ipc::send(reports, k.report);
    hb.cycle();
    hb.beat(k.seq, k.exec_ns);
    (k.seq, k.stamp)
}

fn run(args: &Args) -> anyhow::Result<()> {
    let run = vm_ipc::member_run_id("tracker", args.standalone)?;
    let doc = vm_ipc::load_document(&args.config)?;
    let group = vm_ipc::load_group(&doc)?;
    let term = Termination::install();
    let mut parent = ParentWatch::new();
    let params = TrackParams {
        search_radius_px: group.tracker_search_radius_px,
        partial_ratio: group.tracker_partial_ratio,
    };
    let ipc = Ipc::from_env("tracker")?;
    let frames: Vec<_> = (0..NUM_CAMERAS)
        .map(|c| ipc.subscriber::<CameraFrame>(service::CAMERA_FRAME[c]))
        .collect::<Result<_, _>>()?;
    let wake = ipc.listener(service::event::CAMERA_FRAME)?;
    let observations = ipc.publisher::<Observation>(service::OBSERVATION)?;
    let reports = ipc.publisher::<TrackerReport>(service::TRACKER_REPORT)?;
    let done = ipc.notifier(service::event::OBSERVATION)?;
    let mut hb = Heartbeater::new(&ipc, run, Sender::Tracker)?;
    let mut trackers = [MarkerTracker::new(params); NUM_CAMERAS];
    let deadline_ns = (group.frame_deadline_ratio * group.period_us as f64 * 1e3) as u64;
    let empty = Observation {
        header: Header::new(run, Sender::Tracker, 0, 0),
        trace: Trace::default(),
        end_effector: [MarkerSighting::NONE; NUM_CAMERAS],
        target: [MarkerSighting::NONE; NUM_CAMERAS],
        stale: [1; NUM_CAMERAS],
        reserved: 0,
    };
    let empty_report = TrackerReport {
        header: Header::new(run, Sender::Tracker, 0, 0),
        error_px: [f64::NAN; 2 * NUM_CAMERAS],
        partial: 0,
        stale_mask: 0,
    };
    let camera_sender = [Sender::Camera1, Sender::Camera2, Sender::Camera3];
    let mut cur: Option<Cycle> = None;
    let mut published = 0u64;
    let mut published_stamp = 0u64;
    vm_ipc::enter_realtime();
    hb.beat(0, 0);
    while !term.requested() && !parent.orphaned() {
        // Until the frame deadline of the cycle being gathered, else 5 ms
        // (then a keep-alive heartbeat).
        let until = match &cur {
            Some(c) => c.deadline_ns,
            None => now_ns() + 5_000_000,
        };
        vm_ipc::wait_event_until(&wake, until);
        for c in 0..NUM_CAMERAS {
            while let Ok(Some(sample)) = frames[c].receive() {
                let f = sample.payload();
                // Only this run's camera c (checked in place: a frame is
                // 256 KiB and is never copied).
                if let Err(why) = f.header.check_origin(run, camera_sender[c]) {
                    hb.dropped.foreign(why);
                    continue;
                }
                if f.validate().is_err() || f.camera as usize != c + 1 {
                    hb.dropped.invalid();
                    continue;
                }
                let seq = f.header.seq;
                // Cycles are told apart by the JointState's send stamp, which
                // keeps increasing when a restarted servo counts from 0 again.
                let stamp = f.state_sent_ns;
                if stamp <= published_stamp {
                    continue;
                }
                if cur.as_ref().is_none_or(|k| stamp > k.stamp) {
                    // A newer cycle began before the older one was complete
                    // (this process was held up past its deadline): publish
                    // the older one as it is, its missing cameras stale.
                    if let Some(old) = cur.take() {
                        (published, published_stamp) =
                            publish(old, &observations, &reports, &done, &mut hb);
                    }
                    cur = Some(Cycle {
                        seq,
                        stamp,
                        deadline_ns: f.state_sent_ns + deadline_ns,
                        have: [false; NUM_CAMERAS],
                        obs: empty,
                        report: empty_report,
                        exec_ns: 0,
                    });
                }
                let k = cur.as_mut().expect("set above");
                if stamp != k.stamp || k.have[c] {
                    continue;
                }
                let t0 = now_ns();
                k.have[c] = true;
                k.obs.stale[c] = 0;
                k.obs.trace.state_sent_ns = f.state_sent_ns;
                k.obs.trace.camera_in_ns[c] = f.header.input_ns;
                k.obs.trace.camera_sent_ns[c] = f.header.stamp_ns;
                k.obs.trace.camera_exec_ns[c] = f.exec_ns;
                k.obs.trace.tracker_in_ns = t0;
                if !args.bare {
                    let [ee, tg] = trackers[c].find(&f.pixels);
                    k.obs.end_effector[c] = ee;
                    k.obs.target[c] = tg;
                    let t = &f.truth;
                    let err = |s: &MarkerSighting, truth: [f64; 2], whole: u32| match s.whole() {
                        Some(uv) if whole == 1 => (uv[0] - truth[0]).hypot(uv[1] - truth[1]),
                        _ => f64::NAN,
                    };
                    k.report.error_px[c] = err(&ee, t.end_effector_uv_px, t.end_effector_whole);
                    k.report.error_px[NUM_CAMERAS + c] = err(&tg, t.target_uv_px, t.target_whole);
                    k.report.partial += ee.partial + tg.partial;
                }
                k.exec_ns += now_ns() - t0;
            }
        }
        let ready = match &cur {
            Some(k) => k.have.iter().all(|&h| h) || now_ns() >= k.deadline_ns,
            None => false,
        };
        if ready {
            let k = cur.take().expect("ready");
            (published, published_stamp) = publish(k, &observations, &reports, &done, &mut hb);
        } else {
            hb.keep_alive(published, 5_000_000);
        }
    }
    Ok(())
}
