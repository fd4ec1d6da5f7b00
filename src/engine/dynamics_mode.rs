//! The forward-dynamics mode (FootDynamics.fmu, DESIGN §1.6): the engine side of
//! [`crate::dynamics`]. The chain is built from the `chain.*`, segment, `mtp.*` and
//! `dynamics.*` parameters and the contact model of the contact parameters; the inputs are the
//! knee point, shank orientation and ankle angle with their speeds (their input derivatives,
//! where the host sets them, are the accelerations; derivatives of the positions, orientation
//! and angle are not used: those are extrapolated with the speeds).
//!
//! A communication step from t: the driven bodies follow the inputs at t extrapolated with
//! constant accelerations ([`Extrapolated`]); at t the toes are re-attached to the driven
//! hindfoot at their MTP angle and speed (the host may have moved the knee, shank or ankle
//! differently from the extrapolation of the last step), then integrated to t + h. Outputs
//! are those of the state at the end of the step; the step-averaged outputs (`*.mean_*`) are
//! the impulse over the step / h, by the trapezoidal rule over the integrator's accepted steps.
use model_description::{Axis, ChainBody, DynamicsKey, FormulationChoice, InertiaPart, Key, QuaternionPart, Segment, Variability};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::contact::{ContactModel, SegmentKinematics, Vec3};
use crate::dynamics::{DynamicsSnapshot, unit_quaternion, ChainGeometry, DriveSample, Extrapolated, FootDynamics, FootModel, FootOutputs, FootParameters, Formulation, IntegratorSettings, MtpJoint, SegmentInertia};

use super::coupling::MobilityCache;
use super::inputs::InputPoint;
use super::outputs::{is_step_mean, output_real as contact_output, StepDone, Wrenches, OUTPUT_DERIVATIVE_STEP};
use super::variables::variable;
use super::{EngineError, VariableStore};

fn value(store: &VariableStore, key: DynamicsKey) -> f64 {
    store.real(Key::Dynamics(key))
}

fn vector(store: &VariableStore, key: fn(Axis) -> DynamicsKey) -> Vec3 {
    Vec3::new(value(store, key(Axis::X)), value(store, key(Axis::Y)), value(store, key(Axis::Z)))
}

fn quaternion(store: &VariableStore, name: &str, key: fn(QuaternionPart) -> DynamicsKey) -> Result<crate::contact::Quaternion, EngineError> {
    let [w, x, y, z] = QuaternionPart::ALL.map(|q| value(store, key(q)));
    unit_quaternion(w, x, y, z).ok_or_else(|| EngineError::new(format!("{name} = ({w}, {x}, {y}, {z}) has zero norm: a unit quaternion (w, x, y, z) is required")))
}

fn segment(store: &VariableStore, body: ChainBody) -> SegmentInertia {
    let mut inertia = Matrix3::zeros();
    for part in InertiaPart::ALL {
        let (i, j) = part.index();
        let v = value(store, DynamicsKey::Inertia(body, part));
        inertia[(i, j)] = v;
        inertia[(j, i)] = v;
    }
    SegmentInertia { mass: value(store, DynamicsKey::Mass(body)), com: Vec3::from(Axis::ALL.map(|a| value(store, DynamicsKey::Com(body, a)))), inertia }
}

