//! Analytic partial derivatives of the chain's outputs at a re-attached point with respect to the
//! drive (what the dynamics mode's `fmi2GetDirectionalDerivative` answers).
//!
//! At a communication point the toes' MTP angle and speed (θ, θ̇) and the friction anchors are
//! the integrated state, held, and so are the drive's accelerations (the inputs' derivatives):
//! the outputs are functions of the drive sample alone. Its 14 coordinates ([`DRIVE_COORDINATES`]):
//! knee position δp_K (0..3), knee velocity (3..6), a small rotation δφ of the shank about the
//! ground axes (R_s → exp([δφ]×) R_s, 6..9), shank angular velocity (9..12), ankle angle (12)
//! and speed (13).
//!
//! Forward through the chain, each quantity with its 3 × 14 partials:
//! - a body-fixed point x = p + r, r = R (x̄ − p̄) of a rigid motion: δr = δθ × r, δx = δp + δr,
//!   δv = δv_p + δ(ω × r), δa = δa_p + δα × r + α × δr + δω × (ω × r) + ω × δ(ω × r), with
//!   δ(ω × r) = δω × r + ω × δr; a body-fixed vector u: δu = δθ × u;
//! - the hindfoot (ankle axis u): δθ_h = δφ + u δβ, ω_h = ω_s + u β̇, α_h = α_s + u β̈ + (ω_s × u) β̇;
//! - the toes at the held θ (MTP axis m): δθ_t = δθ_h, ω_t = ω_h + m θ̇, α_t = α₀ + m θ̈ with
//!   α₀ = α_h + (ω_h × m) θ̇;
//! - the contact: the two segments' kinematics (δr, δθ, v, ω: 24 rows) times
//!   [`crate::contact::ContactModel::foot_jacobian`] (its branch at a kink, see there);
//! - θ̈ = Q / I_m of [`super::minimal_coordinate`]: δQ = W · δm + m · δW, W's terms by the product
//!   rule, with δ(I x) = δθ × (I x) − I (δθ × x) + I δx for an inertia I = R Ī Rᵀ;
//! - the knee load of [`super::minimal_stepping::outputs`] likewise, δθ̈ in the toes' α_t;
//! - kinetic energy δ(½ m v² + ½ ω · I ω) per body; contact energy E'(δ) δδ per sphere.
//!
//! Both formulations: re-attached at the same (θ, θ̇), the natural coordinates are the same
//! chain in the same state (the driven entities from the same motion, the toes from the same
//! angle and speed, θ̈ from the mass-matrix solve of the same equations of motion), so their
//! outputs are the same function of the drive and these are their partials (checked against
//! central differences of each formulation's own outputs). The natural coordinates'
//! constraint residual and recomputed MTP angle move with the drive only by rounding: 0.
use std::sync::Arc;

use nalgebra::{Matrix3, SMatrix};

use super::chain::{RigidMotion, SegmentInertia};
use super::drive::DriveSample;
use super::model::FootModel;
use super::chain::Formulation;
use crate::contact::{ContactResult, ContactState, FootJacobian, FootKinematics, Quaternion, Vec3};

/// Coordinates of the drive sample the partials are taken in (see the module documentation).
pub const DRIVE_COORDINATES: usize = 14;
/// Three rows (a vector quantity) over the drive coordinates.
pub type DriveBlock = SMatrix<f64, 3, DRIVE_COORDINATES>;
/// One row over the drive coordinates.
pub type DriveRow = SMatrix<f64, 1, DRIVE_COORDINATES>;

/// Column of the knee position x in the drive coordinates (then y, z; see the module documentation).
pub const KNEE_POSITION: usize = 0;
pub const KNEE_VELOCITY: usize = 3;
pub const SHANK_ROTATION: usize = 6;
pub const SHANK_ANGULAR_VELOCITY: usize = 9;
pub const ANKLE_ANGLE: usize = 12;
pub const ANKLE_SPEED: usize = 13;

/// The point the partials hold for: the drive sample, the held MTP angle and speed, the
/// friction anchors (a stateful law), and the model (kept: the same model is the same pointer).
#[derive(Debug, Clone)]
pub struct PartialsPoint {
    pub model: Arc<FootModel>,
    pub sample: DriveSample,
    pub angle: f64,
    pub speed: f64,
    pub anchors: Option<ContactState>,
}

impl PartialEq for PartialsPoint {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.model, &other.model) && self.sample == other.sample && self.angle.to_bits() == other.angle.to_bits() && self.speed.to_bits() == other.speed.to_bits() && self.anchors == other.anchors
    }
}

