//! Coupled learning of two maps, the paper's Eq. (8)–(24).
//!
//! One trial, for a target seen by at least one map (Section 2.3):
//! 1. Each map that sees the target ranks its neurons by distance to it
//!    (Eq. 8).
//! 2. One map, the *commander*, outputs θ0 (Eq. 9); the cell moves there and
//!    the cameras see the end effector at v0.
//! 3. The commander takes one visual-feedback step to θ1 (Eq. 10); the cell
//!    measures v1.
//! 4. Every map that sees the target (and the end effector at both poses)
//!    updates W, J, ξ_M, ξ_O and θ (Eq. 11–24) from the *same* θ0, θ1 with its
//!    *own* image observations. Because the non-commanding map is pulled
//!    towards poses the commander chose, the two maps come to give the same
//!    pose for targets both see.
//!
//! Readings of the printed equations (README, "Reading the paper"):
//! - Eq. (10) adds θ_i twice as printed. We read it as the evident
//!   visual-feedback step `θ1 = θ0 + Σ g J_i† (u_t − v0) / Σ g`.
//! - Eq. (17) mixes θ^out and θ^n in its superscripts. We read
//!   `θ_jk = θ_k − θ_j` as the difference of the joint angles of the order-0
//!   and order-1 neurons j and k, whose manipulabilities give H_M,jk.
//! - Eq. (20) likewise: `θ_01 = θ1^out − θ0^out`, the executed feedback step.
//! - H_M of neuron i is computed from its learned J_i (nothing else is known
//!   about the arm) as the product of the three largest singular values.
//!
//! Two additions the paper leaves implicit, both documented in config:
//! - Exploration: a small Gaussian term on θ1 (decaying to zero). The
//!   Widrow–Hoff rules of Eq. (14) and (20) only learn along the executed
//!   step θ01, and the pure feedback step J†(u − v0) lies in J's row space,
//!   so without it the null-space columns of J and the null-space component
//!   of ξ_O, which is exactly the part obstacle avoidance needs, would never
//!   be learned.
//! - Babbling: a fresh map's outputs may leave the end effector out of view
//!   (the controller knows nothing of where the arm is). Then the learner
//!   tries random poses around θ0 until a map sees the end effector, and
//!   learns that trial with the observed position as its target. Eq. (11)–(24)
//!   hold for any target; the feedback step is then zero and θ01 is pure
//!   exploration. As soon as outputs land in view, babbling stops by itself.
//! - A trust region: J† steps are limited to `max_step_rad`, so that early,
//!   badly conditioned Jacobians cannot throw the arm across its range.

use crate::map::{neighbours, order_weight, Map, OutputRule, Ranking};
use crate::{InVec, JointVec, Real};
use rand::Rng;
use vm_cell::{Cell, TargetView};

/// A value that decays over training: `start · (end/start)^t` for progress
/// `t ∈ [0, 1]` when both are positive, linear otherwise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    /// Value at the start of training.
    pub start: Real,
    /// Value at the end of training.
    pub end: Real,
}

impl Schedule {
    /// A constant schedule.
    pub const fn constant(v: Real) -> Self {
        Self { start: v, end: v }
    }

    /// The value at progress `t` (clamped into `[0, 1]`).
    pub fn at(&self, t: Real) -> Real {
        let t = t.clamp(0.0, 1.0);
        if self.start > 0.0 && self.end > 0.0 {
            self.start * (self.end / self.start).powf(t)
        } else {
            self.start + (self.end - self.start) * t
        }
    }
}

/// Every decaying coefficient of the learning.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedules {
    /// ε_W of Eq. (11).
    pub eps_w: Schedule,
    /// ε_J of Eq. (12).
    pub eps_j: Schedule,
    /// ε_θ of Eq. (21).
    pub eps_theta: Schedule,
    /// ε_ξM of Eq. (15).
    pub eps_xi_m: Schedule,
    /// ε_ξO of Eq. (18).
    pub eps_xi_o: Schedule,
    /// λ^n of Eq. (8)–(9): the learning neighbourhood (in neuron orders).
    pub lambda: Schedule,
    /// k_p of Eq. (23): gain of the null-space motion along ξ, radians per
    /// unit of H gradient.
    pub kp: Schedule,
    /// Standard deviation of the exploration added to θ1, radians.
    pub explore_rad: Schedule,
    /// Standard deviation of exploration added to θ1 *in the null space*
    /// of the commander's blended J, radians.
    pub explore_null_rad: Schedule,
}

