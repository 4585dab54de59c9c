//! `visuomotor`: train, evaluate, draw and benchmark the visuo-motor maps.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use vm_config::Config;
use vm_mapfile::MapFile;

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
        /// Diagnostic: replace each neuron's θ and J by ground truth (keeps W
        /// and the redundancy choice), to see the representation limit.
        #[arg(long, hide = true)]
        oracle: Option<String>,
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
                    "trained {} targets ({} neurons per map) in {:.2} s learning + {:.2} s sampling; last-window error {:.3} px -> {}",
                    report.targets,
                    report.neurons,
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
        } => {
            let mut cfg = Config::load(&config)?;
            if let Some(l) = output_lambda {
                anyhow::ensure!(
                    l.is_finite() && l >= 0.0,
                    "--output-lambda must be a finite number >= 0, got {l}"
                );
                cfg.som.output.lambda = l;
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
            let (report, _) = visuomotor::eval::evaluate(&cfg, &file, n, seed)?;
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                println!("{}", serde_json::to_string_pretty(&report)?);
            }
        }
    }
    Ok(())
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
