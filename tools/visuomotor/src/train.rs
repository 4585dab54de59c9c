//! Training: sample learning targets, then let the two maps learn them
//! through the cell (Section 2.3 of the paper).

use crate::setup::{build_cell, build_sampler};
use crate::streams;
use anyhow::{bail, Context};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use serde::Serialize;
use std::time::Instant;
use vm_cell::TargetView;
use vm_config::Config;
use vm_mapfile::MapFile;
use vm_som::{CoupledLearner, InVec, LearnStats, Map, StepOutcome};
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
    /// Wall time to sample the targets (ground-truth rejection sampling), s.
    pub sampling_s: f64,
    /// Wall time of the learning itself, s.
    pub learning_s: f64,
    /// Learner counters.
    pub trials_map1_updated: u64,
    /// Learner counters.
    pub trials_map2_updated: u64,
    /// Trials skipped because the end effector was hidden.
    pub trials_end_effector_unseen: u64,
    /// Trials learned from a babbling pose (bootstrap).
    pub trials_babbled: u64,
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

/// Builds the two fresh maps, W seeded from the first targets each map sees.
pub fn fresh_maps(
    cfg: &Config,
    views: &[TargetView],
    rng: &mut Pcg64Mcg,
) -> anyhow::Result<[Map; 2]> {
    let n_joints = cfg.arm.joints.len();
    let mut maps = Vec::with_capacity(2);
    for (m, cams) in cfg.som.map_cameras.iter().enumerate() {
        let seen: Vec<InVec> = views
            .iter()
            .filter_map(|v| vm_som::input_from(*cams, &v.image))
            .take(cfg.som.neurons)
            .collect();
        if seen.is_empty() {
            bail!(
                "no learning target is seen by both cameras of map {}; check the camera placement",
                m + 1
            );
        }
        let seeds: Vec<InVec> = seen.iter().cycle().take(cfg.som.neurons).copied().collect();
        maps.push(Map::new_random(
            *cams,
            n_joints,
            &seeds,
            &cfg.som.init,
            rng,
        )?);
    }
    Ok(maps.try_into().map_err(|_| anyhow::anyhow!("two maps"))?)
}

/// Learns the given targets. `on_progress(done)` is called every few hundred
/// trials.
pub fn learn(
    cfg: &Config,
    targets: &[SampledTarget],
    seed: u64,
    curve_points: usize,
    mut on_progress: impl FnMut(usize),
) -> anyhow::Result<(MapFile, LearnStats, Vec<CurvePoint>, f64)> {
    let mut cell = build_cell(cfg);
    let mut rng = Pcg64Mcg::seed_from_u64(streams::derive(seed, streams::LEARNER));
    let views: Vec<TargetView> = targets.iter().map(|t| t.view).collect();
    let started = Instant::now();
    let maps = fresh_maps(cfg, &views, &mut rng)?;
    let mut learner = CoupledLearner::new(maps, cfg.som.learn);
    let total = views.len();
    let window = (total / curve_points.max(1)).max(1);
    let mut curve = Vec::new();
    let (mut sum0, mut sum1, mut count) = (0.0, 0.0, 0usize);
    for (i, view) in views.iter().enumerate() {
        let progress = if total > 1 {
            i as f64 / (total - 1) as f64
        } else {
            1.0
        };
        let outcome = learner
            .step(&mut cell, view, progress, &mut rng)
            .unwrap_or_else(|e| match e {});
        if let StepOutcome::Learned {
            error_px,
            error_after_feedback_px,
            babbled: false,
            ..
        } = outcome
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
    }
    let learning_s = started.elapsed().as_secs_f64();
    let stats = learner.stats();
    let file = MapFile {
        seed,
        training_targets: total as u64,
        maps: learner.into_maps(),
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
    let t0 = Instant::now();
    let (targets, counts) = sample_targets(
        cfg,
        streams::derive(seed, streams::TRAIN_TARGETS),
        n_targets,
    )?;
    let sampling_s = t0.elapsed().as_secs_f64();
    let (file, stats, curve, learning_s) = learn(cfg, &targets, seed, curve_points, on_progress)?;
    let report = TrainReport {
        seed,
        targets: n_targets,
        neurons: cfg.som.neurons,
        sampling_s,
        learning_s,
        trials_map1_updated: stats.updates[0],
        trials_map2_updated: stats.updates[1],
        trials_end_effector_unseen: stats.end_effector_unseen,
        trials_babbled: stats.babbled,
        curve,
        sampler: counts.into(),
    };
    Ok((file, report))
}
