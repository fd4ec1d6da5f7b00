//! The foot-model paper's chain (Moreira, Silva & Flores 2010) in natural coordinates: shank,
//! hindfoot (main foot part) and toes; revolute ankle and MTP joints; the MTP torsional
//! spring–damper; the contact spheres of [`crate::contact`] on hindfoot and toes.
//!
//! Natural coordinates (4 basic points, 5 unit vectors, 27 coordinates):
//! - shank: knee point K, ankle point A, ankle axis a, a shank vector s ⊥ a;
//! - hindfoot: A and a (shared with the shank: the revolute ankle), MTP point M, MTP axis m,
//!   a hindfoot vector h ⊥ m;
//! - toes: M and m (shared: the revolute MTP), a toes point T, a toes vector t ⊥ m (t = h at
//!   MTP angle 0).
//!
//! Driving: the knee point, the shank orientation and the ankle angle fix every shank and
//! hindfoot entity (K = k(t); A, a, s = shank motion; M, m, h = the shank motion composed with
//! the rotation by the ankle angle about a), with velocities and accelerations from the
//! inputs' derivatives. They are eliminated (see [`super::system`]): the free system is the
//! toes' T and t, 6 coordinates under 5 rigid-body constraints, one degree of freedom (the MTP
//! angle), integrated by [`super::integrator`] ([`Formulation::Natural`]), or that degree of
//! freedom alone by [`super::minimal_coordinate`] ([`Formulation::Minimal`], the default).
//! [`FootDynamics`] holds either state and gives the same outputs for both.
//!
//! Frames follow OpenSim (`foot_chain_right.json`): the shank frame is `tibia`, the hindfoot
//! frame `calcn` (with the welded talus), the toes frame `toes` with its origin at the MTP
//! joint centre.
use std::sync::Arc;

use nalgebra::DVector;

use super::derivatives::{self, OutputPartials, PartialsPoint};
use super::drive::{Drive, DriveSample};
use super::integrator::{Integrator, State};
use super::minimal_coordinate::{DrivenHindfoot, MtpState};
use super::minimal_stepping;
use super::snapshot::DynamicsSnapshot;
use super::system::Forcing;
use super::DynamicsError;
use crate::contact::{ContactResult, ContactState};

use super::chain::*;
use super::model::*;

/// The forward-dynamics foot: model, integrator and state.
#[derive(Debug, Clone)]
pub struct FootDynamics {
    /// Shared: a copy of the dynamics (a saved state, a trial step) does not copy the model.
    pub model: Arc<FootModel>,
    pub integrator: Integrator,
    coordinates: Coordinates,
    dissipation: Dissipation,
    powers: [f64; 3],
    /// The contact at the current state.
    contact: ContactResult,
    /// The driven bodies at the current state (minimal formulation), derived from its sample.
    frame: Option<DrivenHindfoot>,
    /// The stateful friction law's anchors as of the last accepted step (minimal formulation),
    /// and those `contact` was evaluated from (for an exact restore).
    anchors: ContactState,
    contact_anchors: ContactState,
}

struct ChainForcing<'a, D: Drive> {
    model: &'a FootModel,
    drive: &'a D,
    scratch: &'a mut ContactResult,
}

impl<D: Drive> Forcing for ChainForcing<'_, D> {
    fn prescribe(&mut self, t: f64, q: &mut DVector<f64>, qd: &mut DVector<f64>, qdd: &mut DVector<f64>) {
        self.model.prescribe(&self.drive.sample(t), q, qd, qdd);
    }

    fn forces(&mut self, _t: f64, q: &DVector<f64>, qd: &DVector<f64>, out: &mut DVector<f64>) {
        self.model.add_free_forces(q, qd, out, self.scratch);
    }
}

fn finite_sample(drive: &impl Drive, time: f64) -> Result<DriveSample, DynamicsError> {
    let sample = drive.sample(time);
    if sample.is_finite() {
        Ok(sample)
    } else {
        Err(DynamicsError::new(format!("drive sample at t = {time} is not finite: {sample:?}")))
    }
}

