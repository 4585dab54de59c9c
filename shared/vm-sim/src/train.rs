//! Training: sample learning targets, then let the two maps learn them
//! through the cell (Section 2.3 of the paper).

use crate::setup::{build_cell, build_sampler};
use crate::streams;
use crate::Config;
use anyhow::Context;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use serde::Serialize;
use std::time::Instant;
use vm_cell::TargetView;
use vm_mapfile::MapFile;
use vm_som::{LearnStats, Map, StepOutcome};
use vm_world::{SampleCounts, SampledTarget};

/// One point of the learning curve.
#[derive(Clone, Debug, Serialize)]
pub struct CurvePoint {
    /// Targets learned at the end of this window.
    pub targets_learned: usize,
    /// Mean image error of θ0 over the window, px. Each target is new to the
    /// maps when θ0 is computed, so this is a held-out error.
    pub mean_error_px: f64,
    /// The same after the feedback step θ1 (which includes exploration), px.
    pub mean_error_after_feedback_px: f64,
}

/// What a training run did.
#[derive(Clone, Debug, Serialize)]
pub struct TrainReport {
    /// The seed.
    pub seed: u64,
    /// Learning targets presented.
    pub targets: usize,
    /// Neurons per map.
    pub neurons: usize,
    /// Wall time of the whole training (sampling and learning overlap on
    /// two threads), s.
    pub wall_s: f64,
    /// Time the sampler thread spent sampling (ground-truth rejection
    /// sampling), s.
    pub sampling_s: f64,
    /// Wall time of the learning (including any wait for targets), s.
    pub learning_s: f64,
    /// Learner counters.
    pub trials_map1_updated: u64,
    /// Learner counters.
    pub trials_map2_updated: u64,
    /// Trials skipped because the end effector was hidden.
    pub trials_end_effector_unseen: u64,
    /// Trials learned from a babbling pose (bootstrap).
    pub trials_babbled: u64,
    /// Poses the learner commanded.
    pub moves: u64,
    /// Of those, poses with a link inside an obstacle (the simulated cell
    /// teleports, so these are poses, not the sweeps between them).
    pub colliding_moves: u64,
    /// `colliding_moves` per 1,000 learning targets.
    pub colliding_moves_per_1000_targets: f64,

    /// The learning curve.
    pub curve: Vec<CurvePoint>,
    /// Why drawn targets were rejected.
    pub sampler: SamplerCounts,
}

/// [`SampleCounts`] in JSON form.
#[derive(Clone, Debug, Serialize)]
pub struct SamplerCounts {
    /// Points drawn.
    pub drawn: u64,
    /// Rejected: closer to an obstacle than the margin.
    pub too_close_to_obstacle: u64,
    /// Rejected: top camera does not see it.
    pub unseen_by_top: u64,
    /// Rejected: no front camera sees it.
    pub unseen_by_front: u64,
    /// Rejected: no collision-free pose reaches it.
    pub no_collision_free_pose: u64,
    /// Kept.
    pub accepted: u64,
}

impl From<SampleCounts> for SamplerCounts {
    fn from(c: SampleCounts) -> Self {
        Self {
            drawn: c.drawn,
            too_close_to_obstacle: c.too_close_to_obstacle,
            unseen_by_top: c.unseen_by_top,
            unseen_by_front: c.unseen_by_front,
            no_collision_free_pose: c.no_collision_free_pose,
            accepted: c.accepted,
        }
    }
}

/// Draws `n` acceptable targets with the given stream seed.
pub fn sample_targets(
    cfg: &Config,
    stream_seed: u64,
    n: usize,
) -> anyhow::Result<(Vec<SampledTarget>, SampleCounts)> {
    let cell = build_cell(cfg);
    let mut sampler = build_sampler(cfg, stream_seed);
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        out.push(
            sampler
                .sample(&cell)
                .with_context(|| format!("sampling target {} of {n}", i + 1))?,
        );
    }
    Ok((out, sampler.counts()))
}

/// Fresh maps whose W start at the first targets each map sees.
pub fn fresh_maps(
    cfg: &Config,
    views: &[TargetView],
    rng: &mut Pcg64Mcg,
) -> anyhow::Result<[Map; 2]> {
    vm_control::learn::fresh_maps(&cfg.learn_setup(), cfg.arm.joints.len(), views, rng)
        .map_err(|e| anyhow::anyhow!(e))
}

/// Learns the given targets. `on_progress(done)` is called every few hundred
/// trials.
pub fn learn(
    cfg: &Config,
    targets: &[SampledTarget],
    seed: u64,
    curve_points: usize,
    on_progress: impl FnMut(usize),
) -> anyhow::Result<(MapFile, LearnStats, Vec<CurvePoint>, f64)> {
    learn_stream(
        cfg,
        targets.iter().map(|t| t.view),
        targets.len(),
        seed,
        curve_points,
        on_progress,
    )
}

