use rand::{Rng, SeedableRng};
use vm_cell::{Cell, MAX_JOINTS};
use vm_sim::Config;
use vm_som::{widrow_hoff_delta, InVec, Jacobian, JointVec};

fn default_config() -> Config {
    Config::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/default.toml"
    ))
    .expect("default config")
}

/// Observes the map-1 input (cameras 1 and 3) of the end effector.
fn observe(cell: &mut vm_world::SimCell, theta: &JointVec) -> InVec {
    let m = cell.move_to(&theta.as_slice()[..4]).unwrap();
    let a = m.end_effector[0].expect("camera 1 sees the end effector");
    let b = m.end_effector[2].expect("camera 3 sees the end effector");
    InVec::new(a[0], a[1], b[0], b[1])
}

#[test]
fn widrow_hoff_jacobian_approaches_the_finite_difference_image_jacobian() {
    let cfg = default_config();
    let mut cell = visuomotor::setup::build_cell(&cfg);
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
    // A pose whose end effector all cameras see: a sampled target's witness.
    let (targets, _) = visuomotor::train::sample_targets(&cfg, 5, 1).unwrap();
    let theta = JointVec::from_column_slice(&targets[0].witness_rad[..MAX_JOINTS]);
    // Ground truth by central differences.
    let mut truth = Jacobian::zeros();
    for k in 0..4 {
        let h = 1e-5;
        let (mut tp, mut tm) = (theta, theta);
        tp[k] += h;
        tm[k] -= h;
        truth.set_column(
            k,
            &((observe(&mut cell, &tp) - observe(&mut cell, &tm)) / (2.0 * h)),
        );
    }
    // Eq. (12)-(14) from small random steps, starting from zero.
    let v0 = observe(&mut cell, &theta);
    let mut jac = Jacobian::zeros();
    for _ in 0..400 {
        let mut step = JointVec::zeros();
        for k in 0..4 {
            step[k] = rng.random_range(-1e-3..1e-3);
        }
        let v01 = observe(&mut cell, &(theta + step)) - v0;
        jac += widrow_hoff_delta(&jac, &step, &v01) * 0.5;
    }
    let rel = (jac - truth).norm() / truth.norm();
    assert!(
        rel < 0.01,
        "learned J is {rel:.4} away from the true J (relative)"
    );
}

#[test]
fn small_training_run_error_falls_as_it_learns() {
    let cfg = default_config();
    let (_, report) = visuomotor::train::train(&cfg, 3, 3000, 6, |_| {}).unwrap();
    let first = report.curve.first().unwrap().mean_error_px;
    let last = report.curve.last().unwrap().mean_error_px;
    assert!(
        last < first / 5.0,
        "error went from {first:.2} px to {last:.2} px"
    );
    assert!(
        last < 5.0,
        "after 3000 targets the held-out error is still {last:.2} px"
    );
}

#[test]
fn training_is_deterministic_for_a_seed() {
    let cfg = default_config();
    let a = visuomotor::train::train(&cfg, 9, 600, 2, |_| {})
        .unwrap()
        .0
        .to_bytes();
    let b = visuomotor::train::train(&cfg, 9, 600, 2, |_| {})
        .unwrap()
        .0
        .to_bytes();
    let c = visuomotor::train::train(&cfg, 10, 600, 2, |_| {})
        .unwrap()
        .0
        .to_bytes();
    assert!(a == b, "same seed gave different map files");
    assert!(a != c, "different seeds gave the same map file");
}

#[test]
fn trained_maps_reach_targets_without_collisions_and_agree() {
    // The configured run (15,000 targets, seed 1: the binary's shared map
    // file), checked with ground truth on 1,000 test targets. The README
    // gives 0.18 px mean, 0.02 px after feedback and 0.3 deg agreement on
    // 10,000 (`visuomotor eval`); the bounds sit just above, so that a map
    // that regresses to 0.3 px fails here.
    let cfg = default_config();
    let file = vm_mapfile::MapFile::load(&crate::shared_map_file()).unwrap();
    let (r, _) = visuomotor::eval::evaluate(&cfg, &file, 1000, 4).unwrap();
    eprintln!(
        "eval on 1000: mean {:.3} px, p95 {:.3} px, feedback {:.4} px, agreement {:.3} deg, {} colliding, min clearance {:.1} mm",
        r.mean_error_px,
        r.p95_error_px,
        r.mean_error_px_feedback,
        r.map_agreement_median_deg,
        r.colliding_poses,
        r.min_clearance_m * 1e3
    );
    assert!(
        r.mean_error_px <= 0.25,
        "mean error {:.3} px",
        r.mean_error_px
    );
    assert!(r.p95_error_px <= 0.6, "p95 error {:.3} px", r.p95_error_px);
    assert!(
        r.mean_error_px_feedback <= 0.02,
        "after feedback {:.4} px",
        r.mean_error_px_feedback
    );
    assert_eq!(r.colliding_poses, 0);
    assert_eq!(r.colliding_poses_feedback, 0);
    assert!(
        r.map_agreement_median_deg <= 0.5,
        "agreement {:.2} deg",
        r.map_agreement_median_deg
    );
    assert!(
        r.map1_targets > 0 && r.map2_targets > 0,
        "both maps must serve targets"
    );
    assert!(
        r.workspace_extent_px >= 200.0,
        "workspace spans only {:.0} px",
        r.workspace_extent_px
    );
}

#[test]
fn the_papers_variant_trains_to_its_figures() {
    // `config/paper.toml`: the default cell with every rule in the paper's
    // form. The README gives, on 10,000 targets: 0.491 px mean, p95 1.18 px,
    // 0.019 px after feedback, 5 colliding poses (0.05 %).
    let cfg = Config::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/paper.toml"))
        .expect("the paper's config loads and validates");
    let default = default_config();
    assert_ne!(
        cfg.som.output, default.som.output,
        "paper.toml must keep the paper's output rule"
    );
    assert_ne!(cfg.som.learn, default.som.learn, "and its learning rules");
    let (file, _) = visuomotor::train::train(&cfg, 1, cfg.training.targets, 1, |_| {}).unwrap();
    let (r, _) = visuomotor::eval::evaluate(&cfg, &file, 500, 4).unwrap();
    eprintln!(
        "paper.toml on 500: mean {:.3} px, p95 {:.3} px, feedback {:.4} px, {} colliding",
        r.mean_error_px, r.p95_error_px, r.mean_error_px_feedback, r.colliding_poses
    );
    assert!(r.mean_error_px <= 0.6, "mean {:.3} px", r.mean_error_px);
    assert!(r.p95_error_px <= 1.4, "p95 {:.3} px", r.p95_error_px);
    assert!(
        r.mean_error_px_feedback <= 0.03,
        "after feedback {:.4} px",
        r.mean_error_px_feedback
    );
    assert!(
        r.colliding_poses <= 3,
        "{} colliding of 500",
        r.colliding_poses
    );
}
