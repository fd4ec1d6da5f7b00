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

use nalgebra::{DVector, Matrix3, Rotation3, Unit};

use super::body::Body;
use super::drive::{Drive, DriveSample};
use super::integrator::{Integrator, IntegratorSettings, State};
use super::minimal_coordinate::{self, DrivenHindfoot, MtpState, ToesEquation};
use super::natural_coordinates::{Element, Entity, EntityKind};
use super::system::{Forcing, MultibodySystem, SystemBuilder};
pub use super::torsional_spring::MtpJoint;
use super::torsional_spring::TorsionalSpringDamper;
use super::DynamicsError;
use crate::contact::{Anchor, ContactModel, ContactResult, ContactState, FootKinematics, Quaternion, Segment, SegmentKinematics, Vec3, MAX_SPHERES};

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

/// Unit vector along the part of `v` perpendicular to `axis` (`fallback` if v ∥ axis).
fn perpendicular(v: &Vec3, axis: &Vec3, fallback: &Vec3) -> Vec3 {
    let p = v - axis * axis.dot(v);
    if p.norm() > 1e-3 {
        p.normalize()
    } else {
        (fallback - axis * axis.dot(fallback)).normalize()
    }
}

/// The natural coordinates of the chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootEntities {
    pub knee: Entity,
    pub ankle: Entity,
    pub ankle_axis: Entity,
    pub shank_vector: Entity,
    pub mtp: Entity,
    pub mtp_axis: Entity,
    pub hindfoot_vector: Entity,
    pub toe_point: Entity,
    pub toes_vector: Entity,
}

/// Distance of the toes' second basic point T from the MTP centre, m. Any body-fixed point
/// off the axis serves; the mass matrix represents the same body whatever it is.
const TOE_POINT_DISTANCE: f64 = 0.05;

/// Body-frame values of the chain's entities.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LocalValues {
    shank_vector: Vec3,
    ankle_axis_in_hindfoot: Vec3,
    hindfoot_vector: Vec3,
    mtp_axis_in_toes: Vec3,
    toe_point: Vec3,
    toes_vector: Vec3,
}

impl LocalValues {
    fn new(g: &ChainGeometry) -> Self {
        let shank_vector = perpendicular(&Vec3::x(), &g.ankle_axis_in_shank, &Vec3::y());
        let hindfoot_vector = perpendicular(&Vec3::y(), &g.mtp_axis_in_hindfoot, &Vec3::x());
        let to_toes = g.toes_in_hindfoot.inverse();
        let mtp_axis_in_toes = to_toes * g.mtp_axis_in_hindfoot;
        let toes_vector = to_toes * hindfoot_vector;
        let toe_point = perpendicular(&Vec3::x(), &mtp_axis_in_toes, &Vec3::y()) * TOE_POINT_DISTANCE;
        LocalValues {
            shank_vector,
            ankle_axis_in_hindfoot: g.hindfoot_in_shank.inverse() * g.ankle_axis_in_shank,
            hindfoot_vector,
            mtp_axis_in_toes,
            toe_point,
            toes_vector,
        }
    }
}

/// Pose, twist and their rates of a rigid body, about a reference point.
#[derive(Debug, Clone, Copy)]
pub(super) struct RigidMotion {
    point: Vec3,
    point_local: Vec3,
    pub(super) rotation: Matrix3<f64>,
    velocity: Vec3,
    acceleration: Vec3,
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

    fn vector(&self, local: &Vec3) -> (Vec3, Vec3, Vec3) {
        let u = self.rotation * local;
        (u, self.omega.cross(&u), self.alpha.cross(&u) + self.omega.cross(&self.omega.cross(&u)))
    }
}

