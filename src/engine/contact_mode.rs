//! The contact mode (FootContact.fmu): segment poses in, contact result out, the contact state
//! (friction anchors, contact set) carried through the master's steps.
//!
//! **Inside a step** (`do_step(t, h)`): the inputs over [t, t + h] are u(t) + u̇ (τ − t) with the
//! slopes u̇ from [`Engine::set_input_derivatives`](super::Engine::set_input_derivatives) (held
//! where none were set). When nothing moves within the step (all slopes zero and no belt
//! carrying friction anchors), the step is one evaluation at u(t), exactly as the master saw
//! it. Otherwise the step is cut into n equal sub-steps (τ_j = t + h·j/n, never accumulated)
//! and the model is evaluated at each, carrying the contact state from one to the next. n is
//! chosen for the contact: sub-steps of at most `cosimulation.max_substep` (0.1 ms: the
//! normal-force curve of a heel strike, ~20 ms, in hundreds of points), and with the
//! elastic-anchor law short enough that every anchored sphere slips by at most a quarter of its
//! stick range μ_k f_n / k per sub-step (0.6 mm at 200 N with the defaults), so that a stiffer
//! tangential spring gets shorter sub-steps. The step-averaged outputs are the trapezoidal
//! quadrature of the wrenches over these points divided by h (impulse / h); with held inputs
//! they equal the wrenches at u(t). At the end, the inputs hold their extrapolated values
//! u(t) + u̇ h and the outputs are those of the last evaluation. With the mobility coupling
//! (see `coupling`) the step is integrated along the host's predicted motion instead.
//!
//! **Output derivatives** (order 1): central difference of the model along the current input
//! slopes (and the belt's carrying of the anchors), ±[`OUTPUT_DERIVATIVE_STEP`] around the
//! current point, from the committed contact state; zero where nothing moves and for the
//! step-averaged outputs (constant between communication points).

use std::sync::atomic::{AtomicU64, Ordering};

use model_description::{Key, Segment, Variability};
use serde::{Deserialize, Serialize};

use crate::contact::{ContactModel, ContactResult, ContactState, FootKinematics, FrictionLaw, Vec3};

use super::coupling::{contact_slopes, moved, segment_wrenches, twist, CoupledContact, CoupledStep, CouplingHistory, InterfaceMatrix, InterfaceVector, Mobility, MobilityCache, RelativeVelocity};
use super::inputs::InputPoint;
use super::model_builder::contact_model;
use super::outputs::{is_step_mean, output_real, StepDone, Wrenches, OUTPUT_DERIVATIVE_STEP};
use super::variables::variable;
use super::{EngineError, VariableStore};

/// More sub-steps than this in one communication step is refused (a step of hours with
/// moving inputs is a master's mistake, not a reason to hang).
pub const MAX_SUBSTEPS: f64 = 1e6;

/// A sphere touching down (`onset`) or lifting off, at the evaluation at `time`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactEvent {
    pub time: f64,
    /// 0-based (`sphere[sphere + 1]`).
    pub sphere: usize,
    pub onset: bool,
}

/// What an FMU state keeps of the contact mode (the model is rebuilt from the parameters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactSnapshot {
    /// The friction anchors and the contact set at the current communication point.
    pub state: ContactState,
    /// What the mobility coupling needs of the last step; None before the first.
    pub coupling: Option<CouplingHistory>,
}

#[derive(Debug, Clone, Default)]
pub struct ContactStage {
    /// Built from the parameters when first needed and at `exit_initialization`; rebuilt when a
    /// tunable parameter changes.
    model: Option<ContactModel>,
    /// The contact state at the current communication point, committed by a step.
    pub(super) state: ContactState,
    result: ContactResult,
    /// `result` is that of the current inputs and parameters.
    pub(super) fresh: bool,
    /// Names `result` (what the directional derivatives' partials are keyed on): a new number
    /// whenever it is computed for new inputs, parameters or contact state, by an evaluation or
    /// a step; unique in the process, so that no other instance's or restored stage's result
    /// shares it (0: none yet).
    pub(super) result_id: u64,
    pub(super) coupling_history: Option<CouplingHistory>,
    mobility: MobilityCache,
    /// The spheres that touched down or lifted off during the last step.
    events: Vec<ContactEvent>,
}

