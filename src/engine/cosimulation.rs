//! The co-simulation engine of the contact mode: parameters and inputs in, contact result out,
//! the contact state (friction anchors, contact set) carried through the master's steps.
//!
//! **Inside a step** (`do_step(t, h)`): the inputs over [t, t + h] are u(t) + u̇ (τ − t) with the
//! slopes u̇ from [`Engine::set_input_derivatives`] (held where none were set). When nothing
//! moves within the step (all slopes zero and no belt carrying friction anchors), the step is
//! one evaluation at u(t), exactly as the master saw it. Otherwise the step is cut into
//! n equal sub-steps (τ_j = t + h·j/n, never accumulated) and the model is evaluated at each,
//! carrying the contact state from one to the next. n is chosen for the contact: sub-steps of
//! at most `cosimulation.max_substep` (0.1 ms: the normal-force curve of a heel strike, ~20 ms,
//! in hundreds of points), and with the elastic-anchor law short enough that every anchored
//! sphere slips by at most a quarter of its stick range μ_k f_n / k per sub-step (0.6 mm at
//! 200 N with the defaults), so that a stiffer tangential spring gets shorter sub-steps. The step-averaged outputs are the trapezoidal
//! quadrature of the wrenches over these points divided by h (impulse / h); with held inputs
//! they equal the wrenches at u(t). At the end, the inputs hold their extrapolated values
//! u(t) + u̇ h and the outputs are those of the last evaluation.
//!
//! **Output derivatives** (order 1): central difference of the model along the current input
//! slopes (and the belt's carrying of the anchors), ±[`OUTPUT_DERIVATIVE_STEP`] around the
//! current point, from the committed contact state; zero where nothing moves and for the
//! step-averaged outputs (constant between communication points).

use std::borrow::Borrow;
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use model_description::{Causality, DynamicsKey, Fmu, Key, Segment, VariableType, Variability};

use crate::contact::{ContactModel, ContactResult, ContactState, FootKinematics, FrictionLaw, Quaternion, SegmentKinematics, Vec3};
use crate::dynamics::{DriveSample, DynamicsSnapshot, FootOutputs};

use super::coupling::{contact_slopes, moved, segment_wrenches, twist, CoupledContact, CoupledStep, CouplingHistory, InterfaceMatrix, InterfaceVector, Mobility, MobilityCache, RelativeVelocity};
use super::dynamics_mode::{drive_sample, foot_model, is_dynamics, non_finite_output as non_finite_dynamics_output, output_real as dynamics_output, DynamicsMode, DRIVE_INPUTS};
use super::model_builder::contact_model;
use super::outputs::{is_step_mean, non_finite_output, output_boolean, output_integer, output_real, Wrenches};
use super::parameter_file::{resolve, ParameterFile};
use super::variables::{variable, SetPhase, Settable};
use super::{EngineError, VariableStore};

/// Communication points closer than this (relative to max(1, |t|)) are the same point.
pub const COMMUNICATION_POINT_TOLERANCE: f64 = 1e-9;

/// Half-width of the central difference behind the output derivatives, s.
pub const OUTPUT_DERIVATIVE_STEP: f64 = 1e-6;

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

/// What an FMU state holds of an engine, from which [`Engine::restored`] rebuilds it.
pub(super) struct RestoredParts<'a> {
    pub store: VariableStore,
    pub phase: SetPhase,
    pub contact_state: ContactState,
    pub input_slopes: [f64; INPUT_COUNT],
    pub step_mean: Option<Wrenches>,
    pub coupling_history: Option<CouplingHistory>,
    pub time: f64,
    pub stop_time: Option<f64>,
    /// The dynamics mode's snapshot, and whether the outputs were integrated over the last step.
    pub dynamics: Option<(&'a DynamicsSnapshot, bool)>,
}

#[derive(Debug, Clone)]
pub struct Engine {
    pub(super) store: VariableStore,
    pub(super) phase: SetPhase,
    /// Built from the parameters when first needed and at `exit_initialization`; rebuilt when a
    /// tunable parameter changes.
    pub(super) model: Option<ContactModel>,
    /// The contact state at the current communication point, committed by `do_step`.
    pub(super) contact_state: ContactState,
    /// du/dt of the Real inputs, in [`inputs()`] order (0: held).
    pub(super) input_slopes: [f64; INPUT_COUNT],
    result: ContactResult,
    pub(super) result_is_current: bool,
    /// The wrenches averaged over the last step; None before the first step.
    pub(super) step_mean: Option<Wrenches>,
    /// What the mobility coupling needs of the last step (contact mode); None before the first.
    pub(super) coupling_history: Option<CouplingHistory>,
    mobility: MobilityCache,
    /// What the last `do_step` did not fully resolve (it went through): for `fmi2Warning`.
    step_warning: Option<String>,
    contact_events: Vec<ContactEvent>,
    pub(super) time: f64,
    pub(super) stop_time: Option<f64>,
    /// The FMU's `resources/` directory: relative `parameters.file` paths start here.
    resource_dir: Option<PathBuf>,
    // --- forward dynamics
    /// The integrated chain (FootDynamics), from `exit_initialization`.
    pub(super) dynamics: Option<DynamicsMode>,
    /// Its outputs for the current point and inputs (with `result`).
    dynamics_outputs: Option<FootOutputs>,
    /// Those outputs are the integrated state's own, from the last step (not re-attached to
    /// inputs set since): what a saved state must reproduce.
    pub(super) outputs_integrated: bool,
    /// The contact mode's partials at the point they were computed for (directional derivatives).
    pub(super) jacobian_cache: Option<Box<super::directional::JacobianCache>>,
    /// Counts the evaluations of `result` for new inputs or parameters (what the cache is keyed on).
    pub(super) evaluations: u64,
    /// Reused buffers of the directional derivatives (the knowns' input indices, the results
    /// before they are written): a master calls once per Jacobian column, and an allocation
    /// per call costs as much as answering it.
    pub(super) directional_scratch: (Vec<usize>, Vec<f64>),
}

/// Number of the table's Real inputs (13 kinematic values per segment for the contact mode, then
/// the 15 driving values of the dynamics mode): the size of the engine's input arrays; checked
/// against the table where the inputs are first listed.
pub const INPUT_COUNT: usize = 41;

/// The value references of the table's inputs, in its order, and the input index of every value
/// reference.
pub(super) struct Inputs {
    pub(super) vrs: [u32; INPUT_COUNT],
    index_of: Vec<Option<usize>>,
}

pub(super) fn inputs() -> &'static Inputs {
    static INPUTS: OnceLock<Inputs> = OnceLock::new();
    INPUTS.get_or_init(|| {
        // The table's inputs, in its order (the FMU state stores the slopes in this order).
        let vrs: [u32; INPUT_COUNT] = model_description::variables()
            .iter()
            .filter(|v| v.causality == Causality::Input)
            .map(|v| v.value_reference)
            .collect::<Vec<_>>()
            .try_into()
            .unwrap_or_else(|v: Vec<u32>| panic!("the table has {} inputs, INPUT_COUNT is {INPUT_COUNT}", v.len()));
        let mut index_of = vec![None; model_description::variables().len()];
        for (i, &vr) in vrs.iter().enumerate() {
            index_of[vr as usize] = Some(i);
        }
        Inputs { vrs, index_of }
    })
}

pub(super) fn input_index(vr: u32) -> Option<usize> {
    inputs().index_of.get(vr as usize).copied().flatten()
}

