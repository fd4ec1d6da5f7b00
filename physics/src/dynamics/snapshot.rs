//! What the forward-dynamics foot saves and restores: the integrated state in its formulation,
//! the friction anchors, the step size and the energy totals. Serde types, so a host (the FMU
//! state) stores the snapshot as it is; [`DynamicsSnapshot::fits`] is what a restore checks,
//! since the bytes may come from another model or be damaged.
use serde::{Deserialize, Serialize};

use super::chain::Formulation;
use super::model::{Coordinates, Dissipation, FootModel};
use super::DynamicsError;
use crate::contact::ContactState;

/// A state the FMU can save and restore: the integrated state, the step size and the energy
/// totals (with the powers of the last accepted step, for the trapezoidal sums).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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

impl DynamicsSnapshot {
    /// Every value finite: a saved state holds no NaN or infinity anywhere (its restore checks
    /// only what stepping cannot survive).
    pub fn is_finite(&self) -> bool {
        let coordinates = match &self.coordinates {
            Coordinates::Natural(s) => s.time.is_finite() && [&s.q, &s.qd, &s.qdd, &s.multipliers].iter().all(|v| v.iter().all(|x| x.is_finite())),
            Coordinates::Minimal(s) => [s.time, s.angle, s.speed, s.acceleration, s.stiffness].iter().all(|x| x.is_finite()) && s.sample.is_finite(),
        };
        let anchors = [&self.anchors, &self.contact_anchors].iter().all(|a| a.anchors.iter().all(|a| a.point.iter().all(|x| x.is_finite())));
        let d = &self.dissipation;
        coordinates && anchors && [self.step, d.contact, d.friction, d.mtp].iter().chain(&self.powers).all(|x| x.is_finite())
    }

    /// Whether `model` can continue from this snapshot: the same formulation, (natural) q, q̇, q̈
    /// of the model's coordinate count and a multiplier per constraint, finite coordinates,
    /// (minimal) a unit shank orientation, a finite time and a step > 0.
    pub fn fits(&self, model: &FootModel) -> Result<(), DynamicsError> {
        match (&self.coordinates, model.parameters.formulation) {
            (Coordinates::Natural(s), Formulation::Natural) => {
                let (n, m) = (model.system.coordinate_count(), model.system.constraints.len());
                if s.q.len() != n || s.qd.len() != n || s.qdd.len() != n || s.multipliers.len() != m {
                    return Err(DynamicsError::new(format!(
                        "dynamics state does not fit this model: {}, {}, {} coordinates and {} multipliers, the model has {n} coordinates and {m} constraints",
                        s.q.len(),
                        s.qd.len(),
                        s.qdd.len(),
                        s.multipliers.len()
                    )));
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
        if !(self.step > 0.0) || !self.coordinates.time().is_finite() {
            return Err(DynamicsError::new("dynamics state holds a non-finite time or a step <= 0"));
        }
        Ok(())
    }
}