/// The chain the parameters describe, on the given contact model.
pub fn foot_model(store: &VariableStore, contact: ContactModel) -> Result<FootModel, EngineError> {
    let unit = |name: &str, v: Vec3| {
        if (v.norm() - 1.0).abs() < 1e-6 {
            Ok(v)
        } else {
            Err(EngineError::new(format!("{name} = ({}, {}, {}) must be a unit vector (length {})", v.x, v.y, v.z, v.norm())))
        }
    };
    let geometry = ChainGeometry {
        knee_in_shank: vector(store, DynamicsKey::KneeInShank),
        ankle_in_shank: vector(store, DynamicsKey::AnkleInShank),
        ankle_axis_in_shank: unit("chain.ankle_axis", vector(store, DynamicsKey::AnkleAxisInShank))?,
        hindfoot_in_shank: quaternion(store, "chain.hindfoot_in_shank", DynamicsKey::HindfootInShank)?,
        ankle_in_hindfoot: vector(store, DynamicsKey::AnkleInHindfoot),
        mtp_in_hindfoot: vector(store, DynamicsKey::MtpInHindfoot),
        mtp_axis_in_hindfoot: unit("chain.mtp_axis", vector(store, DynamicsKey::MtpAxisInHindfoot))?,
        toes_in_hindfoot: quaternion(store, "chain.toes_in_hindfoot", DynamicsKey::ToesInHindfoot)?,
    };
    let parameters = FootParameters {
        geometry,
        shank: segment(store, ChainBody::Shank),
        hindfoot: segment(store, ChainBody::Hindfoot),
        toes: segment(store, ChainBody::Toes),
        mtp: MtpJoint {
            stiffness: value(store, DynamicsKey::MtpStiffness),
            damping: value(store, DynamicsKey::MtpDamping),
            neutral_angle: value(store, DynamicsKey::MtpNeutralAngle),
        },
        gravity: value(store, DynamicsKey::Gravity),
        integrator: IntegratorSettings {
            max_step: value(store, DynamicsKey::MaxStep),
            tolerance: value(store, DynamicsKey::Tolerance),
            ..IntegratorSettings::default()
        },
        formulation: match store.choice(Key::Dynamics(DynamicsKey::Formulation))? {
            FormulationChoice::Natural => Formulation::Natural,
            FormulationChoice::Minimal => Formulation::Minimal,
        },
    };
    FootModel::new(parameters, contact).map_err(|e| EngineError::new(format!("FootDynamics: {}", e.message)))
}

/// Number of driving inputs: knee position and velocity, shank orientation (w, x, y, z) and
/// angular velocity, ankle angle and speed (the table's order).
pub const DRIVE_INPUTS: usize = 15;

/// The driving inputs `values` (in [`DRIVE_INPUTS`] order), with accelerations from the
/// slopes (input derivatives) of the speed inputs.
pub fn drive_sample(values: &[f64; DRIVE_INPUTS], slopes: &[f64; DRIVE_INPUTS]) -> Result<DriveSample, EngineError> {
    let v = |k: usize| Vec3::new(values[k], values[k + 1], values[k + 2]);
    let a = |k: usize| Vec3::new(slopes[k], slopes[k + 1], slopes[k + 2]);
    let [w, x, y, z] = [values[6], values[7], values[8], values[9]];
    let shank_orientation = unit_quaternion(w, x, y, z)
        .ok_or_else(|| EngineError::new(format!("shank.orientation = ({w}, {x}, {y}, {z}) has zero norm: a unit quaternion (w, x, y, z) is required")))?;
    Ok(DriveSample {
        knee_position: v(0),
        knee_velocity: v(3),
        knee_acceleration: a(3),
        shank_orientation,
        shank_angular_velocity: v(10),
        shank_angular_acceleration: a(10),
        ankle_angle: values[13],
        ankle_speed: values[14],
        ankle_acceleration: slopes[14],
    })
}

/// What an FMU state keeps of the dynamics mode: the integrated chain (the physics crate's
/// snapshot) and whether the outputs were the last step's end, not yet re-attached to inputs set
/// since (the restored instance gives the same).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DynamicsModeSnapshot {
    /// Boxed: it is many times the contact mode's snapshot.
    pub chain: Box<DynamicsSnapshot>,
    pub outputs_integrated: bool,
}

/// The integrated chain of an instance in dynamics mode, and its outputs.
#[derive(Debug, Clone)]
pub struct DynamicsStage {
    pub foot: FootDynamics,
    /// The outputs for the current point and inputs (when `fresh`).
    outputs: Option<FootOutputs>,
    /// `outputs` are those of the current inputs and parameters.
    pub(super) fresh: bool,
    /// Those outputs are the integrated state's own, from the last step (not re-attached to
    /// inputs set since): what a saved state must reproduce.
    integrated: bool,
    /// The host's mobility, refused in this mode.
    mobility: MobilityCache,
}

fn engine_error(e: crate::dynamics::DynamicsError) -> EngineError {
    EngineError::new(format!("FootDynamics: {}", e.message))
}

/// The mobility coupling is for the contact mode: a mobility set in this one is refused.
fn refuse_mobility(cache: &mut MobilityCache, store: &VariableStore) -> Result<(), EngineError> {
    if cache.get(store)?.is_some() {
        return Err(EngineError::new(
            "coupling.mobility is set (not all zero, by a parameter file) but this is FootDynamics: the mobility coupling is FootContact's, whose inputs are the segments' poses",
        ));
    }
    Ok(())
}

