//! A rigid body in natural coordinates: its basic points and unit vectors, the body-fixed frame
//! they span, its constant mass matrix and its rigid-body constraints.
//!
//! Frame: one basic point is the origin o and three elements (point differences or unit
//! vectors) e₁, e₂, e₃ form a (not necessarily orthonormal) basis B = [e₁ e₂ e₃]. Any
//! body-fixed point is x = o + B c, with c = A⁻¹ (x̄ − ō) constant (A: the basis in the body's
//! own Cartesian frame, ō: the origin there). x is linear in the coordinates, so
//! - the kinetic energy is exactly ½ q̇ᵀ M q̇ with a constant M (no velocity-dependent inertia
//!   terms, unlike Euler angles or quaternions);
//! - M = ∫ρ Cᵀ C dV = m w(ḡ) w(ḡ)ᵀ + W Z Wᵀ (per entity pair, times the 3×3 identity), where
//!   w(c) = w₀ + W c are the entity weights of the point with basis coordinates c, ḡ those of
//!   the centre of mass, and Z = A⁻¹ J A⁻ᵀ the second moment of the mass about the centre of
//!   mass in basis coordinates, J = ½ tr(I) 𝟙 − I from the inertia tensor I about the COM.
use nalgebra::{DMatrix, DVector, Matrix3, UnitQuaternion};

use super::constraint::DotConstraint;
use super::natural_coordinates::{Element, Entity, EntityKind, PointWeights};
use super::DynamicsError;
use crate::contact::{SegmentKinematics, Vec3};

#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    pub name: String,
    pub mass: f64,
    /// Centre of mass in the body frame.
    pub com: Vec3,
    /// Inertia tensor about the centre of mass, body axes.
    pub inertia: Matrix3<f64>,
    /// The body's entities and their values in the body frame (points: position; unit
    /// vectors: direction).
    pub entities: Vec<(Entity, EntityKind, Vec3)>,
    pub origin: Entity,
    pub basis: [Element; 3],
    origin_local: Vec3,
    basis_local: Matrix3<f64>,
    basis_local_inverse: Matrix3<f64>,
}

impl Body {
    /// `entities`: every basic point and unit vector of the body with its body-frame value;
    /// `origin` and `basis` must use only these, and the basis must span space.
    pub fn new(
        name: &str,
        mass: f64,
        com: Vec3,
        inertia: Matrix3<f64>,
        entities: Vec<(Entity, EntityKind, Vec3)>,
        origin: Entity,
        basis: [Element; 3],
    ) -> Result<Body, DynamicsError> {
        let err = |m: String| Err(DynamicsError::new(format!("body {name}: {m}")));
        if !(mass.is_finite() && mass >= 0.0) {
            return err(format!("mass = {mass} must be finite and >= 0"));
        }
        if !(com.iter().all(|v| v.is_finite()) && inertia.iter().all(|v| v.is_finite())) {
            return err("centre of mass and inertia must be finite".into());
        }
        // A physical inertia tensor: symmetric, positive semi-definite principal moments that
        // satisfy the triangle inequality.
        if (inertia - inertia.transpose()).abs().max() > 1e-12 * inertia.abs().max().max(1e-300) {
            return err("inertia tensor is not symmetric".into());
        }
        let principal = inertia.symmetric_eigenvalues();
        let (a, b, c) = (principal[0], principal[1], principal[2]);
        let slack = 1e-12 * (a.abs() + b.abs() + c.abs());
        if a < -slack || b < -slack || c < -slack || a + b < c - slack || b + c < a - slack || a + c < b - slack {
            return err(format!("inertia principal moments ({a}, {b}, {c}) are not those of a rigid body (>= 0, triangle inequality)"));
        }
        for (i, &(e, kind, v)) in entities.iter().enumerate() {
            if !v.iter().all(|x| x.is_finite()) {
                return err(format!("entity {} has a non-finite body-frame value", e.0));
            }
            if kind == EntityKind::UnitVector && (v.norm() - 1.0).abs() > 1e-9 {
                return err(format!("unit vector {} has length {} in the body frame", e.0, v.norm()));
            }
            if entities[..i].iter().any(|x| x.0 == e) {
                return err(format!("entity {} listed twice", e.0));
            }
        }
        let local = |e: Entity| entities.iter().find(|x| x.0 == e).map(|x| x.2);
        let Some(origin_local) = local(origin) else { return err("origin is not one of the body's entities".into()) };
        let mut basis_local = Matrix3::zeros();
        for (k, element) in basis.iter().enumerate() {
            let value = match *element {
                Element::Vector(u) => local(u),
                Element::Segment { from, to } => local(to).zip(local(from)).map(|(t, f)| t - f),
            };
            let Some(value) = value else { return err(format!("basis element {k} uses an entity not of the body")) };
            basis_local.set_column(k, &value);
        }
        let scale = basis_local.column_iter().map(|c| c.norm()).product::<f64>();
        if !(basis_local.determinant().abs() > 1e-6 * scale) {
            return err("the basis elements are (nearly) coplanar".into());
        }
        let basis_local_inverse = basis_local.try_inverse().expect("checked non-singular");
        Ok(Body { name: name.into(), mass, com, inertia, entities, origin, basis, origin_local, basis_local, basis_local_inverse })
    }

