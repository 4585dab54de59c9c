//! `visuomotor`: train, evaluate, draw and benchmark the visuo-motor maps.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use vm_mapfile::MapFile;
use vm_sim::Config;

#[derive(Parser)]
#[command(
    name = "visuomotor",
    version,
    about = "Learned, uncalibrated visuo-motor control (Han, Okada & Kondo 2005): train, evaluate and draw the self-organizing maps."
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// The main job: train the maps if the map file does not exist yet,
    /// evaluate them on the config's test targets and write the figures.
    Run {
        /// Config file.
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// Map file, trained first if missing.
        #[arg(long, default_value = "out/maps.vmmap")]
        maps: PathBuf,
        /// Seed of training and of the test targets.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output directory for the report and figures.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Train both maps on sampled targets and write a map file.
    Train {
        /// Config file.
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// Seed of the training targets and of the learner.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Number of learning targets [default: training.targets of the config].
        #[arg(long)]
        targets: Option<usize>,
        /// Output map file.
        #[arg(long, default_value = "out/maps.vmmap")]
        out: PathBuf,
        /// Print a one-line JSON summary (with the learning curve) instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Evaluate a map file on fresh random targets, with ground truth.
    Eval {
        /// Config file.
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// Map file from `visuomotor train`.
        #[arg(long, default_value = "out/maps.vmmap")]
        maps: PathBuf,
        /// Number of test targets [default: eval.targets of the config].
        #[arg(long)]
        targets: Option<usize>,
        /// Seed of the test targets.
        #[arg(long, default_value_t = 2)]
        seed: u64,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
        /// Override λ of Eq. (2)-(3) used at output [default: som.output_lambda].
        #[arg(long)]
        output_lambda: Option<f64>,
        /// Override the output rule: paper (Eq. 2) or trapezoid [default: som.output_rule].
        #[arg(long)]
        output_rule: Option<String>,
        /// Override robust reweighting of the output: true or false [default: som.output_robust].
        #[arg(long)]
        output_robust: Option<bool>,
        /// Diagnostic: replace each neuron's θ and J by ground truth (keeps W
        /// and the redundancy choice), to see the representation limit.
        #[arg(long, hide = true)]
        oracle: Option<String>,
        /// Diagnostic: write per-target results as CSV (x, y, z, map, error_px).
        #[arg(long, hide = true)]
        dump: Option<PathBuf>,
    },
    /// Draw figures like the paper's Fig. 3 and 4 (one PNG per camera): arm
    /// poses, targets (rings; grey where that camera cannot see them) and
    /// reached end-effector positions (crosses).
    Figure {
        /// Config file.
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// Map file from `visuomotor train`.
        #[arg(long, default_value = "out/maps.vmmap")]
        maps: PathBuf,
        /// Test targets drawn per figure.
        #[arg(long, default_value_t = 12)]
        targets: usize,
        /// Seed of the test targets.
        #[arg(long, default_value_t = 2)]
        seed: u64,
        /// Output directory.
        #[arg(long, default_value = "out/figures")]
        out: PathBuf,
    },
    /// Benchmark training and one map lookup; prints JSON with medians,
    /// percentiles and ratios against baselines measured in the same run.
    Bench {
        /// Config file.
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// Training repetitions.
        #[arg(long, default_value_t = 5)]
        train_runs: usize,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Plan a collision-free path in image space and drive the arm along it
    /// through the maps: a named scenario from the config, or --random N
    /// start/goal pairs (with a straight, unplanned baseline beside them).
    Plan {
        /// Config file.
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// Map file from `visuomotor train`.
        #[arg(long, default_value = "out/maps.vmmap")]
        maps: PathBuf,
        /// Scenario name from the config's [[scenarios]].
        #[arg(long, conflicts_with = "random")]
        scenario: Option<String>,
        /// Instead of a scenario: this many random start/goal pairs.
        #[arg(long)]
        random: Option<usize>,
        /// Seed of the random pairs.
        #[arg(long, default_value_t = 3)]
        seed: u64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Write figures (one PNG per camera) into this directory.
        #[arg(long)]
        figures: Option<PathBuf>,
    },
    /// Benchmark the potential solvers (paper's Gauss-Seidel, SOR, multigrid)
    /// on the camera-1 obstacle mask at 128, 256 and 512 px, to the same
    /// relative residual, plus one 512 × 512 solve and descent.
    BenchPlan {
        /// Config file.
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// Time cap per Gauss-Seidel or SOR run, s.
        #[arg(long, default_value_t = 60.0)]
        cap_s: f64,
        /// Relative residual every solver is run to (checked where the path can go).
        #[arg(long, default_value_t = 3e-3)]
        tolerance: f64,
        /// Also write the 512 x 512 problem here, for tools/pyamg_reference.py.
        #[arg(long)]
        dump: Option<PathBuf>,
    },
    /// Benchmark the process group (supervisor run): end-to-end and per-hop
    /// latency and deadline misses of the full group against the bare hop
    /// chain (same topology, no work) in the same run, then the fastest
    /// period the group sustains.
    BenchGroup {
        /// Config file.
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// The map file (the supervisor trains it if missing).
        #[arg(long, default_value = "out/maps.vmmap")]
        maps: PathBuf,
        /// Cycle period of the main comparison, µs.
        #[arg(long, default_value_t = 1000)]
        period_us: u64,
        /// Length of each of the two main runs, s.
        #[arg(long, default_value_t = 60.0)]
        duration_s: f64,
        /// Periods to try for the highest sustained rate, µs.
        #[arg(long, value_delimiter = ',', default_value = "800,600,500,400,300")]
        sweep_us: Vec<u64>,
        /// Length of each sweep run, s.
        #[arg(long, default_value_t = 5.0)]
        sweep_s: f64,
        /// Also write the JSON here.
        #[arg(long, default_value = "out/bench-group.json")]
        out: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("visuomotor: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.cmd {
        Cmd::Run {
            config,
            maps,
            seed,
            out,
        } => {
            let cfg = Config::load(&config)?;
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            if !maps.exists() {
                eprintln!(
                    "no map file at {}: training {} targets (seed {seed})",
                    maps.display(),
                    cfg.training.targets
                );
                let bar = progress_bar(cfg.training.targets as u64, false);
                let (file, report) =
                    visuomotor::train::train(&cfg, seed, cfg.training.targets, 30, |d| {
                        bar.set_position(d as u64)
                    })?;
                bar.finish_and_clear();
                if let Some(dir) = maps.parent().filter(|p| !p.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir)
                        .with_context(|| format!("creating {}", dir.display()))?;
                }
                file.save(&maps)
                    .with_context(|| format!("writing {}", maps.display()))?;
                let train_path = out.join("train.json");
                std::fs::write(&train_path, serde_json::to_string_pretty(&report)?)
                    .with_context(|| format!("writing {}", train_path.display()))?;
                println!(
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
            let figs =
                visuomotor::figure::draw_fig3_fig4(&cell, &results, &out.join("figures"), 12)?;
            println!(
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
            println!(
                "wrote {} and {} figures in {}",
                eval_path.display(),
                figs.len(),
                out.join("figures").display()
            );
        }
        Cmd::Train {
            config,
            seed,
            targets,
            out,
            json,
        } => {
            let cfg = Config::load(&config)?;
            let n = targets.unwrap_or(cfg.training.targets);
            anyhow::ensure!(n >= 1, "--targets must be at least 1");
            let bar = progress_bar(n as u64, json);
            let (file, report) =
                visuomotor::train::train(&cfg, seed, n, 30, |done| bar.set_position(done as u64))?;
            bar.finish_and_clear();
            if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
            }
            file.save(&out)
                .with_context(|| format!("writing {}", out.display()))?;
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                let last = report.curve.last();
                println!(
                    "trained {} targets ({} neurons per map) in {:.2} s wall (learning {:.2} s, sampling {:.2} s overlapped); last-window error {:.3} px -> {}",
                    report.targets,
                    report.neurons,
                    report.wall_s,
                    report.learning_s,
                    report.sampling_s,
                    last.map_or(f64::NAN, |c| c.mean_error_px),
                    out.display()
                );
            }
        }
        Cmd::Eval {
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
        } => {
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
            match output_rule.as_deref() {
                None => {}
                Some("paper") => cfg.som.output.rule = vm_som::OutputRule::Paper,
                Some("trapezoid") => cfg.som.output.rule = vm_som::OutputRule::Trapezoid,
                Some(other) => {
                    anyhow::bail!("--output-rule must be paper or trapezoid, got {other:?}")
                }
            }
            let mut file = MapFile::load(&maps)?;
            check_maps_match(&cfg, &file)?;
            if let Some(which) = oracle.as_deref() {
                let (t, j) = match which {
                    "theta" => (true, false),
                    "jac" => (false, true),
                    _ => (true, true),
                };
                file = visuomotor::eval::oracle_maps(&cfg, &file, t, j)?;
            }
            let n = targets.unwrap_or(cfg.eval.targets);
            anyhow::ensure!(n >= 1, "--targets must be at least 1");
            let (report, results) = visuomotor::eval::evaluate(&cfg, &file, n, seed)?;
            if let Some(path) = dump {
                let mut csv = String::from(
                    "x_m,y_m,z_m,map,both,error_px,clamped,clearance_m,links_m,theta_deg\n",
                );
                let cell = visuomotor::setup::build_cell(&cfg);
                for r in &results {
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
                    let links: Vec<String> =
                        links[..nj].iter().map(|d| format!("{d:.4}")).collect();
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
                std::fs::write(&path, csv)
                    .with_context(|| format!("writing {}", path.display()))?;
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
                        let deg: Vec<String> =
                            t.iter().map(|x| format!("{:.1}", x.to_degrees())).collect();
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
                std::fs::write(&npath, ncsv)
                    .with_context(|| format!("writing {}", npath.display()))?;
            }
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                println!("{}", serde_json::to_string_pretty(&report)?);
            }
        }
        Cmd::Figure {
            config,
            maps,
            targets,
            seed,
            out,
        } => {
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
                println!("{}", p.display());
            }
        }
        Cmd::Plan {
            config,
            maps,
            scenario,
            random,
            seed,
            json,
            figures,
        } => {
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
                            let names: Vec<&str> =
                                cfg.scenarios.iter().map(|s| s.name.as_str()).collect();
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
                        for p in
                            visuomotor::figure::draw_plan(&cell, &trace, sc.goal_m, &dir, &sc.name)?
                        {
                            eprintln!("wrote {}", p.display());
                        }
                    }
                    if json {
                        println!("{}", serde_json::to_string(&report)?);
                    } else {
                        println!("{}", serde_json::to_string_pretty(&report)?);
                    }
                }
                (None, Some(n)) => {
                    anyhow::ensure!(
                        (1..=100_000).contains(&n),
                        "--random must be in 1..=100000, got {n}"
                    );
                    let report = visuomotor::plan::run_random(&cfg, &file, n, seed)?;
                    if json {
                        println!("{}", serde_json::to_string(&report)?);
                    } else {
                        println!("{}", serde_json::to_string_pretty(&report)?);
                    }
                }
                _ => anyhow::bail!("give --scenario NAME or --random N"),
            }
        }
        Cmd::BenchPlan {
            config,
            cap_s,
            tolerance,
            dump,
        } => {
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
            println!("{}", serde_json::to_string_pretty(&report)?);
        }
        Cmd::BenchGroup {
            config,
            maps,
            period_us,
            duration_s,
            sweep_us,
            sweep_s,
            out,
        } => {
            anyhow::ensure!(
                duration_s > 0.0 && sweep_s > 0.0,
                "--duration-s and --sweep-s must be positive"
            );
            let report = visuomotor::group_bench::run(
                &config, &maps, period_us, duration_s, &sweep_us, sweep_s,
            )?;
            if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)?;
            }
            std::fs::write(&out, serde_json::to_string_pretty(&report)?)
                .with_context(|| format!("writing {}", out.display()))?;
            print!("{}", visuomotor::group_bench::table(&report));
            println!("JSON: {}", out.display());
        }
        Cmd::Bench {
            config,
            train_runs,
            seed,
        } => {
            let cfg = Config::load(&config)?;
            anyhow::ensure!(
                (1..=100).contains(&train_runs),
                "--train-runs must be in 1..=100, got {train_runs}"
            );
            let report = visuomotor::bench::run(&cfg, train_runs, seed)?;
            println!("{}", serde_json::to_string_pretty(&report)?);
        }
    }
    Ok(())
}

fn visuomotor_err(pa: [f64; 2], pb: [f64; 2], w: &vm_som::InVec) -> f64 {
    0.5 * (((pa[0] - w[0]).powi(2) + (pa[1] - w[1]).powi(2)).sqrt()
        + ((pb[0] - w[2]).powi(2) + (pb[1] - w[3]).powi(2)).sqrt())
}

/// The map file must fit the config: same joint count and camera pairs.
fn check_maps_match(cfg: &Config, file: &MapFile) -> anyhow::Result<()> {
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

fn progress_bar(len: u64, quiet: bool) -> indicatif::ProgressBar {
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
