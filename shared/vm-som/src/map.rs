//! One self-organizing map: neurons, ranking and the output of Eq. (2)–(3).

use crate::linalg::RankPolicy;
use crate::{InVec, Jacobian, JacobianPinv, JointVec, Real};
use rand::Rng;
use vm_cell::{MAX_JOINTS, NUM_CAMERAS};

/// The learned parameters of one neuron (the paper's Section 2.1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Neuron {
    /// W: position in the map's 4-D image space, pixels.
    pub w: InVec,
    /// J: image Jacobian, pixels per radian.
    pub jac: Jacobian,
    /// θ: joint angles that put the end effector at W, radians.
    pub theta: JointVec,
    /// ξ_M: learned gradient of the manipulability term H_M, per radian.
    pub xi_m: JointVec,
    /// ξ_O: learned gradient of the obstacle term H_O, per radian.
    pub xi_o: JointVec,
}

/// What is derived from a neuron's J, cached because every output needs it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Derived {
    pub pinv: JacobianPinv,
    /// Product of the kept singular values of J (see [`crate::linalg`]).
    pub manipulability: Real,
    /// Eigenvectors of `J Jᵀ`, the warm start of the next refresh.
    pub eigenvectors: nalgebra::Matrix4<Real>,
}

/// How a fresh map is initialised before learning.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapInit {
    /// θ starts uniform in `±theta_spread_rad` around zero.
    pub theta_spread_rad: Real,
    /// J starts with independent entries uniform in `±jacobian_scale_px_per_rad`.
    pub jacobian_scale_px_per_rad: Real,
    /// Rank and tolerance of every pseudo-inverse.
    pub rank: RankPolicy,
}

impl Default for MapInit {
    fn default() -> Self {
        Self {
            theta_spread_rad: 0.2,
            jacobian_scale_px_per_rad: 300.0,
            rank: RankPolicy::default(),
        }
    }
}

/// How the neurons' local linear models are combined at output.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputRule {
    /// Eq. (2): `Σ g (θ_i + J_i† (u − W_i)) / Σ g`. Each term errs by the
    /// curvature of θ(u) over the distance to its neuron, `½ dᵀ H d`.
    Paper,
    /// The trapezoid rule: each neuron integrates with the mean of its own
    /// J_i† and the slope Ĵ† estimated at the target,
    /// `Σ g (θ_i + ½ (J_i† + Ĵ†(u)) (u − W_i)) / Σ g`. The second-order terms
    /// of the two slopes cancel. Ĵ† comes from a local linear regression of
    /// the neighbours' J† (see `Map::slope_at`); it uses nothing but the
    /// learned neurons.
    Trapezoid,
}

/// Parameters of a map's output, Eq. (2)–(3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutputParams {
    /// λ of Eq. (3): neurons of order n get weight `exp(-n / λ)`.
    pub lambda: Real,
    /// ε of Eq. (3): weights at or below it count as zero.
    pub weight_cutoff: Real,
    /// How the local models are combined.
    pub rule: OutputRule,
    /// Down-weight neurons whose prediction disagrees with the others (see
    /// [`Map::output`]). `false` is the paper.
    pub robust: bool,
}

impl Default for OutputParams {
    fn default() -> Self {
        Self {
            lambda: 1.0,
            weight_cutoff: 1e-3,
            rule: OutputRule::Paper,
            robust: false,
        }
    }
}

impl OutputParams {
    /// How many neurons get a weight above the cutoff: orders `0..k`.
    pub fn neighbours(&self, n_neurons: usize) -> usize {
        neighbours(self.lambda, self.weight_cutoff, n_neurons)
    }
}

/// Distances sampled for [`keep_within`]'s threshold.
const SAMPLE: usize = 32;

/// Cuts `order` (at least `4 * SAMPLE` entries, every distance a number
/// from +0 to +∞, where `<=` is `total_cmp`'s order) down to the entries
/// no farther than a threshold: of [`SAMPLE`] distances spread over it,
/// the one four places past the share `keep` has of them. About
/// `keep / n + 4 / SAMPLE` of the entries pass. True if at least `keep`
/// did, and so all of the `keep` nearest (each is no farther than the
/// `keep`-th, which is no farther than the threshold); false if fewer did,
/// with `order` cut short all the same.
fn keep_within(order: &mut Vec<(Real, u32)>, keep: usize) -> bool {
    let n = order.len();
    let mut sample = [0.0; SAMPLE];
    for (j, s) in sample.iter_mut().enumerate() {
        *s = order[j * n / SAMPLE].0;
    }
    let at = ((keep * SAMPLE).div_ceil(n) + 4).min(SAMPLE - 1);
    let limit = *sample.select_nth_unstable_by(at, Real::total_cmp).1;
    let mut w = 0;
    for r in 0..n {
        let e = order[r];
        order[w] = e;
        w += (e.0 <= limit) as usize;
    }
    order.truncate(w);
    w >= keep
}