/// The parameters turned into a system: immutable while stepping.
#[derive(Debug, Clone)]
pub struct FootModel {
    pub parameters: FootParameters,
    pub contact: ContactModel,
    pub system: MultibodySystem,
    pub entities: FootEntities,
    pub spring: TorsionalSpringDamper,
    /// The toes' spheres alone: the only contact forces on the free coordinates, so the
    /// integrator's force evaluations skip the (prescribed) hindfoot's spheres.
    toes_contact: Option<ContactModel>,
    /// The toes' equation in the minimal coordinate.
    pub toes_equation: ToesEquation,
    local: LocalValues,
    shank: usize,
    hindfoot: usize,
    toes: usize,
}

impl FootModel {
    pub fn new(parameters: FootParameters, contact: ContactModel) -> Result<Self, DynamicsError> {
        parameters.geometry.validate()?;
        parameters.integrator.validate()?;
        if !(parameters.gravity.is_finite() && parameters.gravity >= 0.0) {
            return Err(DynamicsError::new(format!("gravity = {} must be finite and >= 0", parameters.gravity)));
        }
        let g = &parameters.geometry;
        let local = LocalValues::new(g);
        let mut b = SystemBuilder::new(-contact.floor.normal() * parameters.gravity);
        let e = FootEntities {
            knee: b.point("knee"),
            ankle: b.point("ankle"),
            ankle_axis: b.unit_vector("ankle_axis"),
            shank_vector: b.unit_vector("shank_vector"),
            mtp: b.point("mtp"),
            mtp_axis: b.unit_vector("mtp_axis"),
            hindfoot_vector: b.unit_vector("hindfoot_vector"),
            toe_point: b.point("toe_point"),
            toes_vector: b.unit_vector("toes_vector"),
        };
        for driven in [e.knee, e.ankle, e.ankle_axis, e.shank_vector, e.mtp, e.mtp_axis, e.hindfoot_vector] {
            b.prescribe(driven);
        }
        use EntityKind::{Point, UnitVector};
        let inertia_of = |s: &SegmentInertia| (s.mass, s.com, s.inertia);
        let (m, c, i) = inertia_of(&parameters.shank);
        let shank = b.body(Body::new(
            "shank",
            m,
            c,
            i,
            vec![(e.knee, Point, g.knee_in_shank), (e.ankle, Point, g.ankle_in_shank), (e.ankle_axis, UnitVector, g.ankle_axis_in_shank), (e.shank_vector, UnitVector, local.shank_vector)],
            e.knee,
            [Element::Segment { from: e.knee, to: e.ankle }, Element::Vector(e.ankle_axis), Element::Vector(e.shank_vector)],
        )?);
        let (m, c, i) = inertia_of(&parameters.hindfoot);
        let hindfoot = b.body(Body::new(
            "hindfoot",
            m,
            c,
            i,
            vec![
                (e.ankle, Point, g.ankle_in_hindfoot),
                (e.ankle_axis, UnitVector, local.ankle_axis_in_hindfoot),
                (e.mtp, Point, g.mtp_in_hindfoot),
                (e.mtp_axis, UnitVector, g.mtp_axis_in_hindfoot),
                (e.hindfoot_vector, UnitVector, local.hindfoot_vector),
            ],
            e.ankle,
            [Element::Segment { from: e.ankle, to: e.mtp }, Element::Vector(e.ankle_axis), Element::Vector(e.hindfoot_vector)],
        )?);
        let (m, c, i) = inertia_of(&parameters.toes);
        let toes = b.body(Body::new(
            "toes",
            m,
            c,
            i,
            vec![(e.mtp, Point, Vec3::zeros()), (e.mtp_axis, UnitVector, local.mtp_axis_in_toes), (e.toe_point, Point, local.toe_point), (e.toes_vector, UnitVector, local.toes_vector)],
            e.mtp,
            [Element::Segment { from: e.mtp, to: e.toe_point }, Element::Vector(e.mtp_axis), Element::Vector(e.toes_vector)],
        )?);
        if !(parameters.toes.mass > 0.0) {
            return Err(DynamicsError::new(format!("toes mass = {} must be > 0: the toes are the free body", parameters.toes.mass)));
        }
        let spring = TorsionalSpringDamper {
            axis: e.mtp_axis,
            parent: e.hindfoot_vector,
            child: e.toes_vector,
            joint: parameters.mtp,
        };
        parameters.mtp.validate("mtp")?;
        let system = b.build()?;
        let toes_spheres: Vec<_> = contact.spheres.iter().filter(|s| s.segment == Segment::Toes).cloned().collect();
        let toes_contact = if toes_spheres.is_empty() {
            None
        } else {
            Some(ContactModel::new(toes_spheres, contact.normal_law, contact.friction_law, contact.floor, contact.cop_force_threshold).map_err(|e| DynamicsError::new(e.to_string()))?)
        };
        if parameters.formulation == Formulation::Natural && contact.friction_law.is_stateful() {
            return Err(DynamicsError::new(
                "the elastic-anchor friction law (stateful) needs the minimal formulation (dynamics.formulation = minimal); the natural coordinates take the stateless laws",
            ));
        }
        let toes_equation = ToesEquation::new(&parameters, -contact.floor.normal() * parameters.gravity, system.bodies[toes].length());
        Ok(FootModel { parameters, contact, system, entities: e, spring, toes_contact, toes_equation, local, shank, hindfoot, toes })
    }

