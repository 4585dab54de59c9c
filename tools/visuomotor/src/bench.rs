//! `visuomotor bench`: training time and map-lookup time, each beside a
//! baseline measured in the same run, reported as medians and percentiles.

use crate::setup::build_cell;
use crate::streams;
use crate::train::{learn, sample_targets};
use serde::Serialize;
use std::hint::black_box;
use std::time::Instant;
use vm_sim::Config;
use vm_som::{InVec, OutputParams, OutputRule, Ranking};

/// Summary statistics of repeated timings.
#[derive(Clone, Debug, Serialize)]
pub struct Stats {
    /// Samples.
    pub n: usize,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl Stats {
    /// Statistics of the samples `v` (not empty).
    pub(crate) fn of(mut v: Vec<f64>) -> Self {
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        Self {
            n: v.len(),
            p50: q(0.5),
            p90: q(0.9),
            p99: q(0.99),
            max: *v.last().expect("non-empty"),
        }
    }
}

/// The machine a benchmark ran on, and its floors for one frame: printed
/// in every benchmark's JSON, since machines of one kind differ 2–5×.
#[derive(Clone, Debug, Serialize)]
pub struct MachineInfo {
    /// CPU model, from `/proc/cpuinfo`.
    pub cpu_model: String,
    /// Cores this process may use.
    pub cores: usize,
    /// Whether shared memory, where the frames are, gets the kernel's
    /// transparent huge pages (`vm_bench::Machine::shmem_huge_pages`).
    pub shmem_huge_pages: String,
    /// memset of one 512×512 frame, µs (p50).
    pub memset_frame_us: f64,
    /// memcpy of one frame, µs (p50).
    pub memcpy_frame_us: f64,
    /// An SSE2 scan of one frame for bytes with the top bit set, µs (p50).
    pub scan_frame_us: f64,
    /// An empty iceoryx2 event round trip between two threads on one CPU,
    /// µs (p50): the floor of a hop between members sharing the cycle CPU,
    /// whose one-way hop is about half of it.
    pub event_round_trip_one_cpu_us: Option<f64>,
    /// The same between two threads on two CPUs (none on one core).
    pub event_round_trip_two_cpus_us: Option<f64>,
}

impl MachineInfo {
    /// This machine, its floors measured now (about 30 ms).
    pub fn measure() -> Self {
        let m = vm_bench::machine();
        let f = vm_bench::FrameFloors::measure(2000);
        Self {
            cpu_model: m.cpu_model,
            cores: m.cores,
            shmem_huge_pages: m.shmem_huge_pages,
            memset_frame_us: f.memset_us,
            memcpy_frame_us: f.memcpy_us,
            scan_frame_us: f.scan_us,
            event_round_trip_one_cpu_us: event_round_trip(2000, Some((0, 0))),
            event_round_trip_two_cpus_us: match m.cores {
                0 | 1 => None,
                _ => event_round_trip(2000, Some((0, 1))),
            },
        }
    }

    /// The floors, one line.
    pub fn line(&self) -> String {
        let us = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1} µs"));
        format!(
            "floor per frame (p50): memset {:.2} µs, memcpy {:.2} µs, SIMD scan {:.2} µs; \
             empty event round trip (p50): one CPU {}, two CPUs {}",
            self.memset_frame_us,
            self.memcpy_frame_us,
            self.scan_frame_us,
            us(self.event_round_trip_one_cpu_us),
            us(self.event_round_trip_two_cpus_us),
        )
    }
}