/// `(jbar * x).norm()` bit for bit, over the first `n_joints` columns
/// only: those past them are zero in every map's J (`from_parts` checks),
/// and their ±0 terms could change no more than the sign of a zero, which
/// the squares drop. The same products and sums as nalgebra's, in its
/// order: a column at a time, and the squares as (v0² + v2²) + (v1² + v3²)
/// onto a zero.
#[inline]
fn deviation(jbar: &Jacobian, x: &JointVec, n_joints: usize) -> Real {
    let mut v = [0.0; 4];
    for (r, v) in v.iter_mut().enumerate() {
        *v = jbar[(r, 0)] * x[0];
        for c in 1..n_joints {
            *v += jbar[(r, c)] * x[c];
        }
    }
    let mut sq = 0.0;
    sq += (v[0] * v[0] + v[2] * v[2]) + (v[1] * v[1] + v[3] * v[3]);
    sq.sqrt()
}

/// Number of orders n with `exp(-n/λ) > cutoff`, at least 1 and at most `n`.
pub(crate) fn neighbours(lambda: Real, cutoff: Real, n_neurons: usize) -> usize {
    if !(lambda > 0.0) {
        return 1;
    }
    // exp(-n/λ) > ε  ⇔  n < λ ln(1/ε)
    let bound = lambda * (1.0 / cutoff).ln();
    let k = if bound.is_finite() {
        (bound.ceil() as usize).max(1)
    } else {
        n_neurons
    };
    k.min(n_neurons)
}

/// The result of one output, Eq. (2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Output {
    /// θ^out, radians.
    pub theta_rad: JointVec,
    /// Index of the nearest neuron (order 0).
    pub nearest: usize,
    /// Image distance from the target to the nearest neuron's W, pixels.
    pub nearest_distance_px: Real,
    /// How many neurons contributed.
    pub neighbours: usize,
}

/// Reusable scratch space for ranking neurons; create once per map size so
/// that outputs do not allocate.
#[derive(Clone, Debug)]
pub struct Ranking {
    /// (squared distance, neuron index), best first after ranking.
    order: Vec<(Real, u32)>,
    /// Eq. (3)'s weight of each order `0..weights.len()` for the λ whose
    /// bits are `weights_for`: a lookup's λ is the same call after call, so
    /// its exponentials are taken once, not three times a neuron a call.
    weights: Vec<Real>,
    weights_for: Option<u64>,
}

impl Ranking {
    /// Scratch for maps of up to `n_neurons` neurons.
    pub fn with_capacity(n_neurons: usize) -> Self {
        Self {
            order: Vec::with_capacity(n_neurons),
            weights: Vec::with_capacity(n_neurons),
            weights_for: None,
        }
    }

    /// The ranked neurons from the last call, nearest first:
    /// `(squared distance px², index)`.
    pub fn ranked(&self) -> &[(Real, u32)] {
        &self.order
    }

    /// Makes [`Ranking::weights`] hold the ranked neurons' weights for
    /// `lambda` ([`order_weight`], bit for bit).
    pub(crate) fn weigh(&mut self, lambda: Real) {
        if self.weights_for != Some(lambda.to_bits()) {
            self.weights.clear();
            self.weights_for = Some(lambda.to_bits());
        }
        for order in self.weights.len()..self.order.len() {
            self.weights.push(order_weight(order, lambda));
        }
    }

    /// The ranked neurons' weights, order by order, as [`Ranking::weigh`]
    /// last made them (it must have been called since the ranking).
    pub(crate) fn weights(&self) -> &[Real] {
        &self.weights[..self.order.len()]
    }
}

/// Why a map could not be built from parts.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MapError {
    /// No neurons.
    #[error("a map needs at least 2 neurons, got {0}")]
    TooFewNeurons(usize),
    /// Joint count out of range.
    #[error("joint count {0} is outside 1..={max}", max = MAX_JOINTS)]
    BadJointCount(usize),
    /// A camera index is not 0, 1 or 2, or both are the same.
    #[error("map cameras {0:?} must be two different indices below {n}", n = NUM_CAMERAS)]
    BadCameras([usize; 2]),
    /// A parameter is NaN or infinite, or non-zero past the joint count.
    #[error("neuron {neuron}: {field} is not finite or is non-zero past joint {n_joints}")]
    BadValue {
        /// Neuron index.
        neuron: usize,
        /// Field name (w, jac, theta, xi_m, xi_o).
        field: &'static str,
        /// The map's joint count.
        n_joints: usize,
    },
}

/// A self-organizing map from one pair of cameras' image space to joint space.
#[derive(Clone, Debug)]
pub struct Map {
    cameras: [usize; 2],
    n_joints: usize,
    rank: RankPolicy,
    neurons: Vec<Neuron>,
    derived: Vec<Derived>,
}

