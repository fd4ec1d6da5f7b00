//! Elastic-anchor friction (DESIGN §1.4, law 4): static friction without drift.
//!
//! Each sphere in contact is tied to an **anchor** point on the floor by a damped tangential
//! spring. With P the contact point, a the anchor, e = (P − a)_t the tangential stretch and v_t
//! the slip velocity (relative to the floor), the friction on the foot is
//!
//! ```text
//! f_trial = −k e − c v_t                                  (k: stiffness N/m, c: damping N·s/m)
//! sticking: |f_trial| ≤ μ_s f_n  →  f = f_trial,           the anchor stays where it is
//! sliding:  otherwise            →  f = μ_k f_n · f_trial/|f_trial|,
//!                                   a ← P_t + (f + c v_t)/k  (the spring and damper then give f)
//! ```
//!
//! Once sliding, the limit is the kinetic one: the sphere sticks again when |f_trial| falls to
//! μ_k f_n or below (the motion stopped or reversed). The anchor is set at the contact point at
//! contact onset (the law is **reset at onset**) and dropped when the sphere leaves the floor or
//! carries no normal force. On a moving floor (treadmill belt) the anchor travels with the belt.
//!
//! Why: every regularised law (§1.4, 1–3) needs slip to make friction, so under a steady
//! tangential load below the friction limit the contact creeps at the speed where F(v) balances
//! the load. Here a load below μ_s f_n is held by the spring at a fixed stretch e = f/k: the
//! displacement is bounded and does not grow with time.
//!
//! The law is rate-independent apart from the damper, so it is exact for any step size when the
//! kinematics are held; under moving kinematics the anchor follows the path sampled by the
//! evaluations (the engine's sub-steps). Energy: the spring stores ½ k |e|² (see
//! [`ElasticAnchor::stored_energy`]); sliding and the damper dissipate.
//!
//! Source: the idea of Simbody's `ExponentialSpringForce` (a friction spring whose zero point
//! slides when the elastic force exceeds μ f_n); the return-mapping form above is ours.
use serde::{Deserialize, Serialize};

use super::{FrictionForce, ParameterError, Vec3};

/// The elastic-anchor law's coefficients.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElasticAnchor {
    /// μ_s: the spring holds while |f| ≤ μ_s f_n.
    pub static_coefficient: f64,
    /// μ_k ≤ μ_s: friction while sliding is μ_k f_n.
    pub kinetic_coefficient: f64,
    /// k, N/m: tangential spring stiffness per sphere.
    pub stiffness: f64,
    /// c, N·s/m: tangential damping per sphere.
    pub damping: f64,
}

/// One sphere's anchor: where it sits on the floor (ground coordinates) and whether the sphere
/// is sliding. `attached = false`: no anchor (off the floor); the next contact sets one.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Anchor {
    pub point: [f64; 3],
    pub attached: bool,
    pub sliding: bool,
}

impl Anchor {
    pub fn point(&self) -> Vec3 {
        Vec3::from(self.point)
    }
}

impl ElasticAnchor {
    /// Checks the coefficients; the error names the FMU parameter.
    pub fn validate(&self) -> Result<(), ParameterError> {
        let finite_non_negative = |name: &str, x: f64| {
            if x.is_finite() && x >= 0.0 {
                Ok(())
            } else {
                Err(ParameterError::new(name, x, "finite and >= 0"))
            }
        };
        finite_non_negative("friction.elastic_anchor.static", self.static_coefficient)?;
        finite_non_negative("friction.elastic_anchor.kinetic", self.kinetic_coefficient)?;
        if self.kinetic_coefficient > self.static_coefficient {
            return Err(ParameterError::new(
                "friction.elastic_anchor.kinetic",
                self.kinetic_coefficient,
                format!("<= friction.elastic_anchor.static = {}", self.static_coefficient),
            ));
        }
        if !(self.stiffness.is_finite() && self.stiffness > 0.0) {
            return Err(ParameterError::new("friction.elastic_anchor.stiffness", self.stiffness, "finite and > 0"));
        }
        finite_non_negative("friction.elastic_anchor.damping", self.damping)
    }