    /// The driven hindfoot for the drive sample, as the minimal coordinate's equation needs it.
    pub fn driven_hindfoot(&self, s: &DriveSample) -> DrivenHindfoot {
        let shank = self.shank_motion(s);
        let hindfoot = self.hindfoot_motion(s, &shank);
        self.toes_equation.driven_hindfoot(&shank, &hindfoot, hindfoot.point(&self.parameters.geometry.mtp_in_hindfoot))
    }

    fn shank_motion(&self, s: &DriveSample) -> RigidMotion {
        RigidMotion {
            point: s.knee_position,
            point_local: self.parameters.geometry.knee_in_shank,
            rotation: s.shank_orientation.to_rotation_matrix().into_inner(),
            velocity: s.knee_velocity,
            acceleration: s.knee_acceleration,
            omega: s.shank_angular_velocity,
            alpha: s.shank_angular_acceleration,
        }
    }

    fn hindfoot_motion(&self, s: &DriveSample, shank: &RigidMotion) -> RigidMotion {
        let g = &self.parameters.geometry;
        let axis = shank.rotation * g.ankle_axis_in_shank;
        let ankle = Rotation3::from_axis_angle(&Unit::new_unchecked(g.ankle_axis_in_shank), s.ankle_angle);
        let rotation = shank.rotation * ankle.matrix() * g.hindfoot_in_shank.to_rotation_matrix().matrix();
        let (point, velocity, acceleration) = shank.point(&g.ankle_in_shank);
        RigidMotion {
            point,
            point_local: g.ankle_in_hindfoot,
            rotation,
            velocity,
            acceleration,
            omega: shank.omega + axis * s.ankle_speed,
            alpha: shank.alpha + axis * s.ankle_acceleration + shank.omega.cross(&axis) * s.ankle_speed,
        }
    }

    /// Writes the driven entities (shank and hindfoot) for the drive sample.
    pub fn prescribe(&self, s: &DriveSample, q: &mut DVector<f64>, qd: &mut DVector<f64>, qdd: &mut DVector<f64>) {
        let (g, e, l) = (&self.parameters.geometry, &self.entities, &self.local);
        let shank = self.shank_motion(s);
        let hindfoot = self.hindfoot_motion(s, &shank);
        let mut put = |entity: Entity, (x, v, a): (Vec3, Vec3, Vec3)| {
            entity.set(q, &x);
            entity.set(qd, &v);
            entity.set(qdd, &a);
        };
        put(e.knee, shank.point(&g.knee_in_shank));
        put(e.ankle, shank.point(&g.ankle_in_shank));
        put(e.ankle_axis, shank.vector(&g.ankle_axis_in_shank));
        put(e.shank_vector, shank.vector(&l.shank_vector));
        put(e.mtp, hindfoot.point(&g.mtp_in_hindfoot));
        put(e.mtp_axis, hindfoot.vector(&g.mtp_axis_in_hindfoot));
        put(e.hindfoot_vector, hindfoot.vector(&l.hindfoot_vector));
    }