impl Map {
    /// A fresh map: W taken from `w_seeds` (cycled if shorter than the map;
    /// neural-gas practice, image samples seen before learning), θ small
    /// random around zero, J random. `w_seeds.len()` is the neuron count.
    pub fn new_random<R: Rng>(
        cameras: [usize; 2],
        n_joints: usize,
        w_seeds: &[InVec],
        init: &MapInit,
        rng: &mut R,
    ) -> Result<Self, MapError> {
        let mut neurons = Vec::with_capacity(w_seeds.len());
        for w in w_seeds {
            let mut theta = JointVec::zeros();
            let mut jac = Jacobian::zeros();
            for k in 0..n_joints.min(MAX_JOINTS) {
                let s = init.theta_spread_rad;
                theta[k] = if s > 0.0 {
                    rng.random_range(-s..=s)
                } else {
                    0.0
                };
                for r in 0..4 {
                    let s = init.jacobian_scale_px_per_rad;
                    jac[(r, k)] = if s > 0.0 {
                        rng.random_range(-s..=s)
                    } else {
                        0.0
                    };
                }
            }
            neurons.push(Neuron {
                w: *w,
                jac,
                theta,
                xi_m: JointVec::zeros(),
                xi_o: JointVec::zeros(),
            });
        }
        Self::from_parts(cameras, n_joints, init.rank, neurons)
    }

    /// Builds a map from stored neurons, checking every value.
    pub fn from_parts(
        cameras: [usize; 2],
        n_joints: usize,
        rank: RankPolicy,
        neurons: Vec<Neuron>,
    ) -> Result<Self, MapError> {
        if neurons.len() < 2 {
            return Err(MapError::TooFewNeurons(neurons.len()));
        }
        if n_joints == 0 || n_joints > MAX_JOINTS {
            return Err(MapError::BadJointCount(n_joints));
        }
        if cameras[0] == cameras[1] || cameras.iter().any(|&c| c >= NUM_CAMERAS) {
            return Err(MapError::BadCameras(cameras));
        }
        for (i, n) in neurons.iter().enumerate() {
            let bad = |field| MapError::BadValue {
                neuron: i,
                field,
                n_joints,
            };
            if !n.w.iter().all(|x| x.is_finite()) {
                return Err(bad("w"));
            }
            let joint_ok = |v: &JointVec| {
                v.iter().all(|x| x.is_finite()) && v.iter().skip(n_joints).all(|x| *x == 0.0)
            };
            if !joint_ok(&n.theta) {
                return Err(bad("theta"));
            }
            if !joint_ok(&n.xi_m) {
                return Err(bad("xi_m"));
            }
            if !joint_ok(&n.xi_o) {
                return Err(bad("xi_o"));
            }
            let jac_ok = n.jac.iter().all(|x| x.is_finite())
                && (n_joints..MAX_JOINTS).all(|c| n.jac.column(c).iter().all(|x| *x == 0.0));
            if !jac_ok {
                return Err(bad("jac"));
            }
        }
        let derived = neurons
            .iter()
            .map(|n| derive(&n.jac, rank, &nalgebra::Matrix4::identity()))
            .collect();
        Ok(Self {
            cameras,
            n_joints,
            rank,
            neurons,
            derived,
        })
    }

    /// The two camera indices whose images form this map's input, in order.
    pub fn cameras(&self) -> [usize; 2] {
        self.cameras
    }

    /// Number of joints.
    pub fn n_joints(&self) -> usize {
        self.n_joints
    }

    /// Rank policy of the pseudo-inverses.
    pub fn rank_policy(&self) -> RankPolicy {
        self.rank
    }

    /// Number of neurons.
    pub fn len(&self) -> usize {
        self.neurons.len()
    }

    /// Always false: a map has at least two neurons.
    pub fn is_empty(&self) -> bool {
        self.neurons.is_empty()
    }

    /// The neurons.
    pub fn neurons(&self) -> &[Neuron] {
        &self.neurons
    }

    /// Manipulability (product of the kept singular values) of neuron `i`'s J.
    pub fn manipulability(&self, i: usize) -> Real {
        self.derived[i].manipulability
    }

    /// Pseudo-inverse of neuron `i`'s J.
    pub fn pinv(&self, i: usize) -> &JacobianPinv {
        &self.derived[i].pinv
    }

    /// The map's input for a set of camera sightings, if both of its cameras
    /// see the point.
    pub fn input_from(&self, sightings: &[vm_cell::Sighting; NUM_CAMERAS]) -> Option<InVec> {
        input_from(self.cameras, sightings)
    }

    /// Where the map expects its cameras to see the end effector at joint
    /// angles `theta`: from the neuron whose θ is nearest (joint space),
    /// its W moved along its J, `W_i + J_i (θ − θ_i)` (each neuron's J is
    /// the image Jacobian it learned). Returns the prediction and the
    /// distance to that neuron's θ, rad. For when the marker is hidden:
    /// an estimate to plan from, not a measurement to correct with.
    pub fn predict_input(&self, theta: &JointVec) -> (InVec, Real) {
        let n = self.n_joints;
        let (mut best, mut best_d2) = (0, Real::INFINITY);
        for (i, nr) in self.neurons.iter().enumerate() {
            let d2: Real = (0..n).map(|j| (theta[j] - nr.theta[j]).powi(2)).sum();
            if d2 < best_d2 {
                (best, best_d2) = (i, d2);
            }
        }
        let nr = &self.neurons[best];
        let mut d = JointVec::zeros();
        for j in 0..n {
            d[j] = theta[j] - nr.theta[j];
        }
        (nr.w + nr.jac * d, best_d2.sqrt())
    }