/// The coordinates at `time` for the drive, the toes at the given MTP angle and speed, with
/// consistent accelerations (and multipliers); with the driven bodies in the minimal formulation
/// (and the Newton tangent's `stiffness` carried; a stateful friction law from `anchors`).
fn attached(
    model: &FootModel,
    integrator: &mut Integrator,
    drive: &impl Drive,
    (time, angle, speed, stiffness): (f64, f64, f64, f64),
    anchors: &ContactState,
    scratch: &mut ContactResult,
) -> Result<(Coordinates, Option<DrivenHindfoot>), DynamicsError> {
    let sample = finite_sample(drive, time)?;
    Ok(match model.parameters.formulation {
        Formulation::Natural => {
            let mut state = model.initial_state(time, &sample, angle, speed);
            integrator.initialize(&model.system, &mut ChainForcing { model, drive, scratch }, &mut state)?;
            (Coordinates::Natural(state), None)
        }
        Formulation::Minimal => {
            let frame = model.driven_hindfoot(&sample);
            let acceleration = minimal_stepping::acceleration(model, &frame, angle, speed, anchors);
            (Coordinates::Minimal(MtpState { time, angle, speed, acceleration, sample, stiffness }), Some(frame))
        }
    })
}

/// Evaluates all spheres at the coordinates (minimal: with its driven bodies `frame`; a stateful
/// friction law advances `anchors`) into `result`; returns the MTP speed.
fn evaluate_contact(model: &FootModel, coordinates: &Coordinates, frame: Option<&DrivenHindfoot>, anchors: &mut ContactState, result: &mut ContactResult) -> f64 {
    match (coordinates, frame) {
        (Coordinates::Minimal(s), Some(frame)) => {
            minimal_stepping::evaluate_contact(model, frame, s, anchors, result);
            s.speed
        }
        (Coordinates::Minimal(_), None) => unreachable!("the minimal formulation keeps its driven bodies"),
        (Coordinates::Natural(s), _) => {
            let mut applied = DVector::zeros(model.system.coordinate_count());
            model.add_applied_forces(&s.q, &s.qd, &mut applied, result);
            model.spring.angular_speed(&s.q, &s.qd)
        }
    }
}

impl FootDynamics {
    /// Starts at `time` with the drive's sample there and the toes at the given MTP angle
    /// and speed.
    pub fn new(model: impl Into<Arc<FootModel>>, time: f64, drive: &impl Drive, mtp_angle: f64, mtp_speed: f64) -> Result<Self, DynamicsError> {
        let model = model.into();
        let mut integrator = Integrator::new(model.parameters.integrator)?;
        let mut contact = ContactResult::default();
        let mut anchors = ContactState::default();
        let (coordinates, frame) = attached(&model, &mut integrator, drive, (time, mtp_angle, mtp_speed, 0.0), &anchors, &mut contact)?;
        // The start is every touching sphere's onset: its anchor is set here.
        let speed = evaluate_contact(&model, &coordinates, frame.as_ref(), &mut anchors, &mut contact);
        let powers = dissipated_powers(&model, &contact, speed);
        Ok(FootDynamics { model, integrator, coordinates, dissipation: Dissipation::default(), powers, contact, frame, anchors, contact_anchors: ContactState::default() })
    }

    /// The state in natural coordinates (computed from the MTP angle in the minimal
    /// formulation).
    pub fn state(&self) -> State {
        match &self.coordinates {
            Coordinates::Natural(s) => s.clone(),
            Coordinates::Minimal(s) => self.model.natural_state(s.time, &s.sample, s.angle, s.speed, s.acceleration),
        }
    }

    pub fn time(&self) -> f64 {
        self.coordinates.time()
    }

    /// Integrates to `t_end` under `drive` (which must cover [time, t_end]).
    pub fn advance(&mut self, drive: &impl Drive, t_end: f64) -> Result<(), DynamicsError> {
        self.advance_observed(drive, t_end, |_, _| {})
    }

