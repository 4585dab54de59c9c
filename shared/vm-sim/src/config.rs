//! The whole config file, as the world's side uses it: every part validated
//! and assembled into one [`Config`], with the checks that span parts. The
//! supervisor and the tool read it; the controller and the tracker read only
//! their own parts (see `vm-config`).

use vm_cell::NUM_CAMERAS;
use vm_config::check::{err, finite3, range, VResult};
use vm_config::raw::RawConfig;
use vm_config::{ConfigError, Document, GroupConfig};
use vm_control::{ControlParams, LearnSetup, PlannerConfig};
use vm_som::SomConfig;
use vm_world::{ArmSpec, CameraSpec, ObstacleSpec, SamplerSpec, Vec3, WorldSpec};

/// A validated configuration: every part of the file.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// The arm (world side only).
    pub arm: ArmSpec,
    /// The three cameras, index 0 = camera 1 (world side only).
    pub cameras: [CameraSpec; NUM_CAMERAS],
    /// The obstacles (world side only).
    pub obstacles: Vec<ObstacleSpec>,
    /// Where targets are drawn (world side only).
    pub workspace: SamplerSpec,
    /// Everything the learner and controller take.
    pub som: SomConfig,
    /// Training run settings.
    pub training: TrainingConfig,
    /// Evaluation settings.
    pub eval: EvalConfig,
    /// Image-space planning.
    pub planner: PlannerConfig,
    /// Named start/goal scenarios (world side: the simulator shows them to
    /// the cameras as markers).
    pub scenarios: Vec<Scenario>,
    /// The real-time process group.
    pub group: GroupConfig,
    /// The fingerprint of the sections a map file is trained for.
    pub cell: vm_config::CellFingerprint,
}

/// A named start and goal.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Name, e.g. `one-map`.
    pub name: String,
    /// Where the end effector starts, world metres.
    pub start_m: Vec3,
    /// The goal marker, world metres.
    pub goal_m: Vec3,
    /// Camera (0-based) whose image the collision-free path is planned in;
    /// `None`: the front camera that sees both ends.
    pub plan_camera: Option<usize>,
}

/// Training run settings.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainingConfig {
    /// Learning targets (trials).
    pub targets: usize,
}

/// Evaluation settings.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalConfig {
    /// Default number of test targets.
    pub targets: usize,
}

impl Config {
    /// Reads and validates a config file.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, ConfigError> {
        Self::from_document(&Document::load(path)?)
    }

    /// Parses and validates config text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        Self::from_document(&Document::from_toml_str(text, origin)?)
    }

    /// Validates every part of `doc`.
    pub fn from_document(doc: &Document) -> Result<Self, ConfigError> {
        doc.section(validate)
    }

    /// The world's part.
    pub fn world(&self) -> WorldSpec {
        WorldSpec {
            arm: self.arm.clone(),
            cameras: self.cameras.clone(),
            obstacles: self.obstacles.clone(),
            workspace: self.workspace.clone(),
        }
    }

    /// The controller's cycle-step settings.
    pub fn control_params(&self) -> ControlParams {
        vm_control::control_params(&self.som, &self.planner, &self.group)
    }

    /// The learner's settings.
    pub fn learn_setup(&self) -> LearnSetup {
        LearnSetup::from_som(&self.som)
    }
}

fn vec3(field: &str, v: [f64; 3]) -> VResult<Vec3> {
    let [x, y, z] = finite3(field, v)?;
    Ok(Vec3::new(x, y, z))
}

