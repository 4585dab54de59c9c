//! Times one camera's frame on the default config (or the cell given):
//! `cargo run --release -p vm-render --example render_bench [-- CELL.toml [--json OUT]]`
//! (`FRAMES=N` in the environment for a shorter moving path, e.g. under
//! `valgrind --tool=callgrind`; 20,000 by default; `CAMERA=k` for camera
//! `k` alone).
//!
//! Per camera, on a moving path (every joint in motion, about a pixel a
//! frame at the tool, the goal marker on screen, frames written into three
//! buffers in turn as iceoryx2 hands out its samples):
//! - the band renderer, the camera's renderer;
//! - the full render it matches bit for bit;
//! - a pose held still (the frame already in the buffer);
//!
//! beside the machine's floor for one frame (memset, memcpy, SIMD scan).
use std::time::Instant;
use vm_bench::{machine, FrameFloors, Summary};
use vm_render::{BandRenderer, Renderer};
use vm_world::{Arm, Camera, Scene, Vec3};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cell = args
        .iter()
        .find(|a| a.ends_with(".toml"))
        .cloned()
        .unwrap_or_else(|| "config/default.toml".into());
    let json_out = args
        .iter()
        .position(|a| a == "--json")
        .and_then(|i| args.get(i + 1).cloned());
    let cfg = match vm_sim::Config::load(&cell) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("render_bench: {cell}: {e}");
            std::process::exit(2);
        }
    };
    let frames = env_number(
        "FRAMES",
        1..=usize::MAX,
        "a whole number of frames, at least 1",
    )
    .unwrap_or(20_000);
    let only = env_number("CAMERA", 1..=3, "1, 2 or 3");
    let m = machine();
    let floors = FrameFloors::measure(2000);
    println!("machine: {m}");
    println!("{}", floors.line());
    let arm = Arm::new(cfg.arm.clone());
    let scene = Scene::new(cfg.obstacles.clone());
    let n = cfg.arm.joints.len();
    // About a pose with the tool in every camera's view (the default
    // cell's; mid-range elsewhere), every joint swings ±0.15 rad at its own
    // rate: 1e-3 rad a frame at most, about a pixel at the tool.
    let mid: Vec<f64> = if n == 4 {
        vec![0.3, 0.9, 1.2, 0.6]
    } else {
        cfg.arm
            .joints
            .iter()
            .map(|j| 0.5 * (j.limits_rad[0] + j.limits_rad[1]))
            .collect()
    };
    let pose = |i: usize| -> Vec<f64> {
        (0..n)
            .map(|j| mid[j] + 0.15 * ((i as f64) * 1e-3 / 0.15 * (1.0 - 0.13 * j as f64)).sin())
            .collect()
    };
    let goal = Some(Vec3::new(0.45, 0.05, 0.15));
    let mut rows = Vec::new();
    for k in (0..3).filter(|k| only.is_none_or(|o| o == k + 1)) {
        let make = || {
            Renderer::new(
                Camera::new(cfg.cameras[k].clone()),
                arm.clone(),
                &scene,
                cfg.group.marker_radius_m,
            )
        };
        let full = make();
        let mut band = BandRenderer::new(make(), 8);
        let mut bufs: Vec<Vec<u8>> = (0..3).map(|_| vec![0u8; 512 * 512]).collect();
        let poses: Vec<Vec<f64>> = (0..frames).map(pose).collect();
        let mut t_band = Vec::with_capacity(frames);
        let mut ee_shown = 0;
        for (i, th) in poses.iter().enumerate() {
            let b = &mut bufs[i % 3];
            let t0 = Instant::now();
            let truth = std::hint::black_box(band.render(th, goal, b));
            t_band.push(t0.elapsed().as_nanos() as f64 / 1e3);
            ee_shown += truth.end_effector_whole as usize;
        }
        let mut t_full = Vec::with_capacity(2000);
        let mut px = vec![0u8; 512 * 512];
        for th in poses.iter().step_by(10) {
            let t0 = Instant::now();
            std::hint::black_box(full.render(th, goal, &mut px));
            t_full.push(t0.elapsed().as_nanos() as f64 / 1e3);
        }
        let mut t_still = Vec::with_capacity(2000);
        let th = &poses[0];
        for i in 0..2000 {
            let t0 = Instant::now();
            std::hint::black_box(band.render(th, goal, &mut bufs[i % 3]));
            t_still.push(t0.elapsed().as_nanos() as f64 / 1e3);
        }
        let drawn = px.iter().filter(|&&p| p != 0).count();
        let (b, f, s) = (
            Summary::of(&mut t_band),
            Summary::of(&mut t_full),
            Summary::of(&mut t_still),
        );
        println!(
            "camera {}: band p50 {:.2} µs p99 {:.2} µs ({:.1}× the memset floor); full render p50 {:.2} µs; held still p50 {:.2} µs; {} non-background px; tool whole in {:.0} % of frames",
            k + 1,
            b.p50,
            b.p99,
            b.p50 / floors.memset_us,
            f.p50,
            s.p50,
            drawn,
            100.0 * ee_shown as f64 / frames as f64
        );
        rows.push(format!(
            "{{\"camera\": {}, \"band\": {}, \"full\": {}, \"still\": {}, \"band_over_memset\": {:.3}}}",
            k + 1,
            b.json(),
            f.json(),
            s.json(),
            b.p50 / floors.memset_us
        ));
    }
    let json = format!(
        "{{\"bench\": \"render\", \"cell\": {:?}, \"machine\": {}, \"floors\": {}, \"cameras\": [{}]}}\n",
        cell,
        m.json(),
        floors.json(),
        rows.join(", ")
    );
    if let Some(p) = json_out {
        if let Err(e) = std::fs::write(&p, &json) {
            eprintln!("render_bench: {p}: {e}");
            std::process::exit(1);
        }
    } else {
        print!("{json}");
    }
}

/// The whole number in environment variable `name`, if it is set: one in
/// `range`, or a one-line complaint (`want`) and exit 2.
fn env_number(name: &str, range: std::ops::RangeInclusive<usize>, want: &str) -> Option<usize> {
    let v = std::env::var(name).ok()?;
    match v.parse() {
        Ok(k) if range.contains(&k) => Some(k),
        _ => {
            eprintln!("render_bench: {name}={v:?}: want {want}");
            std::process::exit(2);
        }
    }
}
