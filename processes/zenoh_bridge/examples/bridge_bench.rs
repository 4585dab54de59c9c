//! The bridge's round trip against a bare Zenoh ping-pong of the same
//! message size, on this machine, in one run.
//!
//! - bare: two Zenoh sessions (two threads of this process) over the
//!   transport, a 436-byte payload (an Observation's CDR) out and back;
//! - bridged: an `Observation` published on one iceoryx2 "host" crosses to
//!   the other through two `zenoh_bridge` processes, an echo there sends a
//!   `JointCommand` back the same way (iceoryx2 → bridge → Zenoh → bridge →
//!   iceoryx2, twice), timed from the publish to the command's arrival.
//!
//! `cargo run --release -p zenoh_bridge --example bridge_bench -- [N] [tcp|unix]`

use std::process::{Child, Command};
use std::time::{Duration, Instant};
use vm_bench::{machine, Summary};
use vm_ipc::Ipc;
use vm_msgs::{service, Header, JointCommand, Observation, RunId, Sender};
use zenoh::Wait;

const RUN: RunId = RunId(0x5eed_b71d_0000_0002);

fn session(listen: Option<&str>, connect: Option<&str>) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    let list = |e: Option<&str>| match e {
        Some(e) => format!("[\"{e}\"]"),
        None => "[]".into(),
    };
    c.insert_json5("listen/endpoints", &list(listen)).unwrap();
    c.insert_json5("connect/endpoints", &list(connect)).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    zenoh::open(c).wait().unwrap()
}

fn bare(endpoint: &str, n: usize, size: usize) -> Summary {
    let a = session(Some(endpoint), None);
    let b = session(None, Some(endpoint));
    let ping = a
        .declare_publisher("bench/ping")
        .express(true)
        .wait()
        .unwrap();
    let pongs = a.declare_subscriber("bench/pong").wait().unwrap();
    let echo_pub = b
        .declare_publisher("bench/pong")
        .express(true)
        .wait()
        .unwrap();
    let echo_sub = b.declare_subscriber("bench/ping").wait().unwrap();
    let echo = std::thread::spawn(move || {
        while let Ok(s) = echo_sub.recv() {
            if s.payload().len() == 1 {
                break;
            }
            let p = s.payload().to_bytes().into_owned();
            echo_pub.put(p).wait().unwrap();
        }
    });
    std::thread::sleep(Duration::from_millis(500));
    let payload = vec![7u8; size];
    // Until the route stands.
    loop {
        ping.put(payload.clone()).wait().unwrap();
        if pongs
            .recv_timeout(Duration::from_millis(100))
            .unwrap()
            .is_some()
        {
            break;
        }
    }
    let mut t = Vec::with_capacity(n);
    for i in 0..n + n / 10 {
        let t0 = Instant::now();
        ping.put(payload.clone()).wait().unwrap();
        pongs.recv().unwrap();
        if i >= n / 10 {
            t.push(t0.elapsed().as_nanos() as f64 / 1e3);
        }
    }
    ping.put(vec![0u8]).wait().unwrap();
    echo.join().unwrap();
    Summary::of(&mut t)
}

