//! The chain in its one minimal coordinate, the MTP angle θ: the fast formulation.
//!
//! With knee, shank and ankle prescribed, the toes are the only free body and can only turn
//! about the MTP axis m (ground axes, moved by the hindfoot). The natural coordinates carry
//! them as 6 coordinates under 5 constraints; here the same motion is the scalar θ (toes
//! dorsiflexion, the angle of [`super::torsional_spring`]) and its equation of motion is the
//! toes' Newton–Euler balance about the moving MTP centre M, projected on m (the revolute
//! joint's reaction has no moment about its own axis):
//!
//! I_m θ̈ = m · [τ_contact + r_c × m_t g − I_c α₀ − ω × I_c ω − m_t r_c × (a_M + α₀ × r_c + ω × (ω × r_c))]
//!         − k (θ − θ₀) − c θ̇,
//!
//! with ω = ω_h + m θ̇ and α₀ = α_h + (ω_h × m) θ̇ the toes' angular velocity and the part of
//! their angular acceleration without θ̈, r_c the toes' centre of mass from M, I_c their inertia
//! about it (ground axes), a_M the acceleration of M, τ_contact the moment of the toes'
//! sphere forces about M, and I_m = m·I_c m + m_t |m × r_c|² the (constant) inertia about the
//! axis.
//!
//! It is integrated with the same trapezoidal rule, error estimate and step control as the
//! natural coordinates ([`super::integrator`]); the Newton iteration is scalar, its tangent
//! carried from the last step (its inertia part 4 I_m / h² exact for the new h; a finite
//! difference when that fails), then secant updates. Nothing is
//! assembled or factorised, so a step costs two or three evaluations of the toes' three
//! spheres. The two formulations are independent derivations of the same dynamics and are
//! checked against each other (`the_minimal_and_natural_formulations_agree`).
use super::drive::DriveSample;
use super::foot::{Dissipation, FootModel, FootOutputs, FootParameters, MtpJoint, RigidMotion};
use super::integrator::{Integrator, Statistics};
use crate::contact::{ContactModel, ContactResult, ContactState, FootKinematics, Quaternion, Segment, SegmentKinematics, Vec3};
use nalgebra::{Matrix3, Rotation3, Unit};

/// The free coordinate at `time`, with the drive sample there (which fixes everything else).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MtpState {
    pub time: f64,
    /// rad, rad/s, rad/s².
    pub angle: f64,
    pub speed: f64,
    pub acceleration: f64,
    pub sample: DriveSample,
    /// The last step's Newton tangent without its inertia part, J − 4 I_m / h² (N·m/rad; 0
    /// before the first step: the inertia part alone): the next step starts from it instead of
    /// a finite difference.
    pub stiffness: f64,
}

/// The driven shank and hindfoot at one instant, as the toes see them.
#[derive(Debug, Clone, Copy)]
pub struct DrivenHindfoot {
    shank: RigidMotion,
    /// The hindfoot's motion, and its origin's pose and twist (what the contact model takes).
    motion: RigidMotion,
    pub hindfoot: SegmentKinematics,
    /// MTP centre M: position, velocity, acceleration.
    mtp: (Vec3, Vec3, Vec3),
    /// MTP axis in ground axes.
    axis: Vec3,
}

/// The toes' mass properties about the MTP, for the scalar equation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToesEquation {
    mass: f64,
    /// Centre of mass and inertia about it, toes frame.
    com: Vec3,
    inertia: Matrix3<f64>,
    /// Inertia about the MTP axis through M, kg·m².
    pub axis_inertia: f64,
    /// MTP axis in the hindfoot frame.
    axis_in_hindfoot: Unit<Vec3>,
    toes_in_hindfoot: Quaternion,
    pub(super) gravity: Vec3,
    mtp: MtpJoint,
    /// Metres per radian for the error and Newton tolerances (the toes' length).
    pub length: f64,
}

impl ToesEquation {
    pub fn new(p: &FootParameters, gravity: Vec3, length: f64) -> Self {
        let g = &p.geometry;
        let axis_in_toes = g.toes_in_hindfoot.inverse() * g.mtp_axis_in_hindfoot;
        let c = p.toes.com;
        let about_mtp = p.toes.inertia + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * p.toes.mass;
        ToesEquation {
            mass: p.toes.mass,
            com: c,
            inertia: p.toes.inertia,
            axis_inertia: axis_in_toes.dot(&(about_mtp * axis_in_toes)),
            axis_in_hindfoot: Unit::new_unchecked(g.mtp_axis_in_hindfoot),
            toes_in_hindfoot: g.toes_in_hindfoot,
            gravity,
            mtp: p.mtp,
            length,
        }
    }

    pub(super) fn driven_hindfoot(&self, shank: &RigidMotion, hindfoot: &RigidMotion, mtp: (Vec3, Vec3, Vec3)) -> DrivenHindfoot {
        let orientation = Quaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(hindfoot.rotation));
        let (origin, velocity, _) = hindfoot.point(&Vec3::zeros());
        DrivenHindfoot {
            shank: *shank,
            motion: *hindfoot,
            hindfoot: SegmentKinematics { position: origin, orientation, velocity, angular_velocity: hindfoot.omega },
            mtp,
            axis: hindfoot.rotation * self.axis_in_hindfoot.into_inner(),
        }
    }

    /// Pose and twist of the toes at (θ, θ̇).
    pub fn toes_kinematics(&self, frame: &DrivenHindfoot, angle: f64, speed: f64) -> SegmentKinematics {
        SegmentKinematics {
            position: frame.mtp.0,
            orientation: frame.hindfoot.orientation * Quaternion::from_axis_angle(&self.axis_in_hindfoot, angle) * self.toes_in_hindfoot,
            velocity: frame.mtp.1,
            angular_velocity: frame.motion.omega + frame.axis * speed,
        }
    }

    /// The toes' angular acceleration for θ̈.
    pub fn toes_angular_acceleration(&self, frame: &DrivenHindfoot, speed: f64, acceleration: f64) -> Vec3 {
        frame.motion.alpha + frame.motion.omega.cross(&frame.axis) * speed + frame.axis * acceleration
    }

    /// The right-hand side of I_m θ̈ = Q(θ, θ̇), with the toes' spheres of `contact` (a stateful
    /// friction law from the anchors of `anchors`).
    pub fn generalised_force(&self, frame: &DrivenHindfoot, angle: f64, speed: f64, contact: &ContactModel, anchors: &ContactState) -> f64 {
        let toes = self.toes_kinematics(frame, angle, speed);
        let rotation = toes.orientation.to_rotation_matrix().into_inner();
        let r_c = rotation * self.com;
        let inertia = rotation * self.inertia * rotation.transpose();
        let omega = toes.angular_velocity;
        let alpha = self.toes_angular_acceleration(frame, speed, 0.0);
        let a_c = frame.mtp.2 + alpha.cross(&r_c) + omega.cross(&omega.cross(&r_c));
        let moment = contact.segment_wrench(Segment::Toes, &toes, Some(anchors)).moment + r_c.cross(&(self.gravity * self.mass))
            - inertia * alpha
            - omega.cross(&(inertia * omega))
            - r_c.cross(&a_c) * self.mass;
        frame.axis.dot(&moment) + self.mtp.moment(angle, speed)
    }
}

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
