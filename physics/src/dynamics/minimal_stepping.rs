//! Stepping the chain in its minimal coordinate (see [`super::minimal_coordinate`]): θ̈ of the
//! model at a state, one trapezoidal step with its error estimate, and the contact and outputs
//! at a state.
use super::drive::DriveSample;
use super::minimal_coordinate::*;
use super::model::*;
use super::integrator::{Integrator, Statistics};
use crate::contact::{ContactResult, ContactState, FootKinematics, SegmentKinematics};

/// θ̈ of the equation at (θ, θ̇) under `frame` (and the friction anchors `anchors`).
pub fn acceleration(model: &FootModel, frame: &DrivenHindfoot, angle: f64, speed: f64, anchors: &ContactState) -> f64 {
    let eq = &model.toes_equation;
    eq.generalised_force(frame, angle, speed, &model.contact, anchors) / eq.axis_inertia
}

/// Finite-difference increment of θ for the Newton tangent, rad.
const TANGENT_INCREMENT: f64 = 1e-7;

impl Integrator {
    /// Attempts one trapezoidal step of the MTP angle of size h ending at `t1` with the drive
    /// `sample` there and the friction anchors `anchors` (those of the step's start carried by
    /// the belt to its end); None if Newton failed or the error is above the tolerance.
    /// The new state comes with the driven hindfoot at its time.
    #[allow(clippy::too_many_arguments)]
    pub fn try_mtp_step(&mut self, model: &FootModel, state: &MtpState, sample: &DriveSample, anchors: &ContactState, h: f64, t1: f64) -> Option<((MtpState, DrivenHindfoot), f64)> {
        let eq = &model.toes_equation;
        let frame = model.driven_hindfoot(sample);
        let (q0, v0, a0) = (state.angle, state.speed, state.acceleration);
        let predictor = q0 + v0 * h + 0.5 * h * h * a0;
        let speed = |q: f64| (q - q0) * (2.0 / h) - v0;
        let accel = |q: f64| (q - q0) * (4.0 / (h * h)) - v0 * (4.0 / h) - a0;
        let residual = |statistics: &mut Statistics, q: f64| {
            statistics.force_evaluations += 1;
            eq.axis_inertia * accel(q) - eq.generalised_force(&frame, q, speed(q), &model.contact, anchors)
        };
        let inertia = 4.0 * eq.axis_inertia / (h * h);
        let tolerance = self.settings.newton_tolerance / eq.length;
        let r0 = residual(&mut self.statistics, predictor);
        // Newton from the predictor with `tangent`, secant updates; the converged θ and tangent.
        let solve = |statistics: &mut Statistics, mut tangent: f64| {
            let (mut q, mut r) = (predictor, r0);
            for _ in 0..self.settings.max_iterations {
                statistics.newton_iterations += 1;
                let delta = -r / tangent;
                if !delta.is_finite() {
                    return None;
                }
                q += delta;
                if delta.abs() < tolerance {
                    return Some((q, tangent));
                }
                let next = residual(statistics, q);
                // Secant update; the trapezoidal rule's 4 I / h² keeps the true tangent positive.
                let secant = (next - r) / delta;
                if secant.is_finite() && secant > 0.0 {
                    tangent = secant;
                }
                r = next;
            }
            None
        };
        let carried = inertia + state.stiffness;
        let solved = if carried > 0.0 { solve(&mut self.statistics, carried) } else { None };
        let (q, tangent) = match solved {
            Some(x) => x,
            None => {
                let difference = (residual(&mut self.statistics, predictor + TANGENT_INCREMENT) - r0) / TANGENT_INCREMENT;
                solve(&mut self.statistics, difference)?
            }
        };
        let error = ((q - predictor) * eq.length / 3.0).abs() / self.settings.tolerance;
        if !(error <= 1.0) {
            return None;
        }
        Some(((MtpState { time: t1, angle: q, speed: speed(q), acceleration: accel(q), sample: *sample, stiffness: tangent - inertia }, frame), error))
    }
}