struct Killed(Child);
impl Drop for Killed {
    /// SIGTERM, so the bridge closes its iceoryx2 node; SIGKILL after 5 s.
    fn drop(&mut self) {
        // SAFETY: plain syscall on our own child.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn bridge(prefix: &str, root: &std::path::Path, args: &[&str]) -> Killed {
    let bin = std::env::current_exe()
        .unwrap()
        .parent()
        .unwrap()
        .parent()
        .unwrap()
        .join("zenoh_bridge");
    Killed(
        Command::new(bin)
            .args(args)
            .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
            .env("VM_IPC_PREFIX", prefix)
            .env("VM_IPC_ROOT", root)
            .env("VM_RUN_ID", RUN.to_string())
            .spawn()
            .expect(
                "zenoh_bridge built beside the example (cargo build --release -p zenoh_bridge)",
            ),
    )
}

fn bridged(endpoint: &str, dir: &std::path::Path, n: usize) -> Summary {
    let (ra, rb) = (dir.join("cell"), dir.join("control"));
    std::fs::create_dir_all(&ra).unwrap();
    std::fs::create_dir_all(&rb).unwrap();
    let (pa, pb) = (
        format!("zbb{}a_", std::process::id()),
        format!("zbb{}b_", std::process::id()),
    );
    let _a = bridge(
        &pa,
        &ra,
        &[
            "--out",
            service::OBSERVATION,
            "--in",
            service::JOINT_COMMAND,
            "--listen",
            endpoint,
        ],
    );
    std::thread::sleep(Duration::from_millis(300));
    let _b = bridge(
        &pb,
        &rb,
        &[
            "--in",
            service::OBSERVATION,
            "--out",
            service::JOINT_COMMAND,
            "--connect",
            endpoint,
        ],
    );
    let ipc = |p: &str, r: &std::path::Path| {
        Ipc::with_config(
            "bench",
            &vm_ipc::run_config(p, Some(r.to_str().unwrap())).unwrap(),
        )
        .unwrap()
    };
    // The echo on the "control host", its own thread and node.
    let (pb2, rb2) = (pb.clone(), rb.clone());
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stop2 = stop.clone();
    let echo = std::thread::spawn(move || {
        let b = ipc(&pb2, &rb2);
        let obs = b.subscriber::<Observation>(service::OBSERVATION).unwrap();
        let wake = b.listener(service::event::OBSERVATION).unwrap();
        let cmd = b.publisher::<JointCommand>(service::JOINT_COMMAND).unwrap();
        let done = b.notifier(service::event::JOINT_COMMAND).unwrap();
        while !stop2.load(std::sync::atomic::Ordering::Relaxed) {
            vm_ipc::wait_event_until(&wake, vm_ipc::now_ns() + 10_000_000);
            while let Ok(Some(s)) = obs.receive() {
                let mut c = JointCommand::zeroed(RUN);
                c.header = Header::new(
                    RUN,
                    Sender::Controller,
                    s.payload().header.seq,
                    vm_ipc::now_ns(),
                );
                c.n_joints = 4;
                vm_ipc::send(&cmd, c);
                let _ = done.notify();
            }
        }
    });
    let a = ipc(&pa, &ra);
    let obs = a.publisher::<Observation>(service::OBSERVATION).unwrap();
    let obs_done = a.notifier(service::event::OBSERVATION).unwrap();
    let cmds = a
        .subscriber::<JointCommand>(service::JOINT_COMMAND)
        .unwrap();
    let wake = a.listener(service::event::JOINT_COMMAND).unwrap();
    let send = |seq: u64| {
        let mut o: Observation = unsafe { core::mem::zeroed() };
        o.header = Header::new(RUN, Sender::Tracker, seq, vm_ipc::now_ns());
        vm_ipc::send(&obs, o);
        obs_done.notify().unwrap();
    };
    let back = |seq: u64, ms: u64| -> bool {
        let until = vm_ipc::now_ns() + ms * 1_000_000;
        loop {
            while let Ok(Some(s)) = cmds.receive() {
                if s.payload().header.seq == seq {
                    return true;
                }
            }
            if vm_ipc::now_ns() >= until {
                return false;
            }
            vm_ipc::wait_event_until(&wake, until);
        }
    };
    let mut seq = 0;
    loop {
        send(seq);
        if back(seq, 100) {
            break;
        }
        seq += 1;
        assert!(seq < 200, "the bridges did not connect in 20 s");
    }
    let mut t = Vec::with_capacity(n);
    for i in 0..n + n / 10 {
        seq += 1;
        let t0 = Instant::now();
        send(seq);
        assert!(back(seq, 1000), "lost {seq}");
        if i >= n / 10 {
            t.push(t0.elapsed().as_nanos() as f64 / 1e3);
        }
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    echo.join().unwrap();
    drop((obs, obs_done, cmds, wake, a, _a, _b));
    for (p, r) in [(&pa, &ra), (&pb, &rb)] {
        let c = vm_ipc::run_config(p, r.to_str()).unwrap();
        vm_ipc::remove_global_segment(&c, p);
        vm_ipc::remove_run_files(p, r.to_str());
    }
    Summary::of(&mut t)
}

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args
        .next()
        .map(|s| s.parse().expect("N: a count"))
        .unwrap_or(5000);
    let transport = args.next().unwrap_or_else(|| "tcp".into());
    let dir = std::env::temp_dir().join(format!("vm-zbb-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let endpoint = |k: u16| match transport.as_str() {
        "unix" => format!(
            "unixsock-stream/{}",
            dir.join(format!("z{k}.sock")).display()
        ),
        _ => format!(
            "tcp/127.0.0.1:{}",
            17400 + k + (std::process::id() % 500) as u16
        ),
    };
    let size = 4 + size_of::<Observation>();
    println!("machine: {}", machine());
    let b = bare(&endpoint(1), n, size);
    let r = bridged(&endpoint(2), &dir, n);
    println!("{transport}, {n} round trips, {size}-byte payload");
    println!(
        "bare Zenoh ping-pong   µs: p50 {:7.1}  p99 {:7.1}  max {:8.1}",
        b.p50, b.p99, b.max
    );
    println!(
        "bridged, iceoryx2 ends µs: p50 {:7.1}  p99 {:7.1}  max {:8.1}",
        r.p50, r.p99, r.max
    );
    println!("bridged / bare p50: {:.2}", r.p50 / b.p50);
    println!(
        "{{\"machine\": {}, \"transport\": \"{transport}\", \"n\": {n}, \"bytes\": {size}, \"bare\": {}, \"bridged\": {}}}",
        machine().json(),
        b.json(),
        r.json()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
