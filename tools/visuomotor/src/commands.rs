//! One function per command of the tool.

use crate::cli::*;
use anyhow::Context;
use vm_mapfile::MapFile;
use vm_sim::Config;

/// `visuomotor run`.
pub fn main_job(a: RunArgs) -> anyhow::Result<()> {
    let RunArgs {
        config,
        maps,
        seed,
        out,
    } = a;
    let cfg = Config::load(&config)?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let stale = maps.exists()
        && match MapFile::load(&maps) {
            Ok(f) => f
                .other_cell(&cfg.cell)
                .inspect(|why| vm_node::errln!("map file {} {why}: retraining", maps.display())),
            Err(e @ vm_mapfile::MapFileError::Version { .. }) => {
                vm_node::errln!("map file {}: {e}: retraining", maps.display());
                Some(String::new())
            }
            Err(_) => None, // reported below, by the load that counts
        }
        .is_some()
        && !ALLOW_OTHER_CELL.load(std::sync::atomic::Ordering::Relaxed);
    if !maps.exists() || stale {
        vm_node::errln!(
            "no map file at {}: training {} targets (seed {seed})",
            maps.display(),
            cfg.training.targets
        );
        let bar = progress_bar(cfg.training.targets as u64, false);
        let (file, report) = visuomotor::train::train(&cfg, seed, cfg.training.targets, 30, |d| {
            bar.set_position(d as u64)
        })?;
        bar.finish_and_clear();
        if let Some(dir) = maps.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        file.save(&maps)
            .with_context(|| format!("writing {}", maps.display()))?;
        let train_path = out.join("train.json");
        std::fs::write(&train_path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", train_path.display()))?;
        vm_node::outln!(
            "trained in {:.2} s wall (learning {:.2} s, sampling {:.2} s on a second thread) -> {}",
            report.wall_s,
            report.learning_s,
            report.sampling_s,
            maps.display()
        );
    }
    let file = MapFile::load(&maps)?;
    check_maps_match(&cfg, &file)?;
    let (report, results) =
        visuomotor::eval::evaluate(&cfg, &file, cfg.eval.targets, seed.wrapping_add(1))?;
    let eval_path = out.join("eval.json");
    std::fs::write(&eval_path, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", eval_path.display()))?;
    let cell = visuomotor::setup::build_cell(&cfg);
    let figs = visuomotor::figure::draw_fig3_fig4(&cell, &results, &out.join("figures"), 12)?;
    vm_node::outln!(
        "eval on {} targets: mean error {:.3} px (median {:.3}, p95 {:.3}), after one feedback step {:.4} px; \
         {} colliding poses, min clearance {:.1} mm; maps agree to {:.2} deg (median); workspace spans {:.0} px",
        report.targets,
        report.mean_error_px,
        report.median_error_px,
        report.p95_error_px,
        report.mean_error_px_feedback,
        report.colliding_poses,
        report.min_clearance_m * 1e3,
        report.map_agreement_median_deg,
        report.workspace_extent_px
    );
    vm_node::outln!(
        "wrote {} and {} figures in {}",
        eval_path.display(),
        figs.len(),
        out.join("figures").display()
    );
    Ok(())
}

/// `visuomotor train`.
pub fn train(a: TrainArgs) -> anyhow::Result<()> {
    let TrainArgs {
        config,
        seed,
        targets,
        out,
        json,
    } = a;
    let cfg = Config::load(&config)?;
    let n = targets.unwrap_or(cfg.training.targets);
    anyhow::ensure!(n >= 1, "--targets must be at least 1");
    // Before the training, not after it.
    vm_node::writable::check_writable_file(&out).map_err(|e| anyhow::anyhow!("--out {e}"))?;
    let bar = progress_bar(n as u64, json);
    let (file, report) =
        visuomotor::train::train(&cfg, seed, n, 30, |done| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    file.save(&out)
        .with_context(|| format!("writing {}", out.display()))?;
    if json {
        vm_node::outln!("{}", serde_json::to_string(&report)?);
    } else {
        let last = report.curve.last();
        vm_node::outln!(
            "trained {} targets ({} neurons per map) in {:.2} s wall (learning {:.2} s, sampling {:.2} s overlapped); last-window error {:.3} px; {} of {} commanded poses collided ({:.1} per 1,000 targets) -> {}",
            report.targets,
            report.neurons,
            report.wall_s,
            report.learning_s,
            report.sampling_s,
            last.map_or(f64::NAN, |c| c.mean_error_px),
            report.colliding_moves,
            report.moves,
            report.colliding_moves_per_1000_targets,
            out.display()
        );
    }
    Ok(())
}

/// `visuomotor eval`.
pub fn eval(a: EvalArgs) -> anyhow::Result<()> {
    let EvalArgs {
        config,
        maps,
        targets,
        seed,
        json,
        output_lambda,
        output_rule,
        oracle,
        dump,
        output_robust,
    } = a;
    let mut cfg = Config::load(&config)?;
    if let Some(l) = output_lambda {
        anyhow::ensure!(
            l.is_finite() && l >= 0.0,
            "--output-lambda must be a finite number >= 0, got {l}"
        );
        cfg.som.output.lambda = l;
    }
    if let Some(r) = output_robust {
        cfg.som.output.robust = r;
    }
    match output_rule {
        None => {}
        Some(RuleArg::Paper) => cfg.som.output.rule = vm_som::OutputRule::Paper,
        Some(RuleArg::Trapezoid) => cfg.som.output.rule = vm_som::OutputRule::Trapezoid,
    }
    let mut file = MapFile::load(&maps)?;
    check_maps_match(&cfg, &file)?;
    if let Some(which) = oracle {
        let (t, j) = match which {
            Oracle::Theta => (true, false),
            Oracle::Jac => (false, true),
            Oracle::Both => (true, true),
        };
        file = visuomotor::eval::oracle_maps(&cfg, &file, t, j)?;
    }
    let n = targets.unwrap_or(cfg.eval.targets);
    anyhow::ensure!(n >= 1, "--targets must be at least 1");
    let (report, results) = visuomotor::eval::evaluate(&cfg, &file, n, seed)?;
    if let Some(path) = dump {
        write_dump(&cfg, &file, &results, &path)?;
    }
    if json {
        vm_node::outln!("{}", serde_json::to_string(&report)?);
    } else {
        vm_node::outln!("{}", serde_json::to_string_pretty(&report)?);
    }
    Ok(())
}

/// `visuomotor figure`.
pub fn figure(a: FigureArgs) -> anyhow::Result<()> {
    let FigureArgs {
        config,
        maps,
        targets,
        seed,
        out,
    } = a;
    let cfg = Config::load(&config)?;
    let file = MapFile::load(&maps)?;
    check_maps_match(&cfg, &file)?;
    anyhow::ensure!(
        (1..=1000).contains(&targets),
        "--targets must be in 1..=1000, got {targets}"
    );
    // Draw enough test targets that both kinds are present.
    let (_, results) = visuomotor::eval::evaluate(&cfg, &file, targets * 20, seed)?;
    let cell = visuomotor::setup::build_cell(&cfg);
    for p in visuomotor::figure::draw_fig3_fig4(&cell, &results, &out, targets)? {
        vm_node::outln!("{}", p.display());
    }
    Ok(())
}

/// `visuomotor plan`.
pub fn plan(a: PlanArgs) -> anyhow::Result<()> {
    let PlanArgs {
        config,
        maps,
        scenario,
        random,
        seed,
        json,
        figures,
    } = a;
    let cfg = Config::load(&config)?;
    let file = MapFile::load(&maps)?;
    check_maps_match(&cfg, &file)?;
    match (scenario, random) {
        (Some(name), None) => {
            let sc = cfg
                .scenarios
                .iter()
                .find(|s| s.name == name)
                .ok_or_else(|| {
                    let names: Vec<&str> = cfg.scenarios.iter().map(|s| s.name.as_str()).collect();
                    anyhow::anyhow!(
                        "no scenario named {name:?} in {}; it has: {}",
                        config.display(),
                        names.join(", ")
                    )
                })?;
            let (report, trace) = visuomotor::plan::run_motion(
                &cfg,
                &file,
                &sc.name,
                sc.start_m,
                sc.goal_m,
                sc.plan_camera,
            );
            if let Some(dir) = figures {
                let cell = visuomotor::setup::build_cell(&cfg);
                for p in visuomotor::figure::draw_plan(&cell, &trace, sc.goal_m, &dir, &sc.name)? {
                    vm_node::errln!("wrote {}", p.display());
                }
            }
            if json {
                vm_node::outln!("{}", serde_json::to_string(&report)?);
            } else {
                vm_node::outln!("{}", serde_json::to_string_pretty(&report)?);
            }
        }
        (None, Some(n)) => {
            anyhow::ensure!(
                (1..=100_000).contains(&n),
                "--random must be in 1..=100000, got {n}"
            );
            let (report, failed) = visuomotor::plan::run_random(&cfg, &file, n, seed)?;
            if let Some(dir) = figures {
                // The failed pairs are the ones worth looking at.
                let cell = visuomotor::setup::build_cell(&cfg);
                for f in &failed {
                    let name = format!("random-{}", f.index);
                    for p in visuomotor::figure::draw_plan(&cell, &f.trace, f.goal_m, &dir, &name)?
                    {
                        vm_node::errln!("wrote {}", p.display());
                    }
                }
                if failed.is_empty() {
                    vm_node::errln!("no pair failed: no figures to write");
                }
            }
            if json {
                vm_node::outln!("{}", serde_json::to_string(&report)?);
            } else {
                vm_node::outln!("{}", serde_json::to_string_pretty(&report)?);
            }
        }
        _ => anyhow::bail!("give --scenario NAME or --random N"),
    }
    Ok(())
}

/// `visuomotor bench-plan`.
pub fn bench_plan(a: BenchPlanArgs) -> anyhow::Result<()> {
    let BenchPlanArgs {
        config,
        cap_s,
        tolerance,
        dump,
    } = a;
    anyhow::ensure!(
        tolerance > 0.0 && tolerance < 1.0,
        "--tolerance must be in (0, 1), got {tolerance}"
    );
    let cfg = Config::load(&config)?;
    anyhow::ensure!(
        cap_s > 0.0 && cap_s.is_finite(),
        "--cap-s must be a positive number of seconds, got {cap_s}"
    );
    let cell = visuomotor::setup::build_cell(&cfg);
    // The paper's Fig. 5 start and goal in camera 1.
    let report = visuomotor::plan::bench(
        &cell,
        [300.0, 100.0],
        [450.0, 20.0],
        6.0,
        cap_s,
        tolerance,
        dump.as_deref(),
    )?;
    vm_node::outln!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}

/// `visuomotor bench-group`.
pub fn bench_group(a: BenchGroupArgs) -> anyhow::Result<()> {
    let BenchGroupArgs {
        config,
        maps,
        period_us,
        duration_s,
        pairs,
        sweep_us,
        sweep_s,
        cycle_cpu,
        idle_poll,
        render_ahead,
        out,
    } = a;
    anyhow::ensure!(
        duration_s > 0.0 && sweep_s > 0.0,
        "--duration-s and --sweep-s must be positive"
    );
    let report = visuomotor::group_bench::run(
        &config,
        &maps,
        &visuomotor::group_bench::HostOptions {
            cycle_cpu,
            idle_poll,
            render_ahead,
        },
        period_us,
        duration_s,
        pairs as usize,
        &sweep_us,
        sweep_s,
    )?;
    if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&out, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", out.display()))?;
    vm_node::outln!("{}", visuomotor::group_bench::table(&report).trim_end());
    vm_node::outln!("JSON: {}", out.display());
    Ok(())
}

/// `visuomotor bench-cells`.
pub fn bench_cells(a: BenchCellsArgs) -> anyhow::Result<()> {
    let mut cells = a.cells;
    if cells.is_empty() {
        cells.push("config/default.toml".into());
        let mut more: Vec<_> = std::fs::read_dir("config/cells")
            .context("reading config/cells (run from the repository root, or name the cells)")?
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        more.sort();
        cells.extend(more);
    }
    anyhow::ensure!(
        a.eval_targets > 0 && a.pairs > 0 && a.group_s >= 0.0 && a.group_s.is_finite(),
        "--eval-targets and --pairs must be positive, --group-s at least 0"
    );
    let supervisor = if a.group_s > 0.0 {
        visuomotor::group_bench::supervisor_bin()?
    } else {
        std::path::PathBuf::new() // no group run
    };
    let b = visuomotor::cells::CellBench {
        train_targets: a.train_targets,
        eval_targets: a.eval_targets,
        pairs: a.pairs,
        group_s: a.group_s,
        seed: a.seed,
        out: a.out,
        supervisor,
        supervisor_args: vec![
            "--ipc-prefix".into(),
            format!("vmcells{}_", std::process::id()),
        ],
    };
    vm_node::outln!("machine: {}", visuomotor::cells::machine());
    let mut rows = Vec::new();
    for (i, c) in cells.iter().enumerate() {
        vm_node::errln!("cell {} of {}: {}", i + 1, cells.len(), c.display());
        let row = visuomotor::cells::bench_cell(c, &b)
            .with_context(|| format!("cell {}", c.display()))?;
        rows.push(row);
    }
    vm_node::outln!("{}", visuomotor::cells::table(&rows).trim_end());
    if let Some(dir) = a.json.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&a.json, serde_json::to_string_pretty(&rows)?)
        .with_context(|| format!("writing {}", a.json.display()))?;
    vm_node::outln!("JSON: {}", a.json.display());
    Ok(())
}

/// `visuomotor bench`.
pub fn bench(a: BenchArgs) -> anyhow::Result<()> {
    let BenchArgs {
        config,
        train_runs,
        seed,
    } = a;
    let cfg = Config::load(&config)?;
    anyhow::ensure!(
        (1..=100).contains(&train_runs),
        "--train-runs must be in 1..=100, got {train_runs}"
    );
    let report = visuomotor::bench::run(&cfg, train_runs, seed)?;
    vm_node::outln!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}

/// `--dump`: per-target results and per-neuron state as CSV, for
/// diagnosis.
fn write_dump(
    cfg: &Config,
    file: &MapFile,
    results: &[visuomotor::eval::TargetResult],
    path: &std::path::Path,
) -> anyhow::Result<()> {
    let mut csv =
        String::from("x_m,y_m,z_m,map,both,error_px,clamped,clearance_m,links_m,theta_deg\n");
    let cell = visuomotor::setup::build_cell(cfg);
    for r in results {
        let p = r.target.position_m;
        let nj = cfg.arm.joints.len();
        let mut t = r.theta.as_slice()[..nj].to_vec();
        let clamped = cell.arm().clamp_to_limits(&mut t);
        let deg: Vec<String> = r.theta.as_slice()[..nj]
            .iter()
            .map(|x| format!("{:.1}", x.to_degrees()))
            .collect();
        let mut links = [0.0; vm_cell::MAX_JOINTS];
        cell.link_clearances(&t, &mut links);
        let links: Vec<String> = links[..nj].iter().map(|d| format!("{d:.4}")).collect();
        csv += &format!(
            "{},{},{},{},{},{},{},{},{},{}
",
            p.x,
            p.y,
            p.z,
            r.map + 1,
            r.both,
            r.error_px,
            clamped,
            cell.min_clearance_m(&t),
            links.join(" "),
            deg.join(" ")
        );
    }
    std::fs::write(path, csv).with_context(|| format!("writing {}", path.display()))?;
    let mut ncsv = String::from(
        "map,w0,w1,w2,w3,self_error_px,manipulability,xi_norm,clearance_m,theta_deg\n",
    );
    for (m, map) in file.maps.iter().enumerate() {
        let [a, b] = map.cameras();
        for (i, nr) in map.neurons().iter().enumerate() {
            let nj = cfg.arm.joints.len();
            let t = &nr.theta.as_slice()[..nj];
            let pr = cell.true_projection(cell.arm().end_effector(t));
            let err = match (pr[a], pr[b]) {
                (Some(pa), Some(pb)) => visuomotor_err(pa, pb, &nr.w),
                _ => f64::INFINITY,
            };
            let deg: Vec<String> = t.iter().map(|x| format!("{:.1}", x.to_degrees())).collect();
            let xi = nr.xi_m * cfg.som.learn.alpha_m + nr.xi_o * cfg.som.learn.alpha_o;
            ncsv += &format!(
                "{},{},{},{},{},{},{},{},{},{}
",
                m + 1,
                nr.w[0],
                nr.w[1],
                nr.w[2],
                nr.w[3],
                err,
                map.manipulability(i),
                xi.norm(),
                cell.min_clearance_m(t),
                deg.join(" ")
            );
        }
    }
    let npath = path.with_extension("neurons.csv");
    std::fs::write(&npath, ncsv).with_context(|| format!("writing {}", npath.display()))?;
    Ok(())
}

fn visuomotor_err(pa: [f64; 2], pb: [f64; 2], w: &vm_som::InVec) -> f64 {
    0.5 * (((pa[0] - w[0]).powi(2) + (pa[1] - w[1]).powi(2)).sqrt()
        + ((pb[0] - w[2]).powi(2) + (pb[1] - w[3]).powi(2)).sqrt())
}

/// The map file must fit the config: same joint count and camera pairs.
/// `--allow-other-cell`, for [`check_maps_match`].
pub static ALLOW_OTHER_CELL: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

pub fn check_maps_match(cfg: &Config, file: &MapFile) -> anyhow::Result<()> {
    if !ALLOW_OTHER_CELL.load(std::sync::atomic::Ordering::Relaxed) {
        if let Some(why) = file.other_cell(&cfg.cell) {
            anyhow::bail!("the map file {why}");
        }
    }
    let nj = cfg.arm.joints.len();
    anyhow::ensure!(
        file.maps[0].n_joints() == nj,
        "map file is for {} joints but the config's arm has {nj}",
        file.maps[0].n_joints()
    );
    for m in 0..2 {
        anyhow::ensure!(
            file.maps[m].cameras() == cfg.som.map_cameras[m],
            "map {} reads cameras {:?} but the config says {:?}",
            m + 1,
            file.maps[m].cameras(),
            cfg.som.map_cameras[m]
        );
    }
    Ok(())
}

pub fn progress_bar(len: u64, quiet: bool) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg:>10} [{bar:40}] {pos}/{len} targets ({eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_message("learning");
    bar
}