    pub fn local(&self, entity: Entity) -> Option<Vec3> {
        self.entities.iter().find(|x| x.0 == entity).map(|x| x.2)
    }

    /// The body-frame value of an element built from the body's entities.
    pub fn local_element(&self, element: &Element) -> Option<Vec3> {
        match *element {
            Element::Vector(u) => self.local(u),
            Element::Segment { from, to } => Some(self.local(to)? - self.local(from)?),
        }
    }

    fn weights_of_basis_coordinates(&self, c: &Vec3) -> PointWeights {
        let mut w = PointWeights::new();
        w.push(self.origin, 1.0);
        for (element, ck) in self.basis.iter().zip(c.iter()) {
            let (terms, n) = element.terms();
            for &(e, coefficient) in &terms[..n] {
                w.push(e, coefficient * ck);
            }
        }
        w
    }

    /// Weights of the body-fixed point with body-frame position `x`.
    pub fn weights(&self, x: &Vec3) -> PointWeights {
        self.weights_of_basis_coordinates(&(self.basis_local_inverse * (x - self.origin_local)))
    }

    /// Weights of the body-fixed point that is at ground position `x` for coordinates `q`.
    pub fn weights_at(&self, q: &DVector<f64>, x: &Vec3) -> PointWeights {
        let basis = self.basis_matrix(q);
        let inverse = basis.try_inverse().unwrap_or_else(Matrix3::zeros);
        self.weights_of_basis_coordinates(&(inverse * (x - self.origin.get(q))))
    }

    /// B(q) = [e₁ e₂ e₃] for coordinates (or velocities) `q`.
    pub fn basis_matrix(&self, q: &DVector<f64>) -> Matrix3<f64> {
        Matrix3::from_columns(&[self.basis[0].value(q), self.basis[1].value(q), self.basis[2].value(q)])
    }

    /// Body-to-ground rotation R = B A⁻¹ (orthonormal when the rigid-body constraints hold).
    pub fn rotation(&self, q: &DVector<f64>) -> Matrix3<f64> {
        self.basis_matrix(q) * self.basis_local_inverse
    }