/// Which manipulability the ξ_M gradient is learned for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Manipulability {
    /// H_M = Π σ_k, Eq. (4) with the rank fix: the paper's variant.
    Paper,
    /// ln Π σ_k. Same maximiser along the self-motion, but its null-space
    /// gradient does not depend on the cameras (the camera factor of Π σ is
    /// constant while the end effector stays put), so the two maps climb the
    /// same landscape at the same rate.
    Log,
}

/// Which executed pose anchors θ_desire of Eq. (23).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Anchor {
    /// θ_desire = θ0 + J_i† (W_i − v0) + null-space term: the paper's variant.
    Paper,
    /// The same from θ1 and v1: after the feedback step the end effector is
    /// closer to the target, so the linear J† extrapolation to W_i errs less.
    Feedback,
}

/// All learning parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LearnParams {
    /// The decaying coefficients.
    pub schedules: Schedules,
    /// ε of Eq. (3): weights at or below it count as zero.
    pub weight_cutoff: Real,
    /// α1 of Eq. (6): weight of the manipulability term.
    pub alpha_m: Real,
    /// α2 of Eq. (6): weight of the obstacle term.
    pub alpha_o: Real,
    /// D0 of Eq. (5), metres.
    pub d0_m: Real,
    /// Variant of H_M.
    pub manipulability: Manipulability,
    /// Variant of θ_desire.
    pub anchor: Anchor,
    /// Largest joint-space step a J† term may take, radians (Euclidean).
    pub max_step_rad: Real,
    /// Babbling: when the commander cannot see the end effector at θ0, up to
    /// this many random poses around θ0 are tried until a map sees it.
    pub babble_tries: usize,
    /// Standard deviation of a babbling move, radians per joint.
    pub babble_rad: Real,
    /// Training progress (0..1) after which the learner no longer babbles:
    /// a babbling pose has a random redundancy choice, and pulling trained
    /// neurons towards it late in training costs them pixels of accuracy.
    /// Later trials whose end effector no map sees are skipped.
    pub babble_until: Real,
    /// How θ_desire's task term of Eq. (23) extrapolates from the executed
    /// pose to W_i. [`OutputRule::Paper`]: `J_i† (W_i − v)`, which carries the
    /// curvature error `½ dᵀ H d` into every θ update, so the neurons learn a
    /// biased θ_i. [`OutputRule::Trapezoid`]: `½ (J_i† + Ĵ†) (W_i − v)` with
    /// `Ĵ†` blended over the ranked neurons, which cancels that term.
    pub desire_rule: OutputRule,
    /// When W_i moves by ΔW (Eq. 11), also move θ_i by `J_i† ΔW`, so that
    /// θ_i keeps reaching W_i instead of lagging behind it at rate ε_θ. W
    /// keeps jittering by about `sqrt(ε_W / 2)` times the spread of its
    /// inputs; without the carry that jitter becomes θ error. `false` is the
    /// paper.
    pub carry_theta: bool,
}

/// Why a trial did not update the maps, or how it did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StepOutcome {
    /// Neither map's cameras both see the target.
    TargetUnseen,
    /// The commander's cameras did not both see the end effector at θ0.
    EndEffectorUnseen,
    /// The maps learned.
    Learned {
        /// Index of the map that commanded the arm.
        commander: usize,
        /// Which maps updated.
        updated: [bool; 2],
        /// Commander's image error at θ0 (mean over its two cameras), px.
        error_px: Real,
        /// The same after the feedback step, at θ1, px.
        error_after_feedback_px: Real,
        /// Whether the trial learned from a babbling pose (then the errors
        /// are not errors on the presented target).
        babbled: bool,
    },
}

