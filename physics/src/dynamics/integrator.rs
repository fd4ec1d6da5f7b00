//! Time integration: index-3 augmented Lagrangian with the trapezoidal rule and mass-
//! orthogonal velocity and acceleration projections (Bayo & Ledesma 1996; Cuadrado,
//! Cardenal & Bayo 1997, "Modeling and solution methods for efficient real-time simulation
//! of multibody dynamics"), with adaptive step size.
//!
//! Why this method:
//! - Index 3 (the position constraints themselves are solved at every step, Φ(q) = 0 to the
//!   Newton tolerance) means nothing drifts: no Baumgarte gains to tune against the contact
//!   stiffness, no growth of the residual over a long run. The projections then make the
//!   velocities and accelerations consistent too (Φ̇ = 0, Φ̈ = 0), which the energy terms and
//!   the knee reaction need.
//! - The augmented Lagrangian (multipliers iterated, λ ← λ + αΦ) keeps the leading matrix
//!   M + (h²/4)(α Φ_qᵀΦ_q + K) + (h/2) C symmetric and non-singular even with redundant
//!   constraints, and needs no saddle-point solve.
//! - The trapezoidal rule is implicit and A-stable: the light toes on a stiff contact (natural
//!   periods of milliseconds) stay stable at steps far above the explicit limit; it is second
//!   order and, without damping, does not dissipate energy numerically (its energy error
//!   stays bounded, O(h²)), which the energy checks rely on. The contact's stiffness K and
//!   damping C enter the Newton matrix (forward differences of the applied forces, once per
//!   step: the free system is small).
//! - Step size: the local truncation error is estimated from the difference between the
//!   corrector and an explicit Taylor predictor (Milne's device: LTE ≈ (q − q_pred)/3 for the
//!   trapezoidal rule against a second-order predictor), measured in metres (unit-vector
//!   coordinates scaled by their body's length), and the step adapts to keep it below
//!   `tolerance`; a Newton failure halves the step. With `tolerance` = ∞ the step is fixed at
//!   `max_step` (used by the convergence checks).
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::system::{Forcing, MultibodySystem};
use super::DynamicsError;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntegratorSettings {
    /// Largest internal step, s.
    pub max_step: f64,
    /// Smallest internal step before the step fails, s.
    pub min_step: f64,
    /// Local position error per step, m (∞: fixed steps of `max_step`).
    pub tolerance: f64,
    /// Newton convergence: coordinate correction, m.
    pub newton_tolerance: f64,
    pub max_iterations: usize,
    /// Penalty α relative to the mass matrix: α (h²/4) max(Φ_qᵀΦ_q) = `penalty_ratio` · max(M).
    pub penalty_ratio: f64,
}

impl Default for IntegratorSettings {
    fn default() -> Self {
        IntegratorSettings {
            max_step: 1e-3,
            min_step: 1e-9,
            tolerance: 1e-6,
            newton_tolerance: 1e-10,
            max_iterations: 25,
            penalty_ratio: 1e2,
        }
    }
}

impl IntegratorSettings {
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let ok = self.max_step.is_finite()
            && self.max_step > 0.0
            && self.min_step > 0.0
            && self.min_step <= self.max_step
            && self.tolerance > 0.0
            && self.newton_tolerance > 0.0
            && self.max_iterations > 0
            && self.penalty_ratio.is_finite()
            && self.penalty_ratio > 0.0;
        if ok {
            Ok(())
        } else {
            Err(DynamicsError::new(format!("integrator settings {self:?}: steps, tolerances and penalty must be > 0 and min_step <= max_step")))
        }
    }
}

/// Positions, velocities, accelerations (all coordinates) and multipliers at `time`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct State {
    pub time: f64,
    pub q: DVector<f64>,
    pub qd: DVector<f64>,
    pub qdd: DVector<f64>,
    pub multipliers: DVector<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Statistics {
    pub steps: u64,
    pub rejected: u64,
    pub newton_iterations: u64,
    pub force_evaluations: u64,
}

/// The integrator: settings, the step size carried between calls, and statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct Integrator {
    pub settings: IntegratorSettings,
    /// Step to try next.
    pub step: f64,
    pub statistics: Statistics,
}

fn gather(v: &DVector<f64>, index: &[usize]) -> DVector<f64> {
    DVector::from_iterator(index.len(), index.iter().map(|&i| v[i]))
}