/// Segment kinematics from the raw input components; the quaternion is normalised here.
pub fn segment_kinematics(
    segment: &str,
    position: [f64; 3],
    orientation_wxyz: [f64; 4],
    velocity: [f64; 3],
    angular_velocity: [f64; 3],
) -> Result<SegmentKinematics, EngineError> {
    let [w, x, y, z] = orientation_wxyz;
    let q = nalgebra::Quaternion::new(w, x, y, z);
    let norm = q.norm();
    if !(norm > 1e-9) {
        return Err(EngineError::new(format!(
            "{segment}.orientation = ({w}, {x}, {y}, {z}) has zero norm: a unit quaternion (w, x, y, z) is required"
        )));
    }
    Ok(SegmentKinematics {
        position: Vec3::from(position),
        orientation: Quaternion::from_quaternion(q),
        velocity: Vec3::from(velocity),
        angular_velocity: Vec3::from(angular_velocity),
    })
}

impl Engine {
    /// An instance of FMU `fmu` (FootContact: the contact mode; FootDynamics: the forward dynamics).
    pub fn new(fmu: Fmu) -> Self {
        Engine {
            store: VariableStore::from_start_values(fmu),
            phase: SetPhase::Configuring,
            model: None,
            contact_state: ContactState::default(),
            input_slopes: [0.0; INPUT_COUNT],
            result: ContactResult::default(),
            result_is_current: false,
            step_mean: None,
            coupling_history: None,
            mobility: MobilityCache::default(),
            step_warning: None,
            contact_events: Vec::new(),
            time: 0.0,
            stop_time: None,
            resource_dir: None,
            dynamics: None,
            dynamics_outputs: None,
            outputs_integrated: false,
            jacobian_cache: None,
            evaluations: 0,
            directional_scratch: (Vec::new(), Vec::new()),
        }
    }

    /// Where relative `parameters.file` paths are resolved (the FMU's `resources/`).
    pub fn set_resource_dir(&mut self, dir: Option<PathBuf>) {
        self.resource_dir = dir;
    }

    /// An engine with these values, rebuilt from them (the model is built again from the
    /// parameters); used when an FMU state is restored.
    pub(super) fn restored(parts: RestoredParts) -> Result<Engine, EngineError> {
        let RestoredParts { store, phase, contact_state, input_slopes, step_mean, coupling_history, time, stop_time, dynamics } = parts;
        let model = match phase {
            SetPhase::Stepping => Some(contact_model(&store)?),
            SetPhase::Configuring => None,
        };
        let (dynamics, outputs_integrated) = match (&model, dynamics) {
            (Some(m), Some((snapshot, integrated))) => (Some(DynamicsMode::restored(&store, foot_model(&store, m.clone())?, snapshot)?), integrated),
            (Some(_), None) if is_dynamics(&store) => return Err(EngineError::new("a FootDynamics state without the chain's state")),
            _ => (None, false),
        };
        let fmu = store.fmu();
        let mut engine = Engine { store, phase, model, contact_state, input_slopes, step_mean, coupling_history, time, stop_time, dynamics, ..Engine::new(fmu) };
        if outputs_integrated {
            // As saved: the outputs of the last step's end, not re-attached to the inputs.
            engine.dynamics_outputs = Some(engine.dynamics.as_ref().expect("restored above").foot.outputs());
            engine.result_is_current = true;
            engine.outputs_integrated = true;
        }
        Ok(engine)
    }

    /// A communication step of size 0 (forbidden by FMI 2.0, sent by masters that propagate
    /// values that way): the outputs are evaluated at the current time for the current inputs;
    /// time, inputs and contact state stay where they are. `current` is checked as for a step.
    pub fn zero_step(&mut self, current: f64) -> Result<(), EngineError> {
        let tolerance = COMMUNICATION_POINT_TOLERANCE * self.time.abs().max(1.0);
        if !current.is_finite() || (current - self.time).abs() > tolerance {
            return Err(EngineError::new(format!(
                "currentCommunicationPoint = {current} does not match the FMU's time {} (the previous point plus its step)",
                self.time
            )));
        }
        self.result().map(|_| ())
    }

    pub fn time(&self) -> f64 {
        self.time
    }

    /// What the last `do_step` went through with but did not fully resolve (reported as
    /// `fmi2Warning`); None after a step that did.
    pub fn step_warning(&self) -> Option<&str> {
        self.step_warning.as_deref()
    }

    /// Past `exit_initialization`: fixed parameters are locked.
    pub fn is_initialized(&self) -> bool {
        self.phase == SetPhase::Stepping
    }

    pub fn variables(&self) -> &VariableStore {
        &self.store
    }

    /// The contact state at the current communication point (friction anchors, contact set).
    pub fn contact_state(&self) -> &ContactState {
        &self.contact_state
    }

    /// The spheres that touched down or lifted off during the last `do_step`.
    pub fn contact_events(&self) -> &[ContactEvent] {
        &self.contact_events
    }

    pub fn setup_experiment(&mut self, start_time: f64, stop_time: Option<f64>) -> Result<(), EngineError> {
        if !start_time.is_finite() {
            return Err(EngineError::new(format!("startTime = {start_time} is not a finite number")));
        }
        if let Some(stop) = stop_time {
            if !(stop >= start_time) {
                return Err(EngineError::new(format!("stopTime = {stop} is before startTime = {start_time}")));
            }
        }
        self.time = start_time;
        self.stop_time = stop_time;
        Ok(())
    }

    /// Checks the parameters as a whole; afterwards only inputs and tunable parameters may change.
    pub fn exit_initialization(&mut self) -> Result<(), EngineError> {
        let model = contact_model(&self.store).map_err(|e| {
            let file = self.store.string(Key::ParametersFile);
            if file.is_empty() {
                e
            } else {
                EngineError::new(format!("{} (with parameters.file = \"{file}\")", e.message))
            }
        })?;
        self.mobility()?;
        // --- the chain starts from the inputs at the start time.
        if is_dynamics(&self.store) {
            let sample = self.drive_sample()?;
            self.dynamics = Some(DynamicsMode::start(&self.store, foot_model(&self.store, model.clone())?, self.time, &sample)?);
            // Outputs read during initialisation were the contact model's alone: the chain's
            // are computed at the next read.
            self.result_is_current = false;
        }
        self.model = Some(model);
        self.phase = SetPhase::Stepping;
        Ok(())
    }

    /// The contact model the current parameters describe.
    pub fn contact_model(&mut self) -> Result<&ContactModel, EngineError> {
        if self.model.is_none() {
            self.model = Some(contact_model(&self.store)?);
        }
        Ok(self.model.as_ref().expect("built above"))
    }

    /// Sets several values at once, all or nothing: every value is checked before any is
    /// stored, and while stepping a parameter change that makes the model invalid is undone.
    fn set_all<T: Settable + ?Sized>(&mut self, vrs: &[u32], values: &[&T]) -> Result<(), EngineError> {
        if vrs.len() != values.len() {
            return Err(EngineError::new(format!("{} value references but {} values", vrs.len(), values.len())));
        }
        // Everything the batch overwrites, so that a refused parameter change undoes the inputs
        // of the same call too.
        let mut previous = Vec::new();
        let mut parameters = false;
        for (&vr, value) in vrs.iter().zip(values) {
            let v = T::check(&self.store, vr, value, self.phase)?;
            // The mobility is checked as a whole where it is used (a master may set it entry by
            // entry); it is no part of the contact model.
            parameters |= v.causality == Causality::Parameter && !matches!(v.key, Key::CouplingMobility(..));
            previous.push((vr, T::read(&self.store, vr)));
        }
        let (slopes, was_current) = (self.input_slopes, self.result_is_current);
        for (&vr, value) in vrs.iter().zip(values) {
            T::write(&mut self.store, vr, value);
            self.hold(vr);
        }
        self.result_is_current = false;
        if !parameters {
            return Ok(());
        }
        match self.phase {
            SetPhase::Configuring => {
                self.model = None;
                Ok(())
            }
            SetPhase::Stepping => match contact_model(&self.store).and_then(|model| {
                if let Some(d) = self.dynamics.as_mut() {
                    d.set_contact(model.clone())?;
                }
                Ok(model)
            }) {
                Ok(model) => {
                    self.model = Some(model);
                    Ok(())
                }
                Err(e) => {
                    for (vr, old) in previous.into_iter().rev() {
                        T::write(&mut self.store, vr, old.borrow());
                    }
                    // Nothing changed: the outputs stay those computed before (in the dynamics
                    // mode the last step's, which a recomputation would re-attach).
                    self.input_slopes = slopes;
                    self.result_is_current = was_current;
                    Err(e)
                }
            },
        }
    }

