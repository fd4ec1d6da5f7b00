//! Resultants (DESIGN §1.5): wrenches, ground reaction, centre of pressure, free moment.
//!
//! With n the floor normal and h the floor height, let M0 = M − (h n) × F be the moment about
//! the floor point h n (on the normal through the ground origin), and F_n = F·n. The centre of
//! pressure is the floor point about which the moment has no tangential part:
//! s = n × M0 / F_n, COP = h n + s, and the free moment is the remaining (up) component,
//! T = (M0 − s × F)·n. For Z-up and h = 0 this is the force-plate formula
//! X_COP = −M_y/F_n, Y_COP = M_x/F_n.
use super::{Floor, Vec3};

/// Force and moment about a stated point, ground axes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wrench {
    pub force: Vec3,
    pub moment: Vec3,
}

impl Wrench {
    /// The same wrench about `to` instead of `from`: M_to = M_from − (to − from) × F.
    pub fn shifted(&self, from: &Vec3, to: &Vec3) -> Wrench {
        Wrench { force: self.force, moment: self.moment - (to - from).cross(&self.force) }
    }
}

/// The total ground reaction on the foot.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GroundReaction {
    pub force: Vec3,
    /// About the ground origin.
    pub moment: Vec3,
    /// On the floor plane; the fallback point while `cop_valid` is false.
    pub cop: Vec3,
    pub cop_valid: bool,
    /// Up component of the moment about the COP.
    pub free_moment: f64,
}

/// Ground reaction from the total force and the moment about the ground origin. Where the
/// normal force is ≤ `threshold`, the COP is `fallback` projected onto the floor, flagged invalid.
///
/// While invalid, `free_moment` is the up component of the moment about the floor point
/// h n (M0·n), which is what a force plate reports with no load: finite, and zero when the
/// foot is off the floor. A normal force that is not finite also gives the fallback, so the
/// outputs are never NaN for finite inputs.
pub fn ground_reaction(force: Vec3, moment: Vec3, floor: &Floor, threshold: f64, fallback: Vec3) -> GroundReaction {
    let n = floor.normal();
    let floor_origin = floor.height * n;
    let moment_at_floor = moment - floor_origin.cross(&force);
    let normal_force = force.dot(&n);
    // A threshold of 0 still excludes F_n = 0 (and NaN), so the division below is safe.
    if normal_force > threshold.max(0.0) && normal_force.is_finite() {
        let s = n.cross(&moment_at_floor) / normal_force;
        GroundReaction {
            force,
            moment,
            cop: floor_origin + s,
            cop_valid: true,
            free_moment: (moment_at_floor - s.cross(&force)).dot(&n),
        }
    } else {
        GroundReaction { force, moment, cop: floor.project(&fallback), cop_valid: false, free_moment: moment_at_floor.dot(&n) }
    }
}

#[cfg(test)]
mod tests {
    use super::super::UpAxis;
    use super::*;

    fn floor(up: UpAxis, height: f64) -> Floor {
        Floor { height, up, belt_velocity: Vec3::zeros() }
    }

    /// A set of point forces, their resultant about the ground origin.
    fn resultant(loads: &[(Vec3, Vec3)]) -> (Vec3, Vec3) {
        loads.iter().fold((Vec3::zeros(), Vec3::zeros()), |(f, m), (p, fi)| (f + fi, m + p.cross(fi)))
    }

    #[test]
    fn z_up_reduces_to_the_force_plate_formula() {
        let f = floor(UpAxis::Z, 0.0);
        let force = Vec3::new(30.0, -12.0, 700.0);
        let moment = Vec3::new(21.0, -84.0, 3.0);
        let g = ground_reaction(force, moment, &f, 1.0, Vec3::zeros());
        assert!(g.cop_valid);
        assert!((g.cop.x - (-moment.y / force.z)).abs() < 1e-14);
        assert!((g.cop.y - moment.x / force.z).abs() < 1e-14);
        assert_eq!(g.cop.z, 0.0);
    }

    #[test]
    fn cop_reproduces_point_loads_and_free_moment() {
        for (up, h) in [(UpAxis::Y, 0.013), (UpAxis::Z, -0.02)] {
            let fl = floor(up, h);
            let n = fl.normal();
            // Two vertical loads on the floor plus a tangential couple (a pure twist).
            let t = if up == UpAxis::Y { Vec3::x() } else { Vec3::y() };
            let b = n.cross(&t);
            let p1 = h * n + 0.1 * t + 0.02 * b;
            let p2 = h * n + 0.3 * t - 0.04 * b;
            let loads = [
                (p1, 300.0 * n + 15.0 * b),
                (p2, 100.0 * n - 15.0 * b),
            ];
            let (force, moment) = resultant(&loads);
            let g = ground_reaction(force, moment, &fl, 1.0, Vec3::zeros());
            let expected_cop = (300.0 * p1 + 100.0 * p2) / 400.0;
            assert!((g.cop - expected_cop).norm() < 1e-13, "{up:?}: {} vs {}", g.cop, expected_cop);
            // Free moment: the twist of the ±15 N couple about n, ((p1 − p2) × 15 b)·n.
            let expected_twist = (p1 - p2).cross(&(15.0 * b)).dot(&n);
            assert!((g.free_moment - expected_twist).abs() < 1e-12, "{} vs {expected_twist}", g.free_moment);
            // The moment about the COP has no tangential part.
            let m_cop = moment - g.cop.cross(&force);
            assert!((m_cop - m_cop.dot(&n) * n).norm() < 1e-11);
        }
    }

    #[test]
    fn unloaded_gives_the_projected_fallback_never_nan() {
        let fl = floor(UpAxis::Y, 0.01);
        let fallback = Vec3::new(0.4, 0.09, -0.1);
        for force in [Vec3::zeros(), Vec3::new(0.0, 0.5, 0.0), Vec3::new(3.0, -2.0, 0.0)] {
            let g = ground_reaction(force, Vec3::new(0.2, 0.1, -0.3), &fl, 1.0, fallback);
            assert!(!g.cop_valid);
            assert!((g.cop - Vec3::new(0.4, 0.01, -0.1)).norm() < 1e-15, "{}", g.cop);
            assert!(g.free_moment.is_finite());
        }
        // Threshold 0 and a zero normal force: still no division by zero.
        let g = ground_reaction(Vec3::zeros(), Vec3::zeros(), &fl, 0.0, fallback);
        assert!(!g.cop_valid && g.cop.iter().all(|x| x.is_finite()));
        assert_eq!(g.free_moment, 0.0);
    }

    #[test]
    fn wrench_shift() {
        let w = Wrench { force: Vec3::new(1.0, 2.0, 3.0), moment: Vec3::new(0.5, 0.0, 0.0) };
        let (a, b) = (Vec3::new(0.1, 0.2, 0.3), Vec3::new(-0.5, 0.0, 1.0));
        let back = w.shifted(&a, &b).shifted(&b, &a);
        assert!((back.moment - w.moment).norm() < 1e-15);
    }
}
