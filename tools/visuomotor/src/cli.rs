//! The tool's command line: one `Args` struct per command.

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "visuomotor",
    version,
    about = "Learned, uncalibrated visuo-motor control (Han, Okada & Kondo 2005): train, evaluate and draw the self-organizing maps."
)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
    /// Take a map file trained on another cell (another arm, cameras,
    /// obstacles, workspace, maps or training): for learning experiments.
    /// Without it such a file is refused.
    #[arg(long, global = true)]
    pub allow_other_cell: bool,
}

/// The output rule of Eq. (2)-(3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum RuleArg {
    /// The paper's weighted sum (Eq. 2).
    Paper,
    /// The trapezoid rule.
    Trapezoid,
}

/// What an oracle evaluation replaces by ground truth.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Oracle {
    /// Each neuron's θ.
    Theta,
    /// Each neuron's J.
    Jac,
    /// Both.
    Both,
}

#[derive(Subcommand)]
pub enum Cmd {
    /// The main job: train the maps if the map file does not exist yet,
    /// evaluate them on the config's test targets and write the figures.
    Run(RunArgs),
    /// Train both maps on sampled targets and write a map file.
    Train(TrainArgs),
    /// Evaluate a map file on fresh random targets, with ground truth.
    Eval(EvalArgs),
    /// Draw figures like the paper's Fig. 3 and 4 (one PNG per camera): arm
    /// poses, targets (rings; grey where that camera cannot see them) and
    /// reached end-effector positions (crosses).
    Figure(FigureArgs),
    /// Benchmark training and one map lookup; prints JSON with medians,
    /// percentiles and ratios against baselines measured in the same run.
    Bench(BenchArgs),
    /// Plan a collision-free path in image space and drive the arm along it
    /// through the maps: a named scenario from the config, or --random N
    /// start/goal pairs (with a straight, unplanned baseline beside them).
    Plan(PlanArgs),
    /// Benchmark the potential solvers (paper's Gauss-Seidel, SOR, multigrid)
    /// on the camera-1 obstacle mask at 128, 256 and 512 px, to the same
    /// relative residual, plus one 512 × 512 solve and descent.
    BenchPlan(BenchPlanArgs),
    /// Benchmark the process group (supervisor run): end-to-end and per-hop
    /// latency and deadline misses of the full group against the bare hop
    /// chain (same topology, no work) in the same run, then the fastest
    /// period the group sustains.
    BenchGroup(BenchGroupArgs),
    /// The cell matrix: train, evaluate, plan random pairs and run the
    /// group's `random` scenario on each cell; one table (about 2 min a
    /// cell with the defaults).
    BenchCells(BenchCellsArgs),
}

/// `visuomotor bench-cells`.
#[derive(Args)]
pub struct BenchCellsArgs {
    /// The cells' configs [default: config/default.toml and every
    /// config/cells/*.toml].
    pub cells: Vec<PathBuf>,
    /// Training targets [default: each config's training.targets].
    #[arg(long, default_value_t = 0)]
    pub train_targets: usize,
    /// Test targets of the evaluation.
    #[arg(long, default_value_t = 10_000)]
    pub eval_targets: usize,
    /// Random start/goal pairs to plan.
    #[arg(long, default_value_t = 200)]
    pub pairs: usize,
    /// Length of the group's random run on each cell, s (0: none).
    #[arg(long, default_value_t = 60.0)]
    pub group_s: f64,
    /// Seed of everything.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Where the map files go.
    #[arg(long, default_value = "out/cells")]
    pub out: PathBuf,
    /// Write the rows as JSON here.
    #[arg(long, default_value = "out/bench-cells.json")]
    pub json: PathBuf,
}

/// `visuomotor run`.
#[derive(Args)]
pub struct RunArgs {
    /// Config file.
    #[arg(long, default_value = "config/default.toml")]
    pub config: PathBuf,
    /// Map file, trained first if missing.
    #[arg(long, default_value = "out/maps.vmmap")]
    pub maps: PathBuf,
    /// Seed of training and of the test targets.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory for the report and figures.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
}