fn scatter(v: &mut DVector<f64>, index: &[usize], values: &DVector<f64>) {
    for (k, &i) in index.iter().enumerate() {
        v[i] = values[k];
    }
}

/// Constraint Jacobian columns of the free coordinates (m × n_f), and Φ_p q̇_p (m).
struct Jacobians {
    free: DMatrix<f64>,
    prescribed_rate: DVector<f64>,
    prescribed_acceleration: DVector<f64>,
}

fn jacobians(system: &MultibodySystem, q: &DVector<f64>, qd: &DVector<f64>, qdd: &DVector<f64>) -> Jacobians {
    let m = system.constraints.len();
    let mut free = DMatrix::zeros(m, system.free.len());
    let mut prescribed_rate = DVector::zeros(m);
    let mut prescribed_acceleration = DVector::zeros(m);
    let mut row = DVector::zeros(system.coordinate_count());
    for (i, c) in system.constraints.iter().enumerate() {
        row.fill(0.0);
        c.add_gradient(q, &mut row);
        for (k, &j) in system.free.iter().enumerate() {
            free[(i, k)] = row[j];
        }
        for &j in &system.prescribed {
            prescribed_rate[i] += row[j] * qd[j];
            prescribed_acceleration[i] += row[j] * qdd[j];
        }
    }
    Jacobians { free, prescribed_rate, prescribed_acceleration }
}

fn residuals(system: &MultibodySystem, q: &DVector<f64>) -> DVector<f64> {
    DVector::from_iterator(system.constraints.len(), system.constraints.iter().map(|c| c.residual(q)))
}

fn velocity_products(system: &MultibodySystem, qd: &DVector<f64>) -> DVector<f64> {
    DVector::from_iterator(system.constraints.len(), system.constraints.iter().map(|c| c.velocity_product(qd)))
}

/// (h²/4) Φ_fᵀ diag(α) Φ_f.
fn penalty_matrix(phi_free: &DMatrix<f64>, alpha: &DVector<f64>, c2: f64) -> DMatrix<f64> {
    let mut weighted = phi_free.clone();
    for (mut row, a) in weighted.row_iter_mut().zip(alpha.iter()) {
        row *= a * c2;
    }
    phi_free.transpose() * weighted
}

/// Newton iterations between refreshes of the Newton matrix.
const REFRESH_EVERY: usize = 4;

impl Integrator {
    /// The Newton matrix at `state`: M + (h/2) C + (h²/4) K (returned, for the projections) and
    /// the LU of it plus (h²/4) α Φ_qᵀΦ_q. K = −∂Q/∂q and C = −∂Q/∂q̇ of the free block by
    /// forward differences (`applied_f`: Q_f at `state`).
    #[allow(clippy::too_many_arguments)]
    fn newton_matrix(
        &mut self,
        system: &MultibodySystem,
        forcing: &mut impl Forcing,
        state: &State,
        applied_f: &DVector<f64>,
        h: f64,
        t1: f64,
        phi_free: &DMatrix<f64>,
        alpha: &DVector<f64>,
    ) -> (DMatrix<f64>, nalgebra::linalg::LU<f64, nalgebra::Dyn, nalgebra::Dyn>) {
        let (free, nf) = (&system.free, system.free.len());
        let mut stiffness = DMatrix::zeros(nf, nf);
        let mut damping = DMatrix::zeros(nf, nf);
        let (mut q, mut qd) = (state.q.clone(), state.qd.clone());
        for (k, &j) in free.iter().enumerate() {
            let dq = 1e-7 * system.scales[j];
            q[j] += dq;
            let df = (gather(&self.applied(system, forcing, t1, &q, &state.qd), free) - applied_f) / dq;
            q[j] = state.q[j];
            stiffness.set_column(k, &(-df));
            let dv = 1e-6 * system.scales[j];
            qd[j] += dv;
            let df = (gather(&self.applied(system, forcing, t1, &state.q, &qd), free) - applied_f) / dv;
            qd[j] = state.qd[j];
            damping.set_column(k, &(-df));
        }
        let c2 = 0.25 * h * h;
        let dynamic = &system.free_mass + &damping * (0.5 * h) + &stiffness * c2;
        let lu = (&dynamic + penalty_matrix(phi_free, alpha, c2)).lu();
        (dynamic, lu)
    }

    pub fn new(settings: IntegratorSettings) -> Result<Self, DynamicsError> {
        settings.validate()?;
        Ok(Integrator { settings, step: settings.max_step, statistics: Statistics::default() })
    }