    /// A value set without a derivative is held over the next step.
    fn hold(&mut self, vr: u32) {
        if let Some(i) = input_index(vr) {
            self.input_slopes[i] = 0.0;
        }
    }

    pub fn set_reals(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), EngineError> {
        // Inputs are set every step: check and store them without the batch bookkeeping.
        if vrs.len() == values.len() && vrs.iter().all(|&vr| input_index(vr).is_some()) {
            for (&vr, &value) in vrs.iter().zip(values) {
                self.store.check_real(vr, value, self.phase)?;
            }
            for (&vr, &value) in vrs.iter().zip(values) {
                self.store.put_real(vr, value);
                self.hold(vr);
            }
            self.result_is_current = false;
            return Ok(());
        }
        let values: Vec<&f64> = values.iter().collect();
        self.set_all(vrs, &values)
    }

    pub fn set_integers(&mut self, vrs: &[u32], values: &[i32]) -> Result<(), EngineError> {
        let values: Vec<&i32> = values.iter().collect();
        self.set_all(vrs, &values)
    }

    pub fn set_booleans(&mut self, vrs: &[u32], values: &[bool]) -> Result<(), EngineError> {
        let values: Vec<&bool> = values.iter().collect();
        self.set_all(vrs, &values)
    }

    pub fn set_strings(&mut self, vrs: &[u32], values: &[&str]) -> Result<(), EngineError> {
        // parameters.file is read and checked when it is set, before anything is stored.
        let file_vr = model_description::value_reference_of(Key::ParametersFile);
        let file = match vrs.iter().rposition(|&vr| vr == file_vr) {
            Some(i) if i < values.len() => {
                self.store.check_string(file_vr, values[i], self.phase)?;
                match values[i] {
                    "" => Some(None),
                    name => Some(Some(ParameterFile::load(&resolve(name, self.resource_dir.as_deref())?)?)),
                }
            }
            _ => None,
        };
        self.set_all::<str>(vrs, values)?;
        if let Some(file) = file {
            self.store.apply_parameter_file(file.as_ref().map_or(&[][..], |f| &f.values[..]));
        }
        Ok(())
    }

    /// Sets du/dt of Real inputs for the coming steps (`fmi2SetRealInputDerivatives`), all or
    /// nothing. A slope holds until the input is set again (then it is held, slope 0) or a new
    /// slope is set. Only order 1 is taken: the inputs are extrapolated linearly, and a higher
    /// order that would be ignored is refused instead.
    pub fn set_input_derivatives(&mut self, vrs: &[u32], orders: &[i32], values: &[f64]) -> Result<(), EngineError> {
        if vrs.len() != orders.len() || vrs.len() != values.len() {
            return Err(EngineError::new(format!(
                "{} value references, {} orders and {} values",
                vrs.len(),
                orders.len(),
                values.len()
            )));
        }
        for ((&vr, &order), &value) in vrs.iter().zip(orders).zip(values) {
            let v = variable(vr)?;
            if input_index(vr).is_none() {
                return Err(EngineError::new(format!("{} (value reference {vr}) is not a Real input: only inputs have derivatives", v.name)));
            }
            if order != 1 {
                return Err(EngineError::new(format!(
                    "order = {order} for {}: this FMU takes first derivatives only (inputs are extrapolated linearly)",
                    v.name
                )));
            }
            if !value.is_finite() {
                return Err(EngineError::new(format!("the derivative of {} = {value} is not a finite number", v.name)));
            }
        }
        for (&vr, &value) in vrs.iter().zip(values) {
            self.input_slopes[input_index(vr).expect("checked")] = value;
        }
        // In the dynamics mode the slopes of the speeds are the driven accelerations, which
        // the knee load at the current point depends on.
        self.result_is_current = false;
        Ok(())
    }

    fn has_slopes(&self) -> bool {
        self.input_slopes.iter().any(|&s| s != 0.0)
    }

    /// The kinematics at `tau` after the current point, along the input slopes.
    fn kinematics_at(&self, tau: f64) -> Result<FootKinematics, EngineError> {
        let vrs = &inputs().vrs;
        let value = |i: usize| {
            let u = self.store.real_at(vrs[i]);
            if tau == 0.0 {
                u
            } else {
                u + self.input_slopes[i] * tau
            }
        };
        let segment = |offset: usize, name: &str| {
            let x = |k: usize| value(offset + k);
            segment_kinematics(
                name,
                [x(0), x(1), x(2)],
                [x(3), x(4), x(5), x(6)],
                [x(7), x(8), x(9)],
                [x(10), x(11), x(12)],
            )
        };
        Ok(FootKinematics { hindfoot: segment(0, Segment::Hindfoot.name())?, toes: segment(13, Segment::Toes.name())? })
    }

    pub fn foot_kinematics(&self) -> Result<FootKinematics, EngineError> {
        self.kinematics_at(0.0)
    }

    /// Whether the state or the inputs change within a step (then it is sub-stepped).
    fn moves_within_step(&self, model: &ContactModel) -> bool {
        self.has_slopes() || (model.friction_law.is_stateful() && model.floor.belt_velocity != Vec3::zeros())
    }

    /// The model evaluated `tau` after the current point (inputs along their slopes, anchors
    /// carried by the belt) from the committed state, which is left unchanged.
    fn trial(&self, model: &ContactModel, tau: f64, result: &mut ContactResult) -> Result<(), EngineError> {
        let kinematics = self.kinematics_at(tau)?;
        if model.friction_law.is_stateful() {
            let mut state = self.contact_state;
            state.advance_floor(&model.floor, tau);
            model.evaluate_stateful(&kinematics, &mut state, result);
        } else {
            model.evaluate_into(&kinematics, result);
        }
        Ok(())
    }

    /// The contact result for the current inputs and parameters (from the committed state).
    pub fn result(&mut self) -> Result<&ContactResult, EngineError> {
        if let Some(dynamics) = &self.dynamics {
            // The dynamics mode's contact result is part of its outputs.
            if !self.result_is_current {
                let outputs = dynamics.outputs_for(&self.drive_sample()?)?;
                self.check_dynamics_finite(&outputs)?;
                self.dynamics_outputs = Some(outputs);
                self.result_is_current = true;
                self.outputs_integrated = false;
            }
            return Ok(&self.dynamics_outputs.as_ref().expect("computed with the result").contact);
        }
        if !self.result_is_current {
            self.evaluations += 1;
            self.contact_model()?;
            let model = self.model.as_ref().expect("built above");
            let mut result = std::mem::take(&mut self.result);
            let outcome = self.trial(model, 0.0, &mut result).and_then(|()| self.check_finite(&result));
            self.result = result;
            outcome?;
            self.result_is_current = true;
        }
        Ok(&self.result)
    }

    /// Inputs far outside a foot's range overflow the force laws: refused, never ±inf or NaN out.
    pub(super) fn check_finite(&self, result: &ContactResult) -> Result<(), EngineError> {
        let Some((name, value)) = non_finite_output(result) else { return Ok(()) };
        let (input, x) = self.largest_input();
        Err(EngineError::new(format!(
            "{name} = {value:?}: the contact forces overflow for these inputs, far outside a foot's range (largest: {input} = {x:?})"
        )))
    }

