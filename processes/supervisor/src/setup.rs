//! Before the group starts: the map file (trained first if missing) and
//! the arm's start pose for a scenario.

use std::path::Path;
use vm_cell::MAX_JOINTS;
use vm_mapfile::MapFile;
use vm_sim::Config;
use vm_world::Vec3;

/// The arm pose that puts the end effector at `start_m` through the maps
/// (their output plus feedback, measured with the simulator): how a scenario
/// sets the cell up before the group starts.
pub fn start_pose(
    cfg: &Config,
    file: &MapFile,
    start_m: Vec3,
) -> anyhow::Result<[f64; MAX_JOINTS]> {
    let cell = vm_sim::setup::build_cell(cfg);
    let view = vm_cell::TargetView {
        image: cell.see_point(start_m),
    };
    let (m, u) = vm_sim::eval::choose_map(&file.maps, &view)
        .ok_or_else(|| anyhow::anyhow!("no map sees the scenario's start {start_m:?}"))?;
    let out = vm_som::OutputParams { ..cfg.som.output };
    let mut ranking = vm_som::Ranking::with_capacity(file.maps[m].len());
    let mut theta = file.maps[m].output(&u, &out, &mut ranking).theta_rad;
    let n = cfg.arm.joints.len();
    for _ in 0..3 {
        let meas = cell.measure(&theta.as_slice()[..n]);
        let Some(v) = file.maps[m].input_from(&meas.end_effector) else {
            break;
        };
        theta = file.maps[m].feedback_step(&u, &theta, &v, &out, &mut ranking);
    }
    let mut pose = [0.0; MAX_JOINTS];
    pose.copy_from_slice(theta.as_slice());
    let clamped = cell.arm().clamped(&pose[..n]);
    pose[..n].copy_from_slice(&clamped[..n]);
    Ok(pose)
}

/// Where the maps come from, and what a stale file means.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapsPolicy {
    /// The config's own map file: trained if missing, retrained if it is
    /// of another cell or an older format (an edited config, an old file).
    Own,
    /// A file the user named: refused if it is of another cell.
    Given,
    /// Any file, of any cell (`--allow-other-cell`).
    AnyCell,
}

/// Loads the map file, training it first if it does not exist (or, for the
/// config's own file, if it is stale).
pub fn ensure_maps(
    cfg: &Config,
    path: &Path,
    seed: u64,
    verbose: bool,
    policy: MapsPolicy,
) -> anyhow::Result<MapFile> {
    let bad = |e: String| {
        anyhow::Error::new(vm_node::BadInput(format!(
            "map file {}: {e}",
            path.display()
        )))
    };
    if path.exists() {
        let stale = match MapFile::load(path) {
            Ok(f) => match (f.other_cell(&cfg.cell), policy) {
                (None, _) | (Some(_), MapsPolicy::AnyCell) => return Ok(f),
                (Some(why), MapsPolicy::Given) => return Err(bad(why)),
                (Some(why), MapsPolicy::Own) => why,
            },
            Err(e @ vm_mapfile::MapFileError::Version { .. }) if policy == MapsPolicy::Own => {
                e.to_string()
            }
            Err(e) => return Err(bad(e.to_string())),
        };
        vm_node::errln!("map file {} {stale}: retraining", path.display());
    } else {
        vm_node::errln!("no map file at {}: training first", path.display());
    }
    train_into(cfg, path, seed, verbose)?;
    MapFile::load(path).map_err(|e| bad(e.to_string()))
}

/// Trains the maps for `cfg` and writes them to `path`.
fn train_into(cfg: &Config, path: &Path, seed: u64, verbose: bool) -> anyhow::Result<()> {
    vm_node::errln!("training {} targets (seed {seed})", cfg.training.targets);
    let bar = indicatif::ProgressBar::new(cfg.training.targets as u64);
    if !verbose {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let (file, report) = vm_sim::train::train(cfg, seed, cfg.training.targets, 30, |d| {
        bar.set_position(d as u64)
    })?;
    bar.finish_and_clear();
    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    file.save(path)
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
    vm_node::errln!("trained in {:.2} s -> {}", report.wall_s, path.display());
    Ok(())
}

/// The config's own map file: `out/maps.vmmap` for `config/default.toml`,
/// else `out/<config's file stem>.vmmap`, so that cells do not overwrite
/// each other's maps.
pub fn own_maps_path(config: &Path) -> std::path::PathBuf {
    match config.file_stem().and_then(|s| s.to_str()) {
        None | Some("default") => "out/maps.vmmap".into(),
        Some(stem) => format!("out/{stem}.vmmap").into(),
    }
}

/// Per goal, whether both cameras of some map see its marker whole with the
/// arm out of the way (standing straight up, its marker far above the
/// workspace). Ground truth, for the report only: it tells goals an
/// obstacle hides from every map from goals the group failed at.
pub fn seen_whole_by_a_map(cfg: &Config, goals: &[vm_world::Vec3]) -> Vec<bool> {
    let renderers = renderers(cfg);
    let up = vec![0.0; cfg.arm.joints.len()];
    let mut frame = vec![0u8; vm_msgs::FRAME_PIXELS];
    goals
        .iter()
        .map(|&g| {
            let whole: Vec<bool> = renderers
                .iter()
                .map(|r| r.render(&up, Some(g), &mut frame).target_whole == 1)
                .collect();
            cfg.som
                .map_cameras
                .iter()
                .any(|cams| cams.iter().all(|&c| whole[c]))
        })
        .collect()
}

/// One renderer per camera of the config, as the camera simulators draw
/// (for the supervisor's ground truth and figures).
pub fn renderers(cfg: &Config) -> Vec<vm_render::Renderer> {
    let arm = vm_world::Arm::new(cfg.arm.clone());
    let scene = vm_world::Scene::new(cfg.obstacles.clone());
    cfg.cameras
        .iter()
        .map(|c| {
            vm_render::Renderer::new(
                vm_world::Camera::new(c.clone()),
                arm.clone(),
                &scene,
                cfg.group.marker_radius_m,
            )
        })
        .collect()
}
