//! The foot contact model: spheres on hindfoot and toes against the floor.
//!
//! One evaluation: for every sphere, the contact kinematics on its segment (§1.2); where it
//! penetrates, the normal force from the normal law (§1.3) and, where that is positive, the
//! friction from the friction law (§1.4). Each sphere's force acts at its contact point P.
//! Resultants (§1.5): per segment, force and moment about the segment origin (what a host
//! applies to that body); in total, the ground reaction about the ground origin, the centre
//! of pressure and the free moment.
use super::geometry::{sphere_plane_axis, ContactKinematics, Floor, SegmentKinematics, Sphere, UpAxis};
use super::resultant::{ground_reaction, GroundReaction, Wrench};
use super::{Anchor, FrictionForce, FrictionLaw, NormalLaw, ParameterError, Segment};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

/// Largest sphere set a model carries (a contact result has a slot for each).
pub const MAX_SPHERES: usize = 16;

/// Largest belt velocity across the floor plane (m/s) accepted as rounding of an in-plane one.
pub const BELT_UP_TOLERANCE: f64 = 1e-9;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootKinematics {
    pub hindfoot: SegmentKinematics,
    pub toes: SegmentKinematics,
}

impl FootKinematics {
    pub fn segment(&self, segment: Segment) -> &SegmentKinematics {
        match segment {
            Segment::Hindfoot => &self.hindfoot,
            Segment::Toes => &self.toes,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct ContactModel {
    pub spheres: Vec<Sphere>,
    pub normal_law: NormalLaw,
    pub friction_law: FrictionLaw,
    pub floor: Floor,
    pub cop_force_threshold: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SphereResult {
    pub contact: ContactKinematics,
    pub normal_force: f64,
    pub friction: FrictionForce,
    /// Normal + friction force on the foot, ground axes.
    pub force: Vec3,
}

use super::Vec3;

/// Everything one evaluation gives; fixed-size so that evaluating allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactResult {
    pub spheres: [SphereResult; MAX_SPHERES],
    pub sphere_count: usize,
    /// About the hindfoot origin, ground axes.
    pub hindfoot: Wrench,
    /// About the toes origin, ground axes.
    pub toes: Wrench,
    pub ground: GroundReaction,
    pub contacts: usize,
}

/// What the contact carries from one evaluation to the next (the model's state): per sphere, the
/// anchor of the elastic-anchor friction law, and which spheres touched the floor at the last
/// evaluation (for onset / lift-off events). The regularised laws need only the latter.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ContactState {
    pub anchors: [Anchor; MAX_SPHERES],
    /// Bit i: sphere i was in contact at the last stateful evaluation.
    pub in_contact: u32,
}

impl ContactState {
    /// Anchors ride on the floor: a moving belt carries them along by `belt_velocity · dt`.
    pub fn advance_floor(&mut self, floor: &Floor, dt: f64) {
        if floor.belt_velocity == Vec3::zeros() {
            return;
        }
        for anchor in self.anchors.iter_mut().filter(|a| a.attached) {
            anchor.point = (anchor.point() + floor.belt_velocity * dt).into();
        }
    }
}

impl ContactResult {
    /// The results of the model's spheres (the first `sphere_count` slots).
    pub fn sphere_results(&self) -> &[SphereResult] {
        &self.spheres[..self.sphere_count]
    }

    /// Elastic energy stored in the contacts, J (see [`NormalLaw::potential_energy`]).
    pub fn potential_energy(&self, model: &ContactModel) -> f64 {
        model
            .spheres
            .iter()
            .zip(self.sphere_results())
            .map(|(s, r)| model.normal_law.potential_energy(r.contact.penetration, s.radius))
            .sum()
    }

    /// Powers dissipated by the spheres in contact, W: (normal damping, friction); see
    /// [`NormalLaw::dissipated_power`] and [`FrictionForce::dissipated_power`].
    pub fn dissipated_powers(&self, model: &ContactModel) -> (f64, f64) {
        let (mut normal, mut friction) = (0.0, 0.0);
        for (sphere, r) in model.spheres.iter().zip(self.sphere_results()) {
            if r.contact.penetration > 0.0 {
                normal += model.normal_law.dissipated_power(r.contact.penetration, r.contact.penetration_rate, r.normal_force, sphere.radius);
                friction += r.friction.dissipated_power(&r.contact.slip_velocity);
            }
        }
        (normal, friction)
    }
}

fn finite(parameter: String, value: f64) -> Result<(), ParameterError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ParameterError::new(parameter, value, "finite"))
    }
}