    /// Eq. (8): orders the `keep` neurons nearest to `u` into `ranking`
    /// (nearest first, ties by index). O(N) selection plus a sort of the
    /// kept ones.
    ///
    /// When few are kept (a lookup keeps about a dozen of hundreds), the
    /// selection runs only on the neurons no farther than a threshold (see
    /// [`keep_within`]), about a fifth of them; a threshold that let too
    /// few pass is dropped for the selection on all. The order is total, so
    /// the list is the same either way.
    pub fn rank_neurons(&self, u: &InVec, keep: usize, ranking: &mut Ranking) {
        let order = &mut ranking.order;
        let fill = |order: &mut Vec<(Real, u32)>| {
            order.clear();
            order.extend(
                self.neurons
                    .iter()
                    .enumerate()
                    .map(|(i, n)| ((u - n.w).norm_squared(), i as u32)),
            );
        };
        fill(order);
        let keep = keep.clamp(1, order.len());
        let by_dist = |a: &(Real, u32), b: &(Real, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
        let few = keep * 8 <= order.len() && order.len() >= 4 * SAMPLE;
        // With u finite (W always is) every distance is +0 to +∞.
        if few && u.iter().all(|x| x.is_finite()) && !keep_within(order, keep) {
            fill(order);
        }
        if keep < order.len() {
            order.select_nth_unstable_by(keep - 1, by_dist);
            order.truncate(keep);
        }
        order.sort_unstable_by(by_dist);
    }

    /// Eq. (2)–(3): `θ^out = Σ g (θ_i + J_i† (u − W_i)) / Σ g` over the
    /// neurons ranked by distance to `u`, with `g = exp(−order/λ)` above the
    /// cutoff. Does not allocate once `ranking` has the map's capacity.
    ///
    /// With `params.robust`, the weighted mean is refined once by iteratively
    /// reweighted least squares. Every neuron's term is a prediction of the
    /// same θ(u), so their image-space disagreement `|J̄ (p_i − θ̄)|` (pixels,
    /// through the blended J̄) is measured, and terms beyond twice its weighted
    /// mean lose weight in proportion (Huber). A neuron whose θ went stale
    /// then cannot pull the output off by pixels.
    pub fn output(&self, u: &InVec, params: &OutputParams, ranking: &mut Ranking) -> Output {
        let k = params.neighbours(self.len());
        self.rank_neurons(u, k, ranking);
        ranking.weigh(params.lambda);
        let theta = self.combine(ranking.ranked(), ranking.weights(), params, u);
        let (d2, nearest) = ranking.ranked()[0];
        Output {
            theta_rad: theta,
            nearest: nearest as usize,
            nearest_distance_px: d2.sqrt(),
            neighbours: ranking.ranked().len(),
        }
    }

    /// One visual-feedback correction, Eq. (10): from the reached pose
    /// `theta0` and the observed end effector `v0`, returns
    /// `θ0 + Σ g J_i† (u − v0) / Σ g` over the neurons ranked for `u`.
    pub fn feedback_step(
        &self,
        u: &InVec,
        theta0: &JointVec,
        v0: &InVec,
        params: &OutputParams,
        ranking: &mut Ranking,
    ) -> JointVec {
        self.rank_neurons(u, params.neighbours(self.len()), ranking);
        ranking.weigh(params.lambda);
        let w = ranking.weights();
        theta0 + self.blend(ranking.ranked(), |o| w[o], |_| u - v0, false)
    }

    /// `Σ g (base_i + J_i† e_i) / Σ g` over `ranked`, with `base_i = θ_i` if
    /// `with_theta`, else zero; `e_i` from `error_of(i)`, and `g` of each
    /// order from `weight`. Shared by Eq. (2), (9) and (10).
    pub(crate) fn blend(
        &self,
        ranked: &[(Real, u32)],
        weight: impl Fn(usize) -> Real,
        error_of: impl Fn(usize) -> InVec,
        with_theta: bool,
    ) -> JointVec {
        let mut sum = JointVec::zeros();
        let mut gsum = 0.0;
        for (order, &(_, idx)) in ranked.iter().enumerate() {
            let i = idx as usize;
            let g = weight(order);
            let mut term = self.derived[i].pinv * error_of(i);
            if with_theta {
                term += self.neurons[i].theta;
            }
            sum += term * g;
            gsum += g;
        }
        sum / gsum
    }

    /// The output rule and the robust refinement over `ranked`, with their
    /// weights for `params.lambda` in `weights`.
    fn combine(
        &self,
        ranked: &[(Real, u32)],
        weights: &[Real],
        params: &OutputParams,
        u: &InVec,
    ) -> JointVec {
        let slope = match params.rule {
            OutputRule::Paper => None,
            OutputRule::Trapezoid => Some(self.slope_for(ranked, weights, params.lambda, u)),
        };
        let predict = |i: usize| -> JointVec {
            let n = &self.neurons[i];
            let p = &self.derived[i].pinv;
            match &slope {
                None => n.theta + p * (u - n.w),
                Some(s) => n.theta + (p + s) * (u - n.w) * 0.5,
            }
        };
        if !params.robust || ranked.len() < 3 {
            let (mut sum, mut gsum) = (JointVec::zeros(), 0.0);
            for (order, &(_, idx)) in ranked.iter().enumerate() {
                let g = weights[order];
                sum += predict(idx as usize) * g;
                gsum += g;
            }
            return sum / gsum;
        }
        // Two passes of iteratively reweighted least squares with a Huber
        // weight; the scale is the weighted median of the deviations, which
        // the outliers themselves cannot inflate. At most 64 neighbours take
        // part (fixed scratch on the stack: the cycle path must not allocate).
        const MAX_ROBUST: usize = 64;
        let k = ranked.len().min(MAX_ROBUST);
        let mut pred = [JointVec::zeros(); MAX_ROBUST];
        let mut weight = [0.0; MAX_ROBUST];
        let (mut sum, mut gsum) = (JointVec::zeros(), 0.0);
        let mut jbar = crate::Jacobian::zeros();
        let nj = self.n_joints;
        for (order, &(_, idx)) in ranked.iter().take(k).enumerate() {
            let g = weights[order];
            pred[order] = predict(idx as usize);
            weight[order] = g;
            sum += pred[order] * g;
            gsum += g;
            let jac = &self.neurons[idx as usize].jac;
            for c in 0..nj {
                for r in 0..4 {
                    jbar[(r, c)] += jac[(r, c)] * g;
                }
            }
        }
        let jbar = jbar / gsum;
        let mut mean = sum / gsum;
        let mut dev = [(0.0, 0.0); MAX_ROBUST];
        for _ in 0..2 {
            for o in 0..k {
                dev[o] = (deviation(&jbar, &(pred[o] - mean), nj), weight[o]);
            }
            let mut sorted = dev;
            sorted[..k].sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
            let half: Real = gsum / 2.0;
            let mut acc = 0.0;
            let mut median = sorted[k - 1].0;
            for &(d, w) in &sorted[..k] {
                acc += w;
                if acc >= half {
                    median = d;
                    break;
                }
            }
            let limit = 2.0 * median;
            if !(limit > 0.0) {
                return mean;
            }
            let (mut s2, mut w2) = (JointVec::zeros(), 0.0);
            for o in 0..k {
                let d = dev[o].0;
                let w = weight[o] * if d > limit { limit / d } else { 1.0 };
                s2 += pred[o] * w;
                w2 += w;
            }
            mean = s2 / w2;
        }
        mean
    }

    /// The order-weighted means `(Σg J_i / Σg, Σg J_i† / Σg)` over `ranked`,
    /// `g` of each order from `weight`.
    pub(crate) fn mean_jacobians(
        &self,
        ranked: &[(Real, u32)],
        weight: impl Fn(usize) -> Real,
    ) -> (Jacobian, JacobianPinv) {
        let (mut jac, mut pinv, mut gs) = (Jacobian::zeros(), JacobianPinv::zeros(), 0.0);
        for (order, &(_, idx)) in ranked.iter().enumerate() {
            let g = weight(order);
            jac += self.neurons[idx as usize].jac * g;
            pinv += self.derived[idx as usize].pinv * g;
            gs += g;
        }
        (jac / gs, pinv / gs)
    }

    /// Estimates J† at `u` from the ranked neurons' J_k† by weighted local
    /// *linear* regression: `Ĵ† = Σ β_k J_k†`, where the weights β reproduce
    /// any field that is linear in W (so the estimate is not biased towards
    /// the nearest neuron, as a plain weighted mean is). The neurons lie on a
    /// 3-D manifold of the 4-D input, so the slope terms get a small ridge;
    /// with fewer than 6 neighbours, or a singular fit, it falls back to the
    /// weighted mean. The weights are those of λ = max(`lambda`, 1): from
    /// `weights` (those of `lambda`, order by order) where that is `lambda`.
    pub(crate) fn slope_for(
        &self,
        ranked: &[(Real, u32)],
        weights: &[Real],
        lambda: Real,
        u: &InVec,
    ) -> JacobianPinv {
        if lambda >= 1.0 {
            self.slope_at(ranked, |o| weights[o], u)
        } else {
            let lambda = lambda.max(1.0);
            self.slope_at(ranked, |o| order_weight(o, lambda), u)
        }
    }

    /// [`Map::slope_for`] with the weight of each order from `weights`.
    fn slope_at(
        &self,
        ranked: &[(Real, u32)],
        weights: impl Fn(usize) -> Real + Copy,
        u: &InVec,
    ) -> JacobianPinv {
        let mean = || self.mean_jacobians(ranked, weights).1;
        if ranked.len() < 6 {
            return mean();
        }
        // Scale offsets to O(1) for conditioning.
        let scale = ranked[ranked.len() - 1].0.sqrt().max(1e-9);
        let mut m = nalgebra::Matrix5::<Real>::zeros();
        let row = |idx: u32| {
            let x = (self.neurons[idx as usize].w - u) / scale;
            nalgebra::Vector5::new(1.0, x[0], x[1], x[2], x[3])
        };
        for (order, &(_, idx)) in ranked.iter().enumerate() {
            let a = row(idx);
            m += a * a.transpose() * weights(order);
        }
        let ridge = 1e-3 * m.trace() / 5.0;
        for k in 1..5 {
            m[(k, k)] += ridge;
        }
        let Some(minv) = m.try_inverse() else {
            return mean();
        };
        let e0 = minv.row(0).transpose();
        let mut acc = JacobianPinv::zeros();
        for (order, &(_, idx)) in ranked.iter().enumerate() {
            let beta = weights(order) * e0.dot(&row(idx));
            acc += self.derived[idx as usize].pinv * beta;
        }
        acc
    }

    /// Mutable access for the learner; it must call [`Map::refresh`] (or
    /// [`Map::refresh_ranked`]) for every neuron whose J it changed.
    pub(crate) fn neurons_mut(&mut self) -> &mut [Neuron] {
        &mut self.neurons
    }

    /// [`Map::refresh`] for each neuron ranked in `ranked` (each at most
    /// once), [`crate::linalg::LANES`] of them side by side: the same bits
    /// as one by one, in less time.
    pub(crate) fn refresh_ranked(&mut self, ranked: &[(Real, u32)]) {
        use crate::linalg::{pseudo_inverse_warm_lanes, LANES};
        let mut chunks = ranked.chunks_exact(LANES);
        for chunk in &mut chunks {
            let idx: [usize; LANES] = std::array::from_fn(|l| chunk[l].1 as usize);
            let out = pseudo_inverse_warm_lanes(
                idx.map(|i| &self.neurons[i].jac),
                self.rank,
                idx.map(|i| &self.derived[i].eigenvectors),
            );
            for (&i, d) in idx.iter().zip(out) {
                self.derived[i] = Derived::from(d);
            }
        }
        for &(_, i) in chunks.remainder() {
            self.refresh(i as usize);
        }
    }

    /// Recomputes neuron `i`'s cached pseudo-inverse and manipulability.
    pub(crate) fn refresh(&mut self, i: usize) {
        self.derived[i] = derive(
            &self.neurons[i].jac,
            self.rank,
            &self.derived[i].eigenvectors,
        );
    }
}

/// The 4-D input of a map reading `cameras`, if both of them see the point.
pub fn input_from(
    cameras: [usize; 2],
    sightings: &[vm_cell::Sighting; NUM_CAMERAS],
) -> Option<InVec> {
    let a = sightings[cameras[0]]?;
    let b = sightings[cameras[1]]?;
    Some(InVec::new(a[0], a[1], b[0], b[1]))
}

/// Eq. (3) without the cutoff (the caller ranks only neurons above it).
#[inline]
pub(crate) fn order_weight(order: usize, lambda: Real) -> Real {
    if lambda > 0.0 {
        (-(order as Real) / lambda).exp()
    } else if order == 0 {
        1.0
    } else {
        0.0
    }
}

fn derive(jac: &Jacobian, rank: RankPolicy, warm: &nalgebra::Matrix4<Real>) -> Derived {
    Derived::from(crate::linalg::pseudo_inverse_warm(jac, rank, warm))
}

impl From<(JacobianPinv, Real, nalgebra::Matrix4<Real>)> for Derived {
    /// From what [`crate::linalg::pseudo_inverse_warm`] returns.
    fn from(
        (pinv, manipulability, eigenvectors): (JacobianPinv, Real, nalgebra::Matrix4<Real>),
    ) -> Self {
        Self {
            pinv,
            manipulability,
            eigenvectors,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A neuron at u_a = `x` whose J maps joint 0 to u_a (100 px/rad) and
    /// joint 1 to u_b (50 px/rad), with θ0 = `theta0`.
    fn linear_neuron(x: f64, theta0: f64) -> Neuron {
        let mut jac = Jacobian::zeros();
        jac[(0, 0)] = 100.0;
        jac[(2, 1)] = 50.0;
        let mut theta = JointVec::zeros();
        theta[0] = theta0;
        Neuron {
            w: InVec::new(x, 0.0, 0.0, 0.0),
            jac,
            theta,
            xi_m: JointVec::zeros(),
            xi_o: JointVec::zeros(),
        }
    }

    fn line_map() -> Map {
        // Three neurons on a line in image space; J maps joint 0 to u_a.
        let mk = linear_neuron;
        let rank = RankPolicy {
            max_rank: 2,
            relative_tolerance: 1e-9,
        };
        Map::from_parts(
            [0, 2],
            2,
            rank,
            vec![mk(0.0, 0.0), mk(100.0, 1.0), mk(300.0, 3.0)],
        )
        .unwrap()
    }

    #[test]
    fn single_neuron_output_is_eq_1() {
        let map = line_map();
        let mut r = Ranking::with_capacity(3);
        let p = OutputParams {
            lambda: 0.0,
            weight_cutoff: 1e-3,
            rule: OutputRule::Paper,
            robust: false,
        };
        // Nearest is neuron 1 at u=100: θ = 1 + (130 - 100) / 100.
        let out = map.output(&InVec::new(130.0, 0.0, 0.0, 0.0), &p, &mut r);
        assert_eq!(out.nearest, 1);
        assert!((out.theta_rad[0] - 1.3).abs() < 1e-12);
        assert_eq!(out.neighbours, 1);
    }

    #[test]
    fn consistent_linear_neurons_blend_to_the_exact_answer() {
        // All three neurons encode the same linear map, so any weighting of
        // their outputs gives the same θ.
        let map = line_map();
        let mut r = Ranking::with_capacity(3);
        for rule in [OutputRule::Paper, OutputRule::Trapezoid] {
            let p = OutputParams {
                lambda: 2.0,
                weight_cutoff: 1e-6,
                rule,
                robust: false,
            };
            let out = map.output(&InVec::new(170.0, 0.0, 20.0, 0.0), &p, &mut r);
            assert_eq!(out.neighbours, 3);
            assert!((out.theta_rad[0] - 1.7).abs() < 1e-12, "{rule:?}");
            assert!((out.theta_rad[1] - 0.4).abs() < 1e-12, "{rule:?}");
        }
    }

    #[test]
    fn trapezoid_is_exact_for_a_quadratic_where_eq_2_is_not() {
        // θ(u) = u²/2 on one axis: neurons carry θ_i = W_i²/2 and the exact
        // slope J_i† = W_i, i.e. J_i = 1/W_i. With the target midway between
        // two neurons the two slopes average to the slope at the target.
        let mk = |x: f64| {
            let mut jac = Jacobian::zeros();
            jac[(0, 0)] = 1.0 / x;
            let mut theta = JointVec::zeros();
            theta[0] = x * x / 2.0;
            Neuron {
                w: InVec::new(x, 0.0, 0.0, 0.0),
                jac,
                theta,
                xi_m: JointVec::zeros(),
                xi_o: JointVec::zeros(),
            }
        };
        let rank = RankPolicy {
            max_rank: 1,
            relative_tolerance: 1e-9,
        };
        let map = Map::from_parts([0, 2], 1, rank, vec![mk(1.0), mk(3.0)]).unwrap();
        let mut r = Ranking::with_capacity(2);
        let u = InVec::new(2.0, 0.0, 0.0, 0.0);
        let mut p = OutputParams {
            lambda: 1e9,
            weight_cutoff: 1e-6,
            rule: OutputRule::Trapezoid,
            robust: false,
        };
        let exact = 2.0;
        let trap = map.output(&u, &p, &mut r).theta_rad[0];
        p.rule = OutputRule::Paper;
        let paper = map.output(&u, &p, &mut r).theta_rad[0];
        assert!((trap - exact).abs() < 1e-6, "trapezoid {trap}");
        assert!(
            (paper - exact).abs() > 0.4,
            "Eq. (2) {paper} should carry the ½ d² error"
        );
    }

    #[test]
    fn robust_output_discounts_a_stale_neuron() {
        // Five neurons encode θ0 = u_a / 100 exactly; one has a stale θ that
        // is off by 0.2 rad (20 px through its J).
        let mk = |x: f64, stale: bool| linear_neuron(x, x / 100.0 + if stale { 0.2 } else { 0.0 });
        let rank = RankPolicy {
            max_rank: 2,
            relative_tolerance: 1e-9,
        };
        let ns = vec![
            mk(90.0, false),
            mk(110.0, true),
            mk(80.0, false),
            mk(120.0, false),
            mk(70.0, false),
        ];
        let map = Map::from_parts([0, 2], 2, rank, ns).unwrap();
        let mut r = Ranking::with_capacity(5);
        let u = InVec::new(100.0, 0.0, 0.0, 0.0);
        let mut p = OutputParams {
            lambda: 2.0,
            weight_cutoff: 1e-6,
            rule: OutputRule::Paper,
            robust: false,
        };
        let plain = (map.output(&u, &p, &mut r).theta_rad[0] - 1.0).abs();
        p.robust = true;
        let robust = (map.output(&u, &p, &mut r).theta_rad[0] - 1.0).abs();
        // A Huber weight keeps `limit / deviation` of a gross outlier's weight,
        // so the pull shrinks by about that factor (here ~0.6), not to zero.
        assert!(
            robust < 0.65 * plain,
            "robust error {robust} vs plain {plain}"
        );
    }

    #[test]
    fn deviation_is_nalgebras_norm_bit_for_bit() {
        // J with zero columns past the joints, x with ±0 there; entries
        // drawn so that some products and sums are exactly ±0.
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(9);
        let pick = |rng: &mut rand_pcg::Pcg64Mcg| match rng.random_range(0..6) {
            0 => 0.0,
            1 => -0.0,
            2 => 1.5,
            _ => rng.random_range(-300.0..300.0),
        };
        for n in 1..=MAX_JOINTS {
            for _ in 0..2000 {
                let j = Jacobian::from_fn(|_, c| if c < n { pick(&mut rng) } else { 0.0 });
                let x = JointVec::from_fn(|c, _| {
                    let v = pick(&mut rng);
                    if c < n {
                        v
                    } else {
                        0.0f64.copysign(v)
                    }
                });
                assert_eq!(
                    deviation(&j, &x, n).to_bits(),
                    (j * x).norm().to_bits(),
                    "{j} {x}"
                );
            }
        }
    }

    #[test]
    fn neighbour_count_follows_the_cutoff() {
        // exp(-n/2) > 0.1 for n = 0..4 (n < 4.6).
        assert_eq!(neighbours(2.0, 0.1, 240), 5);
        assert_eq!(neighbours(0.0, 0.1, 240), 1);
        assert_eq!(neighbours(1e9, 0.1, 240), 240);
    }

    #[test]
    fn bad_parts_are_rejected() {
        let map = line_map();
        let mut ns = map.neurons().to_vec();
        ns[1].theta[0] = f64::NAN;
        let e = Map::from_parts([0, 2], 2, map.rank_policy(), ns).unwrap_err();
        assert_eq!(
            e,
            MapError::BadValue {
                neuron: 1,
                field: "theta",
                n_joints: 2
            }
        );
        let e = Map::from_parts([1, 1], 2, map.rank_policy(), map.neurons().to_vec()).unwrap_err();
        assert_eq!(e, MapError::BadCameras([1, 1]));
    }

    #[test]
    fn random_map_has_zeros_past_the_joint_count() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(1);
        let seeds = vec![InVec::zeros(); 4];
        let m = Map::new_random([0, 2], 3, &seeds, &MapInit::default(), &mut rng).unwrap();
        for n in m.neurons() {
            assert!(n.theta.iter().skip(3).all(|x| *x == 0.0));
            assert!(n.jac.column(5).iter().all(|x| *x == 0.0));
        }
    }

    /// `keep` neurons nearest to `u` by a full sort: what
    /// [`Map::rank_neurons`] must give.
    fn sorted_ranking(map: &Map, u: &InVec, keep: usize) -> Vec<(Real, u32)> {
        let mut all: Vec<(Real, u32)> = (map.neurons().iter().enumerate())
            .map(|(i, n)| ((u - n.w).norm_squared(), i as u32))
            .collect();
        all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        all.truncate(keep.clamp(1, map.len()));
        all
    }

    /// A ranking as bits, so that NaN distances compare.
    fn bits(r: &[(Real, u32)]) -> Vec<(u64, u32)> {
        r.iter().map(|&(d, i)| (d.to_bits(), i)).collect()
    }

    #[test]
    fn ranking_is_the_sorted_order_with_ties_by_index() {
        // W on a coarse grid (many neurons at one distance, some at one
        // place), so ties by index matter; every `keep`, with and without
        // the threshold that cuts the selection short.
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
        let grid = |rng: &mut rand_pcg::Pcg64Mcg| {
            InVec::from_fn(|_, _| rng.random_range(0..4) as f64 * 10.0)
        };
        let neurons: Vec<Neuron> = (0..200)
            .map(|_| Neuron {
                w: grid(&mut rng),
                ..linear_neuron(0.0, 0.0)
            })
            .collect();
        let map = Map::from_parts([0, 2], 2, RankPolicy::default(), neurons).unwrap();
        let mut ranking = Ranking::with_capacity(map.len());
        for trial in 0..100 {
            let u = if trial % 2 == 0 {
                grid(&mut rng)
            } else {
                InVec::from_fn(|_, _| rng.random_range(-5.0..45.0))
            };
            for keep in 1..=map.len() {
                map.rank_neurons(&u, keep, &mut ranking);
                assert_eq!(
                    ranking.ranked(),
                    sorted_ranking(&map, &u, keep),
                    "keep {keep}"
                );
            }
        }
        // A NaN input (no threshold), and `keep` out of range.
        let nan = InVec::repeat(f64::NAN);
        map.rank_neurons(&nan, 5, &mut ranking);
        assert_eq!(bits(ranking.ranked()), bits(&sorted_ranking(&map, &nan, 5)));
        map.rank_neurons(&InVec::zeros(), 0, &mut ranking);
        assert_eq!(ranking.ranked().len(), 1);
    }

    #[test]
    fn a_threshold_that_lets_too_few_pass_falls_back_to_all() {
        // The sampled neurons (every fourth of 128) are the 32 nearest, so
        // the threshold, the 9th nearest of them, lets 9 of the 16 wanted
        // pass.
        let neurons: Vec<Neuron> = (0..128)
            .map(|i| Neuron {
                w: InVec::new(
                    if i % 4 == 0 {
                        i as f64
                    } else {
                        1000.0 + i as f64
                    },
                    0.0,
                    0.0,
                    0.0,
                ),
                ..linear_neuron(0.0, 0.0)
            })
            .collect();
        let map = Map::from_parts([0, 2], 2, RankPolicy::default(), neurons).unwrap();
        let mut ranking = Ranking::with_capacity(map.len());
        let u = InVec::zeros();
        let mut order: Vec<(Real, u32)> = (map.neurons().iter().enumerate())
            .map(|(i, n)| ((u - n.w).norm_squared(), i as u32))
            .collect();
        assert!(!keep_within(&mut order, 16));
        assert_eq!(order.len(), 9);
        map.rank_neurons(&u, 16, &mut ranking);
        assert_eq!(ranking.ranked(), sorted_ranking(&map, &u, 16));
        assert_eq!(ranking.ranked()[15].1, 60);
    }
}