/// Counters over a learner's life.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LearnStats {
    /// Trials attempted.
    pub trials: u64,
    /// Trials where each map updated.
    pub updates: [u64; 2],
    /// Trials where each map commanded.
    pub commanded: [u64; 2],
    /// Trials skipped because no map saw the target.
    pub target_unseen: u64,
    /// Trials skipped because the end effector was not seen, even babbling.
    pub end_effector_unseen: u64,
    /// Trials that learned from a babbling pose instead of the target.
    pub babbled: u64,
    /// Commanded poses at which the cell measured a link inside an
    /// obstacle (a negative clearance): what the learning costs the arm.
    pub colliding_moves: u64,
    /// Poses commanded.
    pub moves: u64,
}

impl LearnStats {
    fn count_move(&mut self, m: &vm_cell::Measurement) {
        self.moves += 1;
        self.colliding_moves += u64::from(m.clearances().iter().any(|&d| d < 0.0));
    }
}

/// H_O of Eq. (5): `Σ_l (1 − D0 / (d_l + D0))`; grows with clearance. For a
/// penetrating link (d < 0) Eq. (5) is continued linearly, `d / D0`, with the
/// same value and slope at contact, so a pose inside an obstacle still has a
/// gradient out of it (Eq. 5 itself would be flat at a clearance of 0).
pub fn obstacle_term(clearances_m: &[Real], d0_m: Real) -> Real {
    clearances_m
        .iter()
        .map(|&d| {
            if d == Real::INFINITY {
                1.0
            } else if d >= 0.0 {
                1.0 - d0_m / (d + d0_m)
            } else {
                d / d0_m
            }
        })
        .sum()
}

/// Mean over the two cameras of the pixel distance between two map inputs.
pub fn image_error_px(a: &InVec, b: &InVec) -> Real {
    let d = a - b;
    0.5 * ((d[0] * d[0] + d[1] * d[1]).sqrt() + (d[2] * d[2] + d[3] * d[3]).sqrt())
}

/// Eq. (14): the Widrow–Hoff correction `ΔJ = (v01 − J θ01) θ01ᵀ / |θ01|²`
/// of a Jacobian from one executed step `θ01` and its observed image motion
/// `v01`. Zero for a vanishing step.
pub fn widrow_hoff_delta(
    jac: &crate::Jacobian,
    theta01: &JointVec,
    v01: &InVec,
) -> crate::Jacobian {
    let t2 = theta01.norm_squared();
    if t2 <= 1e-16 {
        return crate::Jacobian::zeros();
    }
    (v01 - jac * theta01) * theta01.transpose() / t2
}

fn limit_norm(v: JointVec, max: Real) -> JointVec {
    let n = v.norm();
    if n > max && n > 0.0 {
        v * (max / n)
    } else {
        v
    }
}

/// Two maps that learn from the same trials.
pub struct CoupledLearner {
    maps: [Map; 2],
    params: LearnParams,
    rankings: [Ranking; 2],
    stats: LearnStats,
}

impl CoupledLearner {
    /// A learner over two maps with the same joint count.
    pub fn new(maps: [Map; 2], params: LearnParams) -> Self {
        let rankings = [
            Ranking::with_capacity(maps[0].len()),
            Ranking::with_capacity(maps[1].len()),
        ];
        Self {
            maps,
            params,
            rankings,
            stats: LearnStats::default(),
        }
    }

    /// The maps as learned so far.
    pub fn maps(&self) -> &[Map; 2] {
        &self.maps
    }

    /// Gives the maps back.
    pub fn into_maps(self) -> [Map; 2] {
        self.maps
    }

    /// Counters so far.
    pub fn stats(&self) -> LearnStats {
        self.stats
    }

    /// The parameters.
    pub fn params(&self) -> &LearnParams {
        &self.params
    }

    fn h_m(&self, raw: Real) -> Real {
        match self.params.manipulability {
            Manipulability::Paper => raw,
            // A rank-deficient J (volume 0) must not give -inf.
            Manipulability::Log => raw.max(1e-300).ln(),
        }
    }

