//! The foot chain as parameters: each segment's inertia, the joint geometry (frames follow
//! OpenSim's `foot_chain_right.json`: `tibia`, `calcn` with the welded talus, `toes` with its
//! origin at the MTP joint centre), the formulation, and a rigid body's motion about a point.

use nalgebra::{Matrix3, Rotation3};

use super::integrator::IntegratorSettings;
pub use super::torsional_spring::MtpJoint;
use super::DynamicsError;
use crate::contact::{Quaternion, SegmentKinematics, Vec3};


/// Mass (kg), centre of mass (body frame, m) and inertia about the centre of mass (body axes,
/// kg·m²) of a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentInertia {
    pub mass: f64,
    pub com: Vec3,
    pub inertia: Matrix3<f64>,
}

impl SegmentInertia {
    /// The combined inertia of two rigidly joined parts, in the first part's frame (the
    /// second's COM and inertia already expressed there).
    pub fn combined(&self, other: &SegmentInertia) -> SegmentInertia {
        let mass = self.mass + other.mass;
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shift = |s: &SegmentInertia| {
            let d = s.com - com;
            s.inertia + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * s.mass
        };
        SegmentInertia { mass, com, inertia: shift(self) + shift(other) }
    }
}

/// Geometry of the chain (m, unit axes), in the OpenSim body frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainGeometry {
    /// Knee joint centre (the driven point) in the shank frame.
    pub knee_in_shank: Vec3,
    /// Ankle joint centre in the shank frame.
    pub ankle_in_shank: Vec3,
    /// Ankle axis in the shank frame (positive angle: dorsiflexion by the right-hand rule).
    pub ankle_axis_in_shank: Vec3,
    /// Hindfoot frame relative to the shank frame at ankle angle 0.
    pub hindfoot_in_shank: Quaternion,
    /// Ankle joint centre in the hindfoot frame.
    pub ankle_in_hindfoot: Vec3,
    /// MTP joint centre (the toes origin) in the hindfoot frame.
    pub mtp_in_hindfoot: Vec3,
    /// MTP axis in the hindfoot frame (positive angle: toes dorsiflexion).
    pub mtp_axis_in_hindfoot: Vec3,
    /// Toes frame relative to the hindfoot frame at MTP angle 0.
    pub toes_in_hindfoot: Quaternion,
}

impl ChainGeometry {
    /// The bundled subject's right leg (`data/walking-overground/foot_chain_right.json`):
    /// the knee point is the knee joint's child frame on the tibia; the talus is welded to
    /// calcn (subtalar locked) with identical frames on both sides, so the hindfoot frame is
    /// parallel to the tibia at ankle angle 0 and the ankle centre sits at −(subtalar offset)
    /// in calcn.
    pub fn bundled_subject() -> Self {
        ChainGeometry {
            knee_in_shank: Vec3::new(-0.009412249466016974, -0.0041107449115833595, -0.001685507191185958),
            ankle_in_shank: Vec3::new(-0.011635086131000002, -0.46517425728, 0.0),
            ankle_axis_in_shank: Vec3::new(-0.10501402101325395, -0.1740218363523156, 0.9791263737961489),
            hindfoot_in_shank: Quaternion::identity(),
            ankle_in_hindfoot: Vec3::new(0.059897450508054, 0.056290633584509996, -0.010192968293904),
            mtp_in_hindfoot: Vec3::new(0.1788, -0.002, 0.00108),
            mtp_axis_in_hindfoot: Vec3::new(0.0, 0.0, 1.0),
            toes_in_hindfoot: Quaternion::identity(),
        }
    }

    pub fn validate(&self) -> Result<(), DynamicsError> {
        let finite = |name: &str, v: &Vec3| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(DynamicsError::new(format!("{name} = {v:?} must be finite")))
            }
        };
        finite("knee offset in shank", &self.knee_in_shank)?;
        finite("ankle offset in shank", &self.ankle_in_shank)?;
        finite("ankle offset in hindfoot", &self.ankle_in_hindfoot)?;
        finite("MTP offset in hindfoot", &self.mtp_in_hindfoot)?;
        for (name, axis) in [("ankle axis", &self.ankle_axis_in_shank), ("MTP axis", &self.mtp_axis_in_hindfoot)] {
            if !((axis.norm() - 1.0).abs() < 1e-6) {
                return Err(DynamicsError::new(format!("{name} = {axis:?} must be a unit vector (length {})", axis.norm())));
            }
        }
        if (self.ankle_in_shank - self.knee_in_shank).norm() < 1e-3 {
            return Err(DynamicsError::new("knee and ankle joint centres coincide"));
        }
        if (self.mtp_in_hindfoot - self.ankle_in_hindfoot).norm() < 1e-3 {
            return Err(DynamicsError::new("ankle and MTP joint centres coincide"));
        }
        Ok(())
    }
}

/// The coordinates the integrator solves for (both integrate the same dynamics with the same
/// trapezoidal rule and step control).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Formulation {
    /// The MTP angle alone ([`super::minimal_coordinate`]): a scalar equation, the fast default.
    #[default]
    Minimal,
    /// The natural coordinates of the chain, index-3 augmented Lagrangian
    /// ([`super::integrator`]): the general multibody formulation, the reference.
    Natural,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FootParameters {
    pub geometry: ChainGeometry,
    pub shank: SegmentInertia,
    pub hindfoot: SegmentInertia,
    pub toes: SegmentInertia,
    pub mtp: MtpJoint,
    /// Gravitational acceleration, m/s², acting against the floor normal.
    pub gravity: f64,
    pub integrator: IntegratorSettings,
    pub formulation: Formulation,
}

/// Pose, twist and their rates of a rigid body, about a reference point.
#[derive(Debug, Clone, Copy)]
pub(super) struct RigidMotion {
    pub(super) point: Vec3,
    pub(super) point_local: Vec3,
    pub(super) rotation: Matrix3<f64>,
    pub(super) velocity: Vec3,
    pub(super) acceleration: Vec3,
    pub(super) omega: Vec3,
    pub(super) alpha: Vec3,
}

impl RigidMotion {
    /// Position, velocity and acceleration of the body-fixed point `local`.
    pub(super) fn point(&self, local: &Vec3) -> (Vec3, Vec3, Vec3) {
        let r = self.rotation * (local - self.point_local);
        (
            self.point + r,
            self.velocity + self.omega.cross(&r),
            self.acceleration + self.alpha.cross(&r) + self.omega.cross(&self.omega.cross(&r)),
        )
    }

    /// Pose and twist of the body frame's origin.
    pub(super) fn kinematics(&self) -> SegmentKinematics {
        let (position, velocity, _) = self.point(&Vec3::zeros());
        SegmentKinematics { position, orientation: Quaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.rotation)), velocity, angular_velocity: self.omega }
    }

    pub(super) fn vector(&self, local: &Vec3) -> (Vec3, Vec3, Vec3) {
        let u = self.rotation * local;
        (u, self.omega.cross(&u), self.alpha.cross(&u) + self.omega.cross(&self.omega.cross(&u)))
    }
}

