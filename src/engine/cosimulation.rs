//! The co-simulation engine: the values of the table's variables, time, and the mode (contact
//! or dynamics: the instance's FMU) that turns the inputs into outputs. A communication step is a list of
//! stages: the step checked against the FMU's time, the inputs over it (along their slopes),
//! the mode's step (which commits its own state or changes nothing), then the common
//! bookkeeping (the inputs' end values, the step means, time, the warning).

use std::borrow::Borrow;
use std::path::PathBuf;

use model_description::{Causality, DynamicsKey, Fmu, Key, VariableType};

use crate::contact::{ContactModel, ContactResult, ContactState, FootKinematics};

use super::contact_mode::ContactEvent;
use super::directional::{Directional, Subject};
use super::inputs::{acceptable_input, input_index, inputs, InputPoint, INPUT_COUNT};
use super::mode::{Mode, ModeSnapshot};
use super::model_builder::contact_model;
use super::outputs::{is_step_mean, output_boolean, output_integer, output_real, Wrenches};
use super::parameter_file::{resolve, ParameterFile};
use super::variables::{variable, SetPhase, Settable};
use super::{EngineError, VariableStore};

/// Communication points closer than this (relative to max(1, |t|)) are the same point.
pub const COMMUNICATION_POINT_TOLERANCE: f64 = 1e-9;

/// What an FMU state holds of an engine, as [`Engine::saved`] gives it.
pub(super) struct SavedParts<'a> {
    pub store: &'a VariableStore,
    pub initialized: bool,
    pub input_slopes: &'a [f64; INPUT_COUNT],
    pub step_mean: Option<Wrenches>,
    pub time: f64,
    pub stop_time: Option<f64>,
    pub mode: ModeSnapshot,
}

/// What an FMU state holds of an engine, from which [`Engine::restored`] rebuilds it.
pub(super) struct RestoredParts<'a> {
    pub store: VariableStore,
    pub phase: SetPhase,
    pub input_slopes: [f64; INPUT_COUNT],
    pub step_mean: Option<Wrenches>,
    pub time: f64,
    pub stop_time: Option<f64>,
    pub mode: &'a ModeSnapshot,
}

#[derive(Debug, Clone)]
pub struct Engine {
    store: VariableStore,
    phase: SetPhase,
    /// du/dt of the Real inputs, in [`inputs()`] order (0: held).
    input_slopes: [f64; INPUT_COUNT],
    /// What turns the inputs into outputs, with its own state; the contact mode until
    /// `exit_initialization` builds the chosen one.
    mode: Mode,
    /// The wrenches averaged over the last step; None before the first step.
    step_mean: Option<Wrenches>,
    /// What the last `do_step` did not fully resolve (it went through): for `fmi2Warning`.
    step_warning: Option<String>,
    time: f64,
    stop_time: Option<f64>,
    /// The FMU's `resources/` directory: relative `parameters.file` paths start here.
    resource_dir: Option<PathBuf>,
    /// What the directional derivatives reuse from one call to the next.
    directional: Directional,
}


impl Engine {
    /// An instance of FMU `fmu` (FootContact: the contact mode; FootDynamics: the forward dynamics).
    pub fn new(fmu: Fmu) -> Self {
        Engine {
            store: VariableStore::from_start_values(fmu),
            phase: SetPhase::Configuring,
            input_slopes: [0.0; INPUT_COUNT],
            mode: Mode::default(),
            step_mean: None,
            step_warning: None,
            time: 0.0,
            stop_time: None,
            resource_dir: None,
            directional: Directional::default(),
        }
    }

    /// The mode this instance runs: the one place it is chosen (its FMU, from the GUID at
    /// instantiation).
    fn mode_kind(&self) -> Fmu {
        self.store.fmu()
    }

