//! Natural (fully Cartesian) coordinates: every body is described by basic points and unit
//! vectors, three ground coordinates each, shared between bodies at joints (García de Jalón &
//! Bayo, "Kinematic and Dynamic Simulation of Multibody Systems", 1994).
//!
//! An [`Entity`] is one basic point or unit vector; its coordinates are `q[3i..3i + 3]`. An
//! [`Element`] is what the constraints and body frames are built from: a unit vector, or the
//! difference of two points (a body-fixed segment).

use nalgebra::DVector;

use crate::contact::Vec3;

/// A basic point or unit vector, by index into the coordinate vector (coordinates 3i..3i+3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Entity(pub usize);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    Point,
    UnitVector,
}

impl Entity {
    pub fn offset(self) -> usize {
        3 * self.0
    }

    pub fn get(self, q: &DVector<f64>) -> Vec3 {
        let i = self.offset();
        Vec3::new(q[i], q[i + 1], q[i + 2])
    }

    pub fn set(self, q: &mut DVector<f64>, value: &Vec3) {
        let i = self.offset();
        q[i] = value.x;
        q[i + 1] = value.y;
        q[i + 2] = value.z;
    }

    pub fn add(self, q: &mut DVector<f64>, value: &Vec3) {
        let i = self.offset();
        q[i] += value.x;
        q[i + 1] += value.y;
        q[i + 2] += value.z;
    }
}

/// A body-fixed direction in natural coordinates: a unit vector, or the segment between two
/// basic points (`to − from`). Linear in the coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Element {
    Vector(Entity),
    Segment { from: Entity, to: Entity },
}

impl Element {
    /// The element's value for coordinates (or velocities, or accelerations) `q`.
    pub fn value(&self, q: &DVector<f64>) -> Vec3 {
        match *self {
            Element::Vector(u) => u.get(q),
            Element::Segment { from, to } => to.get(q) - from.get(q),
        }
    }

    /// The entities and coefficients of the linear map: value = Σ coefficient · entity.
    pub fn terms(&self) -> ([(Entity, f64); 2], usize) {
        match *self {
            Element::Vector(u) => ([(u, 1.0), (u, 0.0)], 1),
            Element::Segment { from, to } => ([(to, 1.0), (from, -1.0)], 2),
        }
    }

    /// Adds `coefficient · g` to the generalised force of each entity of the element: the
    /// generalised force of a force `g` conjugate to this element.
    pub fn add_force(&self, out: &mut DVector<f64>, g: &Vec3, coefficient: f64) {
        let (terms, n) = self.terms();
        for &(entity, c) in &terms[..n] {
            entity.add(out, &(g * (c * coefficient)));
        }
    }

    pub fn is_unit_vector(&self) -> bool {
        matches!(self, Element::Vector(_))
    }
}

/// A ground point that moves with a body, as a linear combination of that body's entities:
/// x = Σ wᵢ qᵢ (the matrix C of the natural-coordinates literature, one weight per entity).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointWeights {
    pub terms: [(Entity, f64); 7],
    pub len: usize,
}

impl PointWeights {
    pub fn new() -> Self {
        PointWeights { terms: [(Entity(0), 0.0); 7], len: 0 }
    }

    pub fn push(&mut self, entity: Entity, weight: f64) {
        if let Some(t) = self.terms[..self.len].iter_mut().find(|t| t.0 == entity) {
            t.1 += weight;
        } else {
            self.terms[self.len] = (entity, weight);
            self.len += 1;
        }
    }

    pub fn iter(&self) -> impl Iterator<Item = &(Entity, f64)> {
        self.terms[..self.len].iter()
    }

    /// The point's position (or velocity, acceleration) for coordinates `q`.
    pub fn value(&self, q: &DVector<f64>) -> Vec3 {
        self.iter().fold(Vec3::zeros(), |acc, &(e, w)| acc + e.get(q) * w)
    }

    /// Adds the generalised force of a force `f` applied at the point: Cᵀ f.
    pub fn add_force(&self, out: &mut DVector<f64>, f: &Vec3) {
        for &(e, w) in self.iter() {
            e.add(out, &(f * w));
        }
    }
}

impl Default for PointWeights {
    fn default() -> Self {
        PointWeights::new()
    }
}
