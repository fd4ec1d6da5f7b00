//! Forward dynamics of the foot in natural (fully Cartesian) coordinates (DESIGN §1.6): the
//! foot-model paper's shank, hindfoot and toes (Moreira, Silva & Flores 2010), with prescribed
//! knee point, shank orientation and ankle angle, the toes free about the MTP joint on its
//! torsional spring–damper, and the sphere contact forces of [`crate::contact`].
//!
//! One file per concept:
//! - [`natural_coordinates`]: basic points, unit vectors, elements, point weights;
//! - [`body`]: a rigid body's frame, constant mass matrix and rigid-body constraints;
//! - [`constraint`]: the dot-product constraints;
//! - [`torsional_spring`]: the MTP spring–damper as generalised forces;
//! - [`system`]: entities, bodies, prescribed (driven) entities, the driver's reaction;
//! - [`integrator`]: index-3 augmented Lagrangian, trapezoidal rule, projections, step control;
//! - [`chain`]: the chain's parameters: segments, joint geometry, formulation;
//! - [`minimal_coordinate`]: the same chain in its one free coordinate, the MTP angle (fast);
//! - [`model`]: the parameters as a multibody system, contact forces, outputs at a state;
//! - [`minimal_stepping`]: a step in the minimal coordinate;
//! - [`derivatives`]: the outputs' analytic partials with respect to the drive;
//! - [`snapshot`]: what the foot saves and restores (serde), and what a restore checks;
//! - [`foot`]: the forward-dynamics foot: its state and stepping.
//!
//! Plain Rust, no FFI.

pub mod body;
pub mod chain;
pub mod drive;
pub mod constraint;
pub mod derivatives;
pub mod foot;
pub mod integrator;
pub mod minimal_coordinate;
pub mod minimal_stepping;
pub mod model;
pub mod natural_coordinates;
pub mod presets;
pub mod snapshot;
pub mod system;
pub mod torsional_spring;

pub use drive::{unit_quaternion, Drive, DriveSample, Extrapolated, Hermite, Trajectory};
pub use chain::{ChainGeometry, FootParameters, Formulation, MtpJoint, SegmentInertia};
pub use derivatives::{OutputPartials, PartialsPoint, DRIVE_COORDINATES};
pub use foot::FootDynamics;
pub use snapshot::DynamicsSnapshot;
pub use model::{Coordinates, FootModel, FootOutputs};
pub use integrator::{Integrator, IntegratorSettings, State, Statistics};

/// A bad parameter or a failed integration, with a message naming what and why.
#[derive(Debug, Clone, PartialEq)]
pub struct DynamicsError {
    pub message: String,
}

impl DynamicsError {
    pub fn new(message: impl Into<String>) -> Self {
        DynamicsError { message: message.into() }
    }
}

impl std::fmt::Display for DynamicsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for DynamicsError {}

#[cfg(test)]
mod tests;