/// The driving inputs at the current point as a sample.
fn sample_at(point: InputPoint) -> Result<DriveSample, EngineError> {
    let (values, slopes) = point.last::<DRIVE_INPUTS>();
    drive_sample(&values, &slopes)
}

/// As [`InputPoint::check_finite`] for everything the dynamics mode outputs.
pub fn check_outputs_finite(point: InputPoint, outputs: &FootOutputs) -> Result<(), EngineError> {
    point.check_finite(&outputs.contact)?;
    let Some((name, value)) = non_finite_output(outputs) else { return Ok(()) };
    let (input, x) = point.largest();
    Err(EngineError::new(format!(
        "{name} = {value:?}: the chain's loads overflow for these inputs, far outside a foot's range (largest: {input} = {x:?})"
    )))
}

impl DynamicsStage {
    fn new(foot: FootDynamics, mobility: MobilityCache) -> Self {
        DynamicsStage { foot, outputs: None, fresh: false, integrated: false, mobility }
    }

    /// At `exit_initialization`: the chain on `contact`, started at `time` from the inputs
    /// there with the toes at `mtp.start_angle` / `mtp.start_speed`.
    pub fn build(store: &VariableStore, contact: ContactModel, time: f64, point: InputPoint) -> Result<Self, EngineError> {
        let mut mobility = MobilityCache::default();
        refuse_mobility(&mut mobility, store)?;
        let sample = sample_at(point)?;
        let foot = start(store, foot_model(store, contact)?, time, &sample)?;
        Ok(DynamicsStage::new(foot, mobility))
    }

    /// Restores a saved state onto a chain built from the parameters and `contact`.
    pub fn restored(store: &VariableStore, contact: ContactModel, snapshot: &DynamicsModeSnapshot) -> Result<Self, EngineError> {
        let sample = DriveSample::new(Vec3::zeros(), Vec3::zeros(), crate::contact::Quaternion::identity(), Vec3::zeros(), 0.0, 0.0);
        let mut foot = start(store, foot_model(store, contact)?, snapshot.chain.coordinates.time(), &sample)?;
        foot.restore(&snapshot.chain).map_err(engine_error)?;
        let mut stage = DynamicsStage::new(foot, MobilityCache::default());
        if snapshot.outputs_integrated {
            // As saved: the outputs of the last step's end, not re-attached to the inputs.
            stage.outputs = Some(stage.foot.outputs());
            stage.fresh = true;
            stage.integrated = true;
        }
        Ok(stage)
    }

    pub fn snapshot(&self) -> DynamicsModeSnapshot {
        DynamicsModeSnapshot { chain: Box::new(self.foot.snapshot()), outputs_integrated: self.fresh && self.integrated }
    }

    /// The outputs at the current point for the current inputs (the toes re-attached to the
    /// driven hindfoot), computed when they are not current.
    pub fn outputs(&mut self, point: InputPoint) -> Result<&FootOutputs, EngineError> {
        if !self.fresh {
            let outputs = self.outputs_for(&sample_at(point)?)?;
            check_outputs_finite(point, &outputs)?;
            self.outputs = Some(outputs);
            self.fresh = true;
            self.integrated = false;
        }
        Ok(self.current_outputs())
    }

    /// The outputs last computed (by [`DynamicsStage::outputs`] or a step).
    pub fn current_outputs(&self) -> &FootOutputs {
        self.outputs.as_ref().expect("computed with the outputs")
    }

    /// The step from `current` (the current point) by `step` under the inputs there: the chain
    /// integrated, its outputs those of the end; a step that fails changes nothing.
    pub fn step(&mut self, point: InputPoint, current: f64, step: f64) -> Result<StepDone, EngineError> {
        refuse_mobility(&mut self.mobility, point.store)?;
        let sample = sample_at(point)?;
        let undo = (self.foot.snapshot(), self.foot.integrator.statistics);
        let checked = match self.advance(current, &sample, step) {
            Ok(mean) => {
                let outputs = self.foot.outputs();
                check_outputs_finite(point, &outputs).map(|()| (mean, outputs))
            }
            Err(e) => {
                let (input, x) = point.largest();
                Err(EngineError::new(format!("{} (largest input: {input} = {x:?})", e.message)))
            }
        };
        let mean = match checked {
            Ok((mean, outputs)) => {
                self.outputs = Some(outputs);
                mean
            }
            Err(e) => {
                let (snapshot, statistics) = undo;
                self.foot.restore(&snapshot).expect("a snapshot of this instance's own model restores");
                self.foot.integrator.statistics = statistics;
                return Err(e);
            }
        };
        self.fresh = true;
        self.integrated = true;
        Ok(StepDone { mean, warning: None })
    }