impl ContactModel {
    /// Checks the model (sphere count, radii, law coefficients, law/geometry compatibility).
    /// The error names the FMU parameter (`sphere[i]` 1-based), its value and the allowed range.
    pub fn new(
        spheres: Vec<Sphere>,
        normal_law: NormalLaw,
        friction_law: FrictionLaw,
        floor: Floor,
        cop_force_threshold: f64,
    ) -> Result<Self, ParameterError> {
        if spheres.is_empty() || spheres.len() > MAX_SPHERES {
            return Err(ParameterError::new("spheres.count", spheres.len(), format!("1..={MAX_SPHERES}")));
        }
        normal_law.validate()?;
        friction_law.validate()?;
        for (i, sphere) in spheres.iter().enumerate() {
            let n = i + 1;
            for (axis, value) in ["x", "y", "z"].iter().zip(sphere.center.iter()) {
                finite(format!("sphere[{n}].center.{axis}"), *value)?;
            }
            let r = sphere.radius;
            if !(r.is_finite() && r >= 0.0) {
                return Err(ParameterError::new(format!("sphere[{n}].radius"), r, "finite and >= 0 (0 = point contact)"));
            }
            if normal_law.needs_radius() && r <= 0.0 {
                // f ∝ √R: a point contact would silently carry no force at all.
                return Err(ParameterError::new(
                    format!("sphere[{n}].radius"),
                    r,
                    format!(
                        "> 0 with the OpenSim Hertz normal law (f is proportional to sqrt(R), so the point contact '{}' would carry no force)",
                        sphere.name
                    ),
                ));
            }
        }
        finite("floor.height".into(), floor.height)?;
        for (axis, value) in ["x", "y", "z"].iter().zip(floor.belt_velocity.iter()) {
            finite(format!("floor.belt_velocity.{axis}"), *value)?;
        }
        // The floor plane stays at floor.height: a belt velocity across it would feed a
        // penetration rate that the geometry never shows.
        let (up_name, up_velocity) = match floor.up {
            UpAxis::Y => ("y", floor.belt_velocity.y),
            UpAxis::Z => ("z", floor.belt_velocity.z),
        };
        // 1e-9 m/s: what a rotated in-plane vector keeps across the floor (e.g. 3e-18) is no error.
        if up_velocity.abs() > BELT_UP_TOLERANCE {
            return Err(ParameterError::new(
                format!("floor.belt_velocity.{up_name}"),
                up_velocity,
                "0 (to 1e-9 m/s): a treadmill belt moves in the floor plane",
            ));
        }
        if !(cop_force_threshold.is_finite() && cop_force_threshold >= 0.0) {
            return Err(ParameterError::new("grf.cop_force_threshold", cop_force_threshold, "finite and >= 0"));
        }
        Ok(ContactModel { spheres, normal_law, friction_law, floor, cop_force_threshold })
    }

    pub fn evaluate(&self, kinematics: &FootKinematics) -> ContactResult {
        let mut result = ContactResult::default();
        self.evaluate_into(kinematics, &mut result);
        result
    }

    /// Evaluates into `result` without allocating. Slots beyond the model's spheres are reset.
    /// A stateful friction law acts as at contact onset (fresh anchors); see
    /// [`ContactModel::evaluate_stateful`].
    pub fn evaluate_into(&self, kinematics: &FootKinematics, result: &mut ContactResult) {
        // Specialised on the up axis: with n a ground axis, every dot product with n is a
        // component pick (the results are the same as with the general formulas).
        match self.floor.up {
            UpAxis::Y => self.accumulate::<1>(kinematics, None, result),
            UpAxis::Z => self.accumulate::<2>(kinematics, None, result),
        }
    }

    /// Evaluates from the contact state `state` and advances it to this evaluation: anchors
    /// are set at onset, moved while sliding and dropped at lift-off; `state.in_contact` becomes
    /// this evaluation's contact set (compare with the previous one for events).
    pub fn evaluate_stateful(&self, kinematics: &FootKinematics, state: &mut ContactState, result: &mut ContactResult) {
        match self.floor.up {
            UpAxis::Y => self.accumulate::<1>(kinematics, Some(state), result),
            UpAxis::Z => self.accumulate::<2>(kinematics, Some(state), result),
        }
    }