/// Learns `total` targets as they arrive from `targets`, in order (so the
/// result does not depend on how fast they arrive). The first ones seed W;
/// the stream is read ahead only as far as that needs.
pub fn learn_stream(
    cfg: &Config,
    targets: impl Iterator<Item = TargetView>,
    total: usize,
    seed: u64,
    curve_points: usize,
    mut on_progress: impl FnMut(usize),
) -> anyhow::Result<(MapFile, LearnStats, Vec<CurvePoint>, f64)> {
    let mut cell = build_cell(cfg);
    let mut rng = Pcg64Mcg::seed_from_u64(streams::derive(seed, streams::LEARNER));
    let started = Instant::now();
    let window = (total / curve_points.max(1)).max(1);
    let mut curve = Vec::new();
    let (mut sum0, mut sum1, mut count) = (0.0, 0.0, 0usize);
    let learned = vm_control::learn::learn_stream(
        &mut cell,
        &cfg.learn_setup(),
        None,
        targets,
        total,
        &mut rng,
        |i, outcome| {
            if let StepOutcome::Learned {
                error_px,
                error_after_feedback_px,
                babbled: false,
                ..
            } = *outcome
            {
                sum0 += error_px;
                if error_after_feedback_px.is_finite() {
                    sum1 += error_after_feedback_px;
                }
                count += 1;
            }
            if (i + 1) % window == 0 || i + 1 == total {
                if count > 0 {
                    curve.push(CurvePoint {
                        targets_learned: i + 1,
                        mean_error_px: sum0 / count as f64,
                        mean_error_after_feedback_px: sum1 / count as f64,
                    });
                }
                (sum0, sum1, count) = (0.0, 0.0, 0);
            }
            if (i + 1) % 250 == 0 {
                on_progress(i + 1);
            }
        },
    )
    .map_err(|e| match e {
        vm_control::learn::LearnError::Setup(s) => anyhow::anyhow!(s),
        vm_control::learn::LearnError::Cell(e) => match e {},
    })?;
    let vm_control::learn::Learned { maps, views, stats } = learned;
    let learning_s = started.elapsed().as_secs_f64();
    let file = MapFile {
        seed,
        training_targets: views.len() as u64,
        cell: cfg.cell,
        maps,
        database: views,
    };
    Ok((file, stats, curve, learning_s))
}

/// Samples and learns `n_targets` targets for `seed`.
pub fn train(
    cfg: &Config,
    seed: u64,
    n_targets: usize,
    curve_points: usize,
    on_progress: impl FnMut(usize),
) -> anyhow::Result<(MapFile, TrainReport)> {
    // Sampling (ground-truth rejection sampling) runs on its own thread and
    // hands targets to the learner in order through a bounded channel, so the
    // two cores overlap the two jobs. The result is the same as sampling
    // first: the learner sees the same sequence.
    let (tx, rx) = crossbeam_channel::bounded::<SampledTarget>(1024);
    let t0 = Instant::now();
    let (learned, sampled) = std::thread::scope(|scope| {
        let sampler = scope.spawn(move || -> anyhow::Result<(SampleCounts, f64)> {
            let cell = build_cell(cfg);
            let mut sampler = build_sampler(cfg, streams::derive(seed, streams::TRAIN_TARGETS));
            let mut busy = 0.0;
            for i in 0..n_targets {
                let t = Instant::now();
                let target = sampler
                    .sample(&cell)
                    .with_context(|| format!("sampling target {} of {n_targets}", i + 1))?;
                busy += t.elapsed().as_secs_f64();
                if tx.send(target).is_err() {
                    break; // the learner stopped early
                }
            }
            Ok((sampler.counts(), busy))
        });
        let learned = learn_stream(
            cfg,
            rx.iter().map(|t| t.view),
            n_targets,
            seed,
            curve_points,
            on_progress,
        );
        (learned, sampler.join().expect("sampler thread panicked"))
    });
    let wall_s = t0.elapsed().as_secs_f64();
    let (counts, sampling_s) = sampled?;
    let (file, stats, curve, learning_s) = learned?;
    anyhow::ensure!(
        file.training_targets as usize == n_targets,
        "the sampler stopped after {} of {n_targets} targets",
        file.training_targets
    );
    let report = TrainReport {
        seed,
        targets: n_targets,
        neurons: cfg.som.neurons,
        wall_s,
        sampling_s,
        learning_s,
        trials_map1_updated: stats.updates[0],
        trials_map2_updated: stats.updates[1],
        trials_end_effector_unseen: stats.end_effector_unseen,
        trials_babbled: stats.babbled,
        moves: stats.moves,
        colliding_moves: stats.colliding_moves,
        colliding_moves_per_1000_targets: 1000.0 * stats.colliding_moves as f64
            / n_targets.max(1) as f64,
        curve,
        sampler: counts.into(),
    };
    Ok((file, report))
}