    /// Integrates from `start` (the current point) by `step` under the inputs `sample` there.
    /// Returns the mean wrenches over the step (impulse / h, trapezoidal over the internal steps).
    fn advance(&mut self, start: f64, sample: &DriveSample, step: f64) -> Result<Wrenches, EngineError> {
        let drive = Extrapolated { start, sample: *sample };
        self.foot.reattach(&drive).map_err(engine_error)?;
        let mut previous = Wrenches::of(self.foot.contact());
        let mut impulse = Wrenches::default();
        self.foot
            .advance_observed(&drive, start + step, |h, contact| {
                let next = Wrenches::of(contact);
                impulse.add_scaled(&previous, 0.5 * h);
                impulse.add_scaled(&next, 0.5 * h);
                previous = next;
            })
            .map_err(engine_error)?;
        Ok(impulse.scaled(1.0 / step))
    }

    /// The outputs at the current point for the inputs `sample` (the toes re-attached to the
    /// driven hindfoot), leaving the state as it is.
    pub fn outputs_for(&self, sample: &DriveSample) -> Result<FootOutputs, EngineError> {
        let mut foot = self.foot.clone();
        foot.reattach(&Extrapolated { start: foot.time(), sample: *sample }).map_err(engine_error)?;
        Ok(foot.outputs())
    }

    /// The outputs `tau` before and after the current point for the inputs `sample` (the
    /// toes re-attached to the driven hindfoot, the drive extrapolated with the speeds and
    /// slopes), for central-difference output derivatives; the state is left as it is.
    pub fn outputs_around(&self, sample: &DriveSample, tau: f64) -> Result<[FootOutputs; 2], EngineError> {
        let mut foot = self.foot.clone();
        let drive = Extrapolated { start: foot.time(), sample: *sample };
        foot.reattach(&drive).map_err(engine_error)?;
        Ok([foot.outputs_ahead(&drive, -tau), foot.outputs_ahead(&drive, tau)])
    }

