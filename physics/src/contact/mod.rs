//! Foot–ground contact physics: sphere–plane geometry (DESIGN §1.2), normal force laws (§1.3),
//! friction laws (§1.4), resultants and the centre of pressure (§1.5), sphere-set presets.

pub mod anchor_friction;
pub mod error;
pub mod foot_side;
pub mod friction_law;
pub mod geometry;
pub mod jacobian;
pub mod model;
pub mod normal_law;
pub mod presets;
pub mod resultant;
pub mod segment;

pub use anchor_friction::{Anchor, ElasticAnchor};
pub use error::ParameterError;
pub use foot_side::FootSide;
pub use friction_law::{friction_study_table_1, FrictionForce, FrictionLaw};
pub use jacobian::{FootJacobian, FrictionPartials, SphereJacobian};
pub use geometry::{sphere_plane, ContactKinematics, Floor, SegmentKinematics, Sphere, UpAxis};
pub use model::{ContactModel, ContactResult, ContactState, FootKinematics, SphereResult, MAX_SPHERES};
pub use normal_law::{hysteresis_damping, DampingModel, NormalLaw};
pub use presets::{sphere_preset, PRESET_NAMES};
pub use resultant::{ground_reaction, GroundReaction, Wrench};

pub use segment::Segment;

pub type Vec3 = nalgebra::Vector3<f64>;
pub type Quaternion = nalgebra::UnitQuaternion<f64>;