    /// The input of the largest magnitude (name, value), for overflow messages.
    fn largest_input(&self) -> (&'static str, f64) {
        inputs()
            .vrs
            .iter()
            .map(|&vr| (model_description::variables()[vr as usize].name.as_str(), self.store.real_at(vr)))
            .fold(("", 0.0_f64), |a, b| if b.1.abs() > a.1.abs() { b } else { a })
    }

    /// As [`Engine::check_finite`] for everything the dynamics mode outputs.
    pub(super) fn check_dynamics_finite(&self, outputs: &FootOutputs) -> Result<(), EngineError> {
        self.check_finite(&outputs.contact)?;
        let Some((name, value)) = non_finite_dynamics_output(outputs) else { return Ok(()) };
        let (input, x) = self.largest_input();
        Err(EngineError::new(format!(
            "{name} = {value:?}: the chain's loads overflow for these inputs, far outside a foot's range (largest: {input} = {x:?})"
        )))
    }

    pub fn get_real(&mut self, vr: u32) -> Result<f64, EngineError> {
        let v = variable(vr)?;
        if v.var_type != VariableType::Real {
            return Err(EngineError::new(format!("{} (value reference {vr}) is {:?}, not Real", v.name, v.var_type)));
        }
        if v.causality != Causality::Output {
            return Ok(self.store.real_at(vr));
        }
        if let Key::Dynamics(key) = v.key {
            // The dynamics mode's outputs read 0 in the contact mode (where the inputs are
            // checked as for every output).
            self.result()?;
            if self.dynamics.is_none() {
                return Ok(0.0);
            }
            return Ok(dynamics_output(key, self.dynamics_outputs.as_ref().expect("computed with the result")));
        }
        if is_step_mean(v.key) {
            return match self.step_mean {
                Some(mean) => Ok(mean.output(v.key)),
                // Before the first step: the limit of a vanishing step, the current value.
                None => Ok(Wrenches::of(self.result()?).output(v.key)),
            };
        }
        Ok(output_real(v.key, self.result()?))
    }

    pub fn get_integer(&mut self, vr: u32) -> Result<i32, EngineError> {
        let v = variable(vr)?;
        if v.var_type.access() != VariableType::Integer {
            return Err(EngineError::new(format!("{} (value reference {vr}) is {:?}, not Integer", v.name, v.var_type)));
        }
        if v.key == Key::Dynamics(DynamicsKey::Steps) {
            self.result()?;
            return Ok(self.dynamics.as_ref().map_or(0, |d| d.foot.integrator.statistics.steps.min(i32::MAX as u64) as i32));
        }
        if v.causality == Causality::Output {
            Ok(output_integer(v.key, self.result()?))
        } else {
            Ok(self.store.integer_at(vr))
        }
    }

    pub fn get_boolean(&mut self, vr: u32) -> Result<bool, EngineError> {
        let v = variable(vr)?;
        if v.var_type != VariableType::Boolean {
            return Err(EngineError::new(format!("{} (value reference {vr}) is {:?}, not Boolean", v.name, v.var_type)));
        }
        if v.causality == Causality::Output {
            Ok(output_boolean(v.key, self.result()?))
        } else {
            Ok(self.store.boolean_at(vr))
        }
    }

    pub fn get_string(&self, vr: u32) -> Result<&str, EngineError> {
        let v = variable(vr)?;
        if v.var_type != VariableType::String {
            return Err(EngineError::new(format!("{} (value reference {vr}) is {:?}, not String", v.name, v.var_type)));
        }
        Ok(self.store.string_at(vr))
    }

