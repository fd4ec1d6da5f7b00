//! The chain's parameters turned into a multibody system (natural coordinates, the MTP spring,
//! the toes' equation in the minimal coordinate), the contact forces as generalised forces, and
//! what the model gives at a state (outputs, dissipation).

use nalgebra::{DVector, Rotation3, Unit};
use serde::{Deserialize, Serialize};

use super::body::Body;
use super::drive::DriveSample;
use super::integrator::State;
use super::minimal_coordinate::{DrivenHindfoot, MtpState, ToesEquation};
use super::natural_coordinates::{Element, Entity, EntityKind};
use super::system::{MultibodySystem, SystemBuilder};
use super::torsional_spring::TorsionalSpringDamper;
use super::DynamicsError;
use crate::contact::{ContactModel, ContactResult, FootKinematics, Segment, SegmentKinematics, Vec3};

use super::chain::*;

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
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Dissipation {
    pub contact: f64,
    pub friction: f64,
    pub mtp: f64,
}

/// Dissipated powers (W) at a state: contact damping Σ (f_n − f_elastic) δ̇ over the spheres
/// in contact, friction −Σ f_t·v_t, MTP damper c θ̇².
pub(super) fn dissipated_powers(model: &FootModel, result: &ContactResult, mtp_speed: f64) -> [f64; 3] {
    let (contact, friction) = result.dissipated_powers(&model.contact);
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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

