//! Mobility coupling: what keeps a plain explicit master (set inputs, `fmi2DoStep`, get
//! outputs, apply them over the step; no iteration, no rollback) stable with the stiff contact.
//!
//! **Why.** The contact's damping slopes (regularised friction μ f_n / v_t0 ≈ 3600 N·s/m,
//! normal dissipation 1.5 c f_n) on the ~1–2 kg effective mass at the sole make an explicit
//! exchange unstable at 1–10 ms. The host's interface mobility W = J M⁻¹ Jᵀ (the change of the
//! segments' accelerations per unit change of the wrenches on them, which a multibody host
//! such as OpenSim computes) lets the FMU take the host's response to its own force into the
//! step: an interface-Jacobian coupling (Sicklinger et al. 2014) done inside the FMU, so the
//! master needs no derivatives and no iterations.
//!
//! **The interface model.** Over the step [t, t + h] the segments move as the inputs say
//! (extrapolated along their slopes, held where none are set, as without coupling) plus a
//! relative motion. Its displacement is the host's under the held mean, of constant
//! acceleration
//!
//!   α = W (F̄ − F_prev) + a_other,   a_other = P a_obs − W F_prev + trend,
//!
//! Δx(τ) = α τ²/2 (rotations: exp(Δθ) applied in ground axes), where F̄ is the step-mean
//! wrench this step returns (the 12 segment wrench components, `*.mean_force`,
//! `*.mean_moment`), F_prev the one the host held over the previous step, a_obs the host's
//! acceleration over the previous step observed from the velocity inputs ((ν(t) − ν_prev)/h_prev,
//! for the components the master gives no slope for), P = W W⁺ the projector on the range of W
//! and `trend` half the change of a_other from the step before (the prediction would otherwise
//! lag a step; see `coupled_integrate`). With the host integrating F̄ held over the step, the
//! host's acceleration is a_other + W F̄ when its other loads change as predicted: the
//! displacement is the host's motion. Its velocity is what the contact's own force does through
//! the host's mobility, Δν̇ = W (F(τ) − F_prev) + a_other, integrated sub-step by sub-step
//! implicitly ([`RelativeVelocity`]). F̄ is the trapezoidal mean of the contact along that
//! motion, a fixed point F̄ = Φ(F̄) (through the displacement) solved by Newton's method with
//! the linearised pass's derivative; where that stalls (contacts coming or going within the
//! step), the residual's own derivative. Where none resolves it, the best iterate is held and
//! the step reports it (`fmi2Warning`): a plain master cannot retry a step.
//!
//! Why the velocity follows the contact's instantaneous force, not the held mean: on the light
//! foot the damping slopes c (friction μ f_n / v_t0, Hunt–Crossley dissipation) make c W h
//! about 4 at 1 ms and 40 at 10 ms. A velocity consistent with the held mean (constant
//! acceleration) turns the step mean into the trapezoidal rule, whose damped velocity comes
//! back as −(1 − c W h/2) / (1 + c W h/2) of itself each step: −0.9 at 10 ms, a ring that grew
//! into a blow-up in the full-body loop at 10 ms. Integrated with the instantaneous force the
//! velocity decays within the step as the physical one does (to e^(−c W h)), and where a spring
//! acts with the damping, the host's velocity becomes the spring–damper's creep, since the
//! displacement stays the host's.
//!
//! Before the first step, and where the inputs do not continue the previous step's motion
//! (see [`CouplingHistory::continued_by`]), F_prev is the wrench at the inputs and a_obs = 0
//! (the host taken as in balance). The projector keeps directions the host cannot move in (e.g.
//! the toes' motion off their hinge) as the inputs give them. All-zero W is no coupling: the
//! step is exactly the uncoupled one. The coupling is a switch, not a limit: a tiny W still
//! takes the observed acceleration.
//!
//! Held poses stay held (the master's inputs, as without coupling): the relative motion carries
//! the change of velocity that damping and friction act on, and its displacement. The scheme is
//! implicit in the damping and only in part in the stiffness: it holds contacts whose damping
//! dominates over a step, as the foot's laws do (Hunt-Crossley dissipation 1.5 c f_n against
//! stiffness 1.5 f_n / δ; regularised friction), not an undamped spring at ω h > 1. Moving the
//! held poses with the velocity inputs, holding the end-of-step wrench instead of the mean, a
//! velocity of constant acceleration, and the whole of the trend were tried and dropped
//! (docs/coupling.md says what each did).
//!
//! **Master contract.** The outputs read after `fmi2DoStep(t, h)` are held by the host over
//! [t, t + h] (sequential coupling, FMU first): `*.mean_force` / `*.mean_moment` are F̄.