/// The p50 of `n` empty iceoryx2 event round trips between two threads
/// (pinned to CPUs `cpus`, if given; the calling thread is not moved),
/// each waiting as the members do (`vm_ipc::wait_event_until`), on a
/// private prefix and root that are removed after. `None` if the events
/// could not be made or a CPU not used.
pub fn event_round_trip(n: usize, cpus: Option<(usize, usize)>) -> Option<f64> {
    use std::sync::mpsc;
    let id = format!("vmev{}_{}", std::process::id(), cpus.map_or(9, |c| c.1));
    let root = std::env::temp_dir().join(&id);
    std::fs::create_dir_all(&root).ok()?;
    let config = vm_ipc::run_config(&id, root.to_str()).ok()?;
    let (ready_tx, ready_rx) = mpsc::channel();
    let c2 = config.clone();
    let config2 = config.clone();
    let pong = std::thread::spawn(move || -> Option<()> {
        if let Some((_, b)) = cpus {
            vm_ipc::pin_to(&[b]).ok()?;
        }
        let ipc = vm_ipc::Ipc::with_config("pong", &c2).ok()?;
        let ping = ipc.listener("bench/event/ping").ok()?;
        let back = ipc.notifier("bench/event/pong").ok()?;
        let _ = ready_tx.send(());
        for _ in 0..n + n / 10 {
            if !vm_ipc::wait_event_until(&ping, vm_ipc::now_ns() + 1_000_000_000) {
                return None;
            }
            back.notify().ok()?;
        }
        Some(())
    });
    let ping = move || -> Option<Vec<f64>> {
        if let Some((a, _)) = cpus {
            vm_ipc::pin_to(&[a]).ok()?;
        }
        let ipc = vm_ipc::Ipc::with_config("ping", &config).ok()?;
        let back = ipc.listener("bench/event/pong").ok()?;
        let go = ipc.notifier("bench/event/ping").ok()?;
        ready_rx.recv().ok()?;
        let mut t = Vec::with_capacity(n);
        for i in 0..n + n / 10 {
            let t0 = std::time::Instant::now();
            go.notify().ok()?;
            if !vm_ipc::wait_event_until(&back, vm_ipc::now_ns() + 1_000_000_000) {
                return None;
            }
            if i >= n / 10 {
                t.push(t0.elapsed().as_nanos() as f64 / 1e3);
            }
        }
        Some(t)
    };
    // On a thread of its own, so that this one's CPUs stay as they were.
    let times = std::thread::spawn(ping).join().ok().flatten();
    let ok = pong.join().ok().flatten();
    vm_ipc::remove_global_segment(&config2, &id);
    vm_ipc::remove_run_files(&id, root.to_str());
    let mut t = times.filter(|_| ok.is_some())?;
    t.sort_by(f64::total_cmp);
    Some(vm_bench::quantile(&t, 0.5))
}

/// The JSON report.
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    /// Where it ran.
    pub machine: MachineInfo,
    /// Learning targets per training run.
    pub training_targets: usize,
    /// Neurons per map.
    pub neurons: usize,
    /// Wall time of target sampling (ground-truth rejection sampling), s.
    pub sampling_s: Stats,
    /// Wall time of learning, s.
    pub learning_s: Stats,
    /// `visuomotor train` as a whole: sampling and learning overlapped on
    /// two threads, wall time, s.
    pub training_total_s: Stats,
    /// Baseline: the cell moves and measurements the learning needs (three
    /// per target), without any learning, s.
    pub baseline_cell_only_s: Stats,
    /// Median learning time over median baseline.
    pub learning_over_cell_only: f64,
    /// One Eq. (2) lookup with the paper's rule, µs per call (batches of 100).
    pub lookup_paper_us: Stats,
    /// One lookup with the trapezoid rule, not robust, µs per call.
    pub lookup_trapezoid_us: Stats,
    /// One lookup as configured (the default: trapezoid and robust), µs per call.
    pub lookup_configured_us: Stats,
    /// Baseline: a nearest-neuron scan (distances only), µs per call.
    pub baseline_nearest_scan_us: Stats,
    /// The configured lookup over the nearest scan timed beside it (the
    /// neighbouring batch, the same inputs): the median over the rounds.
    pub lookup_configured_over_scan: f64,
    /// λ used for the lookups.
    pub output_lambda: f64,
}

