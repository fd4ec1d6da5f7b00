//! Torsional spring–damper of a revolute joint (the MTP joint), in natural coordinates.
//!
//! The joint angle is measured about the shared axis vector m from a unit vector r of the
//! parent (⊥ m) to a unit vector f of the child (⊥ m, equal to r at angle 0):
//! θ = atan2(m·(r × f), r·f), positive by the right-hand rule about m. The moment on the
//! child about m is τ = −k (θ − θ₀) − c θ̇ (and −τ on the parent). Its generalised forces
//! follow from the virtual work τ δθ, with s = m·(r × f), c = r·f:
//! δθ = (c δs − s δc)/(s² + c²), δs = (m × r)·δf + (f × m)·δr + (r × f)·δm, δc = f·δr + r·δf.
//! Stored energy ½ k (θ − θ₀)²; dissipated power c θ̇².
use nalgebra::DVector;

use super::natural_coordinates::Entity;
use super::DynamicsError;
use crate::contact::Vec3;

/// The MTP torsional spring–damper law, whatever the coordinates of its angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MtpJoint {
    /// N·m/rad.
    pub stiffness: f64,
    /// N·m·s/rad.
    pub damping: f64,
    /// Angle of zero spring moment, rad.
    pub neutral_angle: f64,
}

impl MtpJoint {
    pub fn validate(&self, prefix: &str) -> Result<(), DynamicsError> {
        for (name, v) in [("stiffness", self.stiffness), ("damping", self.damping)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(DynamicsError::new(format!("{prefix}.{name} = {v} must be finite and >= 0")));
            }
        }
        if !self.neutral_angle.is_finite() {
            return Err(DynamicsError::new(format!("{prefix}.neutral_angle = {} must be finite", self.neutral_angle)));
        }
        Ok(())
    }

    /// Moment on the child about the axis at angle θ and angular speed θ̇, N·m.
    pub fn moment(&self, angle: f64, speed: f64) -> f64 {
        -self.stiffness * (angle - self.neutral_angle) - self.damping * speed
    }

    /// Stored energy ½ k (θ − θ₀)², J.
    pub fn energy(&self, angle: f64) -> f64 {
        0.5 * self.stiffness * (angle - self.neutral_angle).powi(2)
    }

    /// Dissipated power c θ̇², W.
    pub fn dissipated_power(&self, speed: f64) -> f64 {
        self.damping * speed * speed
    }
}

/// The law acting on the angle between two unit vectors of natural coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorsionalSpringDamper {
    /// Joint axis (shared by parent and child).
    pub axis: Entity,
    /// Parent's reference vector ⊥ axis.
    pub parent: Entity,
    /// Child's vector ⊥ axis, equal to `parent` at angle 0.
    pub child: Entity,
    pub joint: MtpJoint,
}

/// ∂θ/∂(axis, parent, child) at q.
fn angle_gradient(m: &Vec3, r: &Vec3, f: &Vec3) -> (Vec3, Vec3, Vec3) {
    let (s, c) = (m.dot(&r.cross(f)), r.dot(f));
    let d = s * s + c * c;
    let ds = (m.cross(r), f.cross(m), r.cross(f)); // ∂s/∂f, ∂s/∂r, ∂s/∂m
    let (dc_r, dc_f) = (*f, *r);
    let grad_m = ds.2 * (c / d);
    let grad_r = (ds.1 * c - dc_r * s) / d;
    let grad_f = (ds.0 * c - dc_f * s) / d;
    (grad_m, grad_r, grad_f)
}

impl TorsionalSpringDamper {
    pub fn angle(&self, q: &DVector<f64>) -> f64 {
        let (m, r, f) = (self.axis.get(q), self.parent.get(q), self.child.get(q));
        m.dot(&r.cross(&f)).atan2(r.dot(&f))
    }

    pub fn angular_speed(&self, q: &DVector<f64>, qd: &DVector<f64>) -> f64 {
        let (gm, gr, gf) = angle_gradient(&self.axis.get(q), &self.parent.get(q), &self.child.get(q));
        gm.dot(&self.axis.get(qd)) + gr.dot(&self.parent.get(qd)) + gf.dot(&self.child.get(qd))
    }

    /// Moment on the child about the axis, N·m.
    pub fn moment(&self, q: &DVector<f64>, qd: &DVector<f64>) -> f64 {
        self.joint.moment(self.angle(q), self.angular_speed(q, qd))
    }

    /// Adds the generalised forces τ ∂θ/∂q.
    pub fn add_forces(&self, q: &DVector<f64>, qd: &DVector<f64>, out: &mut DVector<f64>) {
        let (m, r, f) = (self.axis.get(q), self.parent.get(q), self.child.get(q));
        let (gm, gr, gf) = angle_gradient(&m, &r, &f);
        let theta = m.dot(&r.cross(&f)).atan2(r.dot(&f));
        let rate = gm.dot(&self.axis.get(qd)) + gr.dot(&self.parent.get(qd)) + gf.dot(&self.child.get(qd));
        let tau = self.joint.moment(theta, rate);
        self.axis.add(out, &(gm * tau));
        self.parent.add(out, &(gr * tau));
        self.child.add(out, &(gf * tau));
    }

    pub fn energy(&self, q: &DVector<f64>) -> f64 {
        self.joint.energy(self.angle(q))
    }
}