    /// As `advance`, calling `on_step(h, contact)` after each accepted internal step of size h
    /// with the contact result at its end (for impulses over a communication step).
    pub fn advance_observed(&mut self, drive: &impl Drive, t_end: f64, mut on_step: impl FnMut(f64, &ContactResult)) -> Result<(), DynamicsError> {
        let model: &FootModel = &self.model;
        // The natural formulation's force evaluations (toes only) go through a scratch result.
        let mut scratch = ContactResult::default();
        while self.coordinates.time() < t_end {
            let h = match &mut self.coordinates {
                Coordinates::Natural(state) => self.integrator.advance_step(&model.system, &mut ChainForcing { model, drive, scratch: &mut scratch }, state, t_end)?,
                Coordinates::Minimal(state) => {
                    let (current, anchors) = (*state, self.anchors);
                    let floor = &model.contact.floor;
                    let accepted = self.integrator.control_step(current.time, t_end, |integrator, h, t1| {
                        let mut carried = anchors;
                        carried.advance_floor(floor, h);
                        Ok(integrator.try_mtp_step(model, &current, &drive.sample(t1), &carried, h, t1))
                    })?;
                    let Some(((next, frame), h)) = accepted else { break };
                    *state = next;
                    self.frame = Some(frame);
                    self.anchors.advance_floor(floor, h);
                    h
                }
            };
            // The accepted state's evaluation commits the anchors.
            self.contact_anchors = self.anchors;
            let speed = evaluate_contact(model, &self.coordinates, self.frame.as_ref(), &mut self.anchors, &mut self.contact);
            let powers = dissipated_powers(model, &self.contact, speed);
            self.dissipation.contact += 0.5 * h * (self.powers[0] + powers[0]);
            self.dissipation.friction += 0.5 * h * (self.powers[1] + powers[1]);
            self.dissipation.mtp += 0.5 * h * (self.powers[2] + powers[2]);
            self.powers = powers;
            on_step(h, &self.contact);
        }
        Ok(())
    }

    /// The contact result at the current state.
    pub fn contact(&self) -> &ContactResult {
        &self.contact
    }

    pub fn outputs(&self) -> FootOutputs {
        let model = &self.model;
        let state = match &self.coordinates {
            Coordinates::Natural(s) => s,
            Coordinates::Minimal(s) => return minimal_stepping::outputs(model, s, self.frame.as_ref().expect("kept with the state"), &self.anchors, &self.contact, self.dissipation),
        };
        let (q, qd) = (&state.q, &state.qd);
        let mut applied = DVector::zeros(model.system.coordinate_count());
        let mut contact = ContactResult::default();
        model.add_applied_forces(q, qd, &mut applied, &mut contact);
        let (force, moment_origin) = model.system.driving_wrench(q, &state.qdd, &applied);
        let knee = model.entities.knee.get(q);
        let kinematics = model.foot_kinematics(q, qd);
        let (mtp_angle, mtp_speed) = (model.spring.angle(q), model.spring.angular_speed(q, qd));
        FootOutputs {
            contact,
            shank: model.shank_kinematics(q, qd),
            hindfoot: kinematics.hindfoot,
            toes: kinematics.toes,
            mtp_angle,
            mtp_speed,
            mtp_moment: model.parameters.mtp.moment(mtp_angle, mtp_speed),
            knee_force: -force,
            knee_moment: -(moment_origin - knee.cross(&force)),
            constraint_residual: model.system.residual_norm(q),
            kinetic_energy: model.system.kinetic_energy(qd),
            spring_energy: model.parameters.mtp.energy(mtp_angle),
            contact_energy: contact.potential_energy(&model.contact),
            dissipated: self.dissipation,
        }
    }

    /// The outputs `tau` after the current time along the motion, for output derivatives by
    /// central differences: the driven bodies from `drive` at time + τ, the MTP angle and speed
    /// moved along their rates (θ + τθ̇ + ½τ²θ̈, θ̇ + τθ̈), the dissipated totals along the
    /// current powers. Evaluated in the minimal coordinate whatever the formulation (the two
    /// agree; see the tests), so the constraint residual's rate reads 0.
    pub fn outputs_ahead(&self, drive: &impl Drive, tau: f64) -> FootOutputs {
        let model = &self.model;
        let time = self.time();
        let (angle, speed, acceleration) = match &self.coordinates {
            Coordinates::Minimal(s) => (s.angle, s.speed, s.acceleration),
            Coordinates::Natural(s) => {
                let (angle, speed) = (model.spring.angle(&s.q), model.spring.angular_speed(&s.q, &s.qd));
                (angle, speed, minimal_stepping::acceleration(model, &model.driven_hindfoot(&drive.sample(time)), angle, speed, &self.anchors))
            }
        };
        let powers = dissipated_powers(model, &self.contact, speed);
        let sample = drive.sample(time + tau);
        let frame = model.driven_hindfoot(&sample);
        let (angle, speed) = (angle + tau * speed + 0.5 * tau * tau * acceleration, speed + tau * acceleration);
        let mut anchors = self.anchors;
        anchors.advance_floor(&model.contact.floor, tau);
        let state = MtpState { time: time + tau, angle, speed, acceleration: minimal_stepping::acceleration(model, &frame, angle, speed, &anchors), sample, stiffness: 0.0 };
        let mut contact = ContactResult::default();
        minimal_stepping::evaluate_contact(model, &frame, &state, &mut anchors.clone(), &mut contact);
        let d = &self.dissipation;
        let dissipation = Dissipation { contact: d.contact + tau * powers[0], friction: d.friction + tau * powers[1], mtp: d.mtp + tau * powers[2] };
        minimal_stepping::outputs(model, &state, &frame, &anchors, &contact, dissipation)
    }