    /// First time derivatives of Real outputs at the current point (`fmi2GetRealOutputDerivatives`);
    /// see the module documentation for how they are computed.
    pub fn output_derivatives(&mut self, vrs: &[u32], orders: &[i32], values: &mut [f64]) -> Result<(), EngineError> {
        if vrs.len() != orders.len() || vrs.len() != values.len() {
            return Err(EngineError::new(format!("{} value references, {} orders and {} values", vrs.len(), orders.len(), values.len())));
        }
        for (&vr, &order) in vrs.iter().zip(orders) {
            let v = variable(vr)?;
            if v.causality != Causality::Output || v.var_type != VariableType::Real {
                return Err(EngineError::new(format!("{} (value reference {vr}) is not a Real output: no derivative", v.name)));
            }
            if order != 1 {
                return Err(EngineError::new(format!(
                    "order = {order} for {}: this FMU provides first derivatives only (maxOutputDerivativeOrder = 1)",
                    v.name
                )));
            }
        }
        // No derivative where the output itself is undefined (a zero quaternion, an overflow).
        self.result()?;
        if self.dynamics.is_some() {
            return self.dynamics_output_derivatives(vrs, values);
        }
        let model = self.model.as_ref().expect("built by result");
        let moving = self.moves_within_step(model);
        let (mut ahead, mut behind) = (ContactResult::default(), ContactResult::default());
        if moving {
            self.trial(model, OUTPUT_DERIVATIVE_STEP, &mut ahead)?;
            self.trial(model, -OUTPUT_DERIVATIVE_STEP, &mut behind)?;
            self.check_finite(&ahead)?;
            self.check_finite(&behind)?;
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

    /// Sub-steps for a step of length `step` (0: one evaluation, nothing moves within it), from
    /// `first`, the evaluation at its start: at most `cosimulation.max_substep` long, and with
    /// the elastic-anchor law short enough that each anchored sphere slips by at most a quarter
    /// of its stick range μ_k f_n / k per sub-step (a stiffer spring, a shorter sub-step).
    fn substeps(&self, model: &ContactModel, step: f64, coupled: bool, first: &ContactResult) -> Result<usize, EngineError> {
        if !coupled && !self.moves_within_step(model) {
            return Ok(0);
        }
        let longest = self.store.real(Key::MaxSubstep);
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

    /// Advances from `current` (which must be the engine's time, within the tolerance) by `step`.
    /// Time is the master's point plus the step, so it never accumulates rounding. A step that
    /// fails changes nothing.
    pub fn do_step(&mut self, current: f64, step: f64) -> Result<(), EngineError> {
        self.step_warning = None;
        if !current.is_finite() {
            return Err(EngineError::new(format!("currentCommunicationPoint = {current} is not a finite number")));
        }
        if !(step > 0.0 && step.is_finite()) {
            return Err(EngineError::new(format!("communicationStepSize = {step} must be a finite number > 0")));
        }
        let tolerance = COMMUNICATION_POINT_TOLERANCE * self.time.abs().max(1.0);
        if (current - self.time).abs() > tolerance {
            return Err(EngineError::new(format!(
                "currentCommunicationPoint = {current} does not match the FMU's time {} (the previous point plus its step)",
                self.time
            )));
        }
        if let Some(stop) = self.stop_time {
            if current + step > stop + COMMUNICATION_POINT_TOLERANCE * stop.abs().max(1.0) {
                return Err(EngineError::new(format!(
                    "the step from {current} by {step} ends after stopTime = {stop}"
                )));
            }
        }
        let end_inputs = self.extrapolated_inputs(step)?;
        self.contact_model()?;
        let mobility = self.mobility()?;
        if self.dynamics.is_some() {
            return self.dynamics_step(current, step, end_inputs);
        }
        let start = self.foot_kinematics()?;
        self.result_is_current = false;
        self.contact_events.clear();
        let mut events = std::mem::take(&mut self.contact_events);
        let mut result = std::mem::take(&mut self.result);
        let outcome = match &mobility {
            None => self.integrate(current, step, &mut result, &mut events).map(|(state, mean)| (state, mean, None, None)),
            Some(mobility) => self.coupled_integrate(mobility, &start, current, step, &mut result, &mut events),
        };
        self.result = result;
        self.contact_events = events;
        let (state, mean, warning, other) = match outcome {
            Ok(x) => x,
            Err(e) => {
                self.contact_events.clear();
                return Err(e);
            }
        };
        self.step_warning = warning;
        self.contact_state = state;
        self.step_mean = Some(mean);
        self.coupling_history = Some(CouplingHistory::new(&start, step, segment_wrenches(&mean), other));
        self.finish_step(current, step, end_inputs);
        Ok(())
    }

    /// The host's interface mobility (None: all zero, no coupling); only the contact mode
    /// takes one.
    fn mobility(&mut self) -> Result<Option<Arc<Mobility>>, EngineError> {
        let mobility = self.mobility.get(&self.store)?;
        if mobility.is_some() && is_dynamics(&self.store) {
            return Err(EngineError::new(
                "coupling.mobility is set (not all zero, by a parameter file) but this is FootDynamics: the mobility coupling is FootContact's, whose inputs are the segments' poses",
            ));
        }
        Ok(mobility)
    }

    /// A step of the contact mode with the mobility coupling (see `coupling`): the step
    /// integrated along the host's predicted motion, with the step-mean wrench it is predicted
    /// under.
    fn coupled_integrate(
        &self,
        mobility: &Mobility,
        start: &FootKinematics,
        current: f64,
        step: f64,
        result: &mut ContactResult,
        events: &mut Vec<ContactEvent>,
    ) -> Result<(ContactState, Wrenches, Option<String>, Option<InterfaceVector>), EngineError> {
        let model = self.model.as_ref().expect("built by do_step");
        let state = model.friction_law.is_stateful().then_some(&self.contact_state);
        let continued = self.coupling_history.filter(|h| h.continued_by(start));
        let (reference, observed) = match continued {
            Some(last) => {
                let mut observed = (twist(start) - InterfaceVector::from(last.twist)) / last.step;
                // Where the master gives a slope, its extrapolation is the host's prediction.
                for (i, a) in observed.iter_mut().enumerate() {
                    let (s, within) = (i / 6, i % 6);
                    if self.input_slopes[13 * s + 7 + within] != 0.0 {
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
        let mut contact = StepAlongMotion { engine: self, current, step, result, events, last: None };
        let unresolved = problem.solve(&mut contact)?;
        let (state, mean) = contact.last.expect("the coupling integrates the step at least once");
        let warning = unresolved.map(|off| {
            format!(
                "the mobility coupling found no step-mean wrench fully consistent with the host's predicted motion over the step from t = {current} by {step} (the best is off by {off:.3e} N or N.m); the step holds that one: shorter communication steps resolve it"
            )
        });
        Ok((state, mean, warning, other))
    }

    /// The bookkeeping of a step that went through: the inputs take their end-of-step values
    /// (held inputs keep theirs), `result` (the last evaluation, at those inputs) is current,
    /// and the time is the master's point plus the step.
    fn finish_step(&mut self, current: f64, step: f64, end_inputs: Option<[f64; INPUT_COUNT]>) {
        if let Some(values) = end_inputs {
            for (&vr, value) in inputs().vrs.iter().zip(values) {
                self.store.put_real(vr, value);
            }
        }
        self.result_is_current = true;
        self.time = current + step;
    }

    // --- forward dynamics
    /// The driving inputs of the dynamics mode (the last [`DRIVE_INPUTS`] inputs) as a sample.
    pub(super) fn drive_sample(&self) -> Result<DriveSample, EngineError> {
        let first = INPUT_COUNT - DRIVE_INPUTS;
        let values = std::array::from_fn(|i| self.store.real_at(inputs().vrs[first + i]));
        let slopes = std::array::from_fn(|i| self.input_slopes[first + i]);
        drive_sample(&values, &slopes)
    }

    /// Output derivatives of the dynamics mode: central differences ±[`OUTPUT_DERIVATIVE_STEP`]
    /// along the motion (the driven bodies along the inputs' speeds and slopes, the toes along
    /// their own rates; see [`crate::dynamics::FootDynamics::outputs_ahead`]).
    fn dynamics_output_derivatives(&self, vrs: &[u32], values: &mut [f64]) -> Result<(), EngineError> {
        let sample = self.drive_sample()?;
        let [behind, ahead] = self.dynamics.as_ref().expect("dynamics mode").outputs_around(&sample, OUTPUT_DERIVATIVE_STEP)?;
        self.check_dynamics_finite(&ahead)?;
        self.check_dynamics_finite(&behind)?;
        let mut derivatives = Vec::with_capacity(vrs.len());
        for &vr in vrs {
            let v = variable(vr)?;
            let value = |o: &FootOutputs| match v.key {
                Key::Dynamics(key) => dynamics_output(key, o),
                key => output_real(key, &o.contact),
            };
            let d = if v.variability == Variability::Discrete || is_step_mean(v.key) { 0.0 } else { (value(&ahead) - value(&behind)) / (2.0 * OUTPUT_DERIVATIVE_STEP) };
            if !d.is_finite() {
                return Err(EngineError::new(format!("the derivative of {} overflows ({d}) for these inputs and slopes", v.name)));
            }
            derivatives.push(d);
        }
        values.copy_from_slice(&derivatives);
        Ok(())
    }

    /// A step of the dynamics mode (see `dynamics_mode`): the chain integrated from the inputs
    /// at `current`; a step that fails changes nothing.
    fn dynamics_step(&mut self, current: f64, step: f64, end_inputs: Option<[f64; INPUT_COUNT]>) -> Result<(), EngineError> {
        let sample = self.drive_sample()?;
        let dynamics = self.dynamics.as_mut().expect("dynamics mode");
        let undo = dynamics.undo_point();
        let stepped = dynamics.step(current, &sample, step).map(|mean| (mean, dynamics.foot.outputs()));
        let checked = match stepped {
            Ok((mean, outputs)) => self.check_dynamics_finite(&outputs).map(|()| (mean, outputs)),
            Err(e) => {
                let (input, x) = self.largest_input();
                Err(EngineError::new(format!("{} (largest input: {input} = {x:?})", e.message)))
            }
        };
        let (mean, outputs) = match checked {
            Ok(x) => x,
            Err(e) => {
                self.dynamics.as_mut().expect("dynamics mode").undo(undo);
                return Err(e);
            }
        };
        self.step_mean = Some(mean);
        self.dynamics_outputs = Some(outputs);
        self.outputs_integrated = true;
        self.contact_events.clear();
        self.finish_step(current, step, end_inputs);
        Ok(())
    }

    /// u(t) + u̇ h for every input, checked finite; None when all are held.
    fn extrapolated_inputs(&self, step: f64) -> Result<Option<[f64; INPUT_COUNT]>, EngineError> {
        if !self.has_slopes() {
            return Ok(None);
        }
        let mut values = [0.0; INPUT_COUNT];
        for (i, (&vr, out)) in inputs().vrs.iter().zip(values.iter_mut()).enumerate() {
            *out = self.store.real_at(vr) + self.input_slopes[i] * step;
            if !out.is_finite() {
                let name = &variable(vr)?.name;
                return Err(EngineError::new(format!(
                    "{name} extrapolated over the step ({} + {} * {step}) is not a finite number",
                    self.store.real_at(vr),
                    self.input_slopes[i]
                )));
            }
        }
        Ok(Some(values))
    }

    /// The evaluations of one step (see the module documentation): the contact state at its end
    /// and the mean wrenches; `result` ends as the last evaluation.
    fn integrate(&self, current: f64, step: f64, result: &mut ContactResult, events: &mut Vec<ContactEvent>) -> Result<(ContactState, Wrenches), EngineError> {
        let model = self.model.as_ref().expect("built by do_step");
        let mut state = self.contact_state;
        let mut evaluate = |tau: f64, state: &mut ContactState, result: &mut ContactResult| -> Result<(), EngineError> {
            let kinematics = self.kinematics_at(tau)?;
            let before = state.in_contact;
            model.evaluate_stateful(&kinematics, state, result);
            self.check_finite(result)?;
            let changed = before ^ state.in_contact;
            if changed != 0 {
                for sphere in (0..model.spheres.len()).filter(|i| changed & (1 << i) != 0) {
                    events.push(ContactEvent { time: current + tau, sphere, onset: state.in_contact & (1 << sphere) != 0 });
                }
            }
            Ok(())
        };
        evaluate(0.0, &mut state, result)?;
        let n = self.substeps(model, step, false, result)?;
        if n == 0 {
            return Ok((state, Wrenches::of(result)));
        }
        // Trapezoidal rule over the n + 1 evaluations: mean = (½F₀ + F₁ + … + ½Fₙ) / n.
        let mut sum = Wrenches::default();
        sum.add_scaled(&Wrenches::of(result), 0.5);
        for j in 1..=n {
            state.advance_floor(&model.floor, step / n as f64);
            evaluate(step * (j as f64 / n as f64), &mut state, result)?;
            sum.add_scaled(&Wrenches::of(result), if j == n { 0.5 } else { 1.0 });
        }
        Ok((state, sum.scaled(1.0 / n as f64)))
    }

    /// The evaluations of a coupled step (see `coupling`): as [`Engine::integrate`], with the
    /// poses displaced by the constant acceleration `alpha` and the velocities given the
    /// relative velocity that the contact's own force drives through the host's mobility
    /// ([`RelativeVelocity`]). Also returns ∂(mean segment wrenches)/∂α.
    fn integrate_coupled(
        &self,
        problem: &CoupledStep,
        alpha: &InterfaceVector,
        current: f64,
        step: f64,
        result: &mut ContactResult,
        events: &mut Vec<ContactEvent>,
    ) -> Result<(ContactState, Wrenches, InterfaceMatrix), EngineError> {
        let model = self.model.as_ref().expect("built by do_step");
        let stateful = model.friction_law.is_stateful();
        let mut state = self.contact_state;
        let mut relative = RelativeVelocity::new(problem);
        let mut evaluate = |tau: f64, velocity: &InterfaceVector, state: &mut ContactState, result: &mut ContactResult| -> Result<FootKinematics, EngineError> {
            let kinematics = moved(&self.kinematics_at(tau)?, alpha, tau, velocity);
            let before = state.in_contact;
            model.evaluate_stateful(&kinematics, state, result);
            self.check_finite(result)?;
            let changed = before ^ state.in_contact;
            if changed != 0 {
                for sphere in (0..model.spheres.len()).filter(|i| changed & (1 << i) != 0) {
                    events.push(ContactEvent { time: current + tau, sphere, onset: state.in_contact & (1 << sphere) != 0 });
                }
            }
            Ok(kinematics)
        };
        let mut kinematics = evaluate(0.0, &relative.velocity, &mut state, result)?;
        let n = self.substeps(model, step, true, result)?;
        let dt = step / n as f64;
        let mut sum = Wrenches::default();
        for j in 0..=n {
            if j > 0 {
                state.advance_floor(&model.floor, dt);
                kinematics = evaluate(step * (j as f64 / n as f64), &relative.velocity, &mut state, result)?;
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
    engine: &'a Engine,
    current: f64,
    step: f64,
    result: &'a mut ContactResult,
    events: &'a mut Vec<ContactEvent>,
    /// The state and mean wrenches of the last pass.
    last: Option<(ContactState, Wrenches)>,
}

impl CoupledContact for StepAlongMotion<'_> {
    fn pass(&mut self, problem: &CoupledStep, alpha: &InterfaceVector) -> Result<(InterfaceVector, InterfaceMatrix), EngineError> {
        self.events.clear();
        let (state, mean, slope) = self.engine.integrate_coupled(problem, alpha, self.current, self.step, self.result, self.events)?;
        self.last = Some((state, mean));
        Ok((segment_wrenches(&mean), slope))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vr(name: &str) -> u32 {
        model_description::value_reference(name).unwrap()
    }

    fn initialized() -> Engine {
        let mut e = Engine::new(Fmu::Contact);
        e.setup_experiment(0.0, None).unwrap();
        e.exit_initialization().unwrap();
        e
    }

    #[test]
    fn a_batch_with_one_bad_value_changes_nothing() {
        let mut e = initialized();
        let (x, y) = (vr("hindfoot.position.x"), vr("hindfoot.position.y"));
        e.set_reals(&[x, y], &[0.1, 0.2]).unwrap();
        assert!(e.set_reals(&[x, y], &[0.5, f64::NAN]).is_err());
        assert_eq!((e.get_real(x).unwrap(), e.get_real(y).unwrap()), (0.1, 0.2));

        let height = vr("floor.height");
        assert!(e.set_reals(&[height, y], &[-0.01, 11.0_f64.powi(400)]).is_err());
        assert_eq!(e.get_real(height).unwrap(), 0.0);
    }

    #[test]
    fn a_tunable_change_that_breaks_the_model_is_undone() {
        let mut e = Engine::new(Fmu::Contact);
        e.set_strings(&[vr("spheres.preset")], &["custom"]).unwrap();
        e.set_integers(&[vr("spheres.count")], &[1]).unwrap();
        e.setup_experiment(0.0, None).unwrap();
        e.exit_initialization().unwrap();
        // The OpenSim law needs radius > 0: the model rejects a point contact.
        let radius = vr("sphere[1].radius");
        let err = e.set_reals(&[radius], &[0.0]).unwrap_err();
        assert!(err.message.contains("sphere[1]"), "{}", err.message);
        assert_eq!(e.get_real(radius).unwrap(), 0.035);
        e.set_reals(&[radius], &[0.02]).unwrap();
        assert_eq!(e.contact_model().unwrap().spheres[0].radius, 0.02);
    }

    #[test]
    fn time_follows_the_masters_points() {
        let mut e = initialized();
        e.do_step(0.0, 0.1).unwrap();
        e.do_step(0.1 + 1e-12, 0.2).unwrap();
        assert_eq!(e.time(), 0.1 + 1e-12 + 0.2);
        let err = e.do_step(0.5, 0.1).unwrap_err();
        assert!(err.message.contains("does not match"), "{}", err.message);
        assert!(e.do_step(e.time(), 0.0).is_err());
        assert!(e.do_step(e.time(), f64::NAN).is_err());
    }

    #[test]
    fn stop_time_bounds_the_steps() {
        let mut e = Engine::new(Fmu::Contact);
        e.setup_experiment(0.0, Some(1.0)).unwrap();
        e.exit_initialization().unwrap();
        e.do_step(0.0, 1.0).unwrap();
        assert!(e.do_step(1.0, 0.1).unwrap_err().message.contains("stopTime"));
        assert!(Engine::new(Fmu::Contact).setup_experiment(1.0, Some(0.5)).is_err());
    }

    #[test]
    fn outputs_follow_the_inputs_set_last() {
        let mut e = initialized();
        let (fy, contacts) = (vr("grf.force.y"), vr("contacts"));
        let heights = [vr("hindfoot.position.y"), vr("toes.position.y")];
        e.set_reals(&heights, &[0.04, 0.04]).unwrap();
        assert_eq!((e.get_real(fy).unwrap(), e.get_integer(contacts).unwrap()), (0.0, 0));
        // Hindfoot 5 mm into the floor, at rest: four Hertz spheres of the default preset.
        e.set_reals(&heights, &[0.03, 0.04]).unwrap();
        assert_eq!(e.get_integer(contacts).unwrap(), 4);
        let hertz = 4.0 * (2f64.sqrt() / 3.0) * 1e6 * 0.035f64.sqrt() * 0.005f64.powf(1.5);
        let f = e.get_real(fy).unwrap();
        assert!((f - hertz).abs() < 1e-9 * hertz, "{f} vs {hertz}");
    }

    /// One point contact under the linear spring law without damping: F = k δ, so along a
    /// ramp of the penetration the force is a ramp too, and everything has a closed form.
    fn point_contact_on_a_linear_spring() -> Engine {
        let mut e = Engine::new(Fmu::Contact);
        e.set_integers(&[vr("contact.normal_law"), vr("contact.friction_law")], &[2, 1]).unwrap();
        e.set_reals(&[vr("normal.linear.damping")], &[0.0]).unwrap();
        e.set_strings(&[vr("spheres.preset")], &["custom"]).unwrap();
        e.set_integers(&[vr("spheres.count")], &[1]).unwrap();
        e.set_reals(&[vr("sphere[1].radius"), vr("toes.position.y")], &[0.0, 1.0]).unwrap();
        e.setup_experiment(0.0, None).unwrap();
        e.exit_initialization().unwrap();
        e
    }

    #[test]
    fn a_ramped_input_gives_the_analytic_end_value_mean_and_derivative() {
        let mut e = point_contact_on_a_linear_spring();
        let (y, fy, mean) = (vr("hindfoot.position.y"), vr("grf.force.y"), vr("grf.mean_force.y"));
        let (k, depth, sink, h) = (1.5e4, 0.002, 0.01, 0.01);
        e.set_reals(&[y], &[-depth]).unwrap();
        assert_eq!(e.get_real(mean).unwrap(), k * depth, "before the first step: the current value");
        e.set_input_derivatives(&[y], &[1], &[-sink]).unwrap();
        let mut rate = [0.0; 2];
        e.output_derivatives(&[fy, mean], &[1, 1], &mut rate).unwrap();
        assert!((rate[0] - k * sink).abs() < 1e-6 * k * sink, "dF/dt = k v: {} vs {}", rate[0], k * sink);
        assert_eq!(rate[1], 0.0, "a step mean is constant over its step");
        e.do_step(0.0, h).unwrap();
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12 * b;
        assert!(close(e.get_real(fy).unwrap(), k * (depth + sink * h)), "end of step: {}", e.get_real(fy).unwrap());
        assert!(close(e.get_real(mean).unwrap(), k * (depth + 0.5 * sink * h)), "impulse / h: {}", e.get_real(mean).unwrap());
        assert!(close(-e.get_real(y).unwrap(), depth + sink * h), "the input holds its extrapolated value");
        // The slope carries on until the input is set again, then the input is held.
        e.do_step(h, h).unwrap();
        assert!(close(e.get_real(fy).unwrap(), k * (depth + 2.0 * sink * h)));
        e.set_reals(&[y], &[-depth]).unwrap();
        e.do_step(2.0 * h, h).unwrap();
        assert_eq!((e.get_real(fy).unwrap(), e.get_real(mean).unwrap()), (k * depth, k * depth));
        e.output_derivatives(&[fy, mean], &[1, 1], &mut [0.0; 2]).unwrap();
    }

    /// The bundled trial around the first heel strike, one 10 ms step with the inputs ramped
    /// between the samples at its ends, against a 100 000-point trapezoid of the library.
    #[test]
    fn the_step_mean_over_a_heel_strike_converges_to_the_fine_reference() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/walking-overground/foot_kinematics_right.csv")).unwrap();
        let rows: Vec<Vec<f64>> = text.lines().skip(1).map(|l| l.split(',').map(|c| c.parse().unwrap()).collect()).collect();
        let (k0, k1) = (120, 150); // 0.26 s .. 0.275 s: the heel touches down in between
        let h = rows[k1][0] - rows[k0][0];
        let start: Vec<f64> = rows[k0][1..27].to_vec();
        let slope: Vec<f64> = (0..26).map(|i| (rows[k1][i + 1] - start[i]) / h).collect();
        let input_vrs: [u32; 26] = inputs().vrs[..26].try_into().unwrap(); // the contact mode's inputs

        let model = contact_model(&VariableStore::from_start_values(Fmu::Contact)).unwrap();
        let mut e = initialized();
        let kinematics = |tau: f64| {
            let x: Vec<f64> = (0..26).map(|i| start[i] + slope[i] * tau).collect();
            let seg = |o: usize, name: &str| {
                segment_kinematics(name, [x[o], x[o + 1], x[o + 2]], [x[o + 3], x[o + 4], x[o + 5], x[o + 6]], [x[o + 7], x[o + 8], x[o + 9]], [x[o + 10], x[o + 11], x[o + 12]]).unwrap()
            };
            FootKinematics { hindfoot: seg(0, "hindfoot"), toes: seg(13, "toes") }
        };
        let n = 100_000;
        let reference: f64 = (0..=n)
            .map(|j| {
                let w = if j == 0 || j == n { 0.5 } else { 1.0 };
                w * model.evaluate(&kinematics(h * j as f64 / n as f64)).ground.force.y
            })
            .sum::<f64>()
            / n as f64;
        let (f_start, f_end) = (model.evaluate(&kinematics(0.0)).ground.force.y, model.evaluate(&kinematics(h)).ground.force.y);
        assert!(f_start < 1.0 && f_end > 50.0, "the step spans the heel strike: {f_start} → {f_end} N");

        let mut error = |max_substep: f64| {
            e = initialized();
            e.set_reals(&[vr("cosimulation.max_substep")], &[max_substep]).unwrap();
            e.set_reals(&input_vrs, &start).unwrap();
            e.set_input_derivatives(&input_vrs, &[1; 26], &slope).unwrap();
            e.do_step(0.0, h).unwrap();
            (e.get_real(vr("grf.mean_force.y")).unwrap() - reference).abs()
        };
        let (coarse, fine) = (error(1e-3), error(1e-4));
        eprintln!("heel strike, one {h} s step: reference {reference} N; error {coarse:.3e} N (1 ms sub-steps), {fine:.3e} N (0.1 ms)");
        assert!(fine < 1e-3 * f_end, "default sub-steps: {fine} N off the reference {reference} N");
        assert!(fine < coarse / 20.0, "second order: {coarse} N with 1 ms, {fine} N with 0.1 ms");
        // Held inputs would have given the start value, far from the impulse.
        assert!((f_start - reference).abs() > 100.0 * fine, "held inputs: {f_start} N, impulse / h: {reference} N");
    }

    /// A hindfoot pushed at 0.1 m/s over one 20 ms step, on soft undamped anchor springs
    /// (k = 2e4 N/m): it sticks while the springs stretch over their stick range (~1.3 mm) and
    /// then slides. The sub-steps follow the stick range even when cosimulation.max_substep
    /// allows a single 20 ms sub-step, and give the fine-step impulse.
    #[test]
    fn anchor_sub_steps_follow_the_stick_range() {
        let run = |max_substep: f64| {
            let mut e = Engine::new(Fmu::Contact);
            e.set_integers(&[vr("contact.friction_law")], &[4]).unwrap();
            e.set_reals(
                &[vr("cosimulation.max_substep"), vr("friction.elastic_anchor.stiffness"), vr("friction.elastic_anchor.damping")],
                &[max_substep, 2e4, 0.0],
            )
            .unwrap();
            e.setup_experiment(0.0, None).unwrap();
            e.exit_initialization().unwrap();
            let (x, vx, fx) = (vr("hindfoot.position.x"), vr("hindfoot.velocity.x"), vr("grf.force.x"));
            e.set_reals(&[vr("hindfoot.position.y"), vr("toes.position.y"), vx], &[0.03, 0.04, 0.1]).unwrap();
            e.do_step(0.0, 1e-3).unwrap(); // anchors set where the spheres touch down
            let start = e.get_real(fx).unwrap();
            e.set_input_derivatives(&[x], &[1], &[0.1]).unwrap();
            e.do_step(1e-3, 0.02).unwrap();
            assert!(e.contact_state().anchors.iter().any(|a| a.sliding));
            (e.get_real(vr("grf.mean_force.x")).unwrap(), 0.5 * (start + e.get_real(fx).unwrap()))
        };
        let ((coarse, ends), (fine, _)) = (run(1.0), run(1e-6));
        eprintln!("mean friction over the step: {coarse} N (stick-range sub-steps), {fine} N (1 µs sub-steps), {ends} N (trapezoid of the ends)");
        assert!(fine < -20.0, "friction acts: {fine}");
        assert!((coarse - fine).abs() < 0.02 * fine.abs(), "{coarse} N with the stick-range sub-steps vs {fine} N with 1 µs");
        assert!((ends - fine).abs() > 0.2 * fine.abs(), "a single sub-step would miss the stick phase: {ends} vs {fine}");
    }

    #[test]
    fn friction_anchors_ride_on_the_belt() {
        let mut e = Engine::new(Fmu::Contact);
        e.set_integers(&[vr("contact.friction_law")], &[4]).unwrap();
        e.set_reals(&[vr("floor.belt_velocity.x")], &[-0.001]).unwrap();
        e.setup_experiment(0.0, None).unwrap();
        e.exit_initialization().unwrap();
        e.set_reals(&[vr("hindfoot.position.y"), vr("toes.position.y")], &[0.03, 0.04]).unwrap();
        e.do_step(0.0, 0.001).unwrap();
        let before: Vec<f64> = e.contact_state().anchors.iter().filter(|a| a.attached).map(|a| a.point[0]).collect();
        assert_eq!(before.len(), 4);
        e.do_step(0.001, 0.01).unwrap();
        let after: Vec<f64> = e.contact_state().anchors.iter().filter(|a| a.attached).map(|a| a.point[0]).collect();
        for (a, b) in before.iter().zip(&after) {
            assert!((b - a + 1e-5).abs() < 1e-15, "carried 10 µm backwards: {a} → {b}");
        }
        // The foot stands still on the moving belt: its springs pull it along with the belt.
        assert!(e.get_real(vr("grf.force.x")).unwrap() < 0.0);
    }

    #[test]
    fn a_failing_step_changes_nothing() {
        let mut e = initialized();
        e.set_reals(&[vr("hindfoot.position.y"), vr("toes.position.y")], &[0.03, 0.04]).unwrap();
        e.do_step(0.0, 0.001).unwrap();
        let saved = crate::engine::saved_state::encode(&e, 0);
        // A slope that turns the quaternion through zero inside the step.
        e.set_input_derivatives(&[vr("hindfoot.orientation.w")], &[1], &[-2000.0]).unwrap();
        let err = e.do_step(0.001, 0.001).unwrap_err();
        assert!(err.message.contains("hindfoot.orientation"), "{}", err.message);
        e.set_input_derivatives(&[vr("hindfoot.orientation.w")], &[1], &[0.0]).unwrap();
        assert_eq!(crate::engine::saved_state::encode(&e, 0), saved);
        // So many sub-steps that the step is refused instead of hanging.
        e.set_input_derivatives(&[vr("hindfoot.position.x")], &[1], &[1.0]).unwrap();
        assert!(e.do_step(0.001, 1e4).unwrap_err().message.contains("sub-steps"));
    }

    fn parameter_file(dir: &std::path::Path, name: &str, text: &str) -> String {
        std::fs::create_dir_all(dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    }

    #[test]
    fn individually_set_parameters_win_over_the_file_in_any_order() {
        let dir = std::env::temp_dir().join(format!("footcontact_engine_file_{}", std::process::id()));
        let a = parameter_file(&dir, "a.json", r#"{"parameters": {"floor.height": -0.007, "normal.opensim.stiffness": 1.5e6, "foot.side": "left"}}"#);
        let b = parameter_file(&dir, "b.json", r#"{"parameters": {"normal.opensim.dissipation": 1.0}}"#);
        let (file, height, stiffness, dissipation) =
            (vr("parameters.file"), vr("floor.height"), vr("normal.opensim.stiffness"), vr("normal.opensim.dissipation"));
        let mut e = Engine::new(Fmu::Contact);
        e.set_reals(&[stiffness], &[2e6]).unwrap(); // before the file
        e.set_strings(&[file], &[&a]).unwrap();
        assert_eq!(e.get_real(height).unwrap(), -0.007);
        assert_eq!(e.get_real(stiffness).unwrap(), 2e6);
        assert_eq!(e.get_integer(vr("foot.side")).unwrap(), 2);
        e.set_reals(&[height], &[-0.009]).unwrap(); // after the file
        assert_eq!(e.get_real(height).unwrap(), -0.009);
        // Another file replaces the first one's values (back to the start values where it is silent).
        e.set_strings(&[file], &[&b]).unwrap();
        assert_eq!(e.get_integer(vr("foot.side")).unwrap(), 1);
        assert_eq!(e.get_real(dissipation).unwrap(), 1.0);
        assert_eq!((e.get_real(height).unwrap(), e.get_real(stiffness).unwrap()), (-0.009, 2e6));
        e.set_strings(&[file], &[""]).unwrap();
        assert_eq!(e.get_real(dissipation).unwrap(), 2.0);
        e.set_strings(&[file], &[&a]).unwrap();
        e.setup_experiment(0.0, None).unwrap();
        e.exit_initialization().unwrap();
        let model = e.contact_model().unwrap();
        assert_eq!(model.floor.height, -0.009);
        assert!(model.spheres[0].center.z > 0.0, "left foot: the heel sphere's z (right: -0.0123) is mirrored");
        // A fixed parameter: not after initialisation.
        assert!(e.set_strings(&[file], &[&b]).unwrap_err().message.contains("fixed parameter"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_bad_file_changes_nothing_and_names_itself() {
        let dir = std::env::temp_dir().join(format!("footcontact_engine_bad_file_{}", std::process::id()));
        let bad = parameter_file(&dir, "bad.json", r#"{"parameters": {"floor.height": -0.007, "sphere[2].radius": -1}}"#);
        let mut e = Engine::new(Fmu::Contact);
        let err = e.set_strings(&[vr("parameters.file"), vr("spheres.preset")], &[&bad, "custom"]).unwrap_err();
        assert!(err.message.contains("bad.json") && err.message.contains("sphere[2].radius = -1"), "{}", err.message);
        assert_eq!(e.get_real(vr("floor.height")).unwrap(), 0.0);
        assert_eq!(e.get_string(vr("spheres.preset")).unwrap(), "opensim-moco-6");
        assert_eq!(e.get_string(vr("parameters.file")).unwrap(), "");
        // Relative: needs the resources directory.
        let err = e.set_strings(&[vr("parameters.file")], &["bad.json"]).unwrap_err();
        assert!(err.message.contains("relative"), "{}", err.message);
        e.set_resource_dir(Some(dir.clone()));
        let err = e.set_strings(&[vr("parameters.file")], &["bad.json"]).unwrap_err();
        assert!(err.message.contains(&bad), "{}", err.message);
        // Values that pass one by one but not together are reported at initialisation, with the file.
        parameter_file(&dir, "points.json", r#"{"parameters": {"spheres.preset": "friction-study-5"}}"#);
        e.set_strings(&[vr("parameters.file")], &["points.json"]).unwrap();
        let err = e.exit_initialization().unwrap_err();
        assert!(err.message.contains("sphere[1].radius") && err.message.contains("points.json"), "{}", err.message);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
