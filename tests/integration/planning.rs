use vm_sim::Config;

fn default_config() -> Config {
    Config::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/default.toml"
    ))
    .expect("default config")
}

#[test]
fn scenarios_reach_their_goals_without_collisions() {
    let cfg = default_config();
    let (file, _) = visuomotor::train::train(&cfg, 1, cfg.training.targets, 1, |_| {}).unwrap();
    for name in ["one-map", "two-map"] {
        let sc = cfg
            .scenarios
            .iter()
            .find(|s| s.name == name)
            .expect("scenario in config");
        let (r, trace) =
            visuomotor::plan::run_motion(&cfg, &file, name, sc.start_m, sc.goal_m, sc.plan_camera);
        assert!(r.error.is_none(), "{name}: {:?}", r.error);
        assert!(r.reached, "{name}: final error {:.3} px", r.final_error_px);
        assert_eq!(r.collisions, 0, "{name}: {} colliding poses", r.collisions);
        assert!(
            r.final_error_px <= 0.5,
            "{name}: {:.3} px",
            r.final_error_px
        );
        assert!(!trace.segments.is_empty());
        if name == "two-map" {
            assert!(r.changeover, "two-map must hand over between the maps");
            assert!(
                r.max_joint_jump_deg_at_changeover <= 2.0,
                "jump {:.2} deg",
                r.max_joint_jump_deg_at_changeover
            );
            assert_eq!(r.plan_cameras, vec![2, 1]);
        } else {
            assert!(!r.changeover);
            assert_eq!(r.plan_cameras, vec![1], "one-map is planned in camera 1");
        }
    }
}
