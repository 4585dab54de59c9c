//! Two bridges, two iceoryx2 "hosts" (prefixes and roots of their own) on
//! this machine, joined over a Unix socket: observations cross one way and
//! commands the other, bit for bit and with their events; a NaN is dropped
//! and counted at arrival; a payload of the wrong size or protocol put on
//! the key directly is dropped and counted; both bridges stop cleanly.

use std::path::{Path, PathBuf};
use std::process::{Child, Command};

use std::time::{Duration, Instant};
use vm_ipc::{Ipc, Sub};
use vm_msgs::{service, Header, JointCommand, Observation, RunId, Sender, PROTOCOL_VERSION};
use zenoh::Wait;

const BIN: &str = env!("CARGO_BIN_EXE_zenoh_bridge");
const RUN: RunId = RunId(0x5eed_b71d_0000_0001);

struct Host {
    prefix: String,
    root: PathBuf,
}

impl Host {
    fn new(dir: &Path, name: &str) -> Self {
        let root = dir.join(name);
        std::fs::create_dir_all(&root).unwrap();
        Self {
            prefix: format!("zb{}{name}_", std::process::id()),
            root,
        }
    }

    fn ipc(&self) -> Ipc {
        let c = vm_ipc::run_config(&self.prefix, Some(self.root.to_str().unwrap())).unwrap();
        Ipc::with_config("bridge_test", &c).unwrap()
    }

    fn bridge(&self, args: &[&str], stats: &Path) -> Bridge {
        let c = Command::new(BIN)
            .args(args)
            .args(["--stats", stats.to_str().unwrap()])
            .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
            .env("VM_IPC_PREFIX", &self.prefix)
            .env("VM_IPC_ROOT", &self.root)
            .env("VM_RUN_ID", RUN.to_string())
            .spawn()
            .unwrap();
        Bridge(Some(c))
    }
}

/// A bridge process, killed if the test ends without stopping it.
struct Bridge(Option<Child>);

