use vm_world::{Arm, Camera, Scene, Vec3};
fn main() {
    let cfg = vm_config::Config::load("config/default.toml").unwrap();
    let arm = Arm::new(cfg.arm.clone());
    let scene = Scene::new(cfg.obstacles.clone());
    let params = tracker::TrackParams {
        search_radius_px: cfg.group.tracker_search_radius_px,
        partial_ratio: cfg.group.tracker_partial_ratio,
    };
    let sc = cfg.scenarios.iter().find(|s| s.name == "two-map").unwrap();
    for k in 0..3 {
        let r = camera_sim::Renderer::new(
            Camera::new(cfg.cameras[k].clone()),
            arm.clone(),
            &scene,
            cfg.group.marker_radius_m,
        );
        let mut px = vec![0u8; 512 * 512];
        let truth = r.render(
            &[0.0, 0.2, 0.3, 0.2],
            Some(Vec3::new(sc.goal_m.x, sc.goal_m.y, sc.goal_m.z)),
            &mut px,
        );
        let mut t = tracker::MarkerTracker::new(params);
        let s = t.find_full(&px);
        println!("cam {}: truth {:?}\n  found {:?}", k + 1, truth, s);
    }
}