    /// A consistent state at `time`: driven entities from the sample, the toes at MTP angle
    /// `mtp_angle` turning at `mtp_speed` relative to the hindfoot (accelerations and
    /// multipliers for [`Integrator::initialize`] to set).
    pub fn initial_state(&self, time: f64, s: &DriveSample, mtp_angle: f64, mtp_speed: f64) -> State {
        self.natural_state(time, s, mtp_angle, mtp_speed, 0.0)
    }

    /// The natural coordinates, velocities and accelerations of the chain at the drive sample
    /// and the MTP angle, speed and acceleration (multipliers zero).
    pub fn natural_state(&self, time: f64, s: &DriveSample, mtp_angle: f64, mtp_speed: f64, mtp_acceleration: f64) -> State {
        let n = self.system.coordinate_count();
        let (mut q, mut qd, mut qdd) = (DVector::zeros(n), DVector::zeros(n), DVector::zeros(n));
        self.prescribe(s, &mut q, &mut qd, &mut qdd);
        let g = &self.parameters.geometry;
        let shank = self.shank_motion(s);
        let hindfoot = self.hindfoot_motion(s, &shank);
        let axis = hindfoot.rotation * g.mtp_axis_in_hindfoot;
        let mtp = Rotation3::from_axis_angle(&Unit::new_unchecked(g.mtp_axis_in_hindfoot), mtp_angle);
        let (point, velocity, acceleration) = hindfoot.point(&g.mtp_in_hindfoot);
        let toes = RigidMotion {
            point,
            point_local: Vec3::zeros(),
            rotation: hindfoot.rotation * mtp.matrix() * g.toes_in_hindfoot.to_rotation_matrix().matrix(),
            velocity,
            acceleration,
            omega: hindfoot.omega + axis * mtp_speed,
            alpha: hindfoot.alpha + hindfoot.omega.cross(&axis) * mtp_speed + axis * mtp_acceleration,
        };
        let e = &self.entities;
        for (entity, (x, v, a)) in [(e.toe_point, toes.point(&self.local.toe_point)), (e.toes_vector, toes.vector(&self.local.toes_vector))] {
            entity.set(&mut q, &x);
            entity.set(&mut qd, &v);
            entity.set(&mut qdd, &a);
        }
        State { time, q, qd, qdd, multipliers: DVector::zeros(self.system.constraints.len()) }
    }

    /// Hindfoot and toes frames (pose and twist) from the coordinates.
    pub fn foot_kinematics(&self, q: &DVector<f64>, qd: &DVector<f64>) -> FootKinematics {
        FootKinematics {
            hindfoot: self.system.bodies[self.hindfoot].kinematics(q, qd),
            toes: self.system.bodies[self.toes].kinematics(q, qd),
        }
    }

    pub fn shank_kinematics(&self, q: &DVector<f64>, qd: &DVector<f64>) -> SegmentKinematics {
        self.system.bodies[self.shank].kinematics(q, qd)
    }

    /// The generalised forces on the free coordinates only (toes contact and MTP spring); the
    /// entries of the prescribed coordinates are incomplete.
    pub fn add_free_forces(&self, q: &DVector<f64>, qd: &DVector<f64>, out: &mut DVector<f64>, result: &mut ContactResult) {
        if let Some(contact) = &self.toes_contact {
            let toes = &self.system.bodies[self.toes];
            let kinematics = FootKinematics { hindfoot: SegmentKinematics::at_rest(Vec3::zeros()), toes: toes.kinematics(q, qd) };
            add_contact_forces(contact, [&self.system.bodies[self.hindfoot], toes], &kinematics, out, result);
        }
        self.spring.add_forces(q, qd, out);
    }