/// Partials of the outputs with respect to the drive coordinates.
#[derive(Debug, Clone)]
pub struct OutputPartials {
    /// The segments' kinematics as the contact takes them: rows hindfoot origin position (0..3),
    /// rotation δθ about the ground axes (3..6), velocity (6..9), angular velocity (9..12),
    /// then the toes' (12..24, their origin the MTP centre).
    pub kinematics: SMatrix<f64, 24, DRIVE_COORDINATES>,
    /// The contact outputs' partials over the segments' 24 coordinates (times `kinematics`:
    /// over the drive).
    pub contact: FootJacobian,
    pub knee_force: DriveBlock,
    pub knee_moment: DriveBlock,
    pub kinetic_energy: DriveRow,
    pub contact_energy: DriveRow,
    /// θ̈ of the toes' equation.
    pub mtp_acceleration: DriveRow,
    /// The hindfoot's and toes' orientations as the formulation reports them (a quaternion
    /// output's partials follow its sign: δq = ½ (0, δθ) q).
    pub orientations: [Quaternion; 2],
}

impl Default for OutputPartials {
    fn default() -> Self {
        OutputPartials {
            kinematics: SMatrix::zeros(),
            contact: FootJacobian::default(),
            knee_force: DriveBlock::zeros(),
            knee_moment: DriveBlock::zeros(),
            kinetic_energy: DriveRow::zeros(),
            contact_energy: DriveRow::zeros(),
            mtp_acceleration: DriveRow::zeros(),
            orientations: [Quaternion::identity(); 2],
        }
    }
}

impl OutputPartials {
    /// A row over the segments' 24 coordinates (a contact output's) as a row over the drive.
    pub fn over_drive(&self, row: &[f64; 24]) -> DriveRow {
        let mut out = DriveRow::zeros();
        for (k, &x) in row.iter().enumerate() {
            if x != 0.0 {
                out += self.kinematics.row(k) * x;
            }
        }
        out
    }
}

fn skew(x: &Vec3) -> Matrix3<f64> {
    x.cross_matrix()
}

/// The identity in columns `first..first + 3`.
fn identity_at(first: usize) -> DriveBlock {
    let mut out = DriveBlock::zeros();
    out.fixed_view_mut::<3, 3>(0, first).copy_from(&Matrix3::identity());
    out
}

/// `v` in column `k`.
fn column(k: usize, v: &Vec3) -> DriveBlock {
    let mut out = DriveBlock::zeros();
    out.set_column(k, v);
    out
}

/// δ(I x) for the inertia I = R Ī Rᵀ (ground axes) rotated by δθ and x moved by δx.
fn inertia_times(inertia: &Matrix3<f64>, x: &Vec3, d_theta: &DriveBlock, d_x: &DriveBlock) -> DriveBlock {
    -skew(&(inertia * x)) * d_theta + inertia * skew(x) * d_theta + inertia * d_x
}

/// δ(ω × r) and δ(α × r + ω × (ω × r)) (the rotating parts of a point's velocity and
/// acceleration) for r, ω, α moved by δr, δω, δα.
fn rotating(r: &Vec3, d_r: &DriveBlock, omega: &Vec3, d_omega: &DriveBlock, alpha: &Vec3, d_alpha: &DriveBlock) -> (DriveBlock, DriveBlock) {
    let d_velocity = -skew(r) * d_omega + skew(omega) * d_r;
    let d_acceleration = -skew(r) * d_alpha + skew(alpha) * d_r - skew(&omega.cross(r)) * d_omega + skew(omega) * d_velocity;
    (d_velocity, d_acceleration)
}

/// A rigid motion with the partials of its reference point's position, velocity and
/// acceleration, its rotation (δθ), angular velocity and angular acceleration.
struct Moving {
    motion: RigidMotion,
    point: DriveBlock,
    velocity: DriveBlock,
    acceleration: DriveBlock,
    rotation: DriveBlock,
    omega: DriveBlock,
    alpha: DriveBlock,
}

/// A point's position, velocity, acceleration and their partials.
struct PointPartials {
    value: (Vec3, Vec3, Vec3),
    position: DriveBlock,
    velocity: DriveBlock,
    acceleration: DriveBlock,
}

impl Moving {
    fn point(&self, local: &Vec3) -> PointPartials {
        let m = &self.motion;
        let r = m.rotation * (local - m.point_local);
        let d_r = -skew(&r) * self.rotation;
        let (d_velocity, d_acceleration) = rotating(&r, &d_r, &m.omega, &self.omega, &m.alpha, &self.alpha);
        PointPartials { value: m.point(local), position: self.point + d_r, velocity: self.velocity + d_velocity, acceleration: self.acceleration + d_acceleration }
    }

    fn vector(&self, local: &Vec3) -> (Vec3, DriveBlock) {
        let u = self.motion.rotation * local;
        (u, -skew(&u) * self.rotation)
    }
}