impl ContactStage {
    pub fn new(model: Option<ContactModel>) -> Self {
        ContactStage { model, ..ContactStage::default() }
    }

    /// At `exit_initialization`: the model checked with the host's mobility.
    pub fn build(store: &VariableStore, model: ContactModel) -> Result<Self, EngineError> {
        let mut stage = ContactStage::new(Some(model));
        stage.mobility.get(store)?;
        Ok(stage)
    }

    pub fn restored(model: Option<ContactModel>, snapshot: ContactSnapshot) -> Self {
        ContactStage { model, state: snapshot.state, coupling_history: snapshot.coupling, ..ContactStage::default() }
    }

    pub fn snapshot(&self) -> ContactSnapshot {
        ContactSnapshot { state: self.state, coupling: self.coupling_history }
    }

    /// The contact model the parameters describe, built when first needed.
    pub fn model(&mut self, store: &VariableStore) -> Result<&ContactModel, EngineError> {
        if self.model.is_none() {
            self.model = Some(contact_model(store)?);
        }
        Ok(self.model.as_ref().expect("built above"))
    }

    /// The model, once built (by [`ContactStage::outputs`] or a step).
    pub(super) fn built_model(&self) -> &ContactModel {
        self.model.as_ref().expect("built with the outputs")
    }

    /// A parameter changed: the model is `model` (None: built again when needed).
    pub fn set_model(&mut self, model: Option<ContactModel>) {
        self.model = model;
    }

    pub fn events(&self) -> &[ContactEvent] {
        &self.events
    }

    /// The contact result for the current inputs and parameters (from the committed state).
    /// Always inlined: see [`Mode::outputs`](super::mode::Mode::outputs).
    #[inline(always)]
    pub fn outputs(&mut self, point: InputPoint) -> Result<&ContactResult, EngineError> {
        if !self.fresh {
            self.evaluate(point)?;
        }
        Ok(&self.result)
    }

    /// `result` for the current inputs and parameters. Not inlined: every output read checks
    /// that the result is current, and only the first after a change computes it.
    #[inline(never)]
    fn evaluate(&mut self, point: InputPoint) -> Result<(), EngineError> {
        self.result_id = 0;
        self.model(point.store)?;
        let model = self.model.as_ref().expect("built above");
        trial(model, &self.state, point, 0.0, &mut self.result)?;
        point.check_finite(&self.result)?;
        self.fresh = true;
        self.result_id = next_result_id();
        Ok(())
    }

    /// The step from `current` by `step`: commits the contact state at its end and `result`, its
    /// last evaluation; a step that fails leaves the committed state as it was.
    pub fn step(&mut self, point: InputPoint, current: f64, step: f64) -> Result<StepDone, EngineError> {
        self.model(point.store)?;
        let mobility = self.mobility.get(point.store)?;
        let start = point.kinematics_at(0.0)?;
        self.fresh = false;
        self.events.clear();
        let stepper = Stepper { model: self.model.as_ref().expect("built above"), state: &self.state, point, current, step };
        let outcome = match &mobility {
            None => stepper.integrate(&mut self.result, &mut self.events).map(|(state, mean)| (state, mean, None, None)),
            Some(mobility) => stepper.coupled_integrate(mobility, self.coupling_history, &start, &mut self.result, &mut self.events),
        };
        let (state, mean, warning, other) = outcome.inspect_err(|_| self.events.clear())?;
        self.state = state;
        self.coupling_history = Some(CouplingHistory::new(&start, step, segment_wrenches(&mean), other));
        self.fresh = true;
        self.result_id = next_result_id();
        Ok(StepDone { mean, warning })
    }