    /// The wrench of one segment's spheres about the segment origin (ground axes): what a
    /// forward-dynamics iteration needs, without per-sphere results or the ground reaction.
    /// A stateful friction law acts from `state`'s anchors (which are not advanced), or as at
    /// contact onset without a state (as [`ContactModel::evaluate_into`]).
    pub fn segment_wrench(&self, segment: Segment, kinematics: &SegmentKinematics, state: Option<&ContactState>) -> Wrench {
        match self.floor.up {
            UpAxis::Y => self.segment_wrench_axis::<1>(segment, kinematics, state),
            UpAxis::Z => self.segment_wrench_axis::<2>(segment, kinematics, state),
        }
    }

    fn segment_wrench_axis<const UP: usize>(&self, segment: Segment, kinematics: &SegmentKinematics, state: Option<&ContactState>) -> Wrench {
        let rotation: Matrix3<f64> = kinematics.orientation.to_rotation_matrix().into_inner();
        let mut wrench = Wrench::default();
        for (i, sphere) in self.spheres.iter().enumerate().filter(|(_, s)| s.segment == segment) {
            let (contact, arm) = sphere_plane_axis::<UP>(&sphere.center, sphere.radius, &rotation, kinematics, &self.floor);
            let f_n = self.normal_law.normal_force(contact.penetration, contact.penetration_rate, sphere.radius);
            if f_n != 0.0 {
                let friction = match (&self.friction_law, state) {
                    (FrictionLaw::ElasticAnchor(law), Some(state)) if f_n > 0.0 => law.friction::<UP>(f_n, &contact.point, &contact.slip_velocity, &mut state.anchors[i].clone()),
                    (law, _) => law.friction(f_n, &contact.slip_velocity),
                };
                let mut force = friction.force;
                force[UP] += f_n;
                wrench.force += force;
                wrench.moment += arm.cross(&force);
            }
        }
        wrench
    }

    #[inline(always)]
    fn accumulate<const UP: usize>(&self, kinematics: &FootKinematics, mut state: Option<&mut ContactState>, result: &mut ContactResult) {
        // One rotation matrix per segment, not one quaternion rotation per sphere.
        let hindfoot_rotation: Matrix3<f64> = kinematics.hindfoot.orientation.to_rotation_matrix().into_inner();
        let toes_rotation: Matrix3<f64> = kinematics.toes.orientation.to_rotation_matrix().into_inner();

        let mut hindfoot = Wrench::default();
        let mut toes = Wrench::default();
        let mut contacts = 0;

        let count = self.spheres.len().min(MAX_SPHERES);
        let mut in_contact = 0u32;
        let acts_out_of_contact = self.normal_law.is_smooth();
        for (i, (sphere, slot)) in self.spheres.iter().zip(result.spheres.iter_mut()).enumerate() {
            let (segment, rotation, wrench) = match sphere.segment {
                Segment::Hindfoot => (&kinematics.hindfoot, &hindfoot_rotation, &mut hindfoot),
                Segment::Toes => (&kinematics.toes, &toes_rotation, &mut toes),
            };
            let (contact, arm) = sphere_plane_axis::<UP>(&sphere.center, sphere.radius, rotation, segment, &self.floor);
            // Written field by field into the slot: no intermediate copy of the result.
            slot.contact = contact;
            if contact.in_contact {
                contacts += 1;
                in_contact |= 1 << i;
            }
            // 0 out of contact but for the smooth law, which acts at every penetration.
            let f_n = if contact.in_contact || acts_out_of_contact {
                self.normal_law.normal_force(contact.penetration, contact.penetration_rate, sphere.radius)
            } else {
                0.0
            };
            let anchor = state.as_deref_mut().map(|s| &mut s.anchors[i]);
            if f_n != 0.0 {
                // Where a non-smooth normal law gives f ≤ 0 (fast withdrawal), no friction either;
                // the smooth law's friction follows its (slightly negative) pull, as OpenSim's.
                let friction = match (&self.friction_law, anchor) {
                    (FrictionLaw::ElasticAnchor(law), Some(anchor)) if f_n > 0.0 => {
                        law.friction::<UP>(f_n, &contact.point, &contact.slip_velocity, anchor)
                    }
                    (FrictionLaw::ElasticAnchor(_), Some(anchor)) => {
                        // An anchor holds only under a pushing normal force.
                        *anchor = Anchor::default();
                        FrictionForce::default()
                    }
                    (law, _) => law.friction(f_n, &contact.slip_velocity),
                };
                let mut force = friction.force; // tangential
                force[UP] += f_n;
                slot.normal_force = f_n;
                slot.friction = friction;
                slot.force = force;
                wrench.force += force;
                wrench.moment += arm.cross(&force);
            } else {
                slot.normal_force = 0.0;
                slot.friction = FrictionForce::default();
                slot.force = Vec3::zeros();
                if let Some(anchor) = anchor {
                    // Off the floor or unloaded: the next touch-down sets a new anchor.
                    *anchor = Anchor::default();
                }
            }
        }
        if let Some(state) = state {
            state.in_contact = in_contact;
        }
        for slot in result.spheres[count..].iter_mut() {
            *slot = SphereResult::default();
        }

        // Σ P_i × f_i from the segment wrenches: M_O = M_r + r × F for each segment.
        let moment_about_origin = hindfoot.moment
            + kinematics.hindfoot.position.cross(&hindfoot.force)
            + toes.moment
            + kinematics.toes.position.cross(&toes.force);
        result.sphere_count = count;
        result.hindfoot = hindfoot;
        result.toes = toes;
        result.ground = ground_reaction(
            hindfoot.force + toes.force,
            moment_about_origin,
            &self.floor,
            self.cop_force_threshold,
            kinematics.hindfoot.position,
        );
        result.contacts = contacts;
    }
}

