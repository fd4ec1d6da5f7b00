//! FootContact: a biomechanical foot–ground contact model.
//!
//! The FMU crate, on top of the physics crate (`footcontact-physics`, re-exported here as
//! [`contact`] and [`dynamics`]: plain Rust, no FFI, no table) and the variable table
//! (`model_description`):
//! - [`engine`]: the co-simulation engine: parameters, inputs, state and stepping, driven by
//!   the variable table of the `model_description` crate. Knows nothing of C.
//! - [`fmi2`]: the FMI 2.0 Co-Simulation C ABI, a thin translation of C calls into engine
//!   calls; the only module with `unsafe`.
#![deny(unsafe_code)]

pub use footcontact_physics::{contact, dynamics};

pub mod engine;
#[allow(unsafe_code)]
pub mod fmi2;