    /// Adds the contact forces (each sphere's force at its contact point) and the MTP spring–
    /// damper as generalised forces; the contact result is left in `result`.
    pub fn add_applied_forces(&self, q: &DVector<f64>, qd: &DVector<f64>, out: &mut DVector<f64>, result: &mut ContactResult) {
        let kinematics = self.foot_kinematics(q, qd);
        add_contact_forces(&self.contact, [&self.system.bodies[self.hindfoot], &self.system.bodies[self.toes]], &kinematics, out, result);
        self.spring.add_forces(q, qd, out);
    }
}

/// Adds each sphere's contact force, applied at its contact point P, as generalised forces of
/// the body carrying the sphere (`bodies`: hindfoot, toes): Cᵀ(c_P) f with c_P the body
/// coordinates of P. Evaluates the contact model into `result` for the given kinematics.
pub fn add_contact_forces(contact: &ContactModel, bodies: [&Body; 2], kinematics: &FootKinematics, out: &mut DVector<f64>, result: &mut ContactResult) {
    contact.evaluate_into(kinematics, result);
    let rotations = [kinematics.hindfoot.orientation.to_rotation_matrix(), kinematics.toes.orientation.to_rotation_matrix()];
    for (sphere, r) in contact.spheres.iter().zip(result.sphere_results()) {
        if r.force == Vec3::zeros() {
            continue;
        }
        let k = match sphere.segment {
            Segment::Hindfoot => 0,
            Segment::Toes => 1,
        };
        let segment = kinematics.segment(sphere.segment);
        let local = rotations[k].inverse() * (r.contact.point - segment.position);
        bodies[k].weights(&local).add_force(out, &r.force);
    }
}

/// Totals of the energy dissipated since the start, J.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Dissipation {
    pub contact: f64,
    pub friction: f64,
    pub mtp: f64,
}

/// Dissipated powers (W) at a state: contact damping Σ (f_n − f_elastic) δ̇ over the spheres
/// in contact, friction −Σ f_t·v_t, MTP damper c θ̇².
fn dissipated_powers(model: &FootModel, result: &ContactResult, mtp_speed: f64) -> [f64; 3] {
    let mut contact = 0.0;
    let mut friction = 0.0;
    for (sphere, r) in model.contact.spheres.iter().zip(result.sphere_results()) {
        if r.contact.penetration > 0.0 {
            let elastic = model.contact.normal_law.normal_force(r.contact.penetration, 0.0, sphere.radius);
            contact += (r.normal_force - elastic) * r.contact.penetration_rate;
            friction -= r.friction.force.dot(&r.contact.slip_velocity);
        }
    }
    [contact, friction, model.parameters.mtp.dissipated_power(mtp_speed)]
}

/// What the model gives at the current state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootOutputs {
    pub contact: ContactResult,
    pub shank: SegmentKinematics,
    pub hindfoot: SegmentKinematics,
    pub toes: SegmentKinematics,
    /// rad, rad/s (positive: toes dorsiflexion about the MTP axis).
    pub mtp_angle: f64,
    pub mtp_speed: f64,
    /// Spring–damper moment on the toes about the MTP axis, N·m.
    pub mtp_moment: f64,
    /// Load the chain exerts on what drives it, at the knee point (ground axes): the force and
    /// the moment about the knee point that the host applies, as reaction, to its own segment
    /// at the knee (equal and opposite to what the driver applies to the modelled shank).
    pub knee_force: Vec3,
    pub knee_moment: Vec3,
    /// Position-level constraint residual, m.
    pub constraint_residual: f64,
    /// Kinetic energy of the three bodies, J.
    pub kinetic_energy: f64,
    /// MTP spring energy, J.
    pub spring_energy: f64,
    /// Elastic energy stored in the contacts, J.
    pub contact_energy: f64,
    pub dissipated: Dissipation,
}

/// The integrated state in the model's formulation.
#[derive(Debug, Clone, PartialEq)]
pub enum Coordinates {
    Natural(State),
    Minimal(MtpState),
}