    fn applied(&mut self, system: &MultibodySystem, forcing: &mut impl Forcing, t: f64, q: &DVector<f64>, qd: &DVector<f64>) -> DVector<f64> {
        self.statistics.force_evaluations += 1;
        let mut out = system.gravity_force.clone();
        forcing.forces(t, q, qd, &mut out);
        out
    }

    /// Makes `state` consistent at its time: prescribed entities from the forcing, free
    /// positions projected onto Φ = 0 (least change in the mass metric), velocities onto
    /// Φ̇ = 0, and the accelerations and multipliers of the exact index-1 equations.
    pub fn initialize(&mut self, system: &MultibodySystem, forcing: &mut impl Forcing, state: &mut State) -> Result<(), DynamicsError> {
        let n = system.coordinate_count();
        if state.q.len() != n || state.qd.len() != n {
            return Err(DynamicsError::new(format!("state has {} coordinates, the system {n}", state.q.len())));
        }
        state.qdd = DVector::zeros(n);
        forcing.prescribe(state.time, &mut state.q, &mut state.qd, &mut state.qdd);
        let m = system.constraints.len();
        let mass = &system.free_mass;
        let mass_inverse = mass.clone().cholesky().ok_or_else(|| DynamicsError::new("free mass matrix not positive definite"))?.inverse();
        let schur = |phi_f: &DMatrix<f64>| -> Result<nalgebra::linalg::LU<f64, nalgebra::Dyn, nalgebra::Dyn>, DynamicsError> {
            let s = phi_f * &mass_inverse * phi_f.transpose();
            let lu = s.lu();
            if m > 0 && !lu.is_invertible() {
                return Err(DynamicsError::new("the constraints are redundant or singular at the initial configuration"));
            }
            Ok(lu)
        };
        // Positions: Gauss–Newton, Δq = −M⁻¹Φ_qᵀ(Φ_q M⁻¹ Φ_qᵀ)⁻¹ Φ.
        for iteration in 0.. {
            let phi = residuals(system, &state.q);
            if m == 0 || phi.amax() < 1e-15 {
                break;
            }
            if iteration == 50 {
                return Err(DynamicsError::new(format!("initial positions: constraints not met after 50 iterations (residual {:e})", phi.amax())));
            }
            let jac = jacobians(system, &state.q, &state.qd, &state.qdd);
            let lu = schur(&jac.free)?;
            let y = lu.solve(&phi).expect("invertible");
            let dq = -(&mass_inverse * jac.free.transpose() * y);
            let mut qf = gather(&state.q, &system.free);
            qf += dq;
            scatter(&mut state.q, &system.free, &qf);
        }
        let jac = jacobians(system, &state.q, &state.qd, &state.qdd);
        if m > 0 {
            let lu = schur(&jac.free)?;
            let qdf = gather(&state.qd, &system.free);
            let violation = &jac.free * &qdf + &jac.prescribed_rate;
            let y = lu.solve(&violation).expect("invertible");
            let qdf = qdf - &mass_inverse * jac.free.transpose() * y;
            scatter(&mut state.qd, &system.free, &qdf);
        }
        // Accelerations: M_ff q̈_f + Φ_fᵀ λ = Q_f − M_fp q̈_p, Φ_f q̈_f = −(Φ_p q̈_p + 2ȧ·ḃ).
        let t = state.time;
        let applied = self.applied(system, forcing, t, &state.q.clone(), &state.qd.clone());
        let qdd_p = gather(&state.qdd, &system.prescribed);
        let rhs = gather(&applied, &system.free) - &system.coupling_mass * &qdd_p;
        let unconstrained = &mass_inverse * &rhs;
        let (qddf, lambda) = if m > 0 {
            let jac = jacobians(system, &state.q, &state.qd, &state.qdd);
            let gamma = &jac.prescribed_acceleration + velocity_products(system, &state.qd);
            let lu = schur(&jac.free)?;
            let lambda = lu.solve(&(&jac.free * &unconstrained + gamma)).expect("invertible");
            (unconstrained - &mass_inverse * jac.free.transpose() * &lambda, lambda)
        } else {
            (unconstrained, DVector::zeros(0))
        };
        scatter(&mut state.qdd, &system.free, &qddf);
        state.multipliers = lambda;
        Ok(())
    }