    /// One learning trial (steps 1–5 of Section 2.3) at training progress
    /// `progress ∈ [0, 1]`.
    pub fn step<C: Cell, R: Rng>(
        &mut self,
        cell: &mut C,
        target: &TargetView,
        progress: Real,
        rng: &mut R,
    ) -> Result<StepOutcome, C::Error> {
        let p = self.params;
        let s = p.schedules;
        let n_joints = self.maps[0].n_joints();
        self.stats.trials += 1;
        let u = [
            self.maps[0].input_from(&target.image),
            self.maps[1].input_from(&target.image),
        ];
        let commander = match u {
            [Some(_), Some(_)] => usize::from(rng.random_bool(0.5)),
            [Some(_), None] => 0,
            [None, Some(_)] => 1,
            [None, None] => {
                self.stats.target_unseen += 1;
                return Ok(StepOutcome::TargetUnseen);
            }
        };
        let lambda = s.lambda.at(progress);
        let mut u = u;
        self.rank_for(&u, lambda);
        let uc0 = u[commander].expect("commander sees the target");
        let mc = &self.maps[commander];
        // Eq. (9): θ0.
        let theta0_cmd = mc.blend(
            self.rankings[commander].ranked(),
            |o| order_weight(o, lambda),
            |i| uc0 - mc.neurons()[i].w,
            true,
        );
        let mut meas0 = cell.move_to(&theta0_cmd.as_slice()[..n_joints])?;
        self.stats.count_move(&meas0);
        let mut commander = commander;
        let mut babbled = false;
        let other = 1 - commander;
        if self.maps[commander]
            .input_from(&meas0.end_effector)
            .is_none()
            && u[other].is_some()
            && self.maps[other].input_from(&meas0.end_effector).is_some()
        {
            // The other map sees both the target and the end effector: let it
            // take the feedback step instead of babbling.
            commander = other;
        }
        if self.maps[commander]
            .input_from(&meas0.end_effector)
            .is_none()
        {
            if progress >= p.babble_until {
                self.stats.end_effector_unseen += 1;
                return Ok(StepOutcome::EndEffectorUnseen);
            }
            // Babble until some map sees the end effector, then learn with
            // the observed position as target.
            match self.babble(cell, &theta0_cmd, &meas0, commander, rng)? {
                Some((c, seen, mb)) => {
                    commander = c;
                    u = seen;
                    meas0 = mb;
                }
                None => {
                    self.stats.end_effector_unseen += 1;
                    return Ok(StepOutcome::EndEffectorUnseen);
                }
            }
            self.stats.babbled += 1;
            babbled = true;
            self.rank_for(&u, lambda);
        }
        let uc = u[commander].expect("commander has a target");
        let mc = &self.maps[commander];
        let ranked_c = self.rankings[commander].ranked();
        let theta0 = JointVec::from_column_slice(&meas0.joint_rad);
        let v0c = mc
            .input_from(&meas0.end_effector)
            .expect("commander sees the end effector");

        // Eq. (10), read as a feedback step, plus exploration.
        let fb = mc.blend(ranked_c, |o| order_weight(o, lambda), |_| uc - v0c, false);
        let mut theta1_cmd = theta0 + limit_norm(fb, p.max_step_rad);
        self.explore(&mut theta1_cmd, commander, lambda, progress, rng);
        let meas1 = cell.move_to(&theta1_cmd.as_slice()[..n_joints])?;
        self.stats.count_move(&meas1);
        let theta1 = JointVec::from_column_slice(&meas1.joint_rad);
        let error_px = image_error_px(&uc, &v0c);
        let error_after_feedback_px = mc
            .input_from(&meas1.end_effector)
            .map_or(Real::NAN, |v1| image_error_px(&uc, &v1));

        let h_o0 = obstacle_term(meas0.clearances(), p.d0_m);
        let h_o1 = obstacle_term(meas1.clearances(), p.d0_m);
        let mut updated = [false; 2];
        for m in 0..2 {
            let Some(um) = u[m] else { continue };
            let (Some(v0), Some(v1)) = (
                self.maps[m].input_from(&meas0.end_effector),
                self.maps[m].input_from(&meas1.end_effector),
            ) else {
                continue;
            };
            let trial = Trial {
                u: um,
                v0,
                v1,
                theta0,
                theta1,
                h_o01: h_o1 - h_o0,
                lambda,
                progress,
            };
            self.update_map(m, &trial);
            updated[m] = true;
            self.stats.updates[m] += 1;
        }
        self.stats.commanded[commander] += 1;
        Ok(StepOutcome::Learned {
            commander,
            updated,
            error_px,
            error_after_feedback_px,
            babbled,
        })
    }

