//! [internal] The project's configuration: one TOML file, read into `Raw`
//! serde structs that reject unknown keys, then validated into the typed specs
//! the other crates take ([`vm_world::ArmSpec`], [`vm_som::LearnParams`], …).
//!
//! Every number is range-checked so that NaN fails, and every error names the
//! field, what was expected and what was found:
//!
//! ```
//! let err = vm_config::Config::from_toml_str("[arm]\nbogus = 1\n", "inline").unwrap_err();
//! assert!(err.to_string().contains("bogus"), "{err}");
//! ```
//!
//! Does not own behaviour: it only turns text into validated values. The
//! world crate is built from the `world` part, the learner from the `som`
//! part; the learner never sees the `world` part.
#![deny(missing_docs)]

mod raw;
mod validate;

pub use validate::{
    Config, EvalConfig, GroupConfig, PlannerConfig, Scenario, SomConfig, TrainingConfig,
};

/// Why a configuration could not be loaded.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's reason.
        message: String,
    },
    /// The text is not valid TOML for the schema (syntax, wrong type, unknown
    /// or missing key).
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// What the TOML reader said, on one line.
        message: String,
    },
    /// A value is out of range or inconsistent with another.
    #[error("{path}: {field}: {message}")]
    Invalid {
        /// The file.
        path: String,
        /// Dotted path of the offending field, e.g. `arm.joints[1].limits_deg`.
        field: String,
        /// What was expected and what was found.
        message: String,
    },
}

impl PlannerConfig {
    /// The route planner's settings.
    pub fn route_params(&self) -> vm_control::RouteParams {
        vm_control::RouteParams {
            margin_px: self.margin_px,
            step_px: self.step_px,
            relative_tolerance: self.relative_tolerance,
            max_iterations: self.max_iterations,
            mid_target_spacing_px: self.mid_target_spacing_px,
        }
    }
}

impl Config {
    /// The controller's cycle-step settings: output and planner sections,
    /// the joint-speed limit turned into a step per cycle of the period.
    pub fn control_params(&self) -> vm_control::ControlParams {
        let period_s = self.group.period_us as f64 * 1e-6;
        vm_control::ControlParams {
            output: self.som.output,
            feedback_steps: self.planner.feedback_steps,
            reach_tolerance_px: self.planner.reach_tolerance_px,
            max_step_rad: self.group.controller_max_joint_speed_radps * period_s,
            settle_rad: self.group.controller_settle_rad,
            goal_change_px: self.group.goal_change_px,
            goal_settle_cycles: self.group.goal_settle_cycles,
        }
    }

    /// The learner's settings.
    pub fn learn_setup(&self) -> vm_control::LearnSetup {
        vm_control::LearnSetup {
            neurons: self.som.neurons,
            map_cameras: self.som.map_cameras,
            init: self.som.init,
            learn: self.som.learn,
        }
    }

    /// Reads and validates a config file.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and validates config text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let raw: raw::RawConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_string(),
            message: one_line(&e.to_string()),
        })?;
        validate::validate(raw).map_err(|(field, message)| ConfigError::Invalid {
            path: origin.to_string(),
            field,
            message,
        })
    }
}

/// Folds the TOML reader's multi-line message (with its source excerpt) into
/// one line.
fn one_line(s: &str) -> String {
    let mut parts: Vec<&str> = s
        .lines()
        .map(str::trim)
        .filter(|l| {
            !l.is_empty() && !l.starts_with('|') && !l.chars().all(|c| c == '^' || c == ' ')
        })
        .collect();
    parts.dedup();
    parts.join(": ")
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
    }

    #[test]
    fn group_values_are_checked() {
        let zero = with("period_us = 1000", "period_us = 0");
        assert_eq!(invalid_field(&zero), "group.period_us");
        let late = with("frame_deadline_ratio = 0.6", "frame_deadline_ratio = 1.0");
        assert_eq!(invalid_field(&late), "group.frame_deadline_ratio");
        let c = Config::from_toml_str(DEFAULT, "default.toml").unwrap();
        assert_eq!(c.group.period_us, 1000);
        let res = with("resolution_px = [512, 512]", "resolution_px = [640, 480]");
        assert_eq!(invalid_field(&res), "cameras[0].resolution_px");
        let huge = with("goal_settle_cycles = 15", "goal_settle_cycles = 1000000");
        assert_eq!(invalid_field(&huge), "group.goal_settle_cycles");
        assert_eq!(c.control_params().goal_settle_cycles, 15);
    }

    #[test]
    fn unknown_key_is_named() {
        let e = Config::from_toml_str(&with("[training]", "[training]\nbogus_key = 3"), "t.toml")
            .unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("bogus_key") && !msg.contains('\n'), "{msg}");
    }

    #[test]
    fn nan_and_out_of_range_values_name_their_field() {
        assert_eq!(
            invalid_field(&with("d0_m = 0.05", "d0_m = nan")),
            "som.d0_m"
        );
        assert_eq!(
            invalid_field(&with("neurons = 240", "neurons = 1")),
            "som.neurons"
        );
        assert_eq!(
            invalid_field(&with(
                "limits_deg = [-30.0, 135.0]",
                "limits_deg = [40.0, 10.0]"
            )),
            "arm.joints[1].limits_deg"
        );
        assert_eq!(
            invalid_field(&with("map1_cameras = [1, 3]", "map1_cameras = [3, 3]")),
            "som.map1_cameras"
        );
        assert_eq!(
            invalid_field(&with(
                "output_rule = \"trapezoid\"",
                "output_rule = \"cubic\""
            )),
            "som.output_rule"
        );
    }

    #[test]
    fn wrong_type_is_a_parse_error() {
        let e = Config::from_toml_str(&with("neurons = 240", "neurons = \"many\""), "t.toml")
            .unwrap_err();
        assert!(matches!(e, ConfigError::Parse { .. }), "{e}");
    }

    #[test]
    fn missing_file_is_an_io_error() {
        assert!(matches!(
            Config::load("/nonexistent/x.toml").unwrap_err(),
            ConfigError::Io { .. }
        ));
    }
}
