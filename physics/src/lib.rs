//! FootContact's physics, as a plain Rust library (no FFI, no variable table, no XML):
//! - [`contact`]: sphere–plane geometry, the normal and friction laws, the resultants (GRF,
//!   centre of pressure, free moment), their analytic partials and the sphere-set presets;
//! - [`dynamics`]: the foot's forward dynamics (the foot-model paper): shank, hindfoot and toes
//!   with the MTP joint, in natural or minimal coordinates, on the contact above.
#![deny(unsafe_code)]

pub mod contact;
pub mod dynamics;
