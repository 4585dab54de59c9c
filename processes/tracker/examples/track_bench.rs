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
        // The same frames from out of the cache, as the group's tracker
        // reads them (drawn by another process, long before): without and
        // with `prefetch` first.
        let (mut t_cold, mut t_pf) = (t, t);
        let goal = Some(Vec3::new(0.45, 0.05, 0.15));
        let (mut times, mut errs) = (Vec::new(), Vec::new());
        let (mut cold, mut pf) = (Vec::new(), Vec::new());
        for i in 0..2000 {
            let th = [0.3 + 2e-4 * i as f64, 0.9, 1.2, 0.6];
            let truth = r.render(&th, goal, &mut px);
            let t0 = Instant::now();
            let [ee, _tg] = t.find(&px);
            times.push(t0.elapsed().as_nanos() as f64 / 1e3);
            vm_bench::evict(&px);
            let t0 = Instant::now();
            let a = t_cold.find(&px);
            cold.push(t0.elapsed().as_nanos() as f64 / 1e3);
            vm_bench::evict(&px);
            let t0 = Instant::now();
            t_pf.prefetch(&px);
            let b = t_pf.find(&px);
            pf.push(t0.elapsed().as_nanos() as f64 / 1e3);
            assert_eq!(a, b, "prefetching changed a sighting");
            assert_eq!(a, [ee, _tg], "a cold frame gave another sighting");
            if let (Some(uv), 1) = (ee.whole(), truth.end_effector_whole) {
                let e = truth.end_effector_uv_px;
                errs.push((uv[0] - e[0]).hypot(uv[1] - e[1]));
            }
        }
        let t = Summary::of(&mut times);
        let (cold, pf) = (Summary::of(&mut cold), Summary::of(&mut pf));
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
        println!(
            "          out of the cache: find p50 {:.2} µs p99 {:.2} µs; prefetch + find p50 {:.2} µs p99 {:.2} µs",
            cold.p50, cold.p99, pf.p50, pf.p99
        );
        rows.push(format!(
            "{{\"camera\": {}, \"find\": {}, \"find_cold\": {}, \"prefetch_find_cold\": {}, \"find_over_scan\": {:.3}, \"error_mean_px\": {:.5}, \"error_max_px\": {:.5}, \"frames_measured\": {}}}",
            k + 1,
            t.json(),
            cold.json(),
            pf.json(),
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