    /// Output derivatives of the (checked) Real outputs `vrs`: central differences
    /// ±[`OUTPUT_DERIVATIVE_STEP`] along the motion (the driven bodies along the inputs' speeds
    /// and slopes, the toes along their own rates; see
    /// [`crate::dynamics::FootDynamics::outputs_ahead`]).
    pub fn output_derivatives(&self, point: InputPoint, vrs: &[u32], values: &mut [f64]) -> Result<(), EngineError> {
        let [behind, ahead] = self.outputs_around(&sample_at(point)?, OUTPUT_DERIVATIVE_STEP)?;
        check_outputs_finite(point, &ahead)?;
        check_outputs_finite(point, &behind)?;
        let mut derivatives = Vec::with_capacity(vrs.len());
        for &vr in vrs {
            let v = variable(vr)?;
            let value = |o: &FootOutputs| match v.key {
                Key::Dynamics(key) => output_real(key, o),
                key => contact_output(key, &o.contact),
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

    /// Replaces the contact model (a tunable contact parameter changed).
    pub fn set_contact(&mut self, contact: ContactModel) -> Result<(), EngineError> {
        let model = FootModel::new(self.foot.model.parameters.clone(), contact).map_err(engine_error)?;
        self.foot.model = model.into();
        Ok(())
    }

    /// The integrator's accepted steps so far, as the Integer output reads them.
    pub fn steps(&self) -> i32 {
        self.foot.integrator.statistics.steps.min(i32::MAX as u64) as i32
    }
}

/// The chain started at `time` with the toes at `mtp.start_angle` / `mtp.start_speed`.
fn start(store: &VariableStore, model: FootModel, time: f64, sample: &DriveSample) -> Result<FootDynamics, EngineError> {
    let drive = Extrapolated { start: time, sample: *sample };
    FootDynamics::new(model, time, &drive, value(store, DynamicsKey::MtpStartAngle), value(store, DynamicsKey::MtpStartSpeed)).map_err(engine_error)
}

/// The first Real output of the dynamics mode's own (not the contact's) that is not a finite
/// number, with its value.
pub fn non_finite_output(o: &FootOutputs) -> Option<(&'static str, f64)> {
    if o.is_finite() {
        return None;
    }
    model_description::variables()
        .iter()
        .filter(|v| v.causality == model_description::Causality::Output && v.var_type == model_description::VariableType::Real)
        .filter_map(|v| match v.key {
            Key::Dynamics(key) => Some((v.name.as_str(), output_real(key, o))),
            _ => None,
        })
        .find(|(_, x)| !x.is_finite())
}

fn kinematic(k: &SegmentKinematics, key: DynamicsKey) -> Option<f64> {
    Some(match key {
        DynamicsKey::ComputedPosition(_, a) => k.position[a.index()],
        DynamicsKey::ComputedOrientation(_, q) => {
            let c = k.orientation.quaternion();
            [c.w, c.i, c.j, c.k][q.index()]
        }
        DynamicsKey::ComputedVelocity(_, a) => k.velocity[a.index()],
        DynamicsKey::ComputedAngularVelocity(_, a) => k.angular_velocity[a.index()],
        _ => return None,
    })
}

/// A Real output of the dynamics mode.
pub fn output_real(key: DynamicsKey, o: &FootOutputs) -> f64 {
    let segment = |s: Segment| if s == Segment::Hindfoot { &o.hindfoot } else { &o.toes };
    match key {
        DynamicsKey::MtpAngle => o.mtp_angle,
        DynamicsKey::MtpSpeed => o.mtp_speed,
        DynamicsKey::MtpMoment => o.mtp_moment,
        DynamicsKey::ComputedPosition(s, _) | DynamicsKey::ComputedOrientation(s, _) | DynamicsKey::ComputedVelocity(s, _) | DynamicsKey::ComputedAngularVelocity(s, _) => {
            kinematic(segment(s), key).expect("kinematic key")
        }
        DynamicsKey::KneeForce(a) => o.knee_force[a.index()],
        DynamicsKey::KneeMoment(a) => o.knee_moment[a.index()],
        DynamicsKey::ConstraintResidual => o.constraint_residual,
        DynamicsKey::KineticEnergy => o.kinetic_energy,
        DynamicsKey::SpringEnergy => o.spring_energy,
        DynamicsKey::ContactEnergy => o.contact_energy,
        DynamicsKey::ContactDissipated => o.dissipated.contact,
        DynamicsKey::FrictionDissipated => o.dissipated.friction,
        DynamicsKey::MtpDissipated => o.dissipated.mtp,
        other => unreachable!("{other:?} is not a Real output"),
    }
}

#[cfg(test)]
mod tests {
    use super::super::{saved_state, Engine};
    use model_description::Fmu;

    fn vr(name: &str) -> u32 {
        model_description::value_reference(name).unwrap()
    }

    /// An engine in dynamics mode: shank upright, hindfoot sole just on the floor, toes bent.
    fn dynamics_engine() -> Engine {
        let mut e = Engine::new(Fmu::Dynamics);
        e.set_reals(&[vr("mtp.start_angle"), vr("knee.position.y"), vr("knee.velocity.x")], &[0.3, 0.54, 0.2]).unwrap();
        e.setup_experiment(0.0, Some(1.0)).unwrap();
        e.exit_initialization().unwrap();
        e
    }

    #[test]
    fn the_toes_are_integrated_and_the_state_round_trips() {
        let mut e = dynamics_engine();
        let (angle, fy, residual, steps) = (vr("mtp.angle"), vr("grf.force.y"), vr("constraint.residual"), vr("dynamics.steps"));
        assert!((e.get_real(angle).unwrap() - 0.3).abs() < 1e-12);
        for k in 0..50 {
            e.set_reals(&[vr("knee.position.x")], &[0.2 * 0.002 * k as f64]).unwrap();
            e.do_step(0.002 * k as f64, 0.002).unwrap();
        }
        // The toes fall back towards the spring's neutral angle and the floor; the hindfoot's
        // spheres carry load; the chain holds together.
        let a = e.get_real(angle).unwrap();
        assert!(a < 0.25, "MTP angle {a}");
        assert!(e.get_real(fy).unwrap() > 10.0);
        assert!(e.get_real(residual).unwrap() < 1e-9);
        assert!(e.get_integer(steps).unwrap() >= 50);
        // Computed hindfoot pose: the knee, moving at 0.2 m/s, is at x = 0.02 m at t = 0.1 s,
        // and the hindfoot origin 62.12 mm behind it (knee, ankle and subtalar offsets).
        let x = e.get_real(vr("dynamics.hindfoot.position.x")).unwrap();
        let offset = -0.009412249466016974 + 0.011635086131000002 + 0.059897450508054;
        assert!((x - (0.02 - offset)).abs() < 1e-9, "{x}");

        let bytes = saved_state::encode(&e, 0);
        let (mut copy, _) = saved_state::decode(&bytes).unwrap();
        for k in 50..80 {
            let t = 0.002 * k as f64;
            for engine in [&mut e, &mut copy] {
                engine.set_reals(&[vr("knee.position.x")], &[0.2 * t]).unwrap();
                engine.do_step(t, 0.002).unwrap();
            }
        }
        for name in ["mtp.angle", "mtp.speed", "grf.force.y", "knee.force.y", "energy.dissipated_mtp"] {
            assert_eq!(e.get_real(vr(name)).unwrap().to_bits(), copy.get_real(vr(name)).unwrap().to_bits(), "{name}");
        }
    }

    #[test]
    fn the_elastic_anchor_law_is_carried_in_the_state() {
        // The stateful friction law in the dynamics mode: its anchors are part of the FMU state,
        // so a restored copy continues bit-identically.
        let mut e = Engine::new(Fmu::Dynamics);
        e.set_integers(&[vr("contact.friction_law")], &[4]).unwrap();
        e.set_reals(&[vr("mtp.start_angle"), vr("knee.position.y"), vr("knee.velocity.x")], &[0.3, 0.54, 0.05]).unwrap();
        e.setup_experiment(0.0, Some(1.0)).unwrap();
        e.exit_initialization().unwrap();
        let step = |e: &mut Engine, k: usize| {
            let t = 0.002 * k as f64;
            e.set_reals(&[vr("knee.position.x")], &[0.05 * t]).unwrap();
            e.do_step(t, 0.002).unwrap();
        };
        for k in 0..40 {
            step(&mut e, k);
        }
        assert!(e.get_real(vr("toes.force.y")).unwrap() > 1.0, "the toes are on the floor");
        let (mut copy, _) = saved_state::decode(&saved_state::encode(&e, 0)).unwrap();
        for k in 40..80 {
            step(&mut e, k);
            step(&mut copy, k);
        }
        for name in ["mtp.angle", "grf.force.x", "toes.force.x", "knee.moment.z", "energy.dissipated_friction"] {
            assert_eq!(e.get_real(vr(name)).unwrap().to_bits(), copy.get_real(vr(name)).unwrap().to_bits(), "{name}");
        }
        // The natural coordinates take the stateless laws only, and say so.
        let mut n = Engine::new(Fmu::Dynamics);
        n.set_integers(&[vr("contact.friction_law"), vr("dynamics.formulation")], &[4, 2]).unwrap();
        n.setup_experiment(0.0, None).unwrap();
        let message = n.exit_initialization().unwrap_err().message;
        assert!(message.contains("elastic-anchor"), "{message}");
    }

    #[test]
    fn the_step_mean_is_the_impulse_over_the_step() {
        // The knee moves with its velocity input, so one long step and many short ones follow
        // the same drive: their impulses agree (to 4e-10 here), while the end
        // value of the long step is a different number (the toes fall onto the floor).
        let mut e = dynamics_engine();
        let (fy, mean) = (vr("grf.force.y"), vr("grf.mean_force.y"));
        let set_knee = |e: &mut Engine, t: f64| e.set_reals(&[vr("knee.position.x")], &[0.2 * t]).unwrap();
        for k in 0..10 {
            set_knee(&mut e, 0.002 * k as f64);
            e.do_step(0.002 * k as f64, 0.002).unwrap();
        }
        let (mut fine, _) = saved_state::decode(&saved_state::encode(&e, 0)).unwrap();
        let (t0, h, n) = (0.02, 0.1, 100);
        set_knee(&mut e, t0);
        e.do_step(t0, h).unwrap();
        let (coarse_mean, coarse_end) = (e.get_real(mean).unwrap(), e.get_real(fy).unwrap());
        let mut impulse = 0.0;
        for k in 0..n {
            let t = t0 + h * k as f64 / n as f64;
            set_knee(&mut fine, t);
            fine.do_step(t, h / n as f64).unwrap();
            impulse += fine.get_real(mean).unwrap() * h / n as f64;
        }
        let fine_mean = impulse / h;
        assert!((fine.get_real(fy).unwrap() - coarse_end).abs() < 0.01 * coarse_end.abs().max(1.0));
        assert!((coarse_mean - fine_mean).abs() < 1e-6 * fine_mean.abs(), "mean {coarse_mean} vs fine steps {fine_mean}");
        assert!((coarse_end - fine_mean).abs() > 0.01 * fine_mean.abs(), "end {coarse_end} ~ mean {fine_mean}: the test cannot tell them apart");
    }

    #[test]
    fn output_derivatives_follow_the_motion() {
        // Toes swinging onto the floor, knee moving with its velocity input and accelerating
        // (the velocity's input derivative): each output's derivative predicts its change over
        // a short step, and the exact relations hold (dθ/dt = θ̇, d(dissipated)/dt = c θ̇²).
        let mut e = dynamics_engine();
        // 0.1 m/s: away from the OpenSim friction law's kink at its transition velocity (0.2
        // m/s), where the derivative of the friction (and the knee moment) jumps.
        let speed = 0.1;
        e.set_reals(&[vr("knee.velocity.x")], &[speed]).unwrap();
        let names = ["mtp.angle", "mtp.speed", "grf.force.y", "toes.force.y", "knee.force.y", "knee.moment.z", "dynamics.toes.position.x", "energy.kinetic", "energy.dissipated_mtp", "grf.mean_force.y"];
        let vrs: Vec<u32> = names.iter().map(|n| vr(n)).collect();
        for k in 0..20 {
            e.set_reals(&[vr("knee.position.x")], &[speed * 0.002 * k as f64]).unwrap();
            e.do_step(0.002 * k as f64, 0.002).unwrap();
        }
        let t = 0.04;
        e.set_reals(&[vr("knee.position.x")], &[speed * t]).unwrap();
        e.set_input_derivatives(&[vr("knee.velocity.x")], &[1], &[0.5]).unwrap();
        let mut rates = vec![0.0; vrs.len()];
        e.output_derivatives(&vrs, &vec![1; vrs.len()], &mut rates).unwrap();
        let before: Vec<f64> = vrs.iter().map(|&v| e.get_real(v).unwrap()).collect();
        let (angle, mtp_speed) = (before[0], before[1]);
        assert!((rates[0] - mtp_speed).abs() < 1e-8 * mtp_speed.abs().max(1.0), "dθ/dt {} vs θ̇ {mtp_speed}", rates[0]);
        let power = 2.0 * mtp_speed * mtp_speed;
        assert!((rates[8] - power).abs() < 1e-6 * power.max(1e-3), "MTP damper power {} vs {power}", rates[8]);
        assert_eq!(rates[9], 0.0, "a step mean is constant over its step");
        assert!(angle.abs() > 0.01 && rates[2].abs() > 1.0, "the test needs motion: θ = {angle}, dFy/dt = {}", rates[2]);
        // Second-order one-sided difference over two steps: (−3 y₀ + 4 y₁ − y₂) / 2h.
        let h = 1e-5;
        let mut after = [vec![], vec![]];
        for (k, values) in after.iter_mut().enumerate() {
            // The knee position input follows the motion (the velocity follows its slope).
            let tau = k as f64 * h;
            e.set_reals(&[vr("knee.position.x")], &[speed * (t + tau) + 0.5 * 0.5 * tau * tau]).unwrap();
            e.do_step(t + tau, h).unwrap();
            *values = vrs.iter().map(|&v| e.get_real(v).unwrap()).collect();
        }
        for (i, name) in names.iter().enumerate().take(9) {
            let change = (-3.0 * before[i] + 4.0 * after[0][i] - after[1][i]) / (2.0 * h);
            println!("{name}: derivative {:e}, from the steps {change:e}", rates[i]);
            assert!((change - rates[i]).abs() < 1e-4 * rates[i].abs().max(1e-3), "{name}: derivative {} vs the steps' {change}", rates[i]);
        }
    }

    #[test]
    fn huge_driving_inputs_give_finite_outputs_or_a_clear_error() {
        // Far outside a foot's range the chain's inertial loads overflow: every Real output is
        // then refused naming itself (or the step fails naming the largest input), never ±inf
        // or NaN; the instance stays usable.
        let cases = [("knee.velocity.x", 1e300), ("knee.position.y", -1e300), ("knee.position.y", 1e300), ("shank.angular_velocity.z", 1e200), ("ankle.speed", 1e300)];
        let outputs: Vec<u32> = model_description::variables()
            .iter()
            .filter(|v| v.causality == model_description::Causality::Output && v.var_type == model_description::VariableType::Real)
            .map(|v| v.value_reference)
            .collect();
        for (name, value) in cases {
            let mut e = dynamics_engine();
            e.set_reals(&[vr(name)], &[value]).unwrap();
            let check = |e: &mut Engine, when: &str| {
                for &o in &outputs {
                    match e.get_real(o) {
                        Ok(x) => assert!(x.is_finite(), "{name} = {value:e}, {when}: output {o} = {x}"),
                        Err(err) => assert!(err.message.contains("overflow") && err.message.contains(" = "), "{}", err.message),
                    }
                }
            };
            check(&mut e, "before the step");
            let t = match e.do_step(0.0, 0.001) {
                Ok(()) => {
                    check(&mut e, "after the step");
                    0.001
                }
                Err(err) => {
                    assert!(err.message.contains(name), "{name}: {}", err.message);
                    0.0
                }
            };
            // Back in range, it steps again with finite outputs.
            e.set_reals(&[vr(name)], &[if name == "knee.position.y" { 0.54 } else { 0.0 }]).unwrap();
            e.do_step(t, 0.001).unwrap_or_else(|err| panic!("{name}: {}", err.message));
            check(&mut e, "back in range");
            assert!(e.get_real(vr("grf.force.y")).is_ok());
        }
    }

    #[test]
    fn outputs_read_during_initialisation_are_followed_by_the_chains() {
        // A master that reads the outputs in initialisation mode (libcosim does) and after it.
        let mut e = Engine::new(Fmu::Dynamics);
        e.set_reals(&[vr("mtp.start_angle"), vr("knee.position.y")], &[0.3, 0.54]).unwrap();
        e.setup_experiment(0.0, Some(1.0)).unwrap();
        let before = e.get_real(vr("grf.force.y")).unwrap();
        e.exit_initialization().unwrap();
        assert_eq!(e.get_real(vr("mtp.angle")).unwrap(), 0.3);
        assert_eq!(e.get_real(vr("grf.force.y")).unwrap().to_bits(), dynamics_engine_at(0.54).get_real(vr("grf.force.y")).unwrap().to_bits());
        assert!(before.is_finite());
    }

    /// As [`dynamics_engine`] with the knee at height `knee_y`, at rest, outputs not read before.
    fn dynamics_engine_at(knee_y: f64) -> Engine {
        let mut e = Engine::new(Fmu::Dynamics);
        e.set_reals(&[vr("mtp.start_angle"), vr("knee.position.y")], &[0.3, knee_y]).unwrap();
        e.setup_experiment(0.0, Some(1.0)).unwrap();
        e.exit_initialization().unwrap();
        e
    }

    #[test]
    fn bad_chain_parameters_and_inputs_are_named() {
        let mut e = Engine::new(Fmu::Dynamics);
        e.set_reals(&[vr("chain.mtp_axis.x")], &[1.0]).unwrap();
        e.setup_experiment(0.0, None).unwrap();
        let message = e.exit_initialization().unwrap_err().message;
        assert!(message.contains("chain.mtp_axis"), "{message}");

        let mut e = dynamics_engine();
        e.set_reals(&[vr("shank.orientation.w")], &[0.0]).unwrap();
        let message = e.do_step(0.0, 0.001).unwrap_err().message;
        assert!(message.contains("shank.orientation"), "{message}");
        // The contact mode's dynamics outputs read 0.
        let mut c = Engine::new(Fmu::Contact);
        c.setup_experiment(0.0, None).unwrap();
        c.exit_initialization().unwrap();
        assert_eq!(c.get_real(vr("mtp.angle")).unwrap(), 0.0);
    }
}