    /// One accepted step from `state`, of at most `t_end − state.time` (lands on `t_end`
    /// exactly). Returns the step taken.
    pub fn advance_step(&mut self, system: &MultibodySystem, forcing: &mut impl Forcing, state: &mut State, t_end: f64) -> Result<f64, DynamicsError> {
        let current: &State = state;
        match self.control_step(current.time, t_end, |integrator, h, t1| integrator.try_step(system, forcing, current, h, t1))? {
            Some((next, h)) => {
                *state = next;
                Ok(h)
            }
            None => Ok(0.0),
        }
    }

    /// The step-size control shared by the formulations: tries steps from `time` with
    /// `try_step(self, h, t1)` (None: rejected; Some: the new state and its error ratio),
    /// halving on rejection, adapting on acceptance, landing on `t_end` exactly. Returns the
    /// accepted state and its step, None if `time` is already at `t_end`.
    pub fn control_step<S>(
        &mut self,
        time: f64,
        t_end: f64,
        mut try_step: impl FnMut(&mut Self, f64, f64) -> Result<Option<(S, f64)>, DynamicsError>,
    ) -> Result<Option<(S, f64)>, DynamicsError> {
        let remaining = t_end - time;
        if !(remaining > 0.0) {
            return Ok(None);
        }
        loop {
            let step = self.step.min(self.settings.max_step);
            // Land on t_end; no sliver of a step right before it.
            let last = step >= remaining * 0.99;
            let h = if last { remaining } else { step };
            match try_step(self, h, if last { t_end } else { time + h })? {
                Some((next, error)) => {
                    self.statistics.steps += 1;
                    let factor = if error > 0.0 { (0.9 * error.powf(-1.0 / 3.0)).clamp(0.2, 2.0) } else { 2.0 };
                    // A landing step shorter than the step size says nothing about a longer one.
                    if !(last && h < step && h * factor >= step) {
                        self.step = (h * factor).min(self.settings.max_step);
                    }
                    return Ok(Some((next, h)));
                }
                None => {
                    self.statistics.rejected += 1;
                    self.step = h * 0.5;
                    if self.step < self.settings.min_step {
                        return Err(DynamicsError::new(format!(
                            "step size fell below {:e} s at t = {time} (Newton failure or error estimate above tolerance)",
                            self.settings.min_step
                        )));
                    }
                }
            }
        }
    }

    /// Advances `state` to `t_end` with as many steps as needed.
    pub fn advance(&mut self, system: &MultibodySystem, forcing: &mut impl Forcing, state: &mut State, t_end: f64) -> Result<(), DynamicsError> {
        while state.time < t_end {
            self.advance_step(system, forcing, state, t_end)?;
        }
        Ok(())
    }