    /// First time derivatives of the (checked) Real outputs `vrs` at the current point, whose
    /// outputs are current (see the module documentation).
    pub fn output_derivatives(&self, point: InputPoint, vrs: &[u32], values: &mut [f64]) -> Result<(), EngineError> {
        let model = self.built_model();
        let moving = moves_within_step(model, point);
        let (mut ahead, mut behind) = (ContactResult::default(), ContactResult::default());
        if moving {
            trial(model, &self.state, point, OUTPUT_DERIVATIVE_STEP, &mut ahead)?;
            trial(model, &self.state, point, -OUTPUT_DERIVATIVE_STEP, &mut behind)?;
            point.check_finite(&ahead)?;
            point.check_finite(&behind)?;
        }
        let mut derivatives = Vec::with_capacity(vrs.len());
        for &vr in vrs {
            let v = variable(vr)?;
            // Step means are constant over a communication step: their rate is 0.
            let d = if !moving || v.variability == Variability::Discrete || matches!(v.key, Key::Dynamics(_)) || is_step_mean(v.key) {
                0.0
            } else {
                (output_real(v.key, &ahead) - output_real(v.key, &behind)) / (2.0 * OUTPUT_DERIVATIVE_STEP)
            };
            if !d.is_finite() {
                return Err(EngineError::new(format!("the derivative of {} overflows ({d}) for these inputs and slopes", v.name)));
            }
            derivatives.push(d);
        }
        values.copy_from_slice(&derivatives);
        Ok(())
    }
}

/// A result identity no other result in the process has had.
fn next_result_id() -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

/// Whether the state or the inputs change within a step (then it is sub-stepped).
fn moves_within_step(model: &ContactModel, point: InputPoint) -> bool {
    point.has_slopes() || (model.friction_law.is_stateful() && model.floor.belt_velocity != Vec3::zeros())
}

/// The model evaluated `tau` after the current point (inputs along their slopes, anchors
/// carried by the belt) from the committed `state`, which is left unchanged.
fn trial(model: &ContactModel, state: &ContactState, point: InputPoint, tau: f64, result: &mut ContactResult) -> Result<(), EngineError> {
    let kinematics = point.kinematics_at(tau)?;
    if model.friction_law.is_stateful() {
        let mut state = *state;
        state.advance_floor(&model.floor, tau);
        model.evaluate_stateful(&kinematics, &mut state, result);
    } else {
        model.evaluate_into(&kinematics, result);
    }
    Ok(())
}

/// One step's evaluations from the committed state (which they leave as it is).
struct Stepper<'a> {
    model: &'a ContactModel,
    state: &'a ContactState,
    point: InputPoint<'a>,
    current: f64,
    step: f64,
}