#[cfg(test)]
mod tests {
    use super::super::presets::sphere_preset;
    use super::super::{friction_study_table_1, Quaternion};
    use super::*;
    use nalgebra::{Rotation3, Unit};

    fn y_floor() -> Floor {
        Floor { height: 0.0, up: UpAxis::Y, belt_velocity: Vec3::zeros() }
    }

    fn opensim_friction() -> FrictionLaw {
        FrictionLaw::OpenSim { static_coefficient: 0.8, dynamic_coefficient: 0.8, viscous_coefficient: 0.5, transition_velocity: 0.2 }
    }

    fn hertz() -> NormalLaw {
        NormalLaw::OpenSimHertz { modulus: 1e6, dissipation: 2.0 }
    }

    /// A general moving pose of the foot: both segments translated, rotated and spinning.
    fn moving_foot() -> FootKinematics {
        let q_h = Quaternion::from_axis_angle(&Unit::new_normalize(Vec3::new(0.1, 0.2, 1.0)), -0.05);
        let q_t = Quaternion::from_axis_angle(&Unit::new_normalize(Vec3::new(-0.05, 0.1, 1.0)), -0.25);
        FootKinematics {
            hindfoot: SegmentKinematics {
                position: Vec3::new(0.3, 0.032, 0.1),
                orientation: q_h,
                velocity: Vec3::new(0.05, -0.1, 0.02),
                angular_velocity: Vec3::new(0.3, -0.5, 1.2),
            },
            toes: SegmentKinematics {
                position: Vec3::new(0.48, 0.03, 0.1),
                orientation: q_t,
                velocity: Vec3::new(-0.02, -0.05, 0.01),
                angular_velocity: Vec3::new(0.1, 0.4, -2.0),
            },
        }
    }

