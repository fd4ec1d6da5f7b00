//! A multibody system in natural coordinates: entities, bodies, constraints, and which
//! entities are prescribed.
//!
//! Driving constraints (knee point, shank orientation, ankle angle) are of the form
//! "entity = known function of time": all of them are linear in the coordinates once the
//! inputs are known, so the system eliminates them instead of carrying them as equations with
//! multipliers. A prescribed entity's coordinates, velocities and accelerations are set from
//! the inputs and their derivatives ([`Forcing::prescribe`]); the integrator solves only for
//! the free coordinates, under the constraints that involve at least one free entity. The
//! reaction of a driver is then recovered from the equations of the prescribed coordinates
//! (see [`MultibodySystem::driving_wrench`]).
use nalgebra::{DMatrix, DVector};

use super::body::Body;
use super::constraint::DotConstraint;
use super::natural_coordinates::{Entity, EntityKind};
use super::DynamicsError;
use crate::contact::Vec3;

/// Applied loads and prescribed motion, supplied by the model using the system.
pub trait Forcing {
    /// Writes the prescribed entities' coordinates, velocities and accelerations at time `t`.
    fn prescribe(&mut self, t: f64, q: &mut DVector<f64>, qd: &mut DVector<f64>, qdd: &mut DVector<f64>);
    /// Adds the applied generalised forces at (t, q, q̇), gravity excluded (the system's). The
    /// integrator reads only the free coordinates' entries.
    fn forces(&mut self, t: f64, q: &DVector<f64>, qd: &DVector<f64>, out: &mut DVector<f64>);
}

#[derive(Debug, Clone, Default)]
pub struct SystemBuilder {
    kinds: Vec<EntityKind>,
    names: Vec<String>,
    prescribed: Vec<bool>,
    bodies: Vec<Body>,
    gravity: Vec3,
}

impl SystemBuilder {
    pub fn new(gravity: Vec3) -> Self {
        SystemBuilder { gravity, ..Default::default() }
    }

    fn add(&mut self, name: &str, kind: EntityKind) -> Entity {
        self.kinds.push(kind);
        self.names.push(name.into());
        self.prescribed.push(false);
        Entity(self.kinds.len() - 1)
    }

    pub fn point(&mut self, name: &str) -> Entity {
        self.add(name, EntityKind::Point)
    }

    pub fn unit_vector(&mut self, name: &str) -> Entity {
        self.add(name, EntityKind::UnitVector)
    }

    pub fn kind(&self, e: Entity) -> EntityKind {
        self.kinds[e.0]
    }

    /// Marks an entity as driven: its motion comes from [`Forcing::prescribe`].
    pub fn prescribe(&mut self, e: Entity) {
        self.prescribed[e.0] = true;
    }

    pub fn body(&mut self, body: Body) -> usize {
        self.bodies.push(body);
        self.bodies.len() - 1
    }

    pub fn build(self) -> Result<MultibodySystem, DynamicsError> {
        let n = 3 * self.kinds.len();
        let mut mass = DMatrix::zeros(n, n);
        let mut gravity_force = DVector::zeros(n);
        let mut constraints: Vec<DotConstraint> = Vec::new();
        for body in &self.bodies {
            for &(e, kind, _) in &body.entities {
                if self.kinds.get(e.0) != Some(&kind) {
                    return Err(DynamicsError::new(format!("body {}: entity {} is not a {kind:?} of the system", body.name, e.0)));
                }
            }
            for (a, b, m) in body.mass_terms() {
                for k in 0..3 {
                    mass[(a.offset() + k, b.offset() + k)] += m;
                }
            }
            body.weights(&body.com).add_force(&mut gravity_force, &(self.gravity * body.mass));
            for c in body.rigid_constraints() {
                // A vector shared by two bodies (a joint axis) would get its unit length twice.
                if !constraints.iter().any(|x| x.same_elements(&c)) {
                    constraints.push(c);
                }
            }
        }
        let free_entity = |e: Entity| !self.prescribed[e.0];
        constraints.retain(|c| (0..self.kinds.len()).any(|i| free_entity(Entity(i)) && c.involves(Entity(i))));
        let free: Vec<usize> = (0..n).filter(|&i| !self.prescribed[i / 3]).collect();
        let prescribed: Vec<usize> = (0..n).filter(|&i| self.prescribed[i / 3]).collect();
        let free_mass = DMatrix::from_fn(free.len(), free.len(), |i, j| mass[(free[i], free[j])]);
        let coupling_mass = DMatrix::from_fn(free.len(), prescribed.len(), |i, j| mass[(free[i], prescribed[j])]);
        if !free.is_empty() && free_mass.clone().cholesky().is_none() {
            return Err(DynamicsError::new("the mass matrix of the free coordinates is not positive definite (a free entity carries no mass)"));
        }
        let scales = self
            .kinds
            .iter()
            .enumerate()
            .flat_map(|(i, k)| {
                // Error scale of a unit vector's coordinates: the length of the body it moves.
                let length = match k {
                    EntityKind::Point => 1.0,
                    EntityKind::UnitVector => self
                        .bodies
                        .iter()
                        .filter(|b| b.entities.iter().any(|x| x.0 == Entity(i)))
                        .map(|b| b.length())
                        .fold(0.0, f64::max),
                };
                [length; 3]
            })
            .collect();
        Ok(MultibodySystem {
            kinds: self.kinds,
            names: self.names,
            bodies: self.bodies,
            constraints,
            mass,
            free_mass,
            coupling_mass,
            gravity_force,
            free,
            prescribed,
            scales,
        })
    }
}

