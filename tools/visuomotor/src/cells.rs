//! `visuomotor bench-cells`: the cell matrix. Each cell (a complete config)
//! is trained, evaluated on test targets, planned through random start and
//! goal pairs, and run through the process group's `random` scenario; one
//! row per cell.

use crate::plan::run_random;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;
use vm_sim::Config;

/// How much of each step to do.
#[derive(Clone, Debug)]
pub struct CellBench {
    /// Training targets (0: the config's `training.targets`).
    pub train_targets: usize,
    /// Test targets of the evaluation.
    pub eval_targets: usize,
    /// Random start/goal pairs planned.
    pub pairs: usize,
    /// Length of the group's `random` run, s (0: no group run).
    pub group_s: f64,
    /// Seed of training, test targets, pairs and goals.
    pub seed: u64,
    /// Where the map files go.
    pub out: PathBuf,
    /// The supervisor binary.
    pub supervisor: PathBuf,
    /// Extra arguments to `supervisor run` (an iceoryx2 prefix and root).
    pub supervisor_args: Vec<String>,
}

/// One cell's figures.
#[derive(Clone, Debug, Serialize)]
pub struct CellRow {
    /// The config's file stem.
    pub cell: String,
    /// Joints of its arm.
    pub joints: usize,
    /// Obstacles.
    pub obstacles: usize,
    /// Training wall time, s.
    pub train_s: f64,
    /// Test targets evaluated.
    pub eval_targets: usize,
    /// Mean image error (output, no feedback), px.
    pub mean_error_px: f64,
    /// 95th percentile, px.
    pub p95_error_px: f64,
    /// Mean error as a share of the workspace's image extent, %.
    pub mean_error_pct_of_workspace: f64,
    /// Test targets whose pose (output or after feedback) collides.
    pub colliding_poses: usize,
    /// Pairs planned.
    pub pairs: usize,
    /// Share reached without collision.
    pub plan_success_rate: f64,
    /// Executed poses in collision over all pairs.
    pub plan_collisions: usize,
    /// Why pairs failed (first few).
    pub plan_failures: Vec<String>,
    /// The group's run: goals attempted, reached, unreachable (with a
    /// reason), timed out; collision ticks; deadline miss rate; why goals
    /// were given up.
    pub group: Option<GroupRow>,
}

/// The group's `random` run on a cell.
#[derive(Clone, Debug, Serialize)]
pub struct GroupRow {
    /// Length, s.
    pub duration_s: f64,
    /// Goals done.
    pub attempted: u64,
    /// Of those, reached.
    pub reached: u64,
    /// Reported unreachable.
    pub unreachable: u64,
    /// Timed out.
    pub timed_out: u64,
    /// Goals done that a map can see whole with the arm out of the way
    /// (ground truth; the rest an obstacle hides from every map).
    pub a_map_sees: u64,
    /// Of those, reached.
    pub a_map_sees_reached: u64,
    /// Servo ticks in collision.
    pub collisions: u64,
    /// Deadline misses / cycles.
    pub deadline_miss_rate: f64,
    /// Each reason goals were given up for, with its count.
    pub reasons: Vec<(String, u64)>,
    /// Goals given up on (unreachable or timed out) without a reason: a
    /// defect.
    pub without_reason: u64,
    /// Holds of the controller over 1 s that the report could not explain.
    pub unexplained_holds: u64,
    /// The supervisor's exit code.
    pub exit_code: i32,
}

/// Runs the bench on the cell of `config`.
pub fn bench_cell(config: &Path, b: &CellBench) -> anyhow::Result<CellRow> {
    let cfg = Config::load(config)?;
    let name = config
        .file_stem()
        .map_or("cell".into(), |s| s.to_string_lossy().into_owned());
    let targets = match b.train_targets {
        0 => cfg.training.targets,
        k => k,
    };
    let t = Instant::now();
    let (file, _) = vm_sim::train::train(&cfg, b.seed, targets, 1, |_| {})?;
    let train_s = t.elapsed().as_secs_f64();
    std::fs::create_dir_all(&b.out)?;
    let maps = b.out.join(format!("{name}.vmmap"));
    file.save(&maps)?;
    let (eval, _) = vm_sim::eval::evaluate(&cfg, &file, b.eval_targets, b.seed.wrapping_add(1))?;
    let (plan, _) = run_random(&cfg, &file, b.pairs, b.seed.wrapping_add(2))?;
    let group = (b.group_s > 0.0)
        .then(|| run_group(config, &maps, b))
        .transpose()?;
    Ok(CellRow {
        cell: name,
        joints: cfg.arm.joints.len(),
        obstacles: cfg.obstacles.len(),
        train_s,
        eval_targets: b.eval_targets,
        mean_error_px: eval.mean_error_px,
        p95_error_px: eval.p95_error_px,
        mean_error_pct_of_workspace: eval.mean_error_pct_of_workspace,
        colliding_poses: eval.colliding_poses.max(eval.colliding_poses_feedback),
        pairs: b.pairs,
        plan_success_rate: plan.success_rate,
        plan_collisions: plan.collisions,
        plan_failures: plan.failures,
        group,
    })
}