use std::sync::Arc;

use nalgebra::{SMatrix, SVector, SymmetricEigen};
use serde::{Deserialize, Serialize};

use model_description::{Key, Segment, MOBILITY_SIZE};

use crate::contact::{ContactModel, ContactState, FootKinematics, Quaternion, SegmentKinematics, Vec3};

use super::outputs::Wrenches;
use super::{EngineError, VariableStore};

pub type InterfaceVector = SVector<f64, MOBILITY_SIZE>;
pub type InterfaceMatrix = SMatrix<f64, MOBILITY_SIZE, MOBILITY_SIZE>;

/// Eigenvalues of W below this fraction of the largest are its null space (rounding).
const RANK_TOLERANCE: f64 = 1e-9;
/// Newton's method on F̄ stops when no component of F̄ − Φ(F̄) exceeds this, relative to
/// max(1 N, |F̄|∞).
const FIXED_POINT_TOLERANCE: f64 = 1e-7;
const MAX_ITERATIONS: usize = 60;

/// (row, column, value reference) of every `coupling.mobility[i,j]`, looked up once: every
/// step reads them.
fn mobility_entries() -> &'static [(usize, usize, u32)] {
    static ENTRIES: std::sync::OnceLock<Vec<(usize, usize, u32)>> = std::sync::OnceLock::new();
    ENTRIES.get_or_init(|| {
        (0..MOBILITY_SIZE)
            .flat_map(|i| (i..MOBILITY_SIZE).map(move |j| (i, j, model_description::value_reference_of(Key::CouplingMobility(i, j)))))
            .collect()
    })
}

fn mobility_name(i: usize, j: usize) -> String {
    format!("coupling.mobility[{},{}]", i + 1, j + 1)
}

/// The host's interface mobility, checked: W and the projector on its range.
#[derive(Debug, Clone, PartialEq)]
pub struct Mobility {
    pub matrix: InterfaceMatrix,
    pub range: InterfaceMatrix,
}

/// The mobility last read from the parameters, kept while its 78 entries read the same: a
/// master may set W every step, but the eigen-decomposition that checks it and gives its range
/// is redone only when an entry changes (and the all-zero case costs 78 comparisons).
#[derive(Debug, Clone, Default)]
pub struct MobilityCache {
    entries: Vec<u64>,
    checked: Option<Result<Option<Arc<Mobility>>, EngineError>>,
}

impl MobilityCache {
    pub fn get(&mut self, store: &VariableStore) -> Result<Option<Arc<Mobility>>, EngineError> {
        // The table numbers the entries consecutively (checked by a test below).
        let current = store.reals_from(mobility_entries()[0].2, mobility_entries().len());
        let unchanged = current.len() == self.entries.len() && current.iter().zip(&self.entries).all(|(x, &bits)| x.to_bits() == bits);
        match &self.checked {
            Some(checked) if unchanged => checked.clone(),
            _ => {
                self.entries = current.iter().map(|x| x.to_bits()).collect();
                let checked = Mobility::from_store(store).map(|m| m.map(Arc::new));
                self.checked = Some(checked.clone());
                checked
            }
        }
    }
}

impl Mobility {
    /// W from the parameters (upper triangle, mirrored); None when all are zero (no coupling).
    /// A W that is not positive semi-definite is refused, naming its smallest eigenvalue.
    pub fn from_store(store: &VariableStore) -> Result<Option<Mobility>, EngineError> {
        let mut w = InterfaceMatrix::zeros();
        for &(i, j, vr) in mobility_entries() {
            let x = store.real_at(vr);
            w[(i, j)] = x;
            w[(j, i)] = x;
        }
        if w.iter().all(|&x| x == 0.0) {
            return Ok(None);
        }
        let eigen = SymmetricEigen::new(w);
        let largest = eigen.eigenvalues.amax();
        let (k, smallest) = eigen.eigenvalues.argmin();
        if smallest < -RANK_TOLERANCE * largest {
            let v = eigen.eigenvectors.column(k);
            let i = v.iamax();
            return Err(EngineError::new(format!(
                "coupling.mobility is not positive semi-definite: eigenvalue {smallest:e} (largest {largest:e}), its direction mostly along row {} ({}); a mobility J M^-1 J^T has none below 0",
                i + 1,
                mobility_name(i, i)
            )));
        }
        let mut range = InterfaceMatrix::zeros();
        for (k, &lambda) in eigen.eigenvalues.iter().enumerate() {
            if lambda > RANK_TOLERANCE * largest {
                let e = eigen.eigenvectors.column(k);
                range += e * e.transpose();
            }
        }
        Ok(Some(Mobility { matrix: w, range }))
    }
}