#[derive(Debug, Clone)]
pub struct MultibodySystem {
    kinds: Vec<EntityKind>,
    names: Vec<String>,
    pub bodies: Vec<Body>,
    /// The constraints that involve a free entity.
    pub constraints: Vec<DotConstraint>,
    /// Constant mass matrix, all coordinates.
    pub mass: DMatrix<f64>,
    pub free_mass: DMatrix<f64>,
    /// M_fp: free rows, prescribed columns.
    pub coupling_mass: DMatrix<f64>,
    pub gravity_force: DVector<f64>,
    /// Coordinate indices of the free and prescribed entities.
    pub free: Vec<usize>,
    pub prescribed: Vec<usize>,
    /// Metres per unit of each coordinate (1 for points; the body length for unit vectors).
    pub scales: Vec<f64>,
}

impl MultibodySystem {
    pub fn coordinate_count(&self) -> usize {
        self.mass.nrows()
    }

    pub fn entity_name(&self, e: Entity) -> &str {
        &self.names[e.0]
    }

    pub fn entity_kind(&self, e: Entity) -> EntityKind {
        self.kinds[e.0]
    }

    /// Kinetic energy ½ q̇ᵀ M q̇ of all bodies.
    pub fn kinetic_energy(&self, qd: &DVector<f64>) -> f64 {
        0.5 * qd.dot(&(&self.mass * qd))
    }

    /// Kinetic energy of one body.
    pub fn body_kinetic_energy(&self, body: usize, qd: &DVector<f64>) -> f64 {
        let b = &self.bodies[body];
        b.mass_terms().iter().map(|&(e, f, m)| 0.5 * m * e.get(qd).dot(&f.get(qd))).sum()
    }

    /// Potential energy of gravity, −Q_gᵀ q (zero at the ground origin).
    pub fn gravity_energy(&self, q: &DVector<f64>) -> f64 {
        -self.gravity_force.dot(q)
    }

    /// Constraint residual norm in metres (each Φ scaled by its length, Euclidean norm).
    pub fn residual_norm(&self, q: &DVector<f64>) -> f64 {
        self.constraints.iter().map(|c| (c.residual(q) * c.scale).powi(2)).sum::<f64>().sqrt()
    }

    /// Velocity-level residual norm in m/s: Φ̇ = Φ_q q̇ scaled as the positions.
    pub fn velocity_residual_norm(&self, q: &DVector<f64>, qd: &DVector<f64>) -> f64 {
        let mut row = DVector::zeros(self.coordinate_count());
        self.constraints
            .iter()
            .map(|c| {
                row.fill(0.0);
                c.add_gradient(q, &mut row);
                (row.dot(qd) * c.scale).powi(2)
            })
            .sum::<f64>()
            .sqrt()
    }

    /// The wrench that the prescribed motion's drivers apply to the system, as a force and a
    /// moment about the ground origin: the rigid-motion resultant of M q̈ − Q (inertial minus
    /// applied generalised forces, all coordinates, Q including gravity).
    ///
    /// Under a virtual rigid displacement of the whole system (δp = δr + δθ × p for points,
    /// δu = δθ × u for vectors) every internal force does no work — rigid-body and joint
    /// constraints, the MTP spring, the ankle's driving torque — so only the drivers' wrench
    /// remains: F = Σ_points G_p, M_O = Σ_points p × G_p + Σ_vectors u × G_u, G = M q̈ − Q.
    pub fn driving_wrench(&self, q: &DVector<f64>, qdd: &DVector<f64>, applied: &DVector<f64>) -> (Vec3, Vec3) {
        let g = &self.mass * qdd - applied - &self.gravity_force;
        let (mut force, mut moment) = (Vec3::zeros(), Vec3::zeros());
        for (i, kind) in self.kinds.iter().enumerate() {
            let e = Entity(i);
            let (x, gi) = (e.get(q), e.get(&g));
            if *kind == EntityKind::Point {
                force += gi;
            }
            moment += x.cross(&gi);
        }
        (force, moment)
    }
}
