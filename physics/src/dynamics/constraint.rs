//! Constraints of natural coordinates: all are dot products of elements, Φ = a·b − c.
//!
//! With a, b linear in q this covers the rigid-body conditions (constant lengths, unit
//! vectors, constant angles). Revolute joints need no equation: the two bodies share the
//! joint's point and axis vector. The prescribed (driving) coordinates are not constrained
//! here but eliminated: see [`super::system`].
use nalgebra::DVector;

use super::natural_coordinates::Element;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DotConstraint {
    pub a: Element,
    pub b: Element,
    pub value: f64,
    /// Metres per unit of Φ, so that residuals of lengths and of angles add up in metres:
    /// body length / (|a| |b|).
    pub scale: f64,
}

impl DotConstraint {
    pub fn new(a: Element, b: Element, value: f64, scale: f64) -> Self {
        DotConstraint { a, b, value, scale }
    }

    /// Same pair of elements (in either order).
    pub fn same_elements(&self, other: &DotConstraint) -> bool {
        (self.a == other.a && self.b == other.b) || (self.a == other.b && self.b == other.a)
    }

    pub fn residual(&self, q: &DVector<f64>) -> f64 {
        self.a.value(q).dot(&self.b.value(q)) - self.value
    }

    /// Adds ∂Φ/∂q (full coordinates) to `row`.
    pub fn add_gradient(&self, q: &DVector<f64>, row: &mut DVector<f64>) {
        let (a, b) = (self.a.value(q), self.b.value(q));
        self.a.add_force(row, &b, 1.0);
        self.b.add_force(row, &a, 1.0);
    }

    /// Φ̈ − Φ_q q̈ = 2 ȧ·ḃ.
    pub fn velocity_product(&self, qd: &DVector<f64>) -> f64 {
        2.0 * self.a.value(qd).dot(&self.b.value(qd))
    }

    pub fn involves(&self, entity: super::natural_coordinates::Entity) -> bool {
        let uses = |e: &Element| match *e {
            Element::Vector(u) => u == entity,
            Element::Segment { from, to } => from == entity || to == entity,
        };
        uses(&self.a) || uses(&self.b)
    }
}
