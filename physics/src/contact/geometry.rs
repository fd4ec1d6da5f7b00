//! Sphere–plane contact geometry (DESIGN §1.2).
//!
//! A sphere of radius R, centre c in its segment's frame, against the floor plane x·n = h:
//! - centre in ground C = r + R(q) c, signed distance d = (C − p0)·n with p0 = h n;
//! - penetration δ = R − d (negative: clearance), in contact when δ > 0;
//! - contact point P = C − (R − δ/2) n, the midpoint of the overlap on the normal through the
//!   centre (Simbody's convention for two equally stiff surfaces, so OpenSim users get the same
//!   forces and moments);
//! - contact point velocity relative to the floor v_P = v + ω × (P − r) − v_floor;
//! - penetration rate δ̇ = −v_P·n, slip velocity v_t = v_P − (v_P·n) n.
//!
//! Radius 0 is a point contact (the friction study's plantar points): P is then the point
//! itself moved δ/2 back towards the floor surface.
use super::{Quaternion, Segment, Vec3};
use nalgebra::Matrix3;

/// Ground axis normal to the floor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpAxis {
    Y,
    Z,
}

/// The rigid floor plane: `x·n = height`, moving with `belt_velocity` (treadmill).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floor {
    pub height: f64,
    pub up: UpAxis,
    pub belt_velocity: Vec3,
}

impl Floor {
    /// Unit normal of the floor, pointing up (into the half-space the foot lives in).
    pub fn normal(&self) -> Vec3 {
        match self.up {
            UpAxis::Y => Vec3::y(),
            UpAxis::Z => Vec3::z(),
        }
    }

    /// The floor point on the normal through the ground origin, p0 = h n.
    pub fn origin(&self) -> Vec3 {
        self.height * self.normal()
    }

    /// Orthogonal projection of a ground point onto the floor plane.
    pub fn project(&self, point: &Vec3) -> Vec3 {
        let n = self.normal();
        point - (point.dot(&n) - self.height) * n
    }
}

/// Pose and twist of a segment: origin in ground, orientation body-to-ground, origin velocity
/// and angular velocity in ground axes (what OpenSim's `get*InGround` give).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentKinematics {
    pub position: Vec3,
    pub orientation: Quaternion,
    pub velocity: Vec3,
    pub angular_velocity: Vec3,
}

impl SegmentKinematics {
    /// A segment at rest with its frame aligned with ground, origin at `position`.
    pub fn at_rest(position: Vec3) -> Self {
        SegmentKinematics {
            position,
            orientation: Quaternion::identity(),
            velocity: Vec3::zeros(),
            angular_velocity: Vec3::zeros(),
        }
    }
}

/// A contact sphere fixed on a segment; radius 0 is a point contact.
#[derive(Debug, Clone, PartialEq)]
pub struct Sphere {
    pub name: String,
    pub segment: Segment,
    /// Centre in the segment frame.
    pub center: Vec3,
    pub radius: f64,
}

impl Sphere {
    pub fn new(name: impl Into<String>, segment: Segment, center: Vec3, radius: f64) -> Self {
        Sphere { name: name.into(), segment, center, radius }
    }
}

/// The contact state of one sphere against the floor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactKinematics {
    /// δ = R − d, positive in contact.
    pub penetration: f64,
    /// δ̇ = −v_P·n.
    pub penetration_rate: f64,
    /// Contact point: C − (R − δ/2) n (Simbody's convention).
    pub point: Vec3,
    /// Velocity of the contact point relative to the floor, tangential part.
    pub slip_velocity: Vec3,
    pub in_contact: bool,
}

/// Penetration, rate, contact point and slip of `sphere` on a segment with kinematics `segment`.
/// Every field is filled also out of contact (the penetration is then minus the clearance).
pub fn sphere_plane(sphere: &Sphere, segment: &SegmentKinematics, floor: &Floor) -> ContactKinematics {
    let rotation = segment.orientation.to_rotation_matrix().into_inner();
    match floor.up {
        UpAxis::Y => sphere_plane_axis::<1>(&sphere.center, sphere.radius, &rotation, segment, floor).0,
        UpAxis::Z => sphere_plane_axis::<2>(&sphere.center, sphere.radius, &rotation, segment, floor).0,
    }
}