/// What the coupling keeps from one step to the next: the segments' poses and twists at the
/// step's start (interface order), the step's length and the step-mean segment wrenches held
/// over it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CouplingHistory {
    /// Hindfoot and toes origins.
    pub positions: [[f64; 3]; 2],
    /// Hindfoot and toes orientations (w, x, y, z).
    pub orientations: [[f64; 4]; 2],
    pub twist: [f64; MOBILITY_SIZE],
    pub step: f64,
    pub wrench: [f64; MOBILITY_SIZE],
    /// The host's acceleration from its other loads over the step before this one, P a_obs −
    /// W F_prev, as this step measured it (None where it started afresh).
    pub other: Option<[f64; MOBILITY_SIZE]>,
}

/// Below this a pose's departure from the trapezoidal rule is rounding (m, rad).
const CONTINUITY_FLOOR: f64 = 1e-5;
/// Accelerations (m/s², rad/s²) whose change within a step a continued motion may show.
const SMOOTH_ACCELERATION: (f64, f64) = (100.0, 1000.0);

impl CouplingHistory {
    /// The history of a step that started at `kinematics`, lasted `step` and held `wrench`.
    pub fn new(kinematics: &FootKinematics, step: f64, wrench: InterfaceVector, other: Option<InterfaceVector>) -> Self {
        let segments = [&kinematics.hindfoot, &kinematics.toes];
        CouplingHistory {
            positions: segments.map(|k| k.position.into()),
            orientations: segments.map(|k| {
                let q = k.orientation.quaternion();
                [q.w, q.i, q.j, q.k]
            }),
            twist: twist(kinematics).into(),
            step,
            wrench: wrench.into(),
            other: other.map(Into::into),
        }
    }

    /// Whether `now` continues the motion this history started: each segment's pose changed by
    /// the trapezoidal rule of its velocities, within 40 % of what their change moves it over
    /// the step plus what a smooth change of acceleration does (up to [`SMOOTH_ACCELERATION`]:
    /// a host whose acceleration turns within the step departs from the rule by about
    /// a h²/8). A velocity that jumps, or a master that sets the inputs anew (restarts a trial,
    /// restores another state), breaks it, and the coupling then starts afresh.
    pub fn continued_by(&self, now: &FootKinematics) -> bool {
        let before = twist_parts(&self.twist);
        let h = self.step;
        [&now.hindfoot, &now.toes].into_iter().enumerate().all(|(s, k)| {
            let [w, x, y, z] = self.orientations[s];
            let previous = Quaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
            let moved = [k.position - Vec3::from(self.positions[s]), (k.orientation * previous.inverse()).scaled_axis()];
            let (v0, w0) = before[s];
            let pairs = [(v0, k.velocity, SMOOTH_ACCELERATION.0), (w0, k.angular_velocity, SMOOTH_ACCELERATION.1)];
            pairs.into_iter().zip(moved).all(|((a, b, smooth), d)| {
                (d - (a + b) * (0.5 * h)).norm() <= 0.4 * (b - a).norm() * h + smooth * h * h / 8.0 + CONTINUITY_FLOOR
            })
        })
    }
}

/// (velocity, angular velocity) of hindfoot and toes from an interface-order twist.
fn twist_parts(t: &[f64; MOBILITY_SIZE]) -> [(Vec3, Vec3); 2] {
    let v = |i: usize| Vec3::new(t[i], t[i + 1], t[i + 2]);
    [(v(0), v(3)), (v(6), v(9))]
}

