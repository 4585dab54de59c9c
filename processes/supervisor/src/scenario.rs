//! What a run does: a named scenario of the config, `random` goals, online
//! `learn`ing, or `idle`, and the start and goals each one runs.

use vm_node::BadInput;
use vm_sim::Config;
use vm_world::Vec3;

/// Goals drawn for the `random` scenario at the least.
pub const RANDOM_GOALS: usize = 200;

/// Goals a `random` run of `duration_s` is given: 3 a second (a goal took
/// about 1.1 s on the development VM, 0.5 s at the quickest), and at least
/// [`RANDOM_GOALS`], at most [`MAX_RANDOM_GOALS`] (drawn and judged in a
/// few seconds at the start). The same seed draws the same goals in the
/// same order however many are drawn.
pub fn random_goals(duration_s: Option<f64>) -> usize {
    duration_s.map_or(RANDOM_GOALS, |d| {
        RANDOM_GOALS
            .max((3.0 * d).ceil() as usize)
            .min(MAX_RANDOM_GOALS)
    })
}

/// The most goals a `random` run is given (some 6 hours of goals).
pub const MAX_RANDOM_GOALS: usize = 20_000;

/// The scenario of a run.
#[derive(Clone, Debug, PartialEq)]
pub enum Scenario {
    /// A `[[scenarios]]` entry of the config: one start, one goal.
    Named(vm_sim::Scenario),
    /// A new random goal each time the last one is reached.
    Random,
    /// The maps learn online through the group.
    Learn,
    /// No goal: the group runs and holds.
    Idle,
}

/// Where a scenario starts and which goals it shows, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Where the end effector starts (`None`: the arm's zero pose).
    pub start_m: Option<Vec3>,
    /// The goals, world m.
    pub goals: Vec<Vec3>,
    /// The camera (0-based) the controller plans one-map routes in.
    pub plan_camera: Option<usize>,
}

impl Scenario {
    /// The scenario called `name`: the config's own names first, then
    /// `random`, `learn` and `idle`.
    pub fn resolve(name: &str, cfg: &Config) -> Result<Self, BadInput> {
        if let Some(s) = cfg.scenarios.iter().find(|s| s.name == name) {
            return Ok(Self::Named(s.clone()));
        }
        match name {
            "random" => Ok(Self::Random),
            "learn" => Ok(Self::Learn),
            "idle" => Ok(Self::Idle),
            other => {
                let names: Vec<&str> = cfg.scenarios.iter().map(|s| s.name.as_str()).collect();
                Err(BadInput(format!(
                    "unknown scenario {other:?}; the config has {}, and there are \"random\", \"learn\" and \"idle\"",
                    names.join(", ")
                )))
            }
        }
    }

    /// Online learning.
    pub fn is_learning(&self) -> bool {
        matches!(self, Self::Learn)
    }

    /// The start and goals: `seed` draws the random goals and the learning
    /// targets (the targets offline training would draw); `learn_targets`
    /// and `random_goals` say how many of each.
    pub fn plan(
        &self,
        cfg: &Config,
        seed: u64,
        learn_targets: usize,
        random_goals: usize,
    ) -> anyhow::Result<Plan> {
        use vm_sim::streams::{derive, EVAL_TARGETS, TRAIN_TARGETS};
        let draw = |tag, n| -> anyhow::Result<Vec<Vec3>> {
            let (t, _) = vm_sim::train::sample_targets(cfg, derive(seed, tag), n)?;
            Ok(t.iter().map(|t| t.position_m).collect())
        };
        Ok(match self {
            Self::Named(s) => Plan {
                start_m: Some(s.start_m),
                goals: vec![s.goal_m],
                plan_camera: s.plan_camera,
            },
            Self::Learn => Plan {
                start_m: None,
                goals: draw(TRAIN_TARGETS, learn_targets)?,
                plan_camera: None,
            },
            Self::Random => {
                let pts = draw(EVAL_TARGETS, random_goals + 1)?;
                Plan {
                    start_m: Some(pts[0]),
                    goals: pts[1..].to_vec(),
                    plan_camera: None,
                }
            }
            Self::Idle => Plan {
                start_m: None,
                goals: vec![],
                plan_camera: None,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> Config {
        Config::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/default.toml"
        ))
        .unwrap()
    }

    #[test]
    fn names_resolve_to_scenarios_or_a_one_line_error_listing_them() {
        let cfg = cfg();
        assert!(
            matches!(Scenario::resolve("two-map", &cfg), Ok(Scenario::Named(s)) if s.name == "two-map")
        );
        assert_eq!(Scenario::resolve("idle", &cfg).unwrap(), Scenario::Idle);
        assert!(Scenario::resolve("learn", &cfg).unwrap().is_learning());
        let e = Scenario::resolve("tw0-map", &cfg).unwrap_err().0;
        assert!(
            e.contains("two-map") && e.contains("\"random\"") && !e.contains('\n'),
            "{e}"
        );
    }

    #[test]
    fn each_scenario_plans_its_start_and_goals() {
        let cfg = cfg();
        let named = Scenario::resolve("one-map", &cfg)
            .unwrap()
            .plan(&cfg, 1, 0, RANDOM_GOALS)
            .unwrap();
        assert_eq!(named.goals.len(), 1);
        assert_eq!(named.plan_camera, Some(0));
        assert_eq!(
            Scenario::Idle.plan(&cfg, 1, 0, RANDOM_GOALS).unwrap().goals,
            vec![]
        );
        let a = Scenario::Random.plan(&cfg, 4, 0, RANDOM_GOALS).unwrap();
        let b = Scenario::Random.plan(&cfg, 4, 0, RANDOM_GOALS).unwrap();
        assert_eq!(a, b, "the same seed draws the same goals");
        assert_eq!(a.goals.len(), RANDOM_GOALS);
        assert!(a.start_m.is_some());
        assert_eq!(
            Scenario::Learn
                .plan(&cfg, 1, 30, RANDOM_GOALS)
                .unwrap()
                .goals
                .len(),
            30
        );
        // A long run gets more goals; the first ones are the same.
        assert_eq!(random_goals(Some(600.0)), 1800);
        assert_eq!(random_goals(Some(15.0)), RANDOM_GOALS);
        assert_eq!(random_goals(Some(1e9)), MAX_RANDOM_GOALS);
        let long = Scenario::Random.plan(&cfg, 4, 0, 300).unwrap();
        assert_eq!(long.goals.len(), 300);
        assert_eq!(long.goals[..RANDOM_GOALS], a.goals[..]);
    }
}