/// [`sphere_plane`] for the floor normal n = e_UP (UP = 1: y, 2: z), with the segment's
/// rotation matrix already computed (a model evaluates the quaternion once per segment).
/// With n a ground axis, (x·n) is x[UP] and x − a n changes only x[UP]: the same numbers as
/// the general formulas, without the multiplications by zero. Also returns P − r, the lever
/// arm of the contact force about the segment origin.
#[inline(always)]
pub(crate) fn sphere_plane_axis<const UP: usize>(
    center: &Vec3,
    radius: f64,
    rotation: &Matrix3<f64>,
    segment: &SegmentKinematics,
    floor: &Floor,
) -> (ContactKinematics, Vec3) {
    let arm_to_center = rotation * center;
    let center_in_ground = segment.position + arm_to_center;
    let distance = center_in_ground[UP] - floor.height;
    let penetration = radius - distance;
    // Midpoint of the overlap: (R − δ/2) below the centre along the normal.
    let drop = radius - 0.5 * penetration;
    let mut point = center_in_ground;
    point[UP] -= drop;
    let mut arm = arm_to_center; // P − r
    arm[UP] -= drop;
    let point_velocity = segment.velocity + segment.angular_velocity.cross(&arm) - floor.belt_velocity;
    let normal_velocity = point_velocity[UP];
    let mut slip_velocity = point_velocity;
    slip_velocity[UP] = 0.0;
    let contact = ContactKinematics {
        penetration,
        penetration_rate: -normal_velocity,
        point,
        slip_velocity,
        in_contact: penetration > 0.0,
    };
    (contact, arm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Unit;

    fn floor(up: UpAxis, height: f64) -> Floor {
        Floor { height, up, belt_velocity: Vec3::zeros() }
    }

    #[test]
    fn normals_are_unit_up_axes() {
        assert_eq!(floor(UpAxis::Y, 0.0).normal(), Vec3::new(0.0, 1.0, 0.0));
        assert_eq!(floor(UpAxis::Z, 0.0).normal(), Vec3::new(0.0, 0.0, 1.0));
    }

    #[test]
    fn penetration_point_and_rate_of_a_sphere_at_rest() {
        let f = floor(UpAxis::Y, 0.01);
        let s = Sphere::new("s", Segment::Hindfoot, Vec3::new(0.1, -0.02, 0.03), 0.035);
        let seg = SegmentKinematics::at_rest(Vec3::new(1.0, 0.04, 2.0));
        let k = sphere_plane(&s, &seg, &f);
        // Centre at y = 0.02, floor at 0.01: d = 0.01, δ = 0.025.
        assert!((k.penetration - 0.025).abs() < 1e-15);
        assert!(k.in_contact);
        // P: δ/2 below the floor surface, under the centre.
        assert!((k.point - Vec3::new(1.1, 0.01 - 0.0125, 2.03)).norm() < 1e-15);
        assert_eq!(k.penetration_rate, 0.0);
        assert_eq!(k.slip_velocity, Vec3::zeros());
    }

    #[test]
    fn clearance_is_a_negative_penetration_and_fields_are_filled() {
        let f = floor(UpAxis::Z, 0.0);
        let s = Sphere::new("s", Segment::Toes, Vec3::zeros(), 0.01);
        let mut seg = SegmentKinematics::at_rest(Vec3::new(0.0, 0.0, 0.05));
        seg.velocity = Vec3::new(0.3, 0.0, -1.0);
        let k = sphere_plane(&s, &seg, &f);
        assert!((k.penetration + 0.04).abs() < 1e-15);
        assert!(!k.in_contact);
        assert!((k.penetration_rate - 1.0).abs() < 1e-15);
        assert!((k.slip_velocity - Vec3::new(0.3, 0.0, 0.0)).norm() < 1e-15);
        // P = C − (R − δ/2) n = 0.05 − (0.01 + 0.02) = 0.02 (the midpoint of the gap).
        assert!((k.point - Vec3::new(0.0, 0.0, 0.02)).norm() < 1e-15);
    }

    #[test]
    fn rotation_angular_velocity_and_belt_enter_the_slip() {
        let mut f = floor(UpAxis::Y, 0.0);
        f.belt_velocity = Vec3::new(-1.2, 0.0, 0.0);
        // Segment rotated 90° about z: body x maps to ground y, body y to ground −x.
        let q = Quaternion::from_axis_angle(&Unit::new_normalize(Vec3::z()), std::f64::consts::FRAC_PI_2);
        let s = Sphere::new("s", Segment::Hindfoot, Vec3::new(0.0, 0.1, 0.0), 0.02);
        let seg = SegmentKinematics {
            position: Vec3::new(0.0, 0.015, 0.0),
            orientation: q,
            velocity: Vec3::new(0.5, -0.2, 0.0),
            angular_velocity: Vec3::new(0.0, 0.0, 2.0),
        };
        let k = sphere_plane(&s, &seg, &f);
        // C = (−0.1, 0.015, 0); δ = 0.02 − 0.015 = 0.005; P = C − 0.0175 ŷ.
        assert!((k.penetration - 0.005).abs() < 1e-15);
        let p = Vec3::new(-0.1, 0.015 - 0.0175, 0.0);
        assert!((k.point - p).norm() < 1e-15);
        let arm = p - seg.position;
        let v_p = seg.velocity + seg.angular_velocity.cross(&arm) - f.belt_velocity;
        assert!((k.penetration_rate + v_p.y).abs() < 1e-15);
        assert!((k.slip_velocity - Vec3::new(v_p.x, 0.0, v_p.z)).norm() < 1e-15);
    }

    #[test]
    fn point_contact_radius_zero() {
        let f = floor(UpAxis::Y, 0.0);
        let s = Sphere::new("p", Segment::Hindfoot, Vec3::zeros(), 0.0);
        let k = sphere_plane(&s, &SegmentKinematics::at_rest(Vec3::new(0.0, -0.002, 0.0)), &f);
        assert!((k.penetration - 0.002).abs() < 1e-15);
        assert!((k.point.y + 0.001).abs() < 1e-15);
    }
}