    /// Friction on the foot for normal force `normal_force` > 0 at contact point `point` with
    /// slip velocity `slip` (tangential), against a floor whose up axis is ground axis `UP`;
    /// updates `anchor` (sets it at onset, moves it while sliding).
    #[inline]
    pub fn friction<const UP: usize>(&self, normal_force: f64, point: &Vec3, slip: &Vec3, anchor: &mut Anchor) -> FrictionForce {
        if !anchor.attached {
            *anchor = Anchor { point: (*point).into(), attached: true, sliding: false };
        }
        let mut stretch = point - anchor.point();
        stretch[UP] = 0.0;
        let trial = -self.stiffness * stretch - self.damping * slip;
        let magnitude = trial.norm();
        let limit = if anchor.sliding { self.kinetic_coefficient } else { self.static_coefficient } * normal_force;
        if magnitude <= limit || !magnitude.is_finite() {
            anchor.sliding = false;
            return FrictionForce { force: trial, coulomb: magnitude, stribeck: 0.0, viscous: 0.0 };
        }
        let kinetic = self.kinetic_coefficient * normal_force;
        let force = trial * (kinetic / magnitude);
        // The anchor moves so that the spring and damper give exactly the kinetic force.
        let mut new_anchor = point + (force + self.damping * slip) / self.stiffness;
        new_anchor[UP] = anchor.point[UP];
        *anchor = Anchor { point: new_anchor.into(), attached: true, sliding: true };
        FrictionForce { force, coulomb: kinetic, stribeck: 0.0, viscous: 0.0 }
    }

    /// The friction of a sphere whose anchor is set at this instant (contact onset): only the
    /// damper acts, capped like any trial force.
    pub fn onset_friction(&self, normal_force: f64, slip: &Vec3) -> FrictionForce {
        let trial = -self.damping * slip;
        let magnitude = trial.norm();
        if magnitude <= self.static_coefficient * normal_force || !magnitude.is_finite() {
            return FrictionForce { force: trial, coulomb: magnitude, stribeck: 0.0, viscous: 0.0 };
        }
        let kinetic = self.kinetic_coefficient * normal_force;
        FrictionForce { force: trial * (kinetic / magnitude), coulomb: kinetic, stribeck: 0.0, viscous: 0.0 }
    }