/// The partials of the outputs of `model` re-attached to the drive `sample` with the toes at
/// MTP angle `angle` and speed `speed`, a stateful friction law from `anchors` (not advanced),
/// written into `out`.
pub fn output_partials_into(model: &FootModel, sample: &DriveSample, angle: f64, speed: f64, anchors: Option<&ContactState>, out: &mut OutputPartials) {
    let p = &model.parameters;
    let g = &p.geometry;
    let eq = &model.toes_equation;
    let frame = model.driven_hindfoot(sample);
    let zero = DriveBlock::zeros();

    let shank = Moving {
        motion: frame.shank,
        point: identity_at(KNEE_POSITION),
        velocity: identity_at(KNEE_VELOCITY),
        acceleration: zero,
        rotation: identity_at(SHANK_ROTATION),
        omega: identity_at(SHANK_ANGULAR_VELOCITY),
        alpha: zero,
    };
    let (u, d_u) = shank.vector(&g.ankle_axis_in_shank);
    let ankle = shank.point(&g.ankle_in_shank);
    let (omega_s, beta_speed) = (frame.shank.omega, sample.ankle_speed);
    let hindfoot = Moving {
        motion: frame.motion,
        point: ankle.position,
        velocity: ankle.velocity,
        acceleration: ankle.acceleration,
        rotation: shank.rotation + column(ANKLE_ANGLE, &u),
        omega: shank.omega + d_u * beta_speed + column(ANKLE_SPEED, &u),
        alpha: d_u * sample.ankle_acceleration + (skew(&omega_s) * d_u - skew(&u) * shank.omega) * beta_speed + column(ANKLE_SPEED, &omega_s.cross(&u)),
    };
    let origin = hindfoot.point(&Vec3::zeros());

    // The toes at the held (θ, θ̇).
    let (axis, d_axis) = hindfoot.vector(&g.mtp_axis_in_hindfoot);
    let mtp = hindfoot.point(&g.mtp_in_hindfoot);
    let toes = eq.toes_kinematics(&frame, angle, speed);
    let rotation_t = toes.orientation.to_rotation_matrix().into_inner();
    let omega_h = frame.motion.omega;
    let d_omega_t = hindfoot.omega + d_axis * speed;
    let alpha_0 = eq.toes_angular_acceleration(&frame, speed, 0.0);
    let d_alpha_0 = hindfoot.alpha + (skew(&omega_h) * d_axis - skew(&axis) * hindfoot.omega) * speed;

    let k = &mut out.kinematics;
    for (offset, rows) in [(0, [&origin.position, &hindfoot.rotation, &origin.velocity, &hindfoot.omega]), (12, [&mtp.position, &hindfoot.rotation, &mtp.velocity, &d_omega_t])] {
        for (block, d) in rows.into_iter().enumerate() {
            k.fixed_view_mut::<3, DRIVE_COORDINATES>(offset + 3 * block, 0).copy_from(d);
        }
    }

    out.orientations = match p.formulation {
        Formulation::Minimal => [frame.hindfoot.orientation, toes.orientation],
        // From the bodies' rotation matrices (`Body::kinematics`), which pick their own sign.
        Formulation::Natural => [frame.motion.rotation, rotation_t]
            .map(|r| Quaternion::new_normalize(Quaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(r)).into_inner())),
    };

    // The contact and its partials.
    let kinematics = FootKinematics { hindfoot: frame.hindfoot, toes };
    let mut contact = ContactResult::default();
    match anchors {
        Some(a) => model.contact.evaluate_stateful(&kinematics, &mut a.clone(), &mut contact),
        None => model.contact.evaluate_into(&kinematics, &mut contact),
    }
    model.contact.foot_jacobian_into(&kinematics, anchors, &mut out.contact);
    let k_hindfoot = out.kinematics.fixed_view::<12, DRIVE_COORDINATES>(0, 0).into_owned();
    let k_toes = out.kinematics.fixed_view::<12, DRIVE_COORDINATES>(12, 0).into_owned();
    let wrench = |block: &SMatrix<f64, 6, 12>, k: &SMatrix<f64, 12, DRIVE_COORDINATES>| {
        let d = block * k;
        (d.fixed_view::<3, DRIVE_COORDINATES>(0, 0).into_owned(), d.fixed_view::<3, DRIVE_COORDINATES>(3, 0).into_owned())
    };
    let (d_force_h, d_moment_h) = wrench(&out.contact.hindfoot, &k_hindfoot);
    let (d_force_t, d_moment_t) = wrench(&out.contact.toes, &k_toes);

    // θ̈ = Q / I_m: the toes' balance about M projected on the MTP axis.
    let r_c = rotation_t * p.toes.com;
    let d_r_c = -skew(&r_c) * hindfoot.rotation;
    let inertia = rotation_t * p.toes.inertia * rotation_t.transpose();
    let omega = toes.angular_velocity;
    let (_, d_rotating) = rotating(&r_c, &d_r_c, &omega, &d_omega_t, &alpha_0, &d_alpha_0);
    let a_c = mtp.value.2 + alpha_0.cross(&r_c) + omega.cross(&omega.cross(&r_c));
    let d_a_c = mtp.acceleration + d_rotating;
    let weight = eq.gravity * p.toes.mass;
    let spin = inertia * omega;
    let d_spin = inertia_times(&inertia, &omega, &hindfoot.rotation, &d_omega_t);
    let balance = contact.toes.moment + r_c.cross(&weight) - inertia * alpha_0 - omega.cross(&spin) - r_c.cross(&a_c) * p.toes.mass;
    let d_balance = d_moment_t - skew(&weight) * d_r_c - inertia_times(&inertia, &alpha_0, &hindfoot.rotation, &d_alpha_0) - (-skew(&spin) * d_omega_t + skew(&omega) * d_spin)
        - (-skew(&a_c) * d_r_c + skew(&r_c) * d_a_c) * p.toes.mass;
    let theta_acceleration = (axis.dot(&balance) + eq.mtp.moment(angle, speed)) / eq.axis_inertia;
    out.mtp_acceleration = (balance.transpose() * d_axis + axis.transpose() * d_balance) / eq.axis_inertia;
    let alpha_t = alpha_0 + axis * theta_acceleration;
    let d_alpha_t = d_alpha_0 + d_axis * theta_acceleration + axis * out.mtp_acceleration;
    let toes_motion = RigidMotion { point: mtp.value.0, point_local: Vec3::zeros(), rotation: rotation_t, velocity: mtp.value.1, acceleration: mtp.value.2, omega, alpha: alpha_t };
    let toes_moving = Moving { motion: toes_motion, point: mtp.position, velocity: mtp.velocity, acceleration: mtp.acceleration, rotation: hindfoot.rotation, omega: d_omega_t, alpha: d_alpha_t };

    // The knee load: the chain's Newton–Euler balance about the knee point K = p_K.
    let knee = frame.shank.point;
    let d_knee = identity_at(KNEE_POSITION);
    // δ((x − K) × F) for x and F moved by δx and δF.
    let arm_cross = |x: &Vec3, d_x: &DriveBlock, f: &Vec3, d_f: &DriveBlock| -skew(f) * (d_x - d_knee) + skew(&(x - knee)) * d_f;
    let mut d_force = -(d_force_h + d_force_t);
    let mut d_moment = -(d_moment_h + arm_cross(&frame.hindfoot.position, &origin.position, &contact.hindfoot.force, &d_force_h) + d_moment_t + arm_cross(&toes.position, &mtp.position, &contact.toes.force, &d_force_t));
    let mut d_kinetic = DriveRow::zeros();
    let bodies: [(&SegmentInertia, &Moving); 3] = [(&p.shank, &shank), (&p.hindfoot, &hindfoot), (&p.toes, &toes_moving)];
    for (segment, moving) in bodies {
        let com = moving.point(&segment.com);
        let (c, v, a) = com.value;
        let m = &moving.motion;
        let inertia = m.rotation * segment.inertia * m.rotation.transpose();
        let inertial = (a - eq.gravity) * segment.mass;
        let d_inertial = com.acceleration * segment.mass;
        let spin = inertia * m.omega;
        let d_spin = inertia_times(&inertia, &m.omega, &moving.rotation, &moving.omega);
        d_force += d_inertial;
        d_moment += arm_cross(&c, &com.position, &inertial, &d_inertial) + inertia_times(&inertia, &m.alpha, &moving.rotation, &moving.alpha) - skew(&spin) * moving.omega + skew(&m.omega) * d_spin;
        d_kinetic += v.transpose() * com.velocity * segment.mass + 0.5 * (m.omega.transpose() * d_spin + spin.transpose() * moving.omega);
    }
    out.knee_force = -d_force;
    out.knee_moment = -d_moment;
    out.kinetic_energy = d_kinetic;

    // Contact energy: Σ E'(δ) δδ over the spheres.
    let mut d_energy = DriveRow::zeros();
    for (i, (sphere, r)) in model.contact.spheres.iter().zip(contact.sphere_results()).enumerate() {
        let slope = model.contact.normal_law.potential_energy_slope(r.contact.penetration, sphere.radius);
        if slope != 0.0 {
            let rows = if out.contact.segments[i] == crate::contact::Segment::Hindfoot { &k_hindfoot } else { &k_toes };
            d_energy += out.contact.spheres[i].penetration * rows * slope;
        }
    }
    out.contact_energy = d_energy;
}