impl Stepper<'_> {
    /// The model at `kinematics` (`tau` into the step), carrying `state`, checked finite; the
    /// spheres that touched down or lifted off are recorded in `events`.
    fn evaluate(&self, tau: f64, kinematics: &FootKinematics, state: &mut ContactState, result: &mut ContactResult, events: &mut Vec<ContactEvent>) -> Result<(), EngineError> {
        let before = state.in_contact;
        self.model.evaluate_stateful(kinematics, state, result);
        self.point.check_finite(result)?;
        let changed = before ^ state.in_contact;
        if changed != 0 {
            for sphere in (0..self.model.spheres.len()).filter(|i| changed & (1 << i) != 0) {
                events.push(ContactEvent { time: self.current + tau, sphere, onset: state.in_contact & (1 << sphere) != 0 });
            }
        }
        Ok(())
    }

    /// Sub-steps for the step (0: one evaluation, nothing moves within it), from `first`, the
    /// evaluation at its start: at most `cosimulation.max_substep` long, and with the
    /// elastic-anchor law short enough that each anchored sphere slips by at most a quarter of
    /// its stick range μ_k f_n / k per sub-step (a stiffer spring, a shorter sub-step).
    fn substeps(&self, coupled: bool, first: &ContactResult) -> Result<usize, EngineError> {
        let (model, step) = (self.model, self.step);
        if !coupled && !moves_within_step(model, self.point) {
            return Ok(0);
        }
        let longest = self.point.store.real(Key::MaxSubstep);
        let mut n = (step / longest).ceil();
        if let FrictionLaw::ElasticAnchor(law) = model.friction_law {
            for sphere in first.sphere_results().iter().filter(|s| s.normal_force > 0.0) {
                let stick_range = law.kinetic_coefficient * sphere.normal_force / law.stiffness;
                if stick_range > 0.0 {
                    n = n.max((sphere.contact.slip_velocity.norm() * step / (0.25 * stick_range)).ceil());
                }
            }
        }
        if !(n <= MAX_SUBSTEPS) {
            return Err(EngineError::new(format!(
                "communicationStepSize = {step} needs {n:e} sub-steps of at most cosimulation.max_substep = {longest} s (inputs or friction anchors move within the step), more than {MAX_SUBSTEPS:e}: use shorter communication steps"
            )));
        }
        Ok((n as usize).max(1))
    }

    /// The evaluations of one step (see the module documentation): the contact state at its end
    /// and the mean wrenches; `result` ends as the last evaluation.
    fn integrate(&self, result: &mut ContactResult, events: &mut Vec<ContactEvent>) -> Result<(ContactState, Wrenches), EngineError> {
        let (model, step) = (self.model, self.step);
        let mut state = *self.state;
        self.evaluate(0.0, &self.point.kinematics_at(0.0)?, &mut state, result, events)?;
        let n = self.substeps(false, result)?;
        if n == 0 {
            return Ok((state, Wrenches::of(result)));
        }
        // Trapezoidal rule over the n + 1 evaluations: mean = (½F₀ + F₁ + … + ½Fₙ) / n.
        let mut sum = Wrenches::default();
        sum.add_scaled(&Wrenches::of(result), 0.5);
        for j in 1..=n {
            state.advance_floor(&model.floor, step / n as f64);
            let tau = step * (j as f64 / n as f64);
            self.evaluate(tau, &self.point.kinematics_at(tau)?, &mut state, result, events)?;
            sum.add_scaled(&Wrenches::of(result), if j == n { 0.5 } else { 1.0 });
        }
        Ok((state, sum.scaled(1.0 / n as f64)))
    }

    /// A step with the mobility coupling (see `coupling`): the step integrated along the host's
    /// predicted motion, with the step-mean wrench it is predicted under; `history` is what the
    /// last step left.
    #[allow(clippy::type_complexity)]
    fn coupled_integrate(
        &self,
        mobility: &Mobility,
        history: Option<CouplingHistory>,
        start: &FootKinematics,
        result: &mut ContactResult,
        events: &mut Vec<ContactEvent>,
    ) -> Result<(ContactState, Wrenches, Option<String>, Option<InterfaceVector>), EngineError> {
        let (model, current, step) = (self.model, self.current, self.step);
        let state = model.friction_law.is_stateful().then_some(self.state);
        let continued = history.filter(|h| h.continued_by(start));
        let (reference, observed) = match continued {
            Some(last) => {
                let mut observed = (twist(start) - InterfaceVector::from(last.twist)) / last.step;
                // Where the master gives a slope, its extrapolation is the host's prediction.
                for (i, a) in observed.iter_mut().enumerate() {
                    let (s, within) = (i / 6, i % 6);
                    if self.point.slopes[13 * s + 7 + within] != 0.0 {
                        *a = 0.0;
                    }
                }
                (InterfaceVector::from(last.wrench), observed)
            }
            None => {
                let wrench = |segment| model.segment_wrench(segment, start.segment(segment), state);
                let (h, t) = (wrench(Segment::Hindfoot), wrench(Segment::Toes));
                let at_start = InterfaceVector::from_iterator([h.force, h.moment, t.force, t.moment].iter().flat_map(|v| v.iter().copied()));
                (at_start, InterfaceVector::zeros())
            }
        };
        let mut problem = CoupledStep { mobility, reference, observed, trend: InterfaceVector::zeros(), step };
        let other = continued.map(|_| problem.other());
        // The host's other accelerations go half the way of their trend over the last two
        // steps towards the middle of this one. Held at the last step's, the prediction lags by
        // a step: in the full-body loop at 10 ms the push-off peaks came a step late and 150 N
        // high. The whole way (the linear extrapolation) removes the lag but also doubles the
        // step-to-step change of loads that react to the foot's motion (the rigid-foot host's
        // ankle muscles and MTP hinge): that host blew up at 10 ms with it, not with half.
        if let (Some(last), Some(now)) = (continued, other) {
            if let Some(before) = last.other {
                problem.trend = (now - InterfaceVector::from(before)) * (0.5 * 0.5 * (step + last.step) / last.step);
            }
        }
        let mut contact = StepAlongMotion { stepper: self, result, events, last: None };
        let unresolved = problem.solve(&mut contact)?;
        let (state, mean) = contact.last.expect("the coupling integrates the step at least once");
        let warning = unresolved.map(|off| {
            format!(
                "the mobility coupling found no step-mean wrench fully consistent with the host's predicted motion over the step from t = {current} by {step} (the best is off by {off:.3e} N or N.m); the step holds that one: shorter communication steps resolve it"
            )
        });
        Ok((state, mean, warning, other))
    }

    /// The evaluations of a coupled step (see `coupling`): as [`Stepper::integrate`], with the
    /// poses displaced by the constant acceleration `alpha` and the velocities given the
    /// relative velocity that the contact's own force drives through the host's mobility
    /// ([`RelativeVelocity`]). Also returns ∂(mean segment wrenches)/∂α.
    fn integrate_coupled(
        &self,
        problem: &CoupledStep,
        alpha: &InterfaceVector,
        result: &mut ContactResult,
        events: &mut Vec<ContactEvent>,
    ) -> Result<(ContactState, Wrenches, InterfaceMatrix), EngineError> {
        let (model, step) = (self.model, self.step);
        let stateful = model.friction_law.is_stateful();
        let mut state = *self.state;
        let mut relative = RelativeVelocity::new(problem);
        let mut kinematics = moved(&self.point.kinematics_at(0.0)?, alpha, 0.0, &relative.velocity);
        self.evaluate(0.0, &kinematics, &mut state, result, events)?;
        let n = self.substeps(true, result)?;
        let dt = step / n as f64;
        let mut sum = Wrenches::default();
        for j in 0..=n {
            if j > 0 {
                state.advance_floor(&model.floor, dt);
                let tau = step * (j as f64 / n as f64);
                kinematics = moved(&self.point.kinematics_at(tau)?, alpha, tau, &relative.velocity);
                self.evaluate(tau, &kinematics, &mut state, result, events)?;
            }
            let weight = if j == 0 || j == n { 0.5 } else { 1.0 };
            let wrenches = Wrenches::of(result);
            sum.add_scaled(&wrenches, weight);
            let slopes = contact_slopes(model, &kinematics, stateful.then_some(&state));
            relative.advance(step * (j as f64 / n as f64), weight, &segment_wrenches(&wrenches), slopes, (j < n).then_some(dt))?;
        }
        Ok((state, sum.scaled(1.0 / n as f64), relative.mean_slope(n)))
    }
}

/// A contact-mode step as the mobility coupling drives it.
struct StepAlongMotion<'a> {
    stepper: &'a Stepper<'a>,
    result: &'a mut ContactResult,
    events: &'a mut Vec<ContactEvent>,
    /// The state and mean wrenches of the last pass.
    last: Option<(ContactState, Wrenches)>,
}

impl CoupledContact for StepAlongMotion<'_> {
    fn pass(&mut self, problem: &CoupledStep, alpha: &InterfaceVector) -> Result<(InterfaceVector, InterfaceMatrix), EngineError> {
        self.events.clear();
        let (state, mean, slope) = self.stepper.integrate_coupled(problem, alpha, self.result, self.events)?;
        self.last = Some((state, mean));
        Ok((segment_wrenches(&mean), slope))
    }
}