/// Evaluates all spheres at the state (hindfoot driven as `frame`, toes at θ, θ̇); a stateful
/// friction law acts from `anchors` and advances them to this evaluation (pass a copy to
/// commit nothing).
pub fn evaluate_contact(model: &FootModel, frame: &DrivenHindfoot, state: &MtpState, anchors: &mut ContactState, result: &mut ContactResult) {
    let toes = model.toes_equation.toes_kinematics(frame, state.angle, state.speed);
    let kinematics = FootKinematics { hindfoot: frame.hindfoot, toes };
    if model.contact.friction_law.is_stateful() {
        model.contact.evaluate_stateful(&kinematics, anchors, result);
    } else {
        model.contact.evaluate_into(&kinematics, result);
    }
}

/// The outputs at the state, with `contact` evaluated there: kinematics from the drive and θ;
/// the knee load from the Newton–Euler balance of the whole chain (the ankle's driving
/// moment and the MTP spring are internal): F = Σ m (a_c − g) − F_contact, M_K likewise with
/// I α + ω × I ω, as the load of the chain on the host (−F, −M_K), with θ̈ from the equation.
/// The joints hold by construction: the constraint residual is 0.
pub fn outputs(model: &FootModel, state: &MtpState, frame: &DrivenHindfoot, anchors: &ContactState, contact: &ContactResult, dissipated: Dissipation) -> FootOutputs {
    let p = &model.parameters;
    let eq = &model.toes_equation;
    let (shank, hindfoot) = (frame.shank, frame.motion);
    let toes = eq.toes_kinematics(frame, state.angle, state.speed);
    let toes_rotation = toes.orientation.to_rotation_matrix().into_inner();
    // θ̈ of the equation at the state, not the trapezoidal rule's (which carries the Newton
    // tolerance / h²): the knee load is then a function of (t, θ, θ̇) alone.
    let toes_alpha = eq.toes_angular_acceleration(frame, state.speed, acceleration(model, frame, state.angle, state.speed, anchors));
    let knee = shank.point(&p.geometry.knee_in_shank).0;
    let origin_moment = |k: &SegmentKinematics, w: &crate::contact::Wrench| w.moment + (k.position - knee).cross(&w.force);
    let mut force = -(contact.hindfoot.force + contact.toes.force);
    let mut moment = -(origin_moment(&frame.hindfoot, &contact.hindfoot) + origin_moment(&toes, &contact.toes));
    let mut kinetic = 0.0;
    let toes_com = {
        let r = toes_rotation * p.toes.com;
        let omega = toes.angular_velocity;
        (toes.position + r, toes.velocity + omega.cross(&r), frame.mtp.2 + toes_alpha.cross(&r) + omega.cross(&omega.cross(&r)))
    };
    let bodies = [
        (&p.shank, shank.point(&p.shank.com), shank.rotation, shank.omega, shank.alpha),
        (&p.hindfoot, hindfoot.point(&p.hindfoot.com), hindfoot.rotation, hindfoot.omega, hindfoot.alpha),
        (&p.toes, toes_com, toes_rotation, toes.angular_velocity, toes_alpha),
    ];
    for (segment, (c, v, a), rotation, omega, alpha) in bodies {
        let inertia = rotation * segment.inertia * rotation.transpose();
        let inertial = (a - eq.gravity) * segment.mass;
        let spin = inertia * omega;
        force += inertial;
        moment += (c - knee).cross(&inertial) + inertia * alpha + omega.cross(&spin);
        kinetic += 0.5 * (segment.mass * v.norm_squared() + omega.dot(&spin));
    }
    FootOutputs {
        contact: *contact,
        shank: shank.kinematics(),
        hindfoot: frame.hindfoot,
        toes,
        mtp_angle: state.angle,
        mtp_speed: state.speed,
        mtp_moment: eq.mtp.moment(state.angle, state.speed),
        knee_force: -force,
        knee_moment: -moment,
        constraint_residual: 0.0,
        kinetic_energy: kinetic,
        spring_energy: eq.mtp.energy(state.angle),
        contact_energy: contact.potential_energy(&model.contact),
        dissipated,
    }
}