    /// Elastic energy ½ k |e|² stored in the spring of a sphere at `point`, J (0 without anchor).
    pub fn stored_energy<const UP: usize>(&self, point: &Vec3, anchor: &Anchor) -> f64 {
        if !anchor.attached {
            return 0.0;
        }
        let mut stretch = point - anchor.point();
        stretch[UP] = 0.0;
        0.5 * self.stiffness * stretch.norm_squared()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const Y: usize = 1;

    fn law() -> ElasticAnchor {
        ElasticAnchor { static_coefficient: 0.8, kinetic_coefficient: 0.6, stiffness: 2e5, damping: 500.0 }
    }

    #[test]
    fn onset_sets_the_anchor_at_the_contact_point_and_a_held_load_stretches_the_spring() {
        let law = law();
        let mut anchor = Anchor::default();
        let p0 = Vec3::new(0.3, -0.002, 0.1);
        let f = law.friction::<Y>(200.0, &p0, &Vec3::zeros(), &mut anchor);
        assert_eq!(f.force, Vec3::zeros());
        assert_eq!(anchor, Anchor { point: p0.into(), attached: true, sliding: false });
        // 0.5 mm forward: the spring pulls back with k e, below μ_s f_n = 160 N: sticks.
        let p1 = p0 + Vec3::new(5e-4, 0.0, 0.0);
        let f = law.friction::<Y>(200.0, &p1, &Vec3::zeros(), &mut anchor);
        assert!((f.force - Vec3::new(-100.0, 0.0, 0.0)).norm() < 1e-9, "{}", f.force);
        assert_eq!(anchor.point(), p0, "a sticking anchor does not move");
        assert!((law.stored_energy::<Y>(&p1, &anchor) - 0.5 * 2e5 * 25e-8).abs() < 1e-12);
        // The normal component of the stretch does not count.
        let p2 = p1 + Vec3::new(0.0, 0.003, 0.0);
        assert!((law.friction::<Y>(200.0, &p2, &Vec3::zeros(), &mut anchor).force - f.force).norm() < 1e-9);
    }

    #[test]
    fn beyond_the_static_limit_it_slides_with_the_kinetic_force_and_sticks_again_when_stopped() {
        let law = law();
        let f_n = 200.0;
        let mut anchor = Anchor::default();
        let mut x = 0.0;
        law.friction::<Y>(f_n, &Vec3::zeros(), &Vec3::zeros(), &mut anchor);
        // Push at 0.1 m/s: the stretch grows until k e + c v exceeds μ_s f_n, then it slides.
        let (v, dt) = (0.1, 1e-4);
        let mut slid_at = None;
        for step in 1..200 {
            x += v * dt;
            let f = law.friction::<Y>(f_n, &Vec3::new(x, 0.0, 0.0), &Vec3::new(v, 0.0, 0.0), &mut anchor);
            if anchor.sliding {
                slid_at.get_or_insert(step);
                assert!((f.force.norm() - 0.6 * f_n).abs() < 1e-9, "kinetic force while sliding: {}", f.force);
                assert!(f.force.x < 0.0);
            } else {
                assert!(f.force.norm() <= 0.8 * f_n + 1e-9);
            }
        }
        let slid_at = slid_at.expect("slides") as f64;
        // Static limit reached at k x + c v = μ_s f_n.
        let expected = (0.8 * f_n - 500.0 * v) / 2e5 / (v * dt);
        assert!((slid_at - expected).abs() <= 1.0, "{slid_at} vs {expected}");
        // The anchor trails the contact point by the stretch of the kinetic force.
        let stretch = x - anchor.point[0];
        assert!((stretch - (0.6 * f_n - 500.0 * v) / 2e5).abs() < 1e-12, "{stretch}");
        // Stop: the spring force μ_k f_n − c v is below the kinetic limit: sticks, anchor fixed.
        let held = anchor.point;
        let f = law.friction::<Y>(f_n, &Vec3::new(x, 0.0, 0.0), &Vec3::zeros(), &mut anchor);
        assert!(!anchor.sliding);
        assert_eq!(anchor.point, held);
        assert!((f.force.x + (0.6 * f_n - 500.0 * v)).abs() < 1e-9);
    }

    #[test]
    fn onset_friction_is_the_capped_damper() {
        let law = law();
        let f = law.onset_friction(200.0, &Vec3::new(0.1, 0.0, 0.0));
        assert!((f.force.x + 50.0).abs() < 1e-12);
        let f = law.onset_friction(200.0, &Vec3::new(1.0, 0.0, 0.0));
        assert!((f.force.x + 120.0).abs() < 1e-12, "capped at the kinetic force");
        assert_eq!(f.magnitude(), 120.0);
    }

    #[test]
    fn validation_names_the_parameter() {
        let bad = |f: fn(&mut ElasticAnchor)| {
            let mut l = law();
            f(&mut l);
            l.validate().unwrap_err().parameter
        };
        assert!(law().validate().is_ok());
        assert_eq!(bad(|l| l.kinetic_coefficient = 0.9), "friction.elastic_anchor.kinetic");
        assert_eq!(bad(|l| l.stiffness = 0.0), "friction.elastic_anchor.stiffness");
        assert_eq!(bad(|l| l.damping = f64::NAN), "friction.elastic_anchor.damping");
        assert_eq!(bad(|l| l.static_coefficient = -1.0), "friction.elastic_anchor.static");
    }
}