/// Runs the benchmark.
pub fn run(cfg: &Config, train_runs: usize, seed: u64) -> anyhow::Result<BenchReport> {
    let n = cfg.training.targets;
    let (mut sampling, mut learning, mut total, mut baseline) = (vec![], vec![], vec![], vec![]);
    let mut last = None;
    for r in 0..train_runs {
        let s = seed + r as u64;
        let t0 = Instant::now();
        let (targets, _) = sample_targets(cfg, streams::derive(s, streams::TRAIN_TARGETS), n)?;
        let ts = t0.elapsed().as_secs_f64();
        let (file, _, _, tl) = learn(cfg, &targets, s, 1, |_| {})?;
        sampling.push(ts);
        learning.push(tl);
        let t0 = Instant::now();
        black_box(crate::train::train(cfg, s, n, 1, |_| {})?);
        total.push(t0.elapsed().as_secs_f64());
        // Baseline: what the cell costs for the same trials, no learning.
        let cell = build_cell(cfg);
        let nj = cfg.arm.joints.len();
        let t0 = Instant::now();
        for t in &targets {
            for k in 0..3 {
                let mut th = t.witness_rad;
                th[0] += 0.001 * k as f64;
                black_box(cell.measure(&th[..nj]));
            }
        }
        baseline.push(t0.elapsed().as_secs_f64());
        last = Some((file, targets));
    }
    let (file, targets) = last.expect("at least one run");
    let map = &file.maps[0];
    let inputs: Vec<InVec> = targets
        .iter()
        .filter_map(|t| map.input_from(&t.view.image))
        .collect();
    let mut ranking = Ranking::with_capacity(map.len());
    // Batches of 100 lookups with each rule, and of the nearest-neuron scan
    // (the baseline), on the same inputs in neighbouring batches, in an
    // order that turns each round: the host's speed drifts within a run by
    // more than the rules differ, and a ratio of neighbouring batches
    // cancels it where medians taken minutes apart do not.
    const BATCH: usize = 100;
    const ROUNDS: usize = 2000;
    let rules = [
        OutputParams {
            rule: OutputRule::Paper,
            robust: false,
            ..cfg.som.output
        },
        OutputParams {
            rule: OutputRule::Trapezoid,
            robust: false,
            ..cfg.som.output
        },
        cfg.som.output,
    ];
    let chunks: Vec<&[InVec]> = inputs.chunks(BATCH).collect();
    anyhow::ensure!(
        !chunks.is_empty(),
        "no learning target is seen by map 1's cameras"
    );
    let mut times: [Vec<f64>; 4] = Default::default();
    let mut over_scan = Vec::with_capacity(ROUNDS);
    for round in 0..ROUNDS {
        let chunk = chunks[round % chunks.len()];
        let mut last = [0.0; 4];
        for k in 0..4 {
            let which = (round + k) % 4;
            let t0 = Instant::now();
            for u in chunk {
                match rules.get(which) {
                    Some(params) => {
                        black_box(map.output(black_box(u), params, &mut ranking));
                    }
                    None => {
                        let best = map
                            .neurons()
                            .iter()
                            .map(|nr| (black_box(u) - nr.w).norm_squared())
                            .fold(f64::INFINITY, f64::min);
                        black_box(best);
                    }
                }
            }
            last[which] = t0.elapsed().as_secs_f64() * 1e6 / chunk.len() as f64;
            times[which].push(last[which]);
        }
        over_scan.push(last[2] / last[3]);
    }
    let [lp, lt, lc, scan] = times.map(Stats::of);
    over_scan.sort_by(f64::total_cmp);
    let ls = Stats::of(learning);
    let bs = Stats::of(baseline);
    Ok(BenchReport {
        machine: MachineInfo::measure(),
        training_targets: n,
        neurons: cfg.som.neurons,
        sampling_s: Stats::of(sampling),
        learning_over_cell_only: ls.p50 / bs.p50,
        learning_s: ls,
        training_total_s: Stats::of(total),
        baseline_cell_only_s: bs,
        lookup_configured_over_scan: vm_bench::quantile(&over_scan, 0.5),
        lookup_paper_us: lp,
        lookup_trapezoid_us: lt,
        lookup_configured_us: lc,
        baseline_nearest_scan_us: scan,
        output_lambda: cfg.som.output.lambda,
    })
}
