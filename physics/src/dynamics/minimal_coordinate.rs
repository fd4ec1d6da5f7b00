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
use super::chain::{FootParameters, MtpJoint, RigidMotion};
use crate::contact::{ContactModel, ContactState, Quaternion, Segment, SegmentKinematics, Vec3};
use nalgebra::{Matrix3, Rotation3, Unit};
use serde::{Deserialize, Serialize};

/// The free coordinate at `time`, with the drive sample there (which fixes everything else).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
    pub(super) shank: RigidMotion,
    /// The hindfoot's motion, and its origin's pose and twist (what the contact model takes).
    pub(super) motion: RigidMotion,
    pub hindfoot: SegmentKinematics,
    /// MTP centre M: position, velocity, acceleration.
    pub(super) mtp: (Vec3, Vec3, Vec3),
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
    pub(super) mtp: MtpJoint,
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