impl Drop for Bridge {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn stop(mut b: Bridge) -> i32 {
    let mut c = b.0.take().unwrap();
    // SAFETY: plain syscall on our own child.
    unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
    let t0 = Instant::now();
    loop {
        if let Some(s) = c.try_wait().unwrap() {
            return s.code().unwrap_or(-1);
        }
        if t0.elapsed() > Duration::from_secs(10) {
            let _ = c.kill();
            let _ = c.wait();
            panic!("the bridge did not stop on SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn observation(seq: u64) -> Observation {
    let mut o: Observation = unsafe { core::mem::zeroed() };
    o.header = Header::new(RUN, Sender::Tracker, seq, 1000 + seq);
    o.end_effector[1].uv_px = [100.5 + seq as f64, 200.25];
    o
}

fn command(seq: u64) -> JointCommand {
    let mut c = JointCommand::zeroed(RUN);
    c.header = Header::new(RUN, Sender::Controller, seq, 5000 + seq);
    c.n_joints = 4;
    c.joint_rad[..4].copy_from_slice(&[0.1, -0.2, 0.3, seq as f64 * 1e-3]);
    c
}

fn bytes<T>(m: &T) -> Vec<u8> {
    // SAFETY: the messages are repr(C) numbers without padding.
    unsafe { std::slice::from_raw_parts(m as *const T as *const u8, size_of::<T>()).to_vec() }
}

/// Publishes `make(seq)` until `sub` has one (the routes take a moment),
/// then `n` more, and returns all that arrived.
fn cross<T: vm_msgs::Message>(
    publish: &dyn Fn(T),
    make: &dyn Fn(u64) -> T,
    sub: &Sub<T>,
    n: u64,
) -> Vec<T> {
    let mut got = Vec::new();
    let t0 = Instant::now();
    let mut seq = 0;
    while got.is_empty() {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "nothing crossed in 20 s"
        );
        publish(make(seq));
        seq += 1;
        std::thread::sleep(Duration::from_millis(20));
        while let Ok(Some(s)) = sub.receive() {
            got.push(*s.payload());
        }
    }
    let first = seq;
    for i in 0..n {
        publish(make(first + i));
        std::thread::sleep(Duration::from_millis(2));
        while let Ok(Some(s)) = sub.receive() {
            got.push(*s.payload());
        }
    }
    let t1 = Instant::now();
    while got.last().map(|m| m.header().seq) != Some(first + n - 1) {
        assert!(
            t1.elapsed() < Duration::from_secs(5),
            "the last did not cross"
        );
        std::thread::sleep(Duration::from_millis(5));
        while let Ok(Some(s)) = sub.receive() {
            got.push(*s.payload());
        }
    }
    got
}

fn stats(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn messages_cross_both_ways_bit_for_bit_and_bad_arrivals_are_counted_and_dropped() {
    let dir = std::env::temp_dir().join(format!("vm-zb-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (cell, control) = (Host::new(&dir, "cell"), Host::new(&dir, "control"));
    let sock = format!("unixsock-stream/{}", dir.join("z.sock").display());
    let (cell_stats, control_stats) = (dir.join("cell.json"), dir.join("control.json"));
    let a = cell.bridge(
        &[
            "--out",
            service::OBSERVATION,
            "--in",
            service::JOINT_COMMAND,
            "--listen",
            &sock,
        ],
        &cell_stats,
    );
    std::thread::sleep(Duration::from_millis(300));
    let b = control.bridge(
        &[
            "--in",
            service::OBSERVATION,
            "--out",
            service::JOINT_COMMAND,
            "--connect",
            &sock,
        ],
        &control_stats,
    );

    let (ci, oi) = (cell.ipc(), control.ipc());
    // Cell → control: observations, with the event the controller wakes on.
    let obs_pub = ci.publisher::<Observation>(service::OBSERVATION).unwrap();
    let obs_done = ci.notifier(service::event::OBSERVATION).unwrap();
    let obs_sub = oi
        .deep_subscriber::<Observation>(service::OBSERVATION)
        .unwrap();
    let obs_wake = oi.listener(service::event::OBSERVATION).unwrap();
    let got = cross(
        &|o| {
            assert!(vm_ipc::send(&obs_pub, o));
            obs_done.notify().unwrap();
        },
        &observation,
        &obs_sub,
        200,
    );
    let last = got.last().unwrap().header.seq;
    for o in got.iter().rev().take(200) {
        assert_eq!(
            bytes(o),
            bytes(&observation(o.header.seq)),
            "seq {}",
            o.header.seq
        );
    }
    let mut woke = false;
    obs_wake.try_wait(|_| woke = true).unwrap();
    assert!(
        woke,
        "the observation event was notified on the control host"
    );

    // Control → cell: commands.
    let cmd_pub = oi
        .publisher::<JointCommand>(service::JOINT_COMMAND)
        .unwrap();
    let cmd_done = oi.notifier(service::event::JOINT_COMMAND).unwrap();
    let cmd_sub = ci
        .deep_subscriber::<JointCommand>(service::JOINT_COMMAND)
        .unwrap();
    let got = cross(
        &|c| {
            assert!(vm_ipc::send(&cmd_pub, c));
            cmd_done.notify().unwrap();
        },
        &command,
        &cmd_sub,
        100,
    );
    for c in got.iter().rev().take(100) {
        assert_eq!(bytes(c), bytes(&command(c.header.seq)));
    }

    // A NaN leaves the cell (the sender checks only run and protocol) and
    // is dropped on arrival.
    let mut bad = observation(last + 1);
    bad.end_effector[0].seen = 1;
    bad.end_effector[0].uv_px[0] = f64::NAN;
    assert!(vm_ipc::send(&obs_pub, bad));
    obs_done.notify().unwrap();
    // Wrong size and wrong protocol, put on the key straight from Zenoh.
    let mut zc = zenoh::Config::default();
    zc.insert_json5("connect/endpoints", &format!("[\"{sock}\"]"))
        .unwrap();
    zc.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let z = zenoh::open(zc).wait().unwrap();
    let k = zenoh_bridge::key("vm", RUN, service::OBSERVATION);
    let zp = z.declare_publisher(k).wait().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let mut good = Vec::new();
    vm_record::encode(&observation(last + 2), &mut good);
    zp.put(&good[..good.len() - 1]).wait().unwrap();
    let mut old = observation(last + 3);
    old.header.protocol = PROTOCOL_VERSION - 1;
    let mut b2 = Vec::new();
    vm_record::encode(&old, &mut b2);
    zp.put(b2).wait().unwrap();
    zp.put(good.clone()).wait().unwrap();
    let t0 = Instant::now();
    let mut after = Vec::new();
    while after.is_empty() {
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "the good one did not arrive"
        );
        std::thread::sleep(Duration::from_millis(10));
        while let Ok(Some(s)) = obs_sub.receive() {
            after.push(*s.payload());
        }
    }
    // Only the good one was published.
    assert_eq!(after.len(), 1, "{after:?}");
    assert_eq!(bytes(&after[0]), bytes(&observation(last + 2)));
    drop(zp);
    let _ = z.close().wait();

    assert_eq!(stop(a), 0);
    assert_eq!(stop(b), 0);
    let s = stats(&control_stats);
    let rej = &s["incoming"][service::OBSERVATION]["rejected"];
    assert_eq!(rej[0], 1, "size: {s}");
    assert_eq!(rej[1], 1, "protocol: {s}");
    assert_eq!(rej[3], 1, "invalid (NaN): {s}");
    assert!(
        s["outgoing"][service::JOINT_COMMAND]["moved"]
            .as_u64()
            .unwrap()
            >= 100,
        "{s}"
    );
    let s = stats(&cell_stats);
    assert!(
        s["outgoing"][service::OBSERVATION]["moved"]
            .as_u64()
            .unwrap()
            >= 201,
        "{s}"
    );
    assert!(
        s["incoming"][service::JOINT_COMMAND]["moved"]
            .as_u64()
            .unwrap()
            >= 100,
        "{s}"
    );
    // Nothing of either host left in /dev/shm once its nodes are gone.
    drop((
        ci, oi, obs_pub, obs_done, obs_sub, obs_wake, cmd_pub, cmd_done, cmd_sub,
    ));
    for h in [&cell, &control] {
        let c = vm_ipc::run_config(&h.prefix, Some(h.root.to_str().unwrap())).unwrap();
        vm_ipc::remove_global_segment(&c, &h.prefix);
        let left = vm_ipc::shm_files(&h.prefix);
        assert!(left.is_empty(), "shared memory left: {left:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
