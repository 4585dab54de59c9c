//! Config → simulated cell and fresh maps.

use crate::Config;
use vm_world::{Arm, Camera, Scene, SimCell, TargetSampler};

/// The simulated cell described by a config.
pub fn build_cell(cfg: &Config) -> SimCell {
    let cameras = cfg.cameras.clone().map(Camera::new);
    SimCell::new(
        Arm::new(cfg.arm.clone()),
        cameras,
        Scene::new(cfg.obstacles.clone()),
    )
}

/// A target sampler over the config's workspace.
pub fn build_sampler(cfg: &Config, seed: u64) -> TargetSampler {
    TargetSampler::new(cfg.workspace.clone(), seed)
}