/// The twists of hindfoot and toes in interface order (linear, angular; hindfoot, toes).
pub fn twist(kinematics: &FootKinematics) -> InterfaceVector {
    let mut v = InterfaceVector::zeros();
    for (s, k) in [&kinematics.hindfoot, &kinematics.toes].into_iter().enumerate() {
        v.fixed_rows_mut::<3>(6 * s).copy_from(&k.velocity);
        v.fixed_rows_mut::<3>(6 * s + 3).copy_from(&k.angular_velocity);
    }
    v
}

/// The segment wrenches in interface order (force, moment about the origin; hindfoot, toes).
pub fn segment_wrenches(w: &Wrenches) -> InterfaceVector {
    let parts = [w.hindfoot_force, w.hindfoot_moment, w.toes_force, w.toes_moment];
    InterfaceVector::from_iterator(parts.into_iter().flatten())
}

/// `kinematics` (the inputs `tau` into the step) displaced by the relative motion of constant
/// acceleration `alpha` (the host's under the held mean) and given the relative `velocity`.
pub fn moved(kinematics: &FootKinematics, alpha: &InterfaceVector, tau: f64, velocity: &InterfaceVector) -> FootKinematics {
    let segment = |k: &SegmentKinematics, s: usize| {
        let linear: Vec3 = alpha.fixed_rows::<3>(6 * s).into();
        let angular: Vec3 = alpha.fixed_rows::<3>(6 * s + 3).into();
        SegmentKinematics {
            position: k.position + linear * (0.5 * tau * tau),
            orientation: Quaternion::from_scaled_axis(angular * (0.5 * tau * tau)) * k.orientation,
            velocity: k.velocity + Vec3::from(velocity.fixed_rows::<3>(6 * s)),
            angular_velocity: k.angular_velocity + Vec3::from(velocity.fixed_rows::<3>(6 * s + 3)),
        }
    };
    FootKinematics { hindfoot: segment(&kinematics.hindfoot, 0), toes: segment(&kinematics.toes, 1) }
}

/// The relative velocity within the step: what the contact's own force does to the segments
/// through the host's mobility, Δν̇ = W (F(τ) − F_prev) + P a_obs, integrated sub-step by
/// sub-step by the linearly implicit Euler rule with the contact's damping D and stiffness K
/// at each sub-step's start (the damping slopes on the light foot reach 10 or more per
/// sub-step through W: an explicit rule would not hold them). Alongside, the sensitivity
/// S = ∂Δν/∂α of the velocity to the acceleration that displaces the poses, and the
/// trapezoidal mean of ∂F/∂α = K τ²/2 + D S, from which Newton's matrix comes.
pub struct RelativeVelocity<'a> {
    mobility: &'a InterfaceMatrix,
    /// P a_obs − W F_prev.
    drift: InterfaceVector,
    pub velocity: InterfaceVector,
    sensitivity: InterfaceMatrix,
    /// Σ weight · ∂F/∂α over the points so far.
    slope_sum: InterfaceMatrix,
}

impl<'a> RelativeVelocity<'a> {
    pub fn new(problem: &'a CoupledStep) -> Self {
        let w = &problem.mobility.matrix;
        RelativeVelocity {
            mobility: w,
            drift: problem.other() + problem.trend,
            velocity: InterfaceVector::zeros(),
            sensitivity: InterfaceMatrix::zeros(),
            slope_sum: InterfaceMatrix::zeros(),
        }
    }

    /// Takes the point `tau` of the step, with trapezoidal weight `weight`, where the contact
    /// gives the segment wrenches `force` and the slopes (K, D); then, unless it is the last
    /// point, advances the relative velocity by `dt`.
    pub fn advance(&mut self, tau: f64, weight: f64, force: &InterfaceVector, (k, d): (InterfaceMatrix, InterfaceMatrix), dt: Option<f64>) -> Result<(), EngineError> {
        let force_slope = k * (0.5 * tau * tau) + d * self.sensitivity;
        self.slope_sum += force_slope * weight;
        let Some(dt) = dt else { return Ok(()) };
        let lu = (InterfaceMatrix::identity() - self.mobility * d * dt).lu();
        let (Some(dv), Some(ds)) = (lu.solve(&((self.mobility * force + self.drift) * dt)), lu.solve(&(self.mobility * force_slope * dt))) else {
            return Err(EngineError::new("the mobility coupling's sub-step matrix I - dt W D is singular: check coupling.mobility"));
        };
        self.velocity += dv;
        self.sensitivity += ds;
        Ok(())
    }

