//! Planning in image space and driving the arm along the plan through the
//! maps (`visuomotor plan`), offline, on the binary's shared map file.

use vm_sim::Config;

fn default_config() -> Config {
    Config::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/default.toml"
    ))
    .expect("default config")
}

/// Each scenario of the config: reached, no collision, with the final error
/// and clearance the README gives (1e-4 px; 50-57 mm), the maps and cameras
/// it was planned with.
#[test]
fn scenarios_reach_their_goals_without_collisions() {
    let cfg = default_config();
    let file = vm_mapfile::MapFile::load(&crate::shared_map_file()).unwrap();
    // (scenario, planned in, two maps)
    let expected: [(&str, &[usize], bool); 4] = [
        ("one-map", &[1], false),
        ("one-map-top", &[3], false),
        ("two-map", &[2, 1], true),
        ("hidden-goal", &[2], false),
    ];
    for (name, cameras, two) in expected {
        let sc = cfg
            .scenarios
            .iter()
            .find(|s| s.name == name)
            .expect("scenario in config");
        let (r, trace) =
            visuomotor::plan::run_motion(&cfg, &file, name, sc.start_m, sc.goal_m, sc.plan_camera);
        eprintln!(
            "{name}: reached {} ({:.1e} px), {} colliding, min clearance {:.1} mm, planned in {:?}",
            r.reached,
            r.final_error_px,
            r.collisions,
            r.min_clearance_m * 1e3,
            r.plan_cameras
        );
        assert!(r.error.is_none(), "{name}: {:?}", r.error);
        assert!(r.reached, "{name}: final error {:.3} px", r.final_error_px);
        assert_eq!(r.collisions, 0, "{name}: {} colliding poses", r.collisions);
        assert!(
            r.final_error_px <= 0.01,
            "{name}: {:.3} px",
            r.final_error_px
        );
        assert!(
            r.min_clearance_m >= 0.045,
            "{name}: min clearance {:.1} mm",
            r.min_clearance_m * 1e3
        );
        assert!(!trace.segments.is_empty());
        assert_eq!(r.plan_cameras, cameras, "{name} planned in other cameras");
        assert_eq!(r.changeover, two, "{name}: changeover {}", r.changeover);
        if two {
            assert!(
                r.max_joint_jump_deg_at_changeover <= 1.0,
                "{name}: jump {:.2} deg",
                r.max_joint_jump_deg_at_changeover
            );
        }
    }
}

/// `visuomotor plan --random`, at a small size: the README gives 100 % of
/// 200 pairs with 0 collisions, and the straight baseline far below.
#[test]
fn random_pairs_are_planned_and_reached_without_collision() {
    let cfg = default_config();
    let file = vm_mapfile::MapFile::load(&crate::shared_map_file()).unwrap();
    let (r, _) = visuomotor::plan::run_random(&cfg, &file, 24, 3).unwrap();
    eprintln!(
        "24 random pairs: success {:.3}, collisions {}, min clearance {:.1} mm; baseline {:.3} with {} colliding poses",
        r.success_rate,
        r.collisions,
        r.min_clearance_m * 1e3,
        r.baseline_success_rate,
        r.baseline_collisions
    );
    assert_eq!(r.success_rate, 1.0, "failures: {:?}", r.failures);
    assert_eq!(r.collisions, 0, "{:?}", r.failures);
    assert!(r.min_clearance_m > 0.0);
    // The baseline collides on these pairs: the planner is doing the work.
    assert!(
        r.baseline_collisions > 0 && r.baseline_success_rate < 1.0,
        "the straight baseline had no trouble: {r:?}"
    );
}