    /// The inputs at the current point, as the mode reads them.
    fn point(&self) -> InputPoint<'_> {
        InputPoint { store: &self.store, slopes: &self.input_slopes }
    }

    /// Where relative `parameters.file` paths are resolved (the FMU's `resources/`).
    pub fn set_resource_dir(&mut self, dir: Option<PathBuf>) {
        self.resource_dir = dir;
    }

    /// What an FMU state keeps of this engine (the rest is rebuilt from it).
    pub(super) fn saved(&self) -> SavedParts<'_> {
        SavedParts {
            store: &self.store,
            initialized: self.phase == SetPhase::Stepping,
            input_slopes: &self.input_slopes,
            step_mean: self.step_mean,
            time: self.time,
            stop_time: self.stop_time,
            mode: self.mode.snapshot(),
        }
    }

    /// The mode, for tests that look into its state.
    #[cfg(test)]
    pub(super) fn mode(&self) -> &Mode {
        &self.mode
    }

    /// An engine with these values, rebuilt from them (the model is built again from the
    /// parameters); used when an FMU state is restored.
    pub(super) fn restored(parts: RestoredParts) -> Result<Engine, EngineError> {
        let RestoredParts { store, phase, input_slopes, step_mean, time, stop_time, mode } = parts;
        let model = match phase {
            SetPhase::Stepping => Some(contact_model(&store)?),
            SetPhase::Configuring => None,
        };
        let fmu = store.fmu();
        let mut engine = Engine { store, phase, input_slopes, step_mean, time, stop_time, ..Engine::new(fmu) };
        engine.mode = Mode::restored(engine.mode_kind(), &engine.store, model, mode)?;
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
        self.mode.contact_state()
    }

    /// The spheres that touched down or lifted off during the last `do_step`.
    pub fn contact_events(&self) -> &[ContactEvent] {
        self.mode.contact_events()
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

    /// Checks the parameters as a whole and builds the mode; afterwards only inputs and tunable
    /// parameters may change.
    pub fn exit_initialization(&mut self) -> Result<(), EngineError> {
        let model = contact_model(&self.store).map_err(|e| {
            let file = self.store.string(Key::ParametersFile);
            if file.is_empty() {
                e
            } else {
                EngineError::new(format!("{} (with parameters.file = \"{file}\")", e.message))
            }
        })?;
        self.mode = Mode::build(self.mode_kind(), &self.store, model, self.time, self.point())?;
        self.phase = SetPhase::Stepping;
        Ok(())
    }

    /// The contact model the current parameters describe.
    pub fn contact_model(&mut self) -> Result<&ContactModel, EngineError> {
        self.mode.contact_model(&self.store)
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
        let (slopes, was_fresh) = (self.input_slopes, self.mode.is_fresh());
        for (&vr, value) in vrs.iter().zip(values) {
            T::write(&mut self.store, vr, value);
            self.hold(vr);
        }
        self.mode.set_fresh(false);
        if !parameters {
            return Ok(());
        }
        match self.phase {
            SetPhase::Configuring => self.mode.set_contact_model(None),
            SetPhase::Stepping => match contact_model(&self.store).and_then(|model| self.mode.set_contact_model(Some(model))) {
                Ok(()) => Ok(()),
                Err(e) => {
                    for (vr, old) in previous.into_iter().rev() {
                        T::write(&mut self.store, vr, old.borrow());
                    }
                    // Nothing changed: the outputs stay those computed before (in the dynamics
                    // mode the last step's, which a recomputation would re-attach).
                    self.input_slopes = slopes;
                    self.mode.set_fresh(was_fresh);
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
        // Inputs are set every step: checked against their ranges in one pass (inputs are
        // settable in every phase) and stored without the batch bookkeeping. Anything else, or a
        // refused value, goes through the batch, whose checks say why.
        if vrs.len() == values.len() && vrs.iter().zip(values).all(|(&vr, &value)| acceptable_input(vr, value).is_some()) {
            for (&vr, &value) in vrs.iter().zip(values) {
                self.store.put_real(vr, value);
                self.hold(vr);
            }
            self.mode.set_fresh(false);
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
        self.mode.set_fresh(false);
        Ok(())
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
            return Ok(self.mode.dynamics_output(key));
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
            return Ok(self.mode.integrator_steps());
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
        self.mode.output_derivatives(InputPoint { store: &self.store, slopes: &self.input_slopes }, vrs, values)
    }

    /// What the directional derivatives keep between calls (read by their tests).
    #[cfg(test)]
    pub(super) fn directional(&self) -> &Directional {
        &self.directional
    }

    /// Δunknowns = (∂unknowns/∂knowns) · Δknowns at the current point (`fmi2GetDirectionalDerivative`,
    /// see `directional`): `unknowns` Real outputs, `knowns` inputs, `seed` the Δknowns; fills
    /// `values`. Refused (nothing written) for anything else, a non-finite seed, or where the
    /// outputs are undefined.
    pub fn directional_derivative(&mut self, unknowns: &[u32], knowns: &[u32], seed: &[f64], values: &mut [f64]) -> Result<(), EngineError> {
        let subject = Subject { mode: &mut self.mode, point: InputPoint { store: &self.store, slopes: &self.input_slopes }, stepped: self.step_mean.is_some() };
        self.directional.derivative(subject, unknowns, knowns, seed, values)
    }

    /// The outputs for the current inputs and parameters (the mode's, from its committed state).
    pub fn result(&mut self) -> Result<&ContactResult, EngineError> {
        self.mode.outputs(InputPoint { store: &self.store, slopes: &self.input_slopes })
    }

    pub fn foot_kinematics(&self) -> Result<FootKinematics, EngineError> {
        self.point().kinematics_at(0.0)
    }

    /// Advances from `current` (which must be the engine's time, within the tolerance) by `step`.
    /// Time is the master's point plus the step, so it never accumulates rounding. A step that
    /// fails changes nothing.
    pub fn do_step(&mut self, current: f64, step: f64) -> Result<(), EngineError> {
        self.step_warning = None;
        self.check_step(current, step)?;
        let end_inputs = self.point().extrapolated(step)?;
        let done = self.mode.step(InputPoint { store: &self.store, slopes: &self.input_slopes }, current, step)?;
        // The inputs take their end-of-step values (held inputs keep theirs): the mode's outputs
        // are those of its last evaluation, at those inputs.
        if let Some(values) = end_inputs {
            for (&vr, value) in inputs().vrs.iter().zip(values) {
                self.store.put_real(vr, value);
            }
        }
        self.step_mean = Some(done.mean);
        self.step_warning = done.warning;
        self.time = current + step;
        Ok(())
    }

    /// A step from `current` by `step` must start at the FMU's time and end by the stop time.
    fn check_step(&self, current: f64, step: f64) -> Result<(), EngineError> {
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
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::inputs::segment_kinematics;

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
