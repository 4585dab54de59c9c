//! Learning from a stream of targets through any [`Cell`]: the simulated
//! cell offline, or the process group online (the controller's learner
//! thread, whose cell commands the arm through the loop and measures it in
//! the images). One implementation for both, so that their results can be
//! compared.

use rand::Rng;
use vm_cell::{Cell, TargetView};
use vm_som::{CoupledLearner, InVec, LearnParams, LearnStats, Map, MapInit, StepOutcome};

/// What a learning run needs besides the cell and the targets.
#[derive(Clone, Debug)]
pub struct LearnSetup {
    /// Neurons per map.
    pub neurons: usize,
    /// Camera indices (0-based) of map 1 and map 2.
    pub map_cameras: [[usize; 2]; 2],
    /// How fresh maps start.
    pub init: MapInit,
    /// Learning coefficients and variants.
    pub learn: LearnParams,
}

/// Fresh maps whose W start at the first targets each map sees.
pub fn fresh_maps<R: Rng>(
    setup: &LearnSetup,
    n_joints: usize,
    views: &[TargetView],
    rng: &mut R,
) -> Result<[Map; 2], String> {
    let mut maps = Vec::with_capacity(2);
    for (m, cams) in setup.map_cameras.iter().enumerate() {
        let seen: Vec<InVec> = views
            .iter()
            .filter_map(|v| vm_som::input_from(*cams, &v.image))
            .take(setup.neurons)
            .collect();
        if seen.is_empty() {
            return Err(format!(
                "no learning target is seen by both cameras of map {}; check the camera placement",
                m + 1
            ));
        }
        let seeds: Vec<InVec> = seen.iter().cycle().take(setup.neurons).copied().collect();
        maps.push(
            Map::new_random(*cams, n_joints, &seeds, &setup.init, rng)
                .map_err(|e| e.to_string())?,
        );
    }
    maps.try_into().map_err(|_| "two maps".to_string())
}

/// The result of a learning run.
pub struct Learned {
    /// The maps.
    pub maps: [Map; 2],
    /// Every target presented, in order: the example database.
    pub views: Vec<TargetView>,
    /// The learner's counters.
    pub stats: LearnStats,
}

/// Learns `total` targets as they arrive from `targets`, in order (so the
/// result does not depend on how fast they arrive), from fresh maps (`None`)
/// or from given ones. Fresh maps need each map's first `neurons` targets
/// to seed W, so the stream is read ahead that far first. `on_trial(i, outcome)`
/// sees every trial.
pub fn learn_stream<C: Cell, R: Rng>(
    cell: &mut C,
    setup: &LearnSetup,
    start: Option<[Map; 2]>,
    targets: impl Iterator<Item = TargetView>,
    total: usize,
    rng: &mut R,
    mut on_trial: impl FnMut(usize, &StepOutcome),
) -> Result<Learned, LearnError<C::Error>> {
    let mut targets = targets.take(total);
    let mut views: Vec<TargetView> = Vec::with_capacity(total);
    let maps = match start {
        Some(m) => m,
        None => {
            let seen_by = |v: &TargetView, m: usize| {
                vm_som::input_from(setup.map_cameras[m], &v.image).is_some()
            };
            let mut counts = [0usize; 2];
            while counts.iter().any(|&c| c < setup.neurons) {
                let Some(v) = targets.next() else { break };
                for (m, c) in counts.iter_mut().enumerate() {
                    *c += usize::from(seen_by(&v, m));
                }
                views.push(v);
            }
            fresh_maps(setup, cell.n_joints(), &views, rng).map_err(LearnError::Setup)?
        }
    };
    let mut learner = CoupledLearner::new(maps, setup.learn);
    let buffered = views.len();
    for i in 0..total {
        let view = if i < buffered {
            views[i]
        } else {
            match targets.next() {
                Some(v) => {
                    views.push(v);
                    v
                }
                None => break,
            }
        };
        let progress = if total > 1 {
            i as f64 / (total - 1) as f64
        } else {
            1.0
        };
        let outcome = learner
            .step(cell, &view, progress, rng)
            .map_err(LearnError::Cell)?;
        on_trial(i, &outcome);
    }
    let stats = learner.stats();
    Ok(Learned {
        maps: learner.into_maps(),
        views,
        stats,
    })
}

/// Why learning stopped.
#[derive(Debug)]
pub enum LearnError<E> {
    /// The maps could not be set up.
    Setup(String),
    /// The cell failed.
    Cell(E),
}