/// `visuomotor train`.
#[derive(Args)]
pub struct TrainArgs {
    /// Config file.
    #[arg(long, default_value = "config/default.toml")]
    pub config: PathBuf,
    /// Seed of the training targets and of the learner.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of learning targets [default: training.targets of the config].
    #[arg(long)]
    pub targets: Option<usize>,
    /// Output map file.
    #[arg(long, default_value = "out/maps.vmmap")]
    pub out: PathBuf,
    /// Print a one-line JSON summary (with the learning curve) instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `visuomotor eval`.
#[derive(Args)]
pub struct EvalArgs {
    /// Config file.
    #[arg(long, default_value = "config/default.toml")]
    pub config: PathBuf,
    /// Map file from `visuomotor train`.
    #[arg(long, default_value = "out/maps.vmmap")]
    pub maps: PathBuf,
    /// Number of test targets [default: eval.targets of the config].
    #[arg(long)]
    pub targets: Option<usize>,
    /// Seed of the test targets.
    #[arg(long, default_value_t = 2)]
    pub seed: u64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Override λ of Eq. (2)-(3) used at output [default: som.output_lambda].
    #[arg(long)]
    pub output_lambda: Option<f64>,
    /// Override the output rule: paper (Eq. 2) or trapezoid [default: som.output_rule].
    #[arg(long)]
    pub output_rule: Option<RuleArg>,
    /// Override robust reweighting of the output: true or false [default: som.output_robust].
    #[arg(long)]
    pub output_robust: Option<bool>,
    /// Diagnostic: replace each neuron's θ and J by ground truth (keeps W
    /// and the redundancy choice), to see the representation limit.
    #[arg(long, hide = true)]
    pub oracle: Option<Oracle>,
    /// Diagnostic: write per-target results as CSV (x, y, z, map, error_px).
    #[arg(long, hide = true)]
    pub dump: Option<PathBuf>,
}

/// `visuomotor figure`.
#[derive(Args)]
pub struct FigureArgs {
    /// Config file.
    #[arg(long, default_value = "config/default.toml")]
    pub config: PathBuf,
    /// Map file from `visuomotor train`.
    #[arg(long, default_value = "out/maps.vmmap")]
    pub maps: PathBuf,
    /// Test targets drawn per figure.
    #[arg(long, default_value_t = 12)]
    pub targets: usize,
    /// Seed of the test targets.
    #[arg(long, default_value_t = 2)]
    pub seed: u64,
    /// Output directory.
    #[arg(long, default_value = "out/figures")]
    pub out: PathBuf,
}

/// `visuomotor bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// Config file.
    #[arg(long, default_value = "config/default.toml")]
    pub config: PathBuf,
    /// Training repetitions.
    #[arg(long, default_value_t = 5)]
    pub train_runs: usize,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// `visuomotor plan`.
#[derive(Args)]
pub struct PlanArgs {
    /// Config file.
    #[arg(long, default_value = "config/default.toml")]
    pub config: PathBuf,
    /// Map file from `visuomotor train`.
    #[arg(long, default_value = "out/maps.vmmap")]
    pub maps: PathBuf,
    /// Scenario name from the config's [[scenarios]].
    #[arg(long, conflicts_with = "random")]
    pub scenario: Option<String>,
    /// Instead of a scenario: this many random start/goal pairs.
    #[arg(long)]
    pub random: Option<usize>,
    /// Seed of the random pairs.
    #[arg(long, default_value_t = 3)]
    pub seed: u64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Write figures (one PNG per camera) into this directory: of the scenario, or with --random of each failed pair (the first ten).
    #[arg(long)]
    pub figures: Option<PathBuf>,
}

/// `visuomotor bench-plan`.
#[derive(Args)]
pub struct BenchPlanArgs {
    /// Config file.
    #[arg(long, default_value = "config/default.toml")]
    pub config: PathBuf,
    /// Time cap per Gauss-Seidel or SOR run, s.
    #[arg(long, default_value_t = 60.0)]
    pub cap_s: f64,
    /// Relative residual every solver is run to (checked where the path can go).
    #[arg(long, default_value_t = 3e-3)]
    pub tolerance: f64,
    /// Also write the 512 x 512 problem here, for tools/pyamg_reference.py.
    #[arg(long)]
    pub dump: Option<PathBuf>,
}

/// `visuomotor bench-group`.
#[derive(Args)]
pub struct BenchGroupArgs {
    /// Config file.
    #[arg(long, default_value = "config/default.toml")]
    pub config: PathBuf,
    /// The map file (the supervisor trains it if missing).
    #[arg(long, default_value = "out/maps.vmmap")]
    pub maps: PathBuf,
    /// Cycle period of the main comparison, µs.
    #[arg(long, default_value_t = 1000)]
    pub period_us: u64,
    /// How long the full group and the bare chain each run in the main
    /// comparison, s (split over the pairs of legs).
    #[arg(long, default_value_t = 60.0)]
    pub duration_s: f64,
    /// Pairs of legs the main comparison alternates (group then bare, bare
    /// then group, ...): the host's speed drifts within minutes, and the
    /// ratios are the median of the pairs'.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..=100))]
    pub pairs: u64,
    /// Periods to try for the highest sustained rate, µs.
    #[arg(long, value_delimiter = ',', default_value = "800,600,500,400,300")]
    pub sweep_us: Vec<u64>,
    /// Length of each sweep run, s.
    #[arg(long, default_value_t = 5.0)]
    pub sweep_s: f64,
    /// The CPU the members' cycles share: auto, off or a CPU number
    /// (default: the config's group.cycle_cpu).
    #[arg(long)]
    pub cycle_cpu: Option<String>,
    /// Idle CPUs poll during the runs: true or false (default: the
    /// config's group.idle_poll).
    #[arg(long)]
    pub idle_poll: Option<bool>,
    /// The cameras render the next pose while the cycle idles: true or
    /// false (default: the config's group.render_ahead).
    #[arg(long)]
    pub render_ahead: Option<bool>,
    /// Also write the JSON here.
    #[arg(long, default_value = "out/bench-group.json")]
    pub out: PathBuf,
}