    #[test]
    fn segment_wrench_is_the_evaluations_segment_wrench() {
        // The paper's larger spheres sit higher in the segment frames: lower that foot.
        for (preset, drop) in [("opensim-moco-6", 0.0), ("foot-model-paper-9", 0.03)] {
            let mut kin = moving_foot();
            kin.hindfoot.position.y -= drop;
            kin.toes.position.y -= drop;
            let model = ContactModel::new(sphere_preset(preset).unwrap(), hertz(), opensim_friction(), y_floor(), 1.0).unwrap();
            let r = model.evaluate(&kin);
            assert!(r.toes.force.norm() > 0.0 && r.hindfoot.force.norm() > 0.0, "{preset}: both segments in contact");
            for (segment, wrench) in [(Segment::Hindfoot, r.hindfoot), (Segment::Toes, r.toes)] {
                let w = model.segment_wrench(segment, kin.segment(segment), None);
                assert!((w.force - wrench.force).norm() < 1e-12 && (w.moment - wrench.moment).norm() < 1e-12, "{preset} {segment:?}");
            }
            // With the stateful law: from the anchors of an earlier pose, as the stateful
            // evaluation from the same anchors (which it does not advance).
            let law = FrictionLaw::ElasticAnchor(super::super::ElasticAnchor { static_coefficient: 0.8, kinetic_coefficient: 0.6, stiffness: 2e5, damping: 500.0 });
            let model = ContactModel::new(model.spheres.clone(), hertz(), law, y_floor(), 1.0).unwrap();
            let mut earlier = kin;
            earlier.toes.position.x -= 0.002;
            earlier.hindfoot.position.x -= 0.001;
            let mut state = ContactState::default();
            model.evaluate_stateful(&earlier, &mut state, &mut ContactResult::default());
            let before = state;
            let mut r = ContactResult::default();
            model.evaluate_stateful(&kin, &mut state, &mut r);
            for (segment, wrench) in [(Segment::Hindfoot, r.hindfoot), (Segment::Toes, r.toes)] {
                let w = model.segment_wrench(segment, kin.segment(segment), Some(&before));
                assert!((w.force - wrench.force).norm() < 1e-12 && (w.moment - wrench.moment).norm() < 1e-12, "{preset} {segment:?} stateful");
            }
        }
    }

    #[test]
    fn evaluate_sums_the_spheres_consistently() {
        let model = ContactModel::new(sphere_preset("opensim-moco-6").unwrap(), hertz(), opensim_friction(), y_floor(), 1.0).unwrap();
        let kin = moving_foot();
        let r = model.evaluate(&kin);
        assert_eq!(r.sphere_count, 6);
        assert!(r.contacts >= 3, "contacts {}", r.contacts);
        let mut force = Vec3::zeros();
        let mut moment = Vec3::zeros();
        for (s, res) in model.spheres.iter().zip(r.sphere_results()) {
            // Each sphere checked against the stand-alone functions.
            let k = super::super::geometry::sphere_plane(s, kin.segment(s.segment), &model.floor);
            assert!((k.penetration - res.contact.penetration).abs() < 1e-15);
            let f_n = hertz().normal_force(k.penetration, k.penetration_rate, s.radius);
            assert_eq!(res.normal_force, if k.in_contact { f_n } else { 0.0 });
            force += res.force;
            moment += res.contact.point.cross(&res.force);
        }
        assert!((r.ground.force - force).norm() < 1e-12);
        assert!((r.ground.moment - moment).norm() < 1e-12);
        assert!((r.hindfoot.force + r.toes.force - force).norm() < 1e-12);
        // Segment moments about their origins shift to the same moment about the ground origin.
        let m = r.hindfoot.shifted(&kin.hindfoot.position, &Vec3::zeros()).moment
            + r.toes.shifted(&kin.toes.position, &Vec3::zeros()).moment;
        assert!((m - moment).norm() < 1e-12);
        assert!(r.ground.cop_valid);
        assert!(r.ground.cop.y.abs() < 1e-15);
        assert!(r.spheres[6..].iter().all(|s| *s == SphereResult::default()));
    }

    #[test]
    fn unused_slots_are_reset_and_no_contact_is_finite() {
        let model = ContactModel::new(sphere_preset("friction-study-5").unwrap(), NormalLaw::LinearSpring { stiffness: 1.5e4, damping: 1e5, damping_exponent: 1.0 }, friction_study_table_1(), y_floor(), 1.0).unwrap();
        let mut r = ContactResult::default();
        r.spheres[10].normal_force = 5.0;
        let mut kin = moving_foot();
        kin.hindfoot.position.y = 0.5;
        kin.toes.position.y = 0.5;
        model.evaluate_into(&kin, &mut r);
        assert_eq!(r.spheres[10], SphereResult::default());
        assert_eq!(r.contacts, 0);
        assert_eq!(r.ground.force, Vec3::zeros());
        assert!(!r.ground.cop_valid);
        // Fallback: the hindfoot origin projected onto the floor.
        assert_eq!(r.ground.cop, Vec3::new(kin.hindfoot.position.x, 0.0, kin.hindfoot.position.z));
        assert!(r.sphere_results().iter().all(|s| s.contact.penetration < 0.0));
    }

