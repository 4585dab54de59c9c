//! Integration tests: the learner against the real simulated cell, the
//! planner, the process group's stages without IPC, and the group itself.

mod cells;
#[path = "../common/control.rs"]
mod control;
mod faults;
mod graph;
mod group;
mod hosts;
mod learning;
mod planning;
mod record;
mod stages;

use std::path::PathBuf;
use std::sync::OnceLock;

/// A map file trained once for all the tests of this binary (seed 1, the
/// default config).
pub fn shared_map_file() -> PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let cfg = vm_sim::Config::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/default.toml"
        ))
        .expect("default config");
        let (file, _) = visuomotor::train::train(&cfg, 1, cfg.training.targets, 1, |_| {}).unwrap();
        let path = std::env::temp_dir().join(format!("vm-tests-{}.vmmap", std::process::id()));
        file.save(&path).unwrap();
        path
    })
    .clone()
}
