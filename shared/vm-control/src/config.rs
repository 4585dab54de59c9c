//! The controller's part of the config: `[planner]`, validated into
//! [`PlannerConfig`], and the cycle step's settings ([`control_params`])
//! from it, the maps' output rule and the group's controller keys.

use crate::{ControlParams, LearnSetup, RouteParams};
use vm_config::check::{range, VResult};
use vm_config::raw::RawConfig;
use vm_config::{ConfigError, Document, GroupConfig};
use vm_som::SomConfig;

/// Image-space planning settings.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannerConfig {
    /// The obstacle's image region is grown by this much, px.
    pub margin_px: f64,
    /// Step s of the descent, Eq. (29)-(30), px.
    pub step_px: f64,
    /// Relative residual the potential is solved to (where the path can go).
    pub relative_tolerance: f64,
    /// Most V-cycles per solve.
    pub max_iterations: usize,
    /// Mid-targets are taken this far apart along the planned path, px.
    pub mid_target_spacing_px: f64,
    /// Weight of the planned camera against the other in the match of a
    /// path point to its nearest example (1 = the paper's 4-D distance).
    pub mid_target_path_weight: f64,
    /// The arm moves between poses in joint steps of at most this, radians
    /// (every intermediate pose is checked for collision).
    pub joint_step_rad: f64,
    /// Visual-feedback corrections at each mid-target.
    pub feedback_steps: usize,
    /// A goal counts as reached within this image error, px.
    pub reach_tolerance_px: f64,
}

impl PlannerConfig {
    /// Validates the `[planner]` part of `doc`.
    pub fn from_document(doc: &Document) -> Result<Self, ConfigError> {
        doc.section(validate_planner)
    }

    /// The route planner's settings; `output`: the maps' output rule.
    pub fn route_params(&self, output: vm_som::OutputParams) -> RouteParams {
        RouteParams {
            margin_px: self.margin_px,
            step_px: self.step_px,
            relative_tolerance: self.relative_tolerance,
            max_iterations: self.max_iterations,
            mid_target_spacing_px: self.mid_target_spacing_px,
            mid_target_path_weight: self.mid_target_path_weight,
            output,
        }
    }
}

/// Validates `[planner]`.
pub fn validate_planner(raw: &RawConfig) -> VResult<PlannerConfig> {
    let p = &raw.planner;
    Ok(PlannerConfig {
        margin_px: range("planner.margin_px", p.margin_px, 0.0, 100.0)?,
        step_px: range("planner.step_px", p.step_px, 0.05, 50.0)?,
        relative_tolerance: range(
            "planner.relative_tolerance",
            p.relative_tolerance,
            1e-14,
            0.5,
        )?,
        max_iterations: range("planner.max_iterations", p.max_iterations as f64, 1.0, 1e7)?
            as usize,
        mid_target_spacing_px: range(
            "planner.mid_target_spacing_px",
            p.mid_target_spacing_px,
            0.5,
            200.0,
        )?,
        mid_target_path_weight: range(
            "planner.mid_target_path_weight",
            p.mid_target_path_weight,
            1.0,
            1e6,
        )?,
        joint_step_rad: range("planner.joint_step_deg", p.joint_step_deg, 0.01, 45.0)?.to_radians(),
        feedback_steps: range(
            "planner.feedback_steps",
            p.feedback_steps as f64,
            0.0,
            100.0,
        )? as usize,
        reach_tolerance_px: range(
            "planner.reach_tolerance_px",
            p.reach_tolerance_px,
            0.0,
            100.0,
        )?,
    })
}

/// The controller's cycle-step settings: the maps' output rule, the
/// planner's feedback and reach settings, and the joint-speed limit turned
/// into a step per cycle of the group's period.
pub fn control_params(
    som: &SomConfig,
    planner: &PlannerConfig,
    group: &GroupConfig,
) -> ControlParams {
    let period_s = group.period_us as f64 * 1e-6;
    ControlParams {
        output: som.output,
        feedback_steps: planner.feedback_steps,
        reach_tolerance_px: planner.reach_tolerance_px,
        max_step_rad: group.controller_max_joint_speed_radps * period_s,
        settle_rad: group.controller_settle_rad,
        goal_change_px: group.goal_change_px,
        goal_settle_cycles: group.goal_settle_cycles,
    }
}

impl LearnSetup {
    /// The learner's settings from the maps' part of the config.
    pub fn from_som(som: &SomConfig) -> Self {
        Self {
            neurons: som.neurons,
            map_cameras: som.map_cameras,
            init: som.init,
            learn: som.learn,
        }
    }
}
