//! Times the tracker's step on rendered frames of a moving arm and measures
//! its centroid error, beside the machine's floor for one frame:
//! `cargo run --release -p tracker --example track_bench [-- --json OUT]`.
use std::time::Instant;
use vm_bench::{machine, FrameFloors, Summary};
use vm_world::{Arm, Camera, Scene, Vec3};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let json_out = args
        .iter()
        .position(|a| a == "--json")
        .and_then(|i| args.get(i + 1).cloned());
    let cfg = vm_sim::Config::load("config/default.toml").expect("config");
    let m = machine();
    let floors = FrameFloors::measure(2000);
    println!("machine: {m}");
    println!("{}", floors.line());
    let mut rows = Vec::new();
    let arm = Arm::new(cfg.arm.clone());
    let scene = Scene::new(cfg.obstacles.clone());
    let params = tracker::TrackParams {
        search_radius_px: cfg.group.tracker_search_radius_px,
        partial_ratio: cfg.group.tracker_partial_ratio,
    };
    for k in 0..3 {
        let r = vm_render::Renderer::new(
            Camera::new(cfg.cameras[k].clone()),
            arm.clone(),
            &scene,
            cfg.group.marker_radius_m,
        );
        let mut px = vec![0u8; 512 * 512];
        let mut t = tracker::MarkerTracker::new(params);
        let goal = Some(Vec3::new(0.45, 0.05, 0.15));
        let (mut times, mut errs) = (Vec::new(), Vec::new());
        for i in 0..2000 {
            let th = [0.3 + 2e-4 * i as f64, 0.9, 1.2, 0.6];
            let truth = r.render(&th, goal, &mut px);
            let t0 = Instant::now();
            let [ee, _tg] = t.find(&px);
            times.push(t0.elapsed().as_nanos() as f64 / 1e3);
            if let (Some(uv), 1) = (ee.whole(), truth.end_effector_whole) {
                let e = truth.end_effector_uv_px;
                errs.push((uv[0] - e[0]).hypot(uv[1] - e[1]));
            }
        }
        let t = Summary::of(&mut times);
        let mean = errs.iter().sum::<f64>() / errs.len().max(1) as f64;
        let max = errs.iter().copied().fold(0.0, f64::max);
        println!(
            "camera {}: find p50 {:.2} µs p99 {:.2} µs ({:.2}× the SIMD-scan floor); end-effector error mean {:.4} px max {:.4} px over {}",
            k + 1,
            t.p50,
            t.p99,
            t.p50 / floors.scan_us,
            mean,
            max,
            errs.len()
        );
        rows.push(format!(
            "{{\"camera\": {}, \"find\": {}, \"find_over_scan\": {:.3}, \"error_mean_px\": {:.5}, \"error_max_px\": {:.5}, \"frames_measured\": {}}}",
            k + 1,
            t.json(),
            t.p50 / floors.scan_us,
            mean,
            max,
            errs.len()
        ));
    }
    let json = format!(
        "{{\"bench\": \"track\", \"machine\": {}, \"floors\": {}, \"cameras\": [{}]}}\n",
        m.json(),
        floors.json(),
        rows.join(", ")
    );
    match json_out {
        Some(p) => {
            if let Err(e) = std::fs::write(&p, &json) {
                eprintln!("track_bench: {p}: {e}");
                std::process::exit(1);
            }
        }
        None => print!("{json}"),
    }
}