    /// Babbling: random poses around `theta0_cmd` until some map sees the
    /// end effector. Returns the new commander, each map's sighting of the
    /// end effector (the trial's targets) and the measurement there; `None`
    /// when no try was seen.
    #[allow(clippy::type_complexity)]
    fn babble<C: Cell, R: Rng>(
        &mut self,
        cell: &mut C,
        theta0_cmd: &JointVec,
        meas0: &vm_cell::Measurement,
        commander: usize,
        rng: &mut R,
    ) -> Result<Option<(usize, [Option<InVec>; 2], vm_cell::Measurement)>, C::Error> {
        let p = self.params;
        let n_joints = self.maps[0].n_joints();
        for _ in 0..p.babble_tries {
            let mut tb = JointVec::from_column_slice(&meas0.joint_rad);
            for k in 0..n_joints {
                tb[k] = theta0_cmd[k] + p.babble_rad * gaussian(rng);
            }
            let mb = cell.move_to(&tb.as_slice()[..n_joints])?;
            self.stats.count_move(&mb);
            let seen = [
                self.maps[0].input_from(&mb.end_effector),
                self.maps[1].input_from(&mb.end_effector),
            ];
            if seen.iter().any(Option::is_some) {
                let c = if seen[commander].is_some() {
                    commander
                } else {
                    1 - commander
                };
                return Ok(Some((c, seen, mb)));
            }
        }
        Ok(None)
    }

    /// The exploration added to the feedback step θ1: Gaussian noise, and a
    /// step in the commander's null space.
    fn explore<R: Rng>(
        &self,
        theta1_cmd: &mut JointVec,
        commander: usize,
        lambda: Real,
        progress: Real,
        rng: &mut R,
    ) {
        let s = self.params.schedules;
        let n_joints = self.maps[0].n_joints();
        let sigma = s.explore_rad.at(progress);
        if sigma > 0.0 {
            for k in 0..n_joints {
                theta1_cmd[k] += sigma * gaussian(rng);
            }
        }
        let sigma_null = s.explore_null_rad.at(progress);
        if sigma_null > 0.0 {
            // Null-space exploration: a step the end effector (to first
            // order) does not feel, so it can be large enough to measure how
            // H_O changes along the self-motion, which is what ξ_O needs.
            let (jbar, pbar) = self.maps[commander]
                .mean_jacobians(self.rankings[commander].ranked(), |o| {
                    order_weight(o, lambda)
                });
            let mut eta = JointVec::zeros();
            for k in 0..n_joints {
                eta[k] = sigma_null * gaussian(rng);
            }
            *theta1_cmd += eta - pbar * (jbar * eta);
        }
    }

    /// Eq. (8) for every map that has a target.
    fn rank_for(&mut self, u: &[Option<InVec>; 2], lambda: Real) {
        for m in 0..2 {
            if let Some(um) = &u[m] {
                let k = neighbours(lambda, self.params.weight_cutoff, self.maps[m].len());
                self.maps[m].rank_neurons(um, k, &mut self.rankings[m]);
            }
        }
    }