impl Coordinates {
    pub fn time(&self) -> f64 {
        match self {
            Coordinates::Natural(s) => s.time,
            Coordinates::Minimal(s) => s.time,
        }
    }
}

impl FootOutputs {
    /// Every value finite (the contact result's not included).
    pub fn is_finite(&self) -> bool {
        let v = |x: &Vec3| x.iter().all(|c| c.is_finite());
        let k = |s: &SegmentKinematics| v(&s.position) && v(&s.velocity) && v(&s.angular_velocity) && s.orientation.coords.iter().all(|c| c.is_finite());
        let d = &self.dissipated;
        let scalars = [self.mtp_angle, self.mtp_speed, self.mtp_moment, self.constraint_residual, self.kinetic_energy, self.spring_energy, self.contact_energy, d.contact, d.friction, d.mtp];
        k(&self.shank) && k(&self.hindfoot) && k(&self.toes) && v(&self.knee_force) && v(&self.knee_moment) && scalars.iter().all(|x| x.is_finite())
    }
}

/// A state the FMU can save and restore: the integrated state, the step size and the energy
/// totals (with the powers of the last accepted step, for the trapezoidal sums).
#[derive(Debug, Clone, PartialEq)]
pub struct DynamicsSnapshot {
    pub coordinates: Coordinates,
    /// The stateful friction law's anchors (minimal formulation), and those the current contact
    /// was evaluated from (the law moves a sliding anchor at each evaluation).
    pub anchors: ContactState,
    pub contact_anchors: ContactState,
    pub step: f64,
    pub dissipation: Dissipation,
    pub powers: [f64; 3],
}

/// First value of a snapshot's flat values: the formulation.
const NATURAL_TAG: f64 = 1.0;
const MINIMAL_TAG: f64 = 2.0;
/// Tag, step, dissipation, powers, time.
const HEADER: usize = 9;
const SAMPLE_VALUES: usize = 22;
/// The contact-set bits, then per sphere slot the anchor point, attached, sliding.
const ANCHOR_VALUES: usize = 1 + 5 * MAX_SPHERES;

fn sample_values(s: &DriveSample) -> impl Iterator<Item = f64> {
    let o = s.shank_orientation.quaternion();
    [s.knee_position, s.knee_velocity, s.knee_acceleration]
        .into_iter()
        .flat_map(|v| [v.x, v.y, v.z])
        .chain([o.w, o.i, o.j, o.k])
        .chain([s.shank_angular_velocity, s.shank_angular_acceleration].into_iter().flat_map(|v| [v.x, v.y, v.z]))
        .chain([s.ankle_angle, s.ankle_speed, s.ankle_acceleration])
}

fn sample_from_values(v: &[f64]) -> DriveSample {
    let vector = |k: usize| Vec3::new(v[k], v[k + 1], v[k + 2]);
    DriveSample {
        knee_position: vector(0),
        knee_velocity: vector(3),
        knee_acceleration: vector(6),
        // As saved (already unit): renormalising could change the last bit.
        shank_orientation: Quaternion::new_unchecked(nalgebra::Quaternion::new(v[9], v[10], v[11], v[12])),
        shank_angular_velocity: vector(13),
        shank_angular_acceleration: vector(16),
        ankle_angle: v[19],
        ankle_speed: v[20],
        ankle_acceleration: v[21],
    }
}

/// Inverse of the anchor block of [`DynamicsSnapshot::to_values`].
fn anchors_from_values(a: &[f64]) -> Result<ContactState, DynamicsError> {
    let flag = |x: f64| match x {
        0.0 => Ok(false),
        1.0 => Ok(true),
        other => Err(DynamicsError::new(format!("dynamics state: anchor flag {other} is not 0 or 1"))),
    };
    if !(a[0] >= 0.0 && a[0] <= f64::from(u32::MAX) && a[0].fract() == 0.0) {
        return Err(DynamicsError::new(format!("dynamics state: contact set {} is not a 32-bit mask", a[0])));
    }
    let mut state = ContactState { in_contact: a[0] as u32, ..ContactState::default() };
    for (k, anchor) in state.anchors.iter_mut().enumerate() {
        let x = &a[1 + 5 * k..6 + 5 * k];
        *anchor = Anchor { point: [x[0], x[1], x[2]], attached: flag(x[3])?, sliding: flag(x[4])? };
    }
    Ok(state)
}