    /// ∂(mean segment wrenches)/∂α over `n` sub-steps.
    pub fn mean_slope(&self, n: usize) -> InterfaceMatrix {
        self.slope_sum / n as f64
    }
}

/// One step's coupling problem: F̄ = Φ(F̄) with α = W (F̄ − F_prev) + P a_obs.
pub struct CoupledStep<'a> {
    pub mobility: &'a Mobility,
    /// F_prev.
    pub reference: InterfaceVector,
    /// a_obs (zero where the master extrapolates itself).
    pub observed: InterfaceVector,
    /// The change of the host's other accelerations expected from the last step to this one.
    pub trend: InterfaceVector,
    pub step: f64,
}

/// What the coupling asks of the contact: the step integrated along a relative motion.
pub trait CoupledContact {
    /// Integrates the step with the poses displaced by the constant acceleration `alpha` and
    /// the relative velocity of [`RelativeVelocity`]; returns the step-mean segment wrenches Φ
    /// (interface order) and ∂Φ/∂α.
    fn pass(&mut self, problem: &CoupledStep, alpha: &InterfaceVector) -> Result<(InterfaceVector, InterfaceMatrix), EngineError>;
}

impl CoupledStep<'_> {
    fn alpha(&self, mean: &InterfaceVector) -> InterfaceVector {
        self.mobility.matrix * (mean - self.reference) + self.mobility.range * self.observed + self.trend
    }

    /// The host's acceleration from its other loads over the last step, P a_obs − W F_prev.
    pub fn other(&self) -> InterfaceVector {
        self.mobility.range * self.observed - self.mobility.matrix * self.reference
    }

    /// Newton's matrix I − ∂Φ/∂F̄ = I − (∂Φ/∂α) W.
    fn newton_matrix(&self, slope: &InterfaceMatrix) -> InterfaceMatrix {
        InterfaceMatrix::identity() - slope * self.mobility.matrix
    }

    /// Solves for F̄ by Newton's method with the linearised pass's derivative. The contact's
    /// last pass is then the solution's (Φ equal to F̄ within the tolerance): `None`; or, where
    /// no iterate gets there, the best one's: `Some(largest residual component)`, for the caller
    /// to report (a master that cannot retry the step is better served by the best consistent
    /// wrench found than by a refused step).
    pub fn solve(&self, contact: &mut impl CoupledContact) -> Result<Option<f64>, EngineError> {
        let size = |r: &InterfaceVector, f: &InterfaceVector| r.amax() / f.amax().max(1.0);
        let mut mean = self.reference;
        let mut alpha = self.alpha(&mean);
        let (phi, slope) = contact.pass(self, &alpha)?;
        let mut residual = mean - phi;
        let mut newton = self.newton_matrix(&slope);
        // What `newton` is at `mean`: the linearised pass's, or the residual's own derivative
        // (differences of whole passes: exact where contacts come or go within the step, 12
        // passes).
        #[derive(PartialEq)]
        enum Matrix {
            Linearised,
            Exact,
        }
        let mut matrix = Matrix::Linearised;
        for _ in 0..MAX_ITERATIONS {
            let error = size(&residual, &mean);
            if error <= FIXED_POINT_TOLERANCE {
                return Ok(None);
            }
            let Some(update) = newton.lu().solve(&residual) else {
                return Err(EngineError::new("the mobility coupling's Newton matrix I - (dPhi/dalpha) W is singular: check coupling.mobility"));
            };
            // Backtracking: a contact that comes or goes within the step makes Φ kink; halve
            // the update until the residual falls.
            let mut fraction = 1.0;
            let accepted = loop {
                let trial = mean - update * fraction;
                let trial_alpha = self.alpha(&trial);
                let (phi, slope) = contact.pass(self, &trial_alpha)?;
                let trial_residual = trial - phi;
                // Descent in the residual itself (a relative measure would reward any trial
                // that merely grows F̄).
                if trial_residual.norm() < residual.norm() {
                    break Some((trial, trial_alpha, trial_residual, slope));
                }
                if fraction < 1.0 / 64.0 {
                    break None;
                }
                fraction *= 0.5;
            };
            match accepted {
                Some((trial, trial_alpha, trial_residual, slope)) => {
                    (mean, alpha, residual) = (trial, trial_alpha, trial_residual);
                    newton = self.newton_matrix(&slope);
                    matrix = Matrix::Linearised;
                }
                // No descent along the linearisation (a contact came or went within the step):
                // the residual's own derivative.
                None if matrix == Matrix::Linearised => {
                    let delta = 1e-6 * mean.amax().max(1.0);
                    for j in 0..MOBILITY_SIZE {
                        let mut probe = mean;
                        probe[j] += delta;
                        let r = probe - contact.pass(self, &self.alpha(&probe))?.0;
                        newton.set_column(j, &((r - residual) / delta));
                    }
                    matrix = Matrix::Exact;
                }
                None => break,
            }
        }
        // `mean` is the best iterate (only descents are accepted): make it the last pass.
        contact.pass(self, &alpha)?;
        Ok(Some(residual.amax()))
    }
}

