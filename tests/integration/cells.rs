//! The cell matrix (`config/cells/`), reduced: each cell trained with its
//! own config, evaluated on 1,000 test targets, planned through 8 random
//! pairs and run through the group's `random` scenario for 6 s. What
//! `visuomotor bench-cells` measures in full, bounded for CI.

use crate::group::{bin_dir, Isolated};
use std::path::Path;

fn cell(name: &str) -> (visuomotor::cells::CellRow, Isolated) {
    let config = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/cells"))
        .join(format!("{name}.toml"));
    // The machine to itself: two cells started together train for the
    // same few seconds and then run their groups at the same time, two
    // groups on the one cycle CPU, which missed 6-16 % of the deadlines in
    // a debug build on a 2-vCPU AMD EPYC VM (5 % is the bound).
    let run = Isolated::exclusive(&format!("cell{}", name.replace('-', "")));
    let b = visuomotor::cells::CellBench {
        train_targets: 0,
        eval_targets: 1000,
        pairs: 8,
        group_s: 6.0,
        seed: 1,
        out: run.root.with_extension("maps"),
        supervisor: bin_dir().join("supervisor"),
        supervisor_args: vec![
            "--ipc-prefix".into(),
            run.prefix.clone(),
            "--ipc-root".into(),
            run.root.display().to_string(),
            "--heartbeat-deadline-ms".into(),
            crate::group::HEARTBEAT_DEADLINE_MS.into(),
        ],
    };
    let row = visuomotor::cells::bench_cell(&config, &b).unwrap();
    let _ = std::fs::remove_dir_all(&b.out);
    (row, run)
}

/// What every cell must do: accuracy, no colliding pose, planning, and the
/// group reaching its random goals or saying why not, without a collision
/// (a property over the goals the seed draws).
fn check(name: &str, max_mean_px: f64) {
    let (r, run) = cell(name);
    let show = serde_json::to_string(&r).unwrap();
    assert!(r.mean_error_px <= max_mean_px, "{show}");
    assert!(r.mean_error_pct_of_workspace <= 0.15, "{show}");
    assert_eq!(r.colliding_poses, 0, "{show}");
    assert!(r.plan_success_rate >= 7.0 / 8.0, "{show}");
    assert_eq!(r.plan_collisions, 0, "{show}");
    let g = r.group.as_ref().unwrap();
    assert_eq!(g.collisions, 0, "{show}");
    assert_eq!(g.timed_out, 0, "{show}");
    assert_eq!(g.without_reason, 0, "{show}");
    assert_eq!(g.unexplained_holds, 0, "{show}");
    // Of the goals a map can see whole (ground truth, the arm aside), at
    // most one missed in the short run (bench-cells: all, on every cell).
    assert!(g.a_map_sees_reached + 1 >= g.a_map_sees, "{show}");
    assert!(g.attempted >= 2 && g.reached >= 1, "{show}");
    // Timing is the benchmarks' to measure; here only a loop that keeps
    // its period at all (a stage slower than the period misses every
    // cycle). A debug build alone on this 2-vCPU VM missed 0.1-12 % of
    // the deadlines of the default cell in 8 s runs, and CI's machine
    // 5.1-6.1 % on three of these cells, so 5 % was a coin toss.
    assert!(g.deadline_miss_rate <= 0.25, "{show}");
    run.assert_clean();
}

#[test]
fn cell_five_joint() {
    check("five-joint", 0.35);
}

#[test]
fn cell_turned_obstacle() {
    check("turned-obstacle", 0.25);
}

#[test]
fn cell_two_obstacles() {
    check("two-obstacles", 0.25);
}

#[test]
fn cell_moved_cameras() {
    check("moved-cameras", 0.25);
}

#[test]
fn cell_other_links() {
    check("other-links", 0.25);
}
