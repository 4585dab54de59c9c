//! The maps' part of the config (`[som]`): sizes, camera pairs, learning
//! schedules and the output rule. It holds nothing about the arm or the
//! cameras beyond which camera indices each map reads.

use crate::{
    Anchor, LearnParams, Manipulability, MapInit, OutputParams, OutputRule, RankPolicy, Schedule,
    Schedules,
};
use vm_cell::NUM_CAMERAS;
use vm_config::check::{err, positive, range, VResult};
use vm_config::raw::RawSom;
use vm_config::{ConfigError, Document};

/// The learner's and controller's part of the config. Holds nothing about
/// the arm or the cameras beyond which camera indices each map reads.
#[derive(Clone, Debug, PartialEq)]
pub struct SomConfig {
    /// Neurons per map.
    pub neurons: usize,
    /// Camera indices (0-based) of map 1 and map 2.
    pub map_cameras: [[usize; 2]; 2],
    /// How fresh maps start.
    pub init: MapInit,
    /// Learning coefficients and variants.
    pub learn: LearnParams,
    /// Output after learning (Eq. 2–3).
    pub output: OutputParams,
}

impl SomConfig {
    /// Validates the `[som]` part of `doc` for an arm of `n_joints` joints.
    pub fn from_document(doc: &Document, n_joints: usize) -> Result<Self, ConfigError> {
        doc.section(|r| validate_som(&r.som, n_joints))
    }
}

fn schedule(field: &str, s: [f64; 2], lo: f64, hi: f64) -> VResult<Schedule> {
    range(&format!("{field}[0]"), s[0], lo, hi)?;
    range(&format!("{field}[1]"), s[1], lo, hi)?;
    Ok(Schedule {
        start: s[0],
        end: s[1],
    })
}

fn output_rule(field: &str, v: &str) -> VResult<OutputRule> {
    match v {
        "paper" => Ok(OutputRule::Paper),
        "trapezoid" => Ok(OutputRule::Trapezoid),
        other => err(
            field,
            format!("must be \"paper\" or \"trapezoid\", got \"{other}\""),
        ),
    }
}

/// Validates `[som]` for an arm of `n_joints` joints.
pub fn validate_som(s: &RawSom, n_joints: usize) -> VResult<SomConfig> {
    let neurons = range("som.neurons", s.neurons as f64, 2.0, 100_000.0)? as usize;
    let mut map_cameras = [[0usize; 2]; 2];
    for (m, (name, cams)) in [
        ("som.map1_cameras", s.map1_cameras),
        ("som.map2_cameras", s.map2_cameras),
    ]
    .into_iter()
    .enumerate()
    {
        if cams[0] == cams[1] || cams.iter().any(|&c| c == 0 || c > NUM_CAMERAS) {
            return err(
                name,
                format!("must be two different camera numbers in 1..={NUM_CAMERAS}, got {cams:?}"),
            );
        }
        map_cameras[m] = [cams[0] - 1, cams[1] - 1];
    }
    let rank = RankPolicy {
        max_rank: range("som.jacobian_rank", s.jacobian_rank as f64, 1.0, 4.0)? as usize,
        relative_tolerance: range(
            "som.pinv_relative_tolerance",
            s.pinv_relative_tolerance,
            0.0,
            1.0,
        )?,
    };
    if rank.max_rank > n_joints {
        return err(
            "som.jacobian_rank",
            format!(
                "cannot exceed the joint count {n_joints}, got {}",
                rank.max_rank
            ),
        );
    }
    let manipulability = match s.manipulability.as_str() {
        "paper" => Manipulability::Paper,
        "log" => Manipulability::Log,
        other => {
            return err(
                "som.manipulability",
                format!("must be \"paper\" or \"log\", got \"{other}\""),
            )
        }
    };
    let anchor = match s.anchor.as_str() {
        "paper" => Anchor::Paper,
        "feedback" => Anchor::Feedback,
        other => {
            return err(
                "som.anchor",
                format!("must be \"paper\" or \"feedback\", got \"{other}\""),
            )
        }
    };
    let rule = output_rule("som.output_rule", &s.output_rule)?;
    let desire_rule = output_rule("som.desire_rule", &s.desire_rule)?;
    let weight_cutoff = range("som.weight_cutoff", s.weight_cutoff, 1e-12, 0.999)?;
    let sc = &s.schedule;
    let schedules = Schedules {
        eps_w: schedule("som.schedule.eps_w", sc.eps_w, 0.0, 1.0)?,
        eps_j: schedule("som.schedule.eps_j", sc.eps_j, 0.0, 1.0)?,
        eps_theta: schedule("som.schedule.eps_theta", sc.eps_theta, 0.0, 1.0)?,
        eps_xi_m: schedule("som.schedule.eps_xi_m", sc.eps_xi_m, 0.0, 1.0)?,
        eps_xi_o: schedule("som.schedule.eps_xi_o", sc.eps_xi_o, 0.0, 1.0)?,
        lambda: schedule("som.schedule.lambda", sc.lambda, 0.0, neurons as f64)?,
        kp: schedule("som.schedule.kp", sc.kp, 0.0, 100.0)?,
        explore_rad: schedule("som.schedule.explore_rad", sc.explore_rad, 0.0, 1.0)?,
        explore_null_rad: schedule(
            "som.schedule.explore_null_rad",
            sc.explore_null_rad,
            0.0,
            1.0,
        )?,
    };
    Ok(SomConfig {
        neurons,
        map_cameras,
        init: MapInit {
            theta_spread_rad: range(
                "som.init_theta_spread_rad",
                s.init_theta_spread_rad,
                0.0,
                3.2,
            )?,
            jacobian_scale_px_per_rad: range(
                "som.init_jacobian_px_per_rad",
                s.init_jacobian_px_per_rad,
                0.0,
                1e6,
            )?,
            rank,
        },
        learn: LearnParams {
            schedules,
            weight_cutoff,
            alpha_m: range("som.alpha_manipulability", s.alpha_manipulability, 0.0, 1e6)?,
            alpha_o: range("som.alpha_obstacle", s.alpha_obstacle, 0.0, 1e6)?,
            d0_m: positive("som.d0_m", s.d0_m)?,
            manipulability,
            anchor,
            max_step_rad: positive("som.max_step_rad", s.max_step_rad)?,
            babble_tries: range("som.babble_tries", s.babble_tries as f64, 0.0, 10_000.0)? as usize,
            babble_rad: range("som.babble_rad", s.babble_rad, 0.0, 10.0)?,
            babble_until: range("som.babble_until", s.babble_until, 0.0, 1.0)?,
            desire_rule,
            carry_theta: s.carry_theta,
        },
        output: OutputParams {
            lambda: range("som.output_lambda", s.output_lambda, 0.0, neurons as f64)?,
            weight_cutoff: range(
                "som.output_weight_cutoff",
                s.output_weight_cutoff,
                1e-12,
                0.999,
            )?,
            rule,
            robust: s.output_robust,
        },
    })
}