/// ∂(segment wrenches)/∂(pose) and ∂/∂(twist) at `kinematics` (interface order), from the
/// contact model's analytic partials (each segment's wrench depends on its own segment only).
pub fn contact_slopes(model: &ContactModel, kinematics: &FootKinematics, state: Option<&ContactState>) -> (InterfaceMatrix, InterfaceMatrix) {
    let (mut stiffness, mut damping) = (InterfaceMatrix::zeros(), InterfaceMatrix::zeros());
    for (s, segment) in Segment::ALL.into_iter().enumerate() {
        let (_, partials) = model.segment_wrench_jacobian(segment, kinematics.segment(segment), state);
        stiffness.fixed_view_mut::<6, 6>(6 * s, 6 * s).copy_from(&partials.fixed_columns::<6>(0));
        damping.fixed_view_mut::<6, 6>(6 * s, 6 * s).copy_from(&partials.fixed_columns::<6>(6));
    }
    (stiffness, damping)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::Engine;
    use model_description::Fmu;

    fn vr(name: &str) -> u32 {
        model_description::value_reference(name).unwrap()
    }

    /// Sets W (full matrix; the upper triangle goes to the parameters).
    fn set_mobility(e: &mut Engine, w: &InterfaceMatrix) -> Result<(), EngineError> {
        let mut vrs = Vec::new();
        let mut values = Vec::new();
        for i in 0..MOBILITY_SIZE {
            for j in i..MOBILITY_SIZE {
                vrs.push(vr(&format!("coupling.mobility[{},{}]", i + 1, j + 1)));
                values.push(w[(i, j)]);
            }
        }
        e.set_reals(&vrs, &values)
    }

    /// The foot translating vertically as one body of mass m: both origins' y.
    fn vertical(mass: f64) -> InterfaceMatrix {
        let mut b = InterfaceVector::zeros();
        b[1] = 1.0;
        b[7] = 1.0;
        b * b.transpose() / mass
    }

    #[test]
    fn the_mobility_entries_are_numbered_consecutively() {
        let entries = mobility_entries();
        assert!(entries.windows(2).all(|w| w[1].2 == w[0].2 + 1), "{entries:?}");
    }

    #[test]
    fn the_cached_mobility_follows_every_change_of_an_entry() {
        let mut store = VariableStore::from_start_values(Fmu::Contact);
        let mut cache = MobilityCache::default();
        assert_eq!(cache.get(&store).unwrap(), None);
        let diagonal = |i: usize| model_description::value_reference_of(Key::CouplingMobility(i, i));
        store.put_real(diagonal(11), 2.0);
        assert_eq!(cache.get(&store).unwrap().unwrap().matrix[(11, 11)], 2.0);
        store.put_real(model_description::value_reference_of(Key::CouplingMobility(0, 11)), 5.0);
        assert!(cache.get(&store).is_err(), "not positive semi-definite once the off-diagonal entry is set");
        store.put_real(model_description::value_reference_of(Key::CouplingMobility(0, 11)), 0.0);
        store.put_real(diagonal(11), 0.0);
        assert_eq!(cache.get(&store).unwrap(), None);
    }

    #[test]
    fn the_mobility_is_checked_as_a_whole_and_its_range_found() {
        let mut store = VariableStore::from_start_values(Fmu::Contact);
        assert!(Mobility::from_store(&store).unwrap().is_none(), "all zero: no coupling");
        let w = vertical(2.0);
        for i in 0..MOBILITY_SIZE {
            for j in i..MOBILITY_SIZE {
                store.put_real(model_description::value_reference_of(Key::CouplingMobility(i, j)), w[(i, j)]);
            }
        }
        let m = Mobility::from_store(&store).unwrap().unwrap();
        assert!((m.range * m.range - m.range).amax() < 1e-12, "a projector");
        assert!((m.range * w - w).amax() < 1e-12, "onto the range of W");
        assert!((m.range.trace() - 1.0).abs() < 1e-12, "rank 1");
        // Off-diagonal larger than the diagonal: an eigenvalue below zero.
        store.put_real(model_description::value_reference_of(Key::CouplingMobility(1, 2)), 3.0);
        let message = Mobility::from_store(&store).unwrap_err().message;
        assert!(message.contains("not positive semi-definite") && message.contains("coupling.mobility["), "{message}");
    }

    #[test]
    fn a_bad_mobility_is_refused_where_it_is_used_and_the_refused_step_changes_nothing() {
        let mut e = Engine::new(Fmu::Contact);
        e.setup_experiment(0.0, None).unwrap();
        // Entry by entry: each value is checked (finite, diagonal >= 0) when it is set...
        assert!(e.set_reals(&[vr("coupling.mobility[2,2]")], &[-1.0]).is_err());
        assert!(e.set_reals(&[vr("coupling.mobility[1,2]")], &[f64::NAN]).is_err());
        // ...the matrix as a whole when it is used.
        e.set_reals(&[vr("coupling.mobility[1,2]")], &[1.0]).unwrap();
        assert!(e.exit_initialization().unwrap_err().message.contains("not positive semi-definite"));
        e.set_reals(&[vr("coupling.mobility[1,2]")], &[0.0]).unwrap();
        e.exit_initialization().unwrap();
        e.set_reals(&[vr("hindfoot.position.y"), vr("toes.position.y")], &[0.03, 0.03]).unwrap();
        e.do_step(0.0, 0.001).unwrap();
        let fy = vr("grf.mean_force.y");
        let before = (e.get_real(fy).unwrap(), e.time());
        e.set_reals(&[vr("coupling.mobility[1,1]"), vr("coupling.mobility[1,2]")], &[1.0, 2.0]).unwrap();
        assert!(e.do_step(0.001, 0.001).unwrap_err().message.contains("coupling.mobility"));
        assert_eq!((e.get_real(fy).unwrap(), e.time()), before);
    }

    /// The foot translating vertically as one body of mass m (W = 1/m on both origins' y),
    /// loaded by a body weight L, on the default contact (six Hertz spheres with Hunt-Crossley
    /// damping, OpenSim friction), integrated exactly by the test with the FMU's step-mean
    /// segment forces held over each 10 ms step, from 5 mm above the contact.
    fn foot_under_body_weight(coupled: bool) -> Vec<f64> {
        let (m, load, h) = (2.0, 700.0, 0.01);
        let mut e = Engine::new(Fmu::Contact);
        if coupled {
            set_mobility(&mut e, &vertical(m)).unwrap();
        }
        e.setup_experiment(0.0, None).unwrap();
        e.exit_initialization().unwrap();
        let (mut y, mut v) = (0.04, 0.0);
        let inputs = [vr("hindfoot.position.y"), vr("toes.position.y"), vr("hindfoot.velocity.y"), vr("toes.velocity.y")];
        let (hindfoot, toes) = (vr("hindfoot.mean_force.y"), vr("toes.mean_force.y"));
        let mut forces = Vec::new();
        for n in 0..150 {
            e.set_reals(&inputs, &[y, y, v, v]).unwrap();
            e.do_step(n as f64 * h, h).unwrap();
            let f = e.get_real(hindfoot).unwrap() + e.get_real(toes).unwrap();
            let a = (f - load) / m;
            (y, v) = (y + v * h + 0.5 * a * h * h, v + a * h);
            forces.push(f);
        }
        forces
    }

    #[test]
    fn the_coupling_holds_a_light_foot_under_body_weight_that_the_plain_exchange_cannot() {
        let swing = |f: &[f64]| f.iter().fold(0.0_f64, |a, &x| a.max((x - 700.0).abs()));
        let plain = foot_under_body_weight(false);
        assert!(swing(&plain[100..]) >= 700.0, "the plain exchange hops: {}", swing(&plain[100..]));
        let coupled = foot_under_body_weight(true);
        assert!(swing(&coupled[100..]) < 0.01 * 700.0, "coupled, at rest on the load: {}", swing(&coupled[100..]));
    }
}