impl DynamicsSnapshot {
    /// Flat values for serialisation: formulation tag, step, dissipation, powers, time, then
    /// q, q̇, q̈, λ (natural) or θ, θ̇, θ̈, the Newton tangent's stiffness and the drive sample
    /// (minimal).
    pub fn to_values(&self) -> Vec<f64> {
        let tag = match self.coordinates {
            Coordinates::Natural(_) => NATURAL_TAG,
            Coordinates::Minimal(_) => MINIMAL_TAG,
        };
        let mut v = vec![tag, self.step, self.dissipation.contact, self.dissipation.friction, self.dissipation.mtp];
        v.extend_from_slice(&self.powers);
        v.push(self.coordinates.time());
        match &self.coordinates {
            Coordinates::Natural(s) => {
                for x in [&s.q, &s.qd, &s.qdd, &s.multipliers] {
                    v.extend(x.iter());
                }
            }
            Coordinates::Minimal(s) => {
                v.extend([s.angle, s.speed, s.acceleration, s.stiffness]);
                v.extend(sample_values(&s.sample));
                for anchors in [&self.anchors, &self.contact_anchors] {
                    v.push(f64::from(anchors.in_contact));
                    for a in &anchors.anchors {
                        v.extend(a.point);
                        v.extend([f64::from(u8::from(a.attached)), f64::from(u8::from(a.sliding))]);
                    }
                }
            }
        }
        v
    }

    /// Inverse of [`DynamicsSnapshot::to_values`] for a model with `n` natural coordinates and
    /// `m` constraints.
    pub fn from_values(values: &[f64], n: usize, m: usize) -> Result<Self, DynamicsError> {
        let tag = values.first().copied().unwrap_or(f64::NAN);
        let expected = HEADER + if tag == NATURAL_TAG { 3 * n + m } else { 4 + SAMPLE_VALUES + 2 * ANCHOR_VALUES };
        if !(tag == NATURAL_TAG || tag == MINIMAL_TAG) {
            return Err(DynamicsError::new(format!("dynamics state: unknown formulation tag {tag}")));
        }
        if values.len() != expected {
            return Err(DynamicsError::new(format!("dynamics state has {} values, this model needs {expected}", values.len())));
        }
        let time = values[8];
        let (mut anchors, mut contact_anchors) = (ContactState::default(), ContactState::default());
        let coordinates = if tag == NATURAL_TAG {
            let part = |k: usize, len: usize| DVector::from_column_slice(&values[HEADER + k..HEADER + k + len]);
            Coordinates::Natural(State { time, q: part(0, n), qd: part(n, n), qdd: part(2 * n, n), multipliers: part(3 * n, m) })
        } else {
            let v = &values[HEADER..];
            let a = &v[4 + SAMPLE_VALUES..];
            anchors = anchors_from_values(&a[..ANCHOR_VALUES])?;
            contact_anchors = anchors_from_values(&a[ANCHOR_VALUES..])?;
            Coordinates::Minimal(MtpState { time, angle: v[0], speed: v[1], acceleration: v[2], stiffness: v[3], sample: sample_from_values(&v[4..]) })
        };
        Ok(DynamicsSnapshot {
            coordinates,
            anchors,
            contact_anchors,
            step: values[1],
            dissipation: Dissipation { contact: values[2], friction: values[3], mtp: values[4] },
            powers: [values[5], values[6], values[7]],
        })
    }
}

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
            let acceleration = minimal_coordinate::acceleration(model, &frame, angle, speed, anchors);
            (Coordinates::Minimal(MtpState { time, angle, speed, acceleration, sample, stiffness }), Some(frame))
        }
    })
}

