//! Times one camera's frame rendering on the default config:
//! `cargo run --release -p vm-render --example render_bench`.
use std::time::Instant;
use vm_world::{Arm, Camera, Scene, Vec3};

fn main() {
    let cfg = vm_sim::Config::load("config/default.toml").expect("config");
    let arm = Arm::new(cfg.arm.clone());
    let scene = Scene::new(cfg.obstacles.clone());
    for k in 0..3 {
        let r = vm_render::Renderer::new(
            Camera::new(cfg.cameras[k].clone()),
            arm.clone(),
            &scene,
            cfg.group.marker_radius_m,
        );
        let mut px = vec![0u8; 512 * 512];
        let mut dirty = vm_render::DirtyTable::new(4);
        let theta = [0.3, 0.9, 1.2, 0.6];
        let goal = Some(Vec3::new(0.45, 0.05, 0.15));
        let mut times = Vec::new();
        for i in 0..20000 {
            let t = [
                theta[0] + 0.05 * (i as f64 * 1e-3).sin(),
                theta[1],
                theta[2],
                theta[3],
            ];
            let t0 = Instant::now();
            let d = dirty.get(px.as_ptr() as usize);
            r.render_reusing(&t, goal, &mut px, d);
            times.push(t0.elapsed().as_nanos() as f64 / 1e3);
        }
        times.sort_by(f64::total_cmp);
        let mut full = Vec::new();
        for _ in 0..200 {
            let t0 = Instant::now();
            r.render(&theta, goal, &mut px);
            full.push(t0.elapsed().as_nanos() as f64 / 1e3);
        }
        full.sort_by(f64::total_cmp);
        let drawn = px.iter().filter(|&&p| p != 0).count();
        let mut nog = Vec::new();
        for _ in 0..500 {
            let t0 = Instant::now();
            let d = dirty.get(px.as_ptr() as usize);
            r.render_reusing(&theta, None, &mut px, d);
            nog.push(t0.elapsed().as_nanos() as f64 / 1e3);
        }
        nog.sort_by(f64::total_cmp);
        println!("  without the goal marker: p50 {:.1} µs", nog[250]);
        println!(
            "camera {}: reusing p50 {:.1} µs p99 {:.1} µs; whole copy p50 {:.1} µs; {} non-background px",
            k + 1,
            times[10000],
            times[19800],
            full[100],
            drawn
        );
    }
}

#[allow(dead_code)]
fn rows_per_link() {}