    /// Section 2.4: updates every ranked neuron of map `m` from one trial.
    fn update_map(&mut self, m: usize, t: &Trial) {
        let p = self.params;
        let s = p.schedules;
        let (eps_w, eps_j, eps_theta) = (
            s.eps_w.at(t.progress),
            s.eps_j.at(t.progress),
            s.eps_theta.at(t.progress),
        );
        let (eps_xm, eps_xo, kp) = (
            s.eps_xi_m.at(t.progress),
            s.eps_xi_o.at(t.progress),
            s.kp.at(t.progress),
        );
        let (theta_a, v_a) = match p.anchor {
            Anchor::Paper => (t.theta0, t.v0),
            Anchor::Feedback => (t.theta1, t.v1),
        };
        let theta01 = t.theta1 - t.theta0;
        let v01 = t.v1 - t.v0;
        let t01_sq = theta01.norm_squared();
        const TINY_SQ: Real = 1e-16;

        // Eq. (16)–(17): H_M difference between the order-0 and order-1 neurons.
        let ranked_len = self.rankings[m].ranked().len();
        let (h_mjk, theta_jk) = if ranked_len >= 2 {
            let j = self.rankings[m].ranked()[0].1 as usize;
            let k = self.rankings[m].ranked()[1].1 as usize;
            let map = &self.maps[m];
            let h = self.h_m(map.manipulability(k)) - self.h_m(map.manipulability(j));
            (h, map.neurons()[k].theta - map.neurons()[j].theta)
        } else {
            (0.0, JointVec::zeros())
        };
        let tjk_sq = theta_jk.norm_squared();

        // Ĵ†: the slope blended over the ranked neurons, for the trapezoid rule.
        self.rankings[m].weigh(t.lambda);
        let ranking = &self.rankings[m];
        let pinv_blend = match p.desire_rule {
            OutputRule::Paper => None,
            OutputRule::Trapezoid => {
                Some(self.maps[m].slope_for(ranking.ranked(), ranking.weights(), t.lambda, &v_a))
            }
        };
        let map = &mut self.maps[m];
        for order in 0..ranked_len {
            let i = ranking.ranked()[order].1 as usize;
            let g = ranking.weights()[order];
            let pinv = *map.pinv(i);
            let n = map.neurons()[i];

            // Eq. (23)–(24): θ_desire and Δθ, from the old W, J, ξ.
            let xi = n.xi_m * p.alpha_m + n.xi_o * p.alpha_o;
            let slope = match &pinv_blend {
                None => pinv,
                Some(b) => (pinv + b) * 0.5,
            };
            let task = limit_norm(slope * (n.w - v_a), p.max_step_rad);
            let null = xi - pinv * (n.jac * xi);
            let d_theta = theta_a - n.theta + task + null * kp;

            let nm = &mut map.neurons_mut()[i];
            // Eq. (11).
            let dw = (t.u - n.w) * (eps_w * g);
            nm.w += dw;
            if p.carry_theta {
                nm.theta += pinv * dw;
            }
            if t01_sq > TINY_SQ {
                // Eq. (12)–(14): Widrow–Hoff on the executed step.
                nm.jac += widrow_hoff_delta(&n.jac, &theta01, &v01) * (eps_j * g);
                // Eq. (18)–(20).
                let r = t.h_o01 - n.xi_o.dot(&theta01);
                nm.xi_o += theta01 * (eps_xo * g * r / t01_sq);
            }
            if tjk_sq > TINY_SQ {
                // Eq. (15)–(17).
                let r = h_mjk - n.xi_m.dot(&theta_jk);
                nm.xi_m += theta_jk * (eps_xm * g * r / tjk_sq);
            }
            // Eq. (21)–(22).
            nm.theta += d_theta * (eps_theta * g);
        }
        // Each neuron's update above reads its own pseudo-inverse, before
        // the refresh, and no other neuron's: the refreshes can wait until
        // every update is done, and then run side by side.
        map.refresh_ranked(ranking.ranked());
    }
}

/// One trial's observations, in one map's image space.
struct Trial {
    u: InVec,
    v0: InVec,
    v1: InVec,
    theta0: JointVec,
    theta1: JointVec,
    h_o01: Real,
    lambda: Real,
    progress: Real,
}

/// A standard normal deviate (Box–Muller), from any `Rng`.
fn gaussian<R: Rng>(rng: &mut R) -> Real {
    let u1: Real = rng.random_range(Real::MIN_POSITIVE..1.0);
    let u2: Real = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_decays_geometrically_and_linearly() {
        let s = Schedule {
            start: 1.0,
            end: 0.01,
        };
        assert!((s.at(0.0) - 1.0).abs() < 1e-12);
        assert!((s.at(0.5) - 0.1).abs() < 1e-12);
        assert!((s.at(1.0) - 0.01).abs() < 1e-12);
        let l = Schedule {
            start: 0.5,
            end: 0.0,
        };
        assert!((l.at(0.5) - 0.25).abs() < 1e-12);
        assert_eq!(Schedule::constant(3.0).at(0.7), 3.0);
    }

    #[test]
    fn obstacle_term_is_eq_5() {
        // d = D0 gives 1/2 per link; infinitely far gives 1; touching gives 0.
        let h = obstacle_term(&[0.1, f64::INFINITY, 0.0], 0.1);
        assert!((h - 1.5).abs() < 1e-12);
        // Inside an obstacle it keeps falling, continuously.
        assert!((obstacle_term(&[-0.05], 0.1) + 0.5).abs() < 1e-12);
    }
}