    /// Rotation taking the Y-up scene to the Z-up one: x stays, y → z, z → −y.
    fn y_to_z() -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Vec3::x_axis(), std::f64::consts::FRAC_PI_2)
    }

    fn rotate_segment(rot: &Rotation3<f64>, s: &SegmentKinematics) -> SegmentKinematics {
        SegmentKinematics {
            position: rot * s.position,
            orientation: Quaternion::from_rotation_matrix(rot) * s.orientation,
            velocity: rot * s.velocity,
            angular_velocity: rot * s.angular_velocity,
        }
    }

    #[test]
    fn y_up_and_z_up_agree_up_to_the_rotation() {
        let rot = y_to_z();
        for preset in ["opensim-moco-6", "foot-model-paper-9"] {
            let mut floor_y = y_floor();
            floor_y.height = 0.004;
            floor_y.belt_velocity = Vec3::new(-1.1, 0.0, 0.05);
            let floor_z = Floor { height: 0.004, up: UpAxis::Z, belt_velocity: rot * floor_y.belt_velocity };
            let spheres = sphere_preset(preset).unwrap();
            let law = NormalLaw::HuntCrossley { stiffness: 2e5, exponent: 1.5, damping: 3e5 };
            let fric = FrictionLaw::CoulombViscous { coulomb: 0.8, viscous: 20.0, transition_velocity: 0.05 };
            let model_y = ContactModel::new(spheres.clone(), law, fric, floor_y, 1.0).unwrap();
            let model_z = ContactModel::new(spheres, law, fric, floor_z, 1.0).unwrap();
            let mut kin_y = moving_foot();
            if preset == "foot-model-paper-9" {
                // Its spheres sit higher on the segments (bottoms near the sole plane).
                kin_y.hindfoot.position.y -= 0.03;
                kin_y.toes.position.y -= 0.03;
            }
            let kin_z = FootKinematics { hindfoot: rotate_segment(&rot, &kin_y.hindfoot), toes: rotate_segment(&rot, &kin_y.toes) };
            let (ry, rz) = (model_y.evaluate(&kin_y), model_z.evaluate(&kin_z));
            assert!(ry.contacts > 0);
            assert_eq!(ry.contacts, rz.contacts);
            let same = |a: Vec3, b: Vec3| (rot * a - b).norm() < 1e-10 * (1.0 + a.norm());
            for (a, b) in ry.sphere_results().iter().zip(rz.sphere_results()) {
                assert!((a.contact.penetration - b.contact.penetration).abs() < 1e-14);
                assert!((a.normal_force - b.normal_force).abs() < 1e-9);
                assert!(same(a.force, b.force) && same(a.contact.point, b.contact.point));
            }
            assert!(same(ry.ground.force, rz.ground.force));
            assert!(same(ry.ground.moment, rz.ground.moment));
            assert!(same(ry.ground.cop, rz.ground.cop));
            assert!(same(ry.hindfoot.moment, rz.hindfoot.moment) && same(ry.toes.force, rz.toes.force));
            assert!((ry.ground.free_moment - rz.ground.free_moment).abs() < 1e-10);
        }
    }

    fn two_spheres(depth_left: f64, depth_right: f64) -> (ContactModel, FootKinematics) {
        // Two equal spheres 0.1 m apart along x, symmetric about the hindfoot origin.
        let r = 0.02;
        let spheres = vec![
            Sphere::new("left", Segment::Hindfoot, Vec3::new(-0.05, r - depth_left, 0.0), r),
            Sphere::new("right", Segment::Hindfoot, Vec3::new(0.05, r - depth_right, 0.0), r),
        ];
        let model = ContactModel::new(spheres, hertz(), opensim_friction(), y_floor(), 1.0).unwrap();
        let origin = Vec3::new(0.7, 0.0, -0.2);
        let kin = FootKinematics { hindfoot: SegmentKinematics::at_rest(origin), toes: SegmentKinematics::at_rest(origin + Vec3::new(0.18, 0.1, 0.0)) };
        (model, kin)
    }

    #[test]
    fn symmetric_load_has_its_cop_at_the_midpoint() {
        let (model, kin) = two_spheres(0.004, 0.004);
        let r = model.evaluate(&kin);
        assert_eq!(r.contacts, 2);
        assert!(r.ground.cop_valid);
        assert!((r.ground.cop - Vec3::new(0.7, 0.0, -0.2)).norm() < 1e-14, "{}", r.ground.cop);
        assert!(r.ground.free_moment.abs() < 1e-12);
        // Unequal depths move the COP towards the deeper sphere, to the force-weighted mean.
        let (model, kin) = two_spheres(0.002, 0.006);
        let r = model.evaluate(&kin);
        let (f1, f2) = (r.spheres[0].normal_force, r.spheres[1].normal_force);
        let x = 0.7 + (-0.05 * f1 + 0.05 * f2) / (f1 + f2);
        assert!((r.ground.cop.x - x).abs() < 1e-14 && r.ground.cop.x > 0.7);
    }

    #[test]
    fn pure_twist_gives_a_free_moment_and_no_net_force() {
        let (model, mut kin) = two_spheres(0.004, 0.004);
        let spin = 1.5; // rad/s about the up axis through the midpoint
        kin.hindfoot.angular_velocity = Vec3::new(0.0, spin, 0.0);
        let r = model.evaluate(&kin);
        let f_n = r.spheres[0].normal_force;
        assert!(f_n > 0.0);
        // Net tangential force cancels; the normal load remains.
        assert!((r.ground.force - Vec3::new(0.0, 2.0 * f_n, 0.0)).norm() < 1e-12);
        assert!(r.spheres[0].friction.force.norm() > 1.0);
        // Free moment opposes the twist: 2 · 0.05 m · friction.
        let friction = r.spheres[0].friction.force.norm();
        assert!((r.ground.free_moment + 2.0 * 0.05 * friction).abs() < 1e-12, "{}", r.ground.free_moment);
        assert!((r.ground.cop - Vec3::new(0.7, 0.0, -0.2)).norm() < 1e-14);
        // Slip speed at each sphere: ω · 0.05 m.
        assert!((r.spheres[0].contact.slip_velocity.norm() - spin * 0.05).abs() < 1e-14);
    }

    #[test]
    fn opensim_law_gives_neither_force_while_withdrawing_fast() {
        let (model, mut kin) = two_spheres(0.004, 0.004);
        // 1 + 1.5 c δ̇ < 0 for δ̇ < −1/3 m/s with c = 2.
        kin.hindfoot.velocity = Vec3::new(0.3, 0.5, 0.0);
        let r = model.evaluate(&kin);
        assert_eq!(r.contacts, 2);
        for s in r.sphere_results() {
            assert_eq!(s.normal_force, 0.0);
            assert_eq!(s.friction, FrictionForce::default());
            assert_eq!(s.force, Vec3::zeros());
        }
    }

    #[test]
    fn new_rejects_bad_parameters_with_their_names() {
        let spheres = sphere_preset("opensim-moco-6").unwrap();
        let ok = |s: Vec<Sphere>| ContactModel::new(s, hertz(), opensim_friction(), y_floor(), 1.0);
        assert!(ok(spheres.clone()).is_ok());
        assert_eq!(ok(vec![]).unwrap_err().parameter, "spheres.count");
        let many: Vec<Sphere> = (0..17).map(|_| spheres[0].clone()).collect();
        let err = ok(many).unwrap_err();
        assert_eq!((err.parameter.as_str(), err.value.as_str()), ("spheres.count", "17"));
        let mut bad = spheres.clone();
        bad[2].radius = -0.01;
        assert_eq!(ok(bad).unwrap_err().parameter, "sphere[3].radius");
        let mut bad = spheres.clone();
        bad[4].center.z = f64::NAN;
        assert_eq!(ok(bad).unwrap_err().parameter, "sphere[5].center.z");
        let e = ContactModel::new(spheres.clone(), NormalLaw::OpenSimHertz { modulus: 0.0, dissipation: 2.0 }, opensim_friction(), y_floor(), 1.0).unwrap_err();
        assert_eq!(e.parameter, "normal.opensim.stiffness");
        let e = ContactModel::new(spheres.clone(), hertz(), FrictionLaw::OpenSim { static_coefficient: 0.8, dynamic_coefficient: 0.8, viscous_coefficient: 0.5, transition_velocity: -1.0 }, y_floor(), 1.0).unwrap_err();
        assert_eq!(e.parameter, "friction.opensim.transition_velocity");
        let mut f = y_floor();
        f.height = f64::INFINITY;
        assert_eq!(ContactModel::new(spheres.clone(), hertz(), opensim_friction(), f, 1.0).unwrap_err().parameter, "floor.height");
        assert_eq!(ok_threshold(&spheres, -1.0).unwrap_err().parameter, "grf.cop_force_threshold");
    }

    /// Treadmill: slip is measured against the belt. A foot carried by the belt (same velocity,
    /// no rotation) does not slip, so it feels the normal force only.
    #[test]
    fn a_foot_moving_with_the_belt_feels_no_friction() {
        let belt = Vec3::new(-1.25, 0.0, 0.1);
        for friction in [opensim_friction(), friction_study_table_1(), FrictionLaw::CoulombViscous { coulomb: 0.8, viscous: 20.0, transition_velocity: 0.05 }] {
            let (mut model, mut kin) = two_spheres(0.004, 0.003);
            model.friction_law = friction;
            let at_rest = model.evaluate(&kin);
            model.floor.belt_velocity = belt;
            // Standing still on a moving belt: full slip, friction drags the foot along the belt.
            let dragged = model.evaluate(&kin);
            let g = dragged.ground.force;
            assert!(g.x < -0.2 * g.y && g.z > 0.0, "{g:?}");
            kin.hindfoot.velocity = belt;
            kin.toes.velocity = belt;
            let carried = model.evaluate(&kin);
            assert_eq!(carried.contacts, 2);
            for (c, r) in carried.sphere_results().iter().zip(at_rest.sphere_results()) {
                assert_eq!(c.contact.slip_velocity, Vec3::zeros());
                assert_eq!(c.friction, FrictionForce::default());
                assert!(c.normal_force > 0.0);
                assert_eq!(c.normal_force, r.normal_force);
            }
            assert_eq!(carried.ground.force, at_rest.ground.force);
            assert_eq!((carried.ground.force.x, carried.ground.force.z), (0.0, 0.0));
        }
    }

    #[test]
    fn a_belt_velocity_across_the_floor_is_rejected() {
        let spheres = sphere_preset("opensim-moco-6").unwrap();
        let mut f = y_floor();
        f.belt_velocity = Vec3::new(-1.0, 0.2, 0.0);
        let e = ContactModel::new(spheres.clone(), hertz(), opensim_friction(), f, 1.0).unwrap_err();
        assert_eq!((e.parameter.as_str(), e.value.as_str()), ("floor.belt_velocity.y", "0.2"));
        f.up = UpAxis::Z;
        assert!(ContactModel::new(spheres.clone(), hertz(), opensim_friction(), f, 1.0).is_ok());
        f.belt_velocity.z = -0.1;
        assert_eq!(ContactModel::new(spheres, hertz(), opensim_friction(), f, 1.0).unwrap_err().parameter, "floor.belt_velocity.z");
    }

    fn ok_threshold(spheres: &[Sphere], t: f64) -> Result<ContactModel, ParameterError> {
        ContactModel::new(spheres.to_vec(), hertz(), opensim_friction(), y_floor(), t)
    }

    #[test]
    fn point_contacts_with_hertz_are_rejected_naming_the_sphere() {
        let points = sphere_preset("friction-study-5").unwrap();
        let err = ContactModel::new(points.clone(), hertz(), friction_study_table_1(), y_floor(), 1.0).unwrap_err();
        assert_eq!(err.parameter, "sphere[1].radius");
        assert_eq!(err.value, "0");
        assert!(err.allowed.contains("heel"), "{}", err.allowed);
        // The same points are fine with the laws that do not depend on R.
        let linear = NormalLaw::LinearSpring { stiffness: 1.5e4, damping: 1e5, damping_exponent: 1.0 };
        assert!(ContactModel::new(points, linear, friction_study_table_1(), y_floor(), 1.0).is_ok());
    }

    #[test]
    fn potential_energy_of_a_result() {
        let (model, kin) = two_spheres(0.004, 0.002);
        let r = model.evaluate(&kin);
        let expected = hertz().potential_energy(0.004, 0.02) + hertz().potential_energy(0.002, 0.02);
        assert!((r.potential_energy(&model) - expected).abs() < 1e-12 * expected.max(1.0));
    }
}