/// The group's `random` scenario on the cell, through the supervisor.
fn run_group(config: &Path, maps: &Path, b: &CellBench) -> anyhow::Result<GroupRow> {
    let report = std::env::temp_dir().join(format!(
        "vm-bench-cells-{}-{}.json",
        std::process::id(),
        maps.file_stem()
            .map_or("cell".into(), |s| s.to_string_lossy())
    ));
    let log = b.out.join(format!(
        "{}-group.log",
        maps.file_stem()
            .map_or("cell".into(), |s| s.to_string_lossy())
    ));
    let status = Command::new(&b.supervisor)
        .arg("run")
        .args(["--config", &config.display().to_string()])
        .args(["--maps", &maps.display().to_string()])
        .args(["--scenario", "random", "--seed", &b.seed.to_string()])
        .args(["--duration-s", &b.group_s.to_string()])
        .args(["--report", &report.display().to_string()])
        .args(["--quiet", "--no-figures"])
        .args(&b.supervisor_args)
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(&log)?)
        .status()?;
    let text = std::fs::read_to_string(&report).map_err(|e| {
        anyhow::anyhow!(
            "the supervisor ({status}) wrote no report {}: {e}",
            report.display()
        )
    })?;
    let _ = std::fs::remove_file(&report);
    let r: serde_json::Value = serde_json::from_str(&text)?;
    let goals = r["goals"].as_array().cloned().unwrap_or_default();
    let count = |o: &str| goals.iter().filter(|g| g["outcome"] == o).count() as u64;
    let mut reasons: Vec<(String, u64)> = Vec::new();
    for g in &goals {
        if let Some(why) = g["reason"].as_str() {
            match reasons.iter_mut().find(|(w, _)| w == why) {
                Some((_, k)) => *k += 1,
                None => reasons.push((why.to_string(), 1)),
            }
        }
    }
    Ok(GroupRow {
        duration_s: b.group_s,
        attempted: r["goals_attempted"].as_u64().unwrap_or(0),
        reached: count("reached"),
        unreachable: count("unreachable"),
        timed_out: count("timed_out"),
        a_map_sees: r["goals_a_map_sees"].as_u64().unwrap_or(0),
        a_map_sees_reached: r["goals_a_map_sees_reached"].as_u64().unwrap_or(0),
        collisions: r["collisions"].as_u64().unwrap_or(0),
        deadline_miss_rate: r["deadline_miss_rate"].as_f64().unwrap_or(f64::NAN),
        reasons,
        without_reason: goals
            .iter()
            .filter(|g| {
                (g["outcome"] == "unreachable" || g["outcome"] == "timed_out")
                    && g["reason"].as_str().is_none_or(str::is_empty)
            })
            .count() as u64,
        unexplained_holds: r["unexplained_holds"].as_u64().unwrap_or(u64::MAX),
        exit_code: status.code().unwrap_or(-1),
    })
}

/// The table of rows, one line a cell.
pub fn table(rows: &[CellRow]) -> String {
    let mut s = format!(
        "{:<16} {:>2} {:>3} | {:>6} {:>6} {:>6} {:>11} | {:>9} {:>8} | {:>15} {:>15} {:>5} {:>7}\n",
        "cell",
        "j",
        "obs",
        "px",
        "p95",
        "% ws",
        "colliding",
        "plan ok",
        "plan col",
        "group reached",
        "of those seen",
        "col",
        "misses"
    );
    for r in rows {
        let ratio =
            |a: u64, b: u64| format!("{a}/{b} ({:.0} %)", 100.0 * a as f64 / b.max(1) as f64);
        let g = r
            .group
            .as_ref()
            .map_or("-".to_string(), |g| ratio(g.reached, g.attempted));
        let seen = r.group.as_ref().map_or("-".to_string(), |g| {
            ratio(g.a_map_sees_reached, g.a_map_sees)
        });
        s += &format!(
            "{:<16} {:>2} {:>3} | {:>6.3} {:>6.3} {:>6.3} {:>5}/{:<5} | {:>8.1}% {:>8} | {:>15} {:>15} {:>5} {:>6.3}%\n",
            r.cell,
            r.joints,
            r.obstacles,
            r.mean_error_px,
            r.p95_error_px,
            r.mean_error_pct_of_workspace,
            r.colliding_poses,
            r.eval_targets,
            100.0 * r.plan_success_rate,
            r.plan_collisions,
            g,
            seen,
            r.group.as_ref().map_or("-".into(), |g| g.collisions.to_string()),
            r.group.as_ref().map_or(f64::NAN, |g| 100.0 * g.deadline_miss_rate),
        );
    }
    for r in rows {
        if let Some(g) = r.group.as_ref().filter(|g| !g.reasons.is_empty()) {
            let why: Vec<String> = g
                .reasons
                .iter()
                .map(|(w, k)| format!("{k} × {w}"))
                .collect();
            s += &format!("{}: given up: {}\n", r.cell, why.join(", "));
        }
        for f in r.plan_failures.iter().take(3) {
            s += &format!("{}: planning: {f}\n", r.cell);
        }
    }
    s
}

/// The machine, for the benchmark's header: CPU model and cores.
pub fn machine() -> String {
    vm_bench::machine().to_string()
}
