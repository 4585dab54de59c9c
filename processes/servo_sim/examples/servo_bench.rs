//! Times the servo's tick on the default config (or the cell given), with
//! poses near and far from the obstacles:
//! `cargo run --release -p servo_sim --example servo_bench [-- CELL.toml]`.
//!
//! Prints the whole tick (`Hardware::tick`), and its ground-truth
//! clearance both ways: every link with parry's query, and the bounded
//! form the tick uses (exact for the nearest link only).
use std::time::Instant;
use vm_bench::{machine, Summary};
use vm_msgs::{JointCommand, RunId, Sender};
use vm_world::{Arm, Camera, Scene, SimCell};

fn main() {
    let cell = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "config/default.toml".into());
    let cfg = match vm_sim::Config::load(&cell) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("servo_bench: {cell}: {e}");
            std::process::exit(2);
        }
    };
    println!("machine: {}", machine());
    let world = cfg.world();
    let n = cfg.arm.joints.len();
    // Poses drawn uniformly within the limits (xorshift, seeded): some
    // near an obstacle or in it, most not.
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut poses: Vec<Vec<f64>> = Vec::new();
    for _ in 0..20_001 {
        poses.push(
            cfg.arm
                .joints
                .iter()
                .map(|j| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    let u = (state >> 11) as f64 / (1u64 << 53) as f64;
                    j.limits_rad[0] + u * (j.limits_rad[1] - j.limits_rad[0])
                })
                .collect(),
        );
    }
    let pose = |i: usize| poses[i].clone();
    let sim = SimCell::new(
        Arm::new(cfg.arm.clone()),
        cfg.cameras.clone().map(Camera::new),
        Scene::new(cfg.obstacles.clone()),
    );
    let frames = 20_000;
    let (mut exact, mut bounded, mut near) = (Vec::new(), Vec::new(), 0);
    for i in 0..frames {
        let th = pose(i);
        let mut c = [f64::INFINITY; 8];
        let t0 = Instant::now();
        std::hint::black_box(sim.link_clearances(&th, &mut c));
        exact.push(t0.elapsed().as_nanos() as f64 / 1e3);
        near += usize::from(c[..n].iter().any(|&c| c < 0.05));
        let t0 = Instant::now();
        std::hint::black_box(sim.link_clearances_bounded(&th, &mut c));
        bounded.push(t0.elapsed().as_nanos() as f64 / 1e3);
    }
    let mut hw = servo_sim::Hardware::new(&world, &cfg.group, &pose(0));
    let mut tick = Vec::new();
    for i in 0..frames {
        let mut cmd = JointCommand::zeroed(RunId::STANDALONE);
        cmd.header = vm_msgs::Header::new(RunId::STANDALONE, Sender::Controller, i as u64, 0);
        cmd.n_joints = n as u32;
        cmd.joint_rad[..n].copy_from_slice(&pose(i + 1));
        let t0 = Instant::now();
        std::hint::black_box(hw.tick(Some(&cmd), true, i as u64));
        tick.push(t0.elapsed().as_nanos() as f64 / 1e3);
    }
    let (e, b, t) = (
        Summary::of(&mut exact),
        Summary::of(&mut bounded),
        Summary::of(&mut tick),
    );
    println!(
        "clearance, every link exact: p50 {:.2} µs p99 {:.2} µs; bounded: p50 {:.2} µs p99 {:.2} µs ({:.1}× faster); a link within 5 cm in {:.0} % of poses",
        e.p50,
        e.p99,
        b.p50,
        b.p99,
        e.p50 / b.p50,
        100.0 * near as f64 / frames as f64
    );
    println!("whole tick: p50 {:.2} µs p99 {:.2} µs", t.p50, t.p99);
    println!(
        "{{\"bench\": \"servo\", \"cell\": {:?}, \"machine\": {}, \"clearance_exact\": {}, \"clearance_bounded\": {}, \"tick\": {}}}",
        cell,
        machine().json(),
        e.json(),
        b.json(),
        t.json()
    );
}