    /// Attempts one step of size h ending at `t1`; None if Newton failed or the error is too
    /// large (the error ratio is returned with the new state otherwise).
    fn try_step(
        &mut self,
        system: &MultibodySystem,
        forcing: &mut impl Forcing,
        state: &State,
        h: f64,
        t1: f64,
    ) -> Result<Option<(State, f64)>, DynamicsError> {
        let (free, nf, m) = (&system.free, system.free.len(), system.constraints.len());
        let mut next = State { time: t1, q: state.q.clone(), qd: state.qd.clone(), qdd: state.qdd.clone(), multipliers: state.multipliers.clone() };
        forcing.prescribe(t1, &mut next.q, &mut next.qd, &mut next.qdd);
        if nf == 0 {
            return Ok(Some((next, 0.0)));
        }
        let (q0, qd0, qdd0) = (gather(&state.q, free), gather(&state.qd, free), gather(&state.qdd, free));
        let predictor = &q0 + &qd0 * h + &qdd0 * (0.5 * h * h);
        let hat_qd = &q0 * (2.0 / h) + &qd0;
        let hat_qdd = &q0 * (4.0 / (h * h)) + &qd0 * (4.0 / h) + &qdd0;
        let qdd_p = gather(&next.qdd, &system.prescribed);
        let coupling = &system.coupling_mass * &qdd_p;
        let set_free = |s: &mut State, qf: &DVector<f64>| {
            let qdf = qf * (2.0 / h) - &hat_qd;
            let qddf = qf * (4.0 / (h * h)) - &hat_qdd;
            scatter(&mut s.q, free, qf);
            scatter(&mut s.qd, free, &qdf);
            scatter(&mut s.qdd, free, &qddf);
        };
        let mut qf = predictor.clone();
        set_free(&mut next, &qf);

        let c2 = 0.25 * h * h;
        let mut jac = jacobians(system, &next.q, &next.qd, &next.qdd);
        let mut applied_f = gather(&self.applied(system, forcing, t1, &next.q, &next.qd), free);
        // One penalty per constraint, α_i (h²/4) |∇Φ_i|² = ratio · max(M + (h/2)C + (h²/4)K): each
        // multiplier update then removes all but ~1/ratio of every violation, whatever the
        // constraint's units (a length² or a cosine).
        let (mut dynamic, _) = self.newton_matrix(system, forcing, &next, &applied_f, h, t1, &jac.free, &DVector::zeros(m));
        let scale = dynamic.diagonal().iter().fold(system.free_mass.amax(), |a, &b| a.max(b.abs()));
        let alpha = DVector::from_iterator(m, jac.free.row_iter().map(|row| self.settings.penalty_ratio * scale / (c2 * row.norm_squared().max(1e-300))));
        let mut lu = (&dynamic + penalty_matrix(&jac.free, &alpha, c2)).lu();
        if !lu.is_invertible() {
            return Ok(None);
        }
        let mut lambda = if next.multipliers.len() == m { next.multipliers.clone() } else { DVector::zeros(m) };
        let mut phi = residuals(system, &next.q);
        let mut converged = false;
        for iteration in 0..self.settings.max_iterations {
            self.statistics.newton_iterations += 1;
            // Modified Newton: the matrix of the predictor, refreshed where convergence is slow
            // (friction and contact kinks).
            if iteration > 0 && iteration % REFRESH_EVERY == 0 {
                (dynamic, lu) = self.newton_matrix(system, forcing, &next, &applied_f, h, t1, &jac.free, &alpha);
                if !lu.is_invertible() {
                    return Ok(None);
                }
            }
            let qddf = gather(&next.qdd, free);
            let mut r = &system.free_mass * &qddf + &coupling - &applied_f;
            if m > 0 {
                r += jac.free.transpose() * (phi.component_mul(&alpha) + &lambda);
            }
            r *= c2;
            let delta = -lu.solve(&r).expect("invertible");
            qf += &delta;
            set_free(&mut next, &qf);
            phi = residuals(system, &next.q);
            if m > 0 {
                lambda += phi.component_mul(&alpha);
                jac = jacobians(system, &next.q, &next.qd, &next.qdd);
            }
            // (f64::max ignores NaN: test finiteness first.)
            if !(delta.iter().all(|d| d.is_finite()) && phi.iter().all(|p| p.is_finite())) {
                break;
            }
            let correction = delta.iter().zip(free).map(|(d, &j)| (d * system.scales[j]).abs()).fold(0.0, f64::max);
            let violation = phi.iter().zip(&system.constraints).map(|(p, c)| (p * c.scale).abs()).fold(0.0, f64::max);
            if iteration > 0 && correction < self.settings.newton_tolerance && violation < self.settings.newton_tolerance {
                converged = true;
                break;
            }
            applied_f = gather(&self.applied(system, forcing, t1, &next.q, &next.qd), free);
        }
        if !converged {
            return Ok(None);
        }
        // Local error (metres) against the tolerance.
        let error = qf
            .iter()
            .zip(predictor.iter())
            .zip(free)
            .map(|((a, b), &j)| ((a - b) * system.scales[j] / 3.0).abs())
            .fold(0.0, f64::max)
            / self.settings.tolerance;
        if !(error <= 1.0) {
            return Ok(None);
        }
        // Projections onto Φ̇ = 0 and Φ̈ = 0 in the metric of the Newton matrix.
        if m > 0 {
            let lu = (&dynamic + penalty_matrix(&jac.free, &alpha, c2)).lu();
            let qdf = gather(&next.qd, free);
            let rhs = &dynamic * &qdf - jac.free.transpose() * (jac.prescribed_rate.component_mul(&alpha) * c2);
            let qdf = lu.solve(&rhs).expect("invertible");
            scatter(&mut next.qd, free, &qdf);
            let jac = jacobians(system, &next.q, &next.qd, &next.qdd);
            let gamma = &jac.prescribed_acceleration + velocity_products(system, &next.qd);
            let qddf = gather(&next.qdd, free);
            let rhs = &dynamic * &qddf - jac.free.transpose() * (gamma.component_mul(&alpha) * c2);
            let qddf = lu.solve(&rhs).expect("invertible");
            scatter(&mut next.qdd, free, &qddf);
        }
        next.multipliers = lambda;
        Ok(Some((next, error)))
    }
}