    /// Re-attaches the toes to the driven bodies of `drive` at the current time: the driven
    /// entities from the drive, the toes at their current MTP angle and speed, accelerations
    /// (and multipliers) from the equations of motion. For a host that moves the driven bodies
    /// differently from the drive of the last step.
    pub fn reattach(&mut self, drive: &impl Drive) -> Result<(), DynamicsError> {
        let model = &self.model;
        let (time, angle, speed, stiffness) = match &self.coordinates {
            Coordinates::Natural(s) => (s.time, model.spring.angle(&s.q), model.spring.angular_speed(&s.q, &s.qd), 0.0),
            Coordinates::Minimal(s) => (s.time, s.angle, s.speed, s.stiffness),
        };
        (self.coordinates, self.frame) = attached(model, &mut self.integrator, drive, (time, angle, speed, stiffness), &self.anchors, &mut self.contact)?;
        // The anchors stay those of the last accepted step (the re-attached pose stretches them).
        self.contact_anchors = self.anchors;
        evaluate_contact(model, &self.coordinates, self.frame.as_ref(), &mut self.anchors.clone(), &mut self.contact);
        Ok(())
    }

    /// The point the analytic output partials at the inputs `sample` are taken at: the sample,
    /// the held MTP angle and speed, the anchors of a stateful friction law, the model.
    pub fn partials_point(&self, sample: &DriveSample) -> PartialsPoint {
        let model = &self.model;
        let (angle, speed) = match &self.coordinates {
            Coordinates::Natural(s) => (model.spring.angle(&s.q), model.spring.angular_speed(&s.q, &s.qd)),
            Coordinates::Minimal(s) => (s.angle, s.speed),
        };
        PartialsPoint { model: Arc::clone(model), sample: *sample, angle, speed, anchors: model.contact.friction_law.is_stateful().then_some(self.anchors) }
    }

    /// The partials of the outputs re-attached to `sample` (as [`FootDynamics::reattach`] then
    /// [`FootDynamics::outputs`] give them) with respect to the drive, analytic (see
    /// [`super::derivatives`]), into `out`; the point they hold for.
    pub fn output_partials_into(&self, sample: &DriveSample, out: &mut OutputPartials) -> PartialsPoint {
        let point = self.partials_point(sample);
        derivatives::output_partials_into(&self.model, sample, point.angle, point.speed, point.anchors.as_ref(), out);
        point
    }

    pub fn snapshot(&self) -> DynamicsSnapshot {
        DynamicsSnapshot { coordinates: self.coordinates.clone(), anchors: self.anchors, contact_anchors: self.contact_anchors, step: self.integrator.step, dissipation: self.dissipation, powers: self.powers }
    }

    pub fn restore(&mut self, snapshot: &DynamicsSnapshot) -> Result<(), DynamicsError> {
        snapshot.fits(&self.model)?;
        self.coordinates = snapshot.coordinates.clone();
        self.integrator.step = snapshot.step;
        self.dissipation = snapshot.dissipation;
        self.powers = snapshot.powers;
        self.frame = match &self.coordinates {
            Coordinates::Minimal(s) => Some(self.model.driven_hindfoot(&s.sample)),
            Coordinates::Natural(_) => None,
        };
        self.anchors = snapshot.anchors;
        self.contact_anchors = snapshot.contact_anchors;
        evaluate_contact(&self.model, &self.coordinates, self.frame.as_ref(), &mut self.contact_anchors.clone(), &mut self.contact);
        Ok(())
    }
}
