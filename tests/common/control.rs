//! The controller and its planner thread over a map file, with the
//! obstacle masks rendered from the simulated cell: what the stage tests of
//! both test binaries start from.

use std::sync::Arc;
use vm_control::{ControlParams, Controller, PlannerThread, RouteContext};
use vm_mapfile::MapFile;

/// A controller with `params` and a planner thread for `file`'s maps.
pub fn controller(
    cfg: &vm_sim::Config,
    file: &MapFile,
    params: ControlParams,
) -> (Controller, PlannerThread) {
    let cell = visuomotor::setup::build_cell(cfg);
    let raw = [0, 1, 2].map(|c| visuomotor::plan::obstacle_mask(&cell, c));
    let cams = [file.maps[0].cameras(), file.maps[1].cameras()];
    let ctx = RouteContext::new(raw, cams, &file.database, cfg.planner.margin_px);
    let maps = Arc::new(file.maps.clone());
    let planner = PlannerThread::spawn(
        maps.clone(),
        ctx,
        cfg.planner.route_params(cfg.som.output),
        vm_msgs::FRAME_SIDE_PX,
        vm_msgs::pixel::OBSTACLE,
        None,
    );
    (Controller::new(maps, cfg.arm.joints.len(), params), planner)
}

/// The config's scenario `name` and the arm's start pose for it (joint
/// angles, from `file`'s maps, as the supervisor starts the servo).
pub fn scenario(
    cfg: &vm_sim::Config,
    file: &MapFile,
    name: &str,
) -> (vm_sim::Scenario, [f64; vm_msgs::MAX_JOINTS]) {
    let sc = cfg
        .scenarios
        .iter()
        .find(|s| s.name == name)
        .unwrap_or_else(|| panic!("no scenario {name:?}"))
        .clone();
    let start = supervisor::start_pose(cfg, file, sc.start_m).unwrap();
    (sc, start)
}

/// Slow, precise settings for stepping the controller by hand.
pub fn careful(cfg: &vm_sim::Config) -> ControlParams {
    ControlParams {
        feedback_steps: 2,
        reach_tolerance_px: 0.5,
        max_step_rad: 1e-3,
        settle_rad: 3e-4,
        goal_change_px: 3.0,
        ..cfg.control_params()
    }
}