/// Evaluates all spheres at the coordinates (minimal: with its driven bodies `frame`; a stateful
/// friction law advances `anchors`) into `result`; returns the MTP speed.
fn evaluate_contact(model: &FootModel, coordinates: &Coordinates, frame: Option<&DrivenHindfoot>, anchors: &mut ContactState, result: &mut ContactResult) -> f64 {
    match (coordinates, frame) {
        (Coordinates::Minimal(s), Some(frame)) => {
            minimal_coordinate::evaluate_contact(model, frame, s, anchors, result);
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
            Coordinates::Minimal(s) => return minimal_coordinate::outputs(model, s, self.frame.as_ref().expect("kept with the state"), &self.anchors, &self.contact, self.dissipation),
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
                (angle, speed, minimal_coordinate::acceleration(model, &model.driven_hindfoot(&drive.sample(time)), angle, speed, &self.anchors))
            }
        };
        let powers = dissipated_powers(model, &self.contact, speed);
        let sample = drive.sample(time + tau);
        let frame = model.driven_hindfoot(&sample);
        let (angle, speed) = (angle + tau * speed + 0.5 * tau * tau * acceleration, speed + tau * acceleration);
        let mut anchors = self.anchors;
        anchors.advance_floor(&model.contact.floor, tau);
        let state = MtpState { time: time + tau, angle, speed, acceleration: minimal_coordinate::acceleration(model, &frame, angle, speed, &anchors), sample, stiffness: 0.0 };
        let mut contact = ContactResult::default();
        minimal_coordinate::evaluate_contact(model, &frame, &state, &mut anchors.clone(), &mut contact);
        let d = &self.dissipation;
        let dissipation = Dissipation { contact: d.contact + tau * powers[0], friction: d.friction + tau * powers[1], mtp: d.mtp + tau * powers[2] };
        minimal_coordinate::outputs(model, &state, &frame, &anchors, &contact, dissipation)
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

    pub fn snapshot(&self) -> DynamicsSnapshot {
        DynamicsSnapshot { coordinates: self.coordinates.clone(), anchors: self.anchors, contact_anchors: self.contact_anchors, step: self.integrator.step, dissipation: self.dissipation, powers: self.powers }
    }

    pub fn restore(&mut self, snapshot: &DynamicsSnapshot) -> Result<(), DynamicsError> {
        match (&snapshot.coordinates, self.model.parameters.formulation) {
            (Coordinates::Natural(s), Formulation::Natural) => {
                let (n, m) = (self.model.system.coordinate_count(), self.model.system.constraints.len());
                if s.q.len() != n || s.qd.len() != n || s.qdd.len() != n || s.multipliers.len() != m {
                    return Err(DynamicsError::new("dynamics state does not fit this model (coordinate or constraint count)"));
                }
                if !s.q.iter().chain(s.qd.iter()).all(|x| x.is_finite()) {
                    return Err(DynamicsError::new("dynamics state holds a non-finite coordinate"));
                }
            }
            (Coordinates::Minimal(s), Formulation::Minimal) => {
                if !([s.angle, s.speed, s.acceleration].iter().all(|x| x.is_finite()) && s.sample.is_finite() && s.stiffness.is_finite()) {
                    return Err(DynamicsError::new("dynamics state holds a non-finite MTP angle, speed, acceleration or drive value"));
                }
                let norm = s.sample.shank_orientation.quaternion().norm();
                if (norm - 1.0).abs() > 1e-9 {
                    return Err(DynamicsError::new(format!("dynamics state: the shank orientation has norm {norm}, not 1")));
                }
            }
            (_, formulation) => return Err(DynamicsError::new(format!("dynamics state is of the other formulation than this model's ({formulation:?})"))),
        }
        if !(snapshot.step > 0.0) || !snapshot.coordinates.time().is_finite() {
            return Err(DynamicsError::new("dynamics state holds a non-finite time or a step <= 0"));
        }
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
