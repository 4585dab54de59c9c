//! Evaluation of trained maps on fresh targets, with ground truth.

use crate::setup::build_cell;
use crate::streams;
use crate::train::{sample_targets, SamplerCounts};
use crate::Config;
use serde::Serialize;
use vm_cell::{TargetView, NUM_CAMERAS};
use vm_mapfile::MapFile;
use vm_som::{InVec, JointVec, Map, Ranking};
use vm_world::{SampledTarget, SimCell, Vec3};

/// The JSON summary of `visuomotor eval`.
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    /// Test targets evaluated.
    pub targets: usize,
    /// Seed of the test targets.
    pub seed: u64,
    /// Image error of the map's output alone (Eq. 2): ground-truth distance
    /// between end effector and target, mean over the map's two cameras, px.
    pub mean_error_px: f64,
    /// Median of the same, px.
    pub median_error_px: f64,
    /// 95th percentile, px.
    pub p95_error_px: f64,
    /// Largest, px.
    pub max_error_px: f64,
    /// Mean error after one visual-feedback correction (Eq. 10), px.
    pub mean_error_px_feedback: f64,
    /// Max error after that correction, px.
    pub max_error_px_feedback: f64,
    /// Poses of the map output in which a link touches an obstacle.
    pub colliding_poses: usize,
    /// The same for the pose after the feedback correction.
    pub colliding_poses_feedback: usize,
    /// Smallest link–obstacle clearance over all output poses, m.
    pub min_clearance_m: f64,
    /// Over targets both maps see: median of the largest joint-angle
    /// difference between map 1's and map 2's outputs, degrees.
    pub map_agreement_median_deg: f64,
    /// 95th percentile of the same, degrees.
    pub map_agreement_p95_deg: f64,
    /// Targets both maps see.
    pub both_maps_targets: usize,
    /// Targets served by map 1 (preferred when both see).
    pub map1_targets: usize,
    /// Targets served by map 2.
    pub map2_targets: usize,
    /// Mean error of the targets served by each map, px.
    pub mean_error_px_per_map: [f64; 2],
    /// Smallest over the cameras of the workspace's linear extent in the
    /// image, px: per camera, the shorter side of the bounding box of all
    /// learning targets' image positions.
    pub workspace_extent_px: f64,
    /// Per camera, the bounding-box size `[width, height]` of the learning
    /// targets' image positions, px.
    pub workspace_bbox_px: [[f64; 2]; NUM_CAMERAS],
    /// `mean_error_px` as a percentage of `workspace_extent_px`.
    pub mean_error_pct_of_workspace: f64,
    /// Per map, the mean over neurons of the ground-truth image distance
    /// between where θ_i puts the end effector and W_i, px: how well the
    /// neurons themselves learned, apart from interpolation.
    pub neuron_self_error_px: [f64; 2],
    /// Drawn test points the sampler excluded, by reason. Only
    /// `no_collision_free_pose` excludes targets that are otherwise valid.
    pub excluded: SamplerCounts,
}

/// Per-target result, for figures.
#[derive(Clone, Debug)]
pub struct TargetResult {
    /// The target.
    pub target: SampledTarget,
    /// Which map served it (0 or 1).
    pub map: usize,
    /// Output pose.
    pub theta: JointVec,
    /// Error, px.
    pub error_px: f64,
    /// Whether both maps see it.
    pub both: bool,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let idx = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[idx]
}

/// Ground-truth image error of a pose for a target, mean over `cams`.
pub fn true_error_px(cell: &SimCell, theta: &[f64], target: Vec3, cams: [usize; 2]) -> f64 {
    let ee = cell.arm().end_effector(&cell.arm().clamped(theta));
    let pe = cell.true_projection(ee);
    let pt = cell.true_projection(target);
    let mut sum = 0.0;
    for c in cams {
        match (pe[c], pt[c]) {
            (Some(a), Some(b)) => sum += ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt(),
            _ => return f64::INFINITY,
        }
    }
    sum / 2.0
}