fn validate(raw: &RawConfig) -> VResult<Config> {
    let world = vm_world::validate_world(raw)?;
    let som = vm_som::validate_som(&raw.som, world.arm.joints.len())?;
    let training = TrainingConfig {
        targets: range("training.targets", raw.training.targets as f64, 1.0, 1e8)? as usize,
    };
    if training.targets < som.neurons {
        return err(
            "training.targets",
            format!(
                "must be at least som.neurons ({}), got {}",
                som.neurons, training.targets
            ),
        );
    }
    let planner = vm_control::validate_planner(raw)?;
    let mut scenarios: Vec<Scenario> = Vec::new();
    for (i, sc) in raw.scenarios.iter().enumerate() {
        let f = format!("scenarios[{i}]");
        if sc.name.is_empty() || scenarios.iter().any(|s| s.name == sc.name) {
            return err(
                format!("{f}.name"),
                format!("must be a unique, non-empty name, got \"{}\"", sc.name),
            );
        }
        if let Some(c) = sc.plan_camera {
            if c == 0 || c > NUM_CAMERAS {
                return err(
                    format!("{f}.plan_camera"),
                    format!("must be a camera number in 1..={NUM_CAMERAS}, got {c}"),
                );
            }
        }
        scenarios.push(Scenario {
            name: sc.name.clone(),
            start_m: vec3(&format!("{f}.start_m"), sc.start_m)?,
            goal_m: vec3(&format!("{f}.goal_m"), sc.goal_m)?,
            plan_camera: sc.plan_camera.map(|c| c - 1),
        });
    }
    let eval = EvalConfig {
        targets: range("eval.targets", raw.eval.targets as f64, 1.0, 1e8)? as usize,
    };
    let group = vm_config::GroupConfig::validate(&raw.group)?;
    let WorldSpec {
        arm,
        cameras,
        obstacles,
        workspace,
    } = world;
    Ok(Config {
        arm,
        cameras,
        obstacles,
        workspace,
        som,
        training,
        eval,
        planner,
        scenarios,
        group,
        cell: vm_config::CellFingerprint::of(raw),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEFAULT: &str = include_str!("../../../config/default.toml");

    fn with(old: &str, new: &str) -> String {
        assert!(DEFAULT.contains(old), "default config lacks {old:?}");
        DEFAULT.replacen(old, new, 1)
    }

    fn invalid_field(text: &str) -> String {
        match Config::from_toml_str(text, "t.toml").unwrap_err() {
            ConfigError::Invalid { field, .. } => field,
            other => panic!("expected a validation error, got {other}"),
        }
    }

    #[test]
    fn default_config_loads() {
        let c = Config::from_toml_str(DEFAULT, "default.toml").unwrap();
        assert_eq!(c.arm.joints.len(), 4);
        assert_eq!(c.som.neurons, 240);
        assert_eq!(c.som.map_cameras, [[0, 2], [1, 2]]);
        assert_eq!(c.group.period_us, 1000);
        assert_eq!(c.control_params().goal_settle_cycles, 15);
    }

    #[test]
    fn every_part_is_checked_and_names_its_field() {
        for (old, new, field) in [
            (
                "resolution_px = [512, 512]",
                "resolution_px = [640, 480]",
                "cameras[0].resolution_px",
            ),
            ("period_us = 1000", "period_us = 0", "group.period_us"),
            ("d0_m = 0.05", "d0_m = nan", "som.d0_m"),
            ("neurons = 240", "neurons = 1", "som.neurons"),
            (
                "limits_deg = [-30.0, 135.0]",
                "limits_deg = [40.0, 10.0]",
                "arm.joints[1].limits_deg",
            ),
            (
                "map1_cameras = [1, 3]",
                "map1_cameras = [3, 3]",
                "som.map1_cameras",
            ),
            (
                "output_rule = \"trapezoid\"",
                "output_rule = \"cubic\"",
                "som.output_rule",
            ),
            ("margin_px = ", "margin_px = -1.0 #", "planner.margin_px"),
        ] {
            assert_eq!(invalid_field(&with(old, new)), field, "{old} -> {new}");
        }
    }

    #[test]
    fn the_parts_agree_with_the_whole() {
        let doc = Document::from_toml_str(DEFAULT, "default.toml").unwrap();
        let whole = Config::from_document(&doc).unwrap();
        let n = doc.n_joints().unwrap();
        assert_eq!(n, whole.arm.joints.len());
        assert_eq!(SomConfig::from_document(&doc, n).unwrap(), whole.som);
        assert_eq!(PlannerConfig::from_document(&doc).unwrap(), whole.planner);
        assert_eq!(doc.group().unwrap(), whole.group);
        assert_eq!(WorldSpec::from_document(&doc).unwrap(), whole.world());
    }
}