    /// Pose and twist of the body frame: origin, orientation, origin velocity, angular velocity.
    pub fn kinematics(&self, q: &DVector<f64>, qd: &DVector<f64>) -> SegmentKinematics {
        let frame_origin = self.weights(&Vec3::zeros());
        let rotation = self.rotation(q);
        let rotation_rate = self.basis_matrix(qd) * self.basis_local_inverse;
        let w = rotation_rate * rotation.transpose();
        let angular_velocity = Vec3::new(w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)]) * 0.5;
        // R is orthonormal to the constraint tolerance: extract and renormalise the quaternion.
        let q_raw = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(rotation));
        let orientation = UnitQuaternion::new_normalize(q_raw.into_inner());
        SegmentKinematics { position: frame_origin.value(q), orientation, velocity: frame_origin.value(qd), angular_velocity }
    }

    /// The body's mass matrix as scalar entries per entity pair (the 3×3 blocks are these
    /// times the identity).
    pub fn mass_terms(&self) -> Vec<(Entity, Entity, f64)> {
        let mut entities: Vec<Entity> = vec![self.origin];
        for element in &self.basis {
            let (terms, n) = element.terms();
            for &(e, _) in &terms[..n] {
                if !entities.contains(&e) {
                    entities.push(e);
                }
            }
        }
        let index = |e: Entity| entities.iter().position(|&x| x == e).expect("listed");
        let n = entities.len();
        let mut w0: DVector<f64> = DVector::zeros(n);
        for &(e, w) in self.weights(&self.com).iter() {
            w0[index(e)] += w;
        }
        let mut w: DMatrix<f64> = DMatrix::zeros(n, 3);
        for (k, element) in self.basis.iter().enumerate() {
            let (terms, count) = element.terms();
            for &(e, c) in &terms[..count] {
                w[(index(e), k)] += c;
            }
        }
        let second_moment = Matrix3::identity() * (0.5 * self.inertia.trace()) - self.inertia;
        let z = self.basis_local_inverse * second_moment * self.basis_local_inverse.transpose();
        let z = DMatrix::from_iterator(3, 3, z.iter().copied());
        let m: DMatrix<f64> = &w0 * w0.transpose() * self.mass + &w * z * w.transpose();
        let mut out = Vec::with_capacity(n * n);
        for i in 0..n {
            for j in 0..n {
                out.push((entities[i], entities[j], m[(i, j)]));
            }
        }
        out
    }

    /// Characteristic length: the longest point-to-point basis segment (0.1 m without one).
    pub fn length(&self) -> f64 {
        let l = self
            .basis
            .iter()
            .filter(|e| !e.is_unit_vector())
            .filter_map(|e| self.local_element(e))
            .map(|v| v.norm())
            .fold(0.0, f64::max);
        if l > 0.0 {
            l
        } else {
            0.1
        }
    }

    /// Rigid-body constraints: every dot product among the basis elements keeps its body-frame
    /// value (6 equations), and every other entity keeps its three dot products with the
    /// basis (points as the segment from the origin): exactly the coordinates beyond the
    /// body's 6 degrees of freedom, no redundant equation.
    pub fn rigid_constraints(&self) -> Vec<DotConstraint> {
        let length = self.length();
        let mut out = Vec::new();
        let mut add = |a: Element, b: Element, la: Vec3, lb: Vec3| {
            out.push(DotConstraint::new(a, b, la.dot(&lb), length / (la.norm() * lb.norm())));
        };
        for i in 0..3 {
            for j in i..3 {
                add(self.basis[i], self.basis[j], self.basis_local.column(i).into_owned(), self.basis_local.column(j).into_owned());
            }
        }
        let in_basis = |e: Entity| {
            e == self.origin
                || self.basis.iter().any(|b| match *b {
                    Element::Vector(u) => u == e,
                    Element::Segment { from, to } => from == e || to == e,
                })
        };
        for &(e, kind, value) in &self.entities {
            if in_basis(e) {
                continue;
            }
            let (element, local) = match kind {
                EntityKind::UnitVector => (Element::Vector(e), value),
                EntityKind::Point => (Element::Segment { from: self.origin, to: e }, value - self.origin_local),
            };
            for k in 0..3 {
                add(element, self.basis[k], local, self.basis_local.column(k).into_owned());
            }
        }
        out
    }
}