/// Per camera, the bounding box of the database's sightings.
pub fn workspace_bbox(db: &[TargetView]) -> [[f64; 2]; NUM_CAMERAS] {
    std::array::from_fn(|c| {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for s in db.iter().filter_map(|v| v.image[c]) {
            for k in 0..2 {
                lo[k] = lo[k].min(s[k]);
                hi[k] = hi[k].max(s[k]);
            }
        }
        [(hi[0] - lo[0]).max(0.0), (hi[1] - lo[1]).max(0.0)]
    })
}

/// Which map serves a view: map 1 when its cameras both see, else map 2.
pub fn choose_map(maps: &[Map; 2], view: &TargetView) -> Option<(usize, InVec)> {
    (0..2).find_map(|m| maps[m].input_from(&view.image).map(|u| (m, u)))
}

/// Evaluates `file` on `n` fresh targets drawn with `seed`.
pub fn evaluate(
    cfg: &Config,
    file: &MapFile,
    n: usize,
    seed: u64,
) -> anyhow::Result<(EvalReport, Vec<TargetResult>)> {
    let cell = build_cell(cfg);
    let (targets, counts) = sample_targets(cfg, streams::derive(seed, streams::EVAL_TARGETS), n)?;
    let maps = &file.maps;
    let nj = maps[0].n_joints();
    let params = cfg.som.output;
    let mut ranking = Ranking::with_capacity(maps[0].len().max(maps[1].len()));
    let (mut errors, mut errors_fb, mut agreement) = (Vec::new(), Vec::new(), Vec::new());
    let (mut colliding, mut colliding_fb, mut min_clear) = (0, 0, f64::INFINITY);
    let mut served = [0usize; 2];
    let mut per_map = [0.0f64; 2];
    let mut results = Vec::with_capacity(n);
    for t in &targets {
        let Some((m, u)) = choose_map(maps, &t.view) else {
            continue;
        };
        let out = maps[m].output(&u, &params, &mut ranking);
        let theta = out.theta_rad;
        let e = true_error_px(
            &cell,
            &theta.as_slice()[..nj],
            t.position_m,
            maps[m].cameras(),
        );
        errors.push(e);
        served[m] += 1;
        per_map[m] += e;
        let clear = cell.min_clearance_m(&cell.arm().clamped(theta.as_slice()));
        min_clear = min_clear.min(clear);
        colliding += usize::from(clear <= 0.0);
        // One visual-feedback correction from what the cameras see.
        let seen = cell.measure(&theta.as_slice()[..nj]);
        let theta_fb = match maps[m].input_from(&seen.end_effector) {
            Some(v0) => {
                let t0 = JointVec::from_column_slice(&seen.joint_rad);
                maps[m].feedback_step(&u, &t0, &v0, &params, &mut ranking)
            }
            None => theta,
        };
        errors_fb.push(true_error_px(
            &cell,
            &theta_fb.as_slice()[..nj],
            t.position_m,
            maps[m].cameras(),
        ));
        colliding_fb +=
            usize::from(cell.min_clearance_m(&cell.arm().clamped(theta_fb.as_slice())) <= 0.0);
        let both = maps[1 - m].input_from(&t.view.image);
        if let Some(u2) = both {
            let o2 = maps[1 - m].output(&u2, &params, &mut ranking).theta_rad;
            let d = (0..nj)
                .map(|k| (o2[k] - theta[k]).abs())
                .fold(0.0, f64::max);
            agreement.push(d.to_degrees());
        }
        results.push(TargetResult {
            target: *t,
            map: m,
            theta,
            error_px: e,
            both: both.is_some(),
        });
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let mut sorted = errors.clone();
    sorted.sort_by(f64::total_cmp);
    let mut agree_sorted = agreement.clone();
    agree_sorted.sort_by(f64::total_cmp);
    let bbox = workspace_bbox(&file.database);
    let extent = bbox
        .iter()
        .map(|b| b[0].min(b[1]))
        .fold(f64::INFINITY, f64::min);
    let mean_error = mean(&errors);
    let neuron_self_error_px: [f64; 2] = std::array::from_fn(|m| {
        let map = &maps[m];
        let [a, b] = map.cameras();
        let mut sum = 0.0;
        for n in map.neurons() {
            let p = cell.true_projection(
                cell.arm()
                    .end_effector(&cell.arm().clamped(n.theta.as_slice())),
            );
            let (Some(pa), Some(pb)) = (p[a], p[b]) else {
                return f64::INFINITY;
            };
            sum += 0.5
                * (((pa[0] - n.w[0]).powi(2) + (pa[1] - n.w[1]).powi(2)).sqrt()
                    + ((pb[0] - n.w[2]).powi(2) + (pb[1] - n.w[3]).powi(2)).sqrt());
        }
        sum / map.len() as f64
    });
    let report = EvalReport {
        neuron_self_error_px,
        targets: errors.len(),
        seed,
        mean_error_px: mean_error,
        median_error_px: percentile(&sorted, 0.5),
        p95_error_px: percentile(&sorted, 0.95),
        max_error_px: sorted.last().copied().unwrap_or(f64::NAN),
        mean_error_px_feedback: mean(&errors_fb),
        max_error_px_feedback: errors_fb.iter().copied().fold(f64::NAN, f64::max),
        colliding_poses: colliding,
        colliding_poses_feedback: colliding_fb,
        min_clearance_m: min_clear,
        map_agreement_median_deg: percentile(&agree_sorted, 0.5),
        map_agreement_p95_deg: percentile(&agree_sorted, 0.95),
        both_maps_targets: agreement.len(),
        map1_targets: served[0],
        map2_targets: served[1],
        mean_error_px_per_map: [
            per_map[0] / served[0].max(1) as f64,
            per_map[1] / served[1].max(1) as f64,
        ],
        workspace_extent_px: extent,
        workspace_bbox_px: bbox,
        mean_error_pct_of_workspace: 100.0 * mean_error / extent,
        excluded: counts.into(),
    };
    Ok((report, results))
}

/// Diagnostic (ground truth): the same maps with every θ_i replaced by the
/// pose that reaches W_i exactly (image-space Gauss–Newton from θ_i, so the
/// learned redundancy choice is kept) and J_i by the true image Jacobian.
/// Evaluating it gives the representation limit of the neurons' placement
/// and output rule, apart from learning error.
pub fn oracle_maps(
    cfg: &Config,
    file: &MapFile,
    theta: bool,
    jac: bool,
) -> anyhow::Result<MapFile> {
    let cell = build_cell(cfg);
    let nj = file.maps[0].n_joints();
    let mut maps = Vec::new();
    for map in &file.maps {
        let cams = map.cameras();
        let proj = |t: &[f64]| -> Option<InVec> {
            let p = cell.true_projection(cell.arm().end_effector(t));
            let (a, b) = (p[cams[0]]?, p[cams[1]]?);
            Some(InVec::new(a[0], a[1], b[0], b[1]))
        };
        let jac_at = |t: &[f64]| -> Option<vm_som::Jacobian> {
            let mut j = vm_som::Jacobian::zeros();
            for k in 0..nj {
                let h = 1e-6;
                let (mut tp, mut tm) = (t.to_vec(), t.to_vec());
                tp[k] += h;
                tm[k] -= h;
                let d = (proj(&tp)? - proj(&tm)?) / (2.0 * h);
                j.set_column(k, &d);
            }
            Some(j)
        };
        let mut neurons = map.neurons().to_vec();
        for n in &mut neurons {
            let mut t: Vec<f64> = n.theta.as_slice()[..nj].to_vec();
            for _ in 0..50 {
                let (Some(p), Some(j)) = (proj(&t), jac_at(&t)) else {
                    break;
                };
                let (pinv, _) = vm_som::pseudo_inverse(&j, map.rank_policy());
                let step = pinv * (n.w - p);
                for k in 0..nj {
                    t[k] += step[k];
                }
                if step.norm() < 1e-12 {
                    break;
                }
            }
            if let Some(j) = jac_at(&t) {
                if jac {
                    n.jac = j;
                }
                if theta {
                    for k in 0..nj {
                        n.theta[k] = t[k];
                    }
                }
            }
        }
        maps.push(Map::from_parts(cams, nj, map.rank_policy(), neurons)?);
    }
    let [a, b]: [Map; 2] = maps.try_into().map_err(|_| anyhow::anyhow!("two maps"))?;
    Ok(MapFile {
        seed: file.seed,
        training_targets: file.training_targets,
        cell: file.cell,
        maps: [a, b],
        database: file.database.clone(),
    })
}
