//! The prescribed motion: knee point, shank orientation and ankle angle with their first and
//! second time derivatives, at any time inside a step.
use crate::contact::{Quaternion, Vec3};
use serde::{Deserialize, Serialize};

/// The unit quaternion (w, x, y, z), normalised; None for a zero or non-finite one.
pub fn unit_quaternion(w: f64, x: f64, y: f64, z: f64) -> Option<Quaternion> {
    let q = nalgebra::Quaternion::new(w, x, y, z);
    let norm = q.norm();
    (norm > 1e-9 && norm.is_finite()).then(|| Quaternion::from_quaternion(q))
}

/// The driving inputs at one instant (ground axes; the orientation body-to-ground).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DriveSample {
    pub knee_position: Vec3,
    pub knee_velocity: Vec3,
    pub knee_acceleration: Vec3,
    pub shank_orientation: Quaternion,
    pub shank_angular_velocity: Vec3,
    pub shank_angular_acceleration: Vec3,
    pub ankle_angle: f64,
    pub ankle_speed: f64,
    pub ankle_acceleration: f64,
}

impl DriveSample {
    /// Positions and velocities only (accelerations zero).
    pub fn new(knee_position: Vec3, knee_velocity: Vec3, shank_orientation: Quaternion, shank_angular_velocity: Vec3, ankle_angle: f64, ankle_speed: f64) -> Self {
        DriveSample {
            knee_position,
            knee_velocity,
            knee_acceleration: Vec3::zeros(),
            shank_orientation,
            shank_angular_velocity,
            shank_angular_acceleration: Vec3::zeros(),
            ankle_angle,
            ankle_speed,
            ankle_acceleration: 0.0,
        }
    }

    pub fn is_finite(&self) -> bool {
        let v = |x: &Vec3| x.iter().all(|c| c.is_finite());
        v(&self.knee_position)
            && v(&self.knee_velocity)
            && v(&self.knee_acceleration)
            && self.shank_orientation.coords.iter().all(|c| c.is_finite())
            && v(&self.shank_angular_velocity)
            && v(&self.shank_angular_acceleration)
            && self.ankle_angle.is_finite()
            && self.ankle_speed.is_finite()
            && self.ankle_acceleration.is_finite()
    }
}

/// Left Jacobian of SO(3) at rotation vector φ: the angular velocity (ground axes) of
/// exp([φ]) R₀ is J(φ) φ̇.
fn left_jacobian(phi: &Vec3) -> nalgebra::Matrix3<f64> {
    let theta = phi.norm();
    let k = phi.cross_matrix();
    let (a, b) = if theta < 1e-4 {
        (0.5 - theta * theta / 24.0, 1.0 / 6.0 - theta * theta / 120.0)
    } else {
        ((1.0 - theta.cos()) / (theta * theta), (theta - theta.sin()) / theta.powi(3))
    };
    nalgebra::Matrix3::identity() + k * a + k * k * b
}

/// Orientation, angular velocity and (to first order in φ) angular acceleration of
/// exp([φ]) R₀ for φ(τ) with rates φ̇, φ̈.
fn rotate(start: &Quaternion, phi: &Vec3, phi_rate: &Vec3, phi_acc: &Vec3) -> (Quaternion, Vec3, Vec3) {
    let j = left_jacobian(phi);
    (Quaternion::from_scaled_axis(*phi) * start, j * phi_rate, j * phi_acc)
}

/// A prescribed motion over a time interval.
pub trait Drive {
    fn sample(&self, t: f64) -> DriveSample;
}

/// Constant accelerations from the sample at `start` (what a co-simulation step knows: the
/// inputs at the communication point and, if the host sets them, their derivatives).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extrapolated {
    pub start: f64,
    pub sample: DriveSample,
}

impl Drive for Extrapolated {
    fn sample(&self, t: f64) -> DriveSample {
        let s = &self.sample;
        let tau = t - self.start;
        // Rotation vector φ(τ) = ω τ + ½ α τ², applied in ground axes.
        let phi = s.shank_angular_velocity * tau + s.shank_angular_acceleration * (0.5 * tau * tau);
        let phi_rate = s.shank_angular_velocity + s.shank_angular_acceleration * tau;
        let (orientation, omega, alpha) = rotate(&s.shank_orientation, &phi, &phi_rate, &s.shank_angular_acceleration);
        DriveSample {
            knee_position: s.knee_position + s.knee_velocity * tau + s.knee_acceleration * (0.5 * tau * tau),
            knee_velocity: s.knee_velocity + s.knee_acceleration * tau,
            knee_acceleration: s.knee_acceleration,
            shank_orientation: orientation,
            shank_angular_velocity: omega,
            shank_angular_acceleration: alpha,
            ankle_angle: s.ankle_angle + s.ankle_speed * tau + 0.5 * s.ankle_acceleration * tau * tau,
            ankle_speed: s.ankle_speed + s.ankle_acceleration * tau,
            ankle_acceleration: s.ankle_acceleration,
        }
    }
}

/// Cubic Hermite interpolation between two samples (positions and velocities at both ends),
/// for drivers that know the whole trajectory (the CLI driving the library with a trial).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hermite {
    pub start: f64,
    pub end: f64,
    pub a: DriveSample,
    pub b: DriveSample,
}

/// Value, derivative and second derivative at τ ∈ [0, h] of the cubic with values p0, p1
/// and slopes v0, v1 at the ends.
fn hermite(p0: f64, v0: f64, p1: f64, v1: f64, h: f64, tau: f64) -> (f64, f64, f64) {
    let s = tau / h;
    let (h00, h10, h01, h11) = (2.0 * s.powi(3) - 3.0 * s * s + 1.0, s.powi(3) - 2.0 * s * s + s, -2.0 * s.powi(3) + 3.0 * s * s, s.powi(3) - s * s);
    let (d00, d10, d01, d11) = (6.0 * s * s - 6.0 * s, 3.0 * s * s - 4.0 * s + 1.0, -6.0 * s * s + 6.0 * s, 3.0 * s * s - 2.0 * s);
    let (e00, e10, e01, e11) = (12.0 * s - 6.0, 6.0 * s - 4.0, -12.0 * s + 6.0, 6.0 * s - 2.0);
    (
        h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1,
        (d00 * p0 + d10 * h * v0 + d01 * p1 + d11 * h * v1) / h,
        (e00 * p0 + e10 * h * v0 + e01 * p1 + e11 * h * v1) / (h * h),
    )
}

fn hermite3(p0: &Vec3, v0: &Vec3, p1: &Vec3, v1: &Vec3, h: f64, tau: f64) -> (Vec3, Vec3, Vec3) {
    let mut out = (Vec3::zeros(), Vec3::zeros(), Vec3::zeros());
    for k in 0..3 {
        let (p, v, a) = hermite(p0[k], v0[k], p1[k], v1[k], h, tau);
        out.0[k] = p;
        out.1[k] = v;
        out.2[k] = a;
    }
    out
}

impl Drive for Hermite {
    fn sample(&self, t: f64) -> DriveSample {
        let h = self.end - self.start;
        let tau = (t - self.start).clamp(0.0, h);
        let (a, b) = (&self.a, &self.b);
        let (knee_position, knee_velocity, knee_acceleration) = hermite3(&a.knee_position, &a.knee_velocity, &b.knee_position, &b.knee_velocity, h, tau);
        // Orientation: rotation vector φ(τ) from a to b in ground axes, cubic in τ with
        // slopes ω_a, ω_b (the end slope to first order in φ, which is ω h ≈ 1e-3 rad here).
        let phi_end = (b.shank_orientation * a.shank_orientation.inverse()).scaled_axis();
        let (phi, phi_rate, phi_acc) = hermite3(&Vec3::zeros(), &a.shank_angular_velocity, &phi_end, &b.shank_angular_velocity, h, tau);
        let (orientation, omega, alpha) = rotate(&a.shank_orientation, &phi, &phi_rate, &phi_acc);
        let (ankle_angle, ankle_speed, ankle_acceleration) = hermite(a.ankle_angle, a.ankle_speed, b.ankle_angle, b.ankle_speed, h, tau);
        DriveSample {
            knee_position,
            knee_velocity,
            knee_acceleration,
            shank_orientation: orientation,
            shank_angular_velocity: omega,
            shank_angular_acceleration: alpha,
            ankle_angle,
            ankle_speed,
            ankle_acceleration,
        }
    }
}

/// A whole trajectory: samples at increasing times, cubic Hermite between neighbours (a
/// step may span several samples). Outside the samples it holds the end values.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    times: Vec<f64>,
    samples: Vec<DriveSample>,
}

impl Trajectory {
    /// None unless there are two or more samples at strictly increasing times.
    pub fn new(times: Vec<f64>, samples: Vec<DriveSample>) -> Option<Self> {
        (times.len() == samples.len() && times.len() >= 2 && times.windows(2).all(|w| w[0] < w[1])).then_some(Trajectory { times, samples })
    }

    /// The Hermite segment of samples k and k + 1.
    pub fn segment(&self, k: usize) -> Hermite {
        Hermite { start: self.times[k], end: self.times[k + 1], a: self.samples[k], b: self.samples[k + 1] }
    }
}

impl Drive for Trajectory {
    fn sample(&self, t: f64) -> DriveSample {
        // The segment [t_k, t_k+1] holding t (the earlier one at a sample time).
        let k = self.times.partition_point(|&x| x < t).clamp(1, self.times.len() - 1) - 1;
        self.segment(k).sample(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hermite_matches_a_cubic_and_its_derivatives() {
        let f = |t: f64| (0.3 * t.powi(3) - t * t + 2.0 * t + 1.0, 0.9 * t * t - 2.0 * t + 2.0, 1.8 * t - 2.0);
        let (t0, t1) = (0.2, 0.7);
        for tau in [0.0, 0.1, 0.25, 0.5] {
            let (p, v, a) = hermite(f(t0).0, f(t0).1, f(t1).0, f(t1).1, t1 - t0, tau);
            let e = f(t0 + tau);
            assert!((p - e.0).abs() < 1e-12 && (v - e.1).abs() < 1e-12 && (a - e.2).abs() < 1e-11);
        }
    }

    #[test]
    fn a_trajectory_is_its_hermite_segments() {
        let sample = |k: f64| DriveSample::new(Vec3::new(k, k * k, 0.0), Vec3::new(1.0, 2.0 * k, 0.0), Quaternion::from_scaled_axis(Vec3::z() * 0.1 * k), Vec3::z() * 0.1, 0.2 * k, 0.2);
        let times = vec![0.0, 1.0, 2.5];
        let trajectory = Trajectory::new(times.clone(), vec![sample(0.0), sample(1.0), sample(2.5)]).unwrap();
        for (t, k) in [(0.0, 0), (0.4, 0), (1.0, 0), (1.7, 1), (2.5, 1)] {
            assert_eq!(trajectory.sample(t), trajectory.segment(k).sample(t), "t = {t}");
        }
        assert_eq!(trajectory.sample(1.0).knee_position, Vec3::new(1.0, 1.0, 0.0));
        assert!(Trajectory::new(vec![0.0, 0.0], vec![sample(0.0), sample(0.0)]).is_none());
    }

    #[test]
    fn extrapolated_rotation_has_the_angular_velocity() {
        let s = DriveSample {
            shank_angular_acceleration: Vec3::new(3.0, -1.0, 2.0),
            ..DriveSample::new(Vec3::zeros(), Vec3::zeros(), Quaternion::from_scaled_axis(Vec3::new(0.1, 0.2, 0.3)), Vec3::new(1.0, -2.0, 4.0), 0.0, 0.0)
        };
        let d = Extrapolated { start: 1.0, sample: s };
        let (t, dt) = (1.01, 1e-6);
        let (q0, q1) = (d.sample(t - dt).shank_orientation, d.sample(t + dt).shank_orientation);
        let omega_fd = (q1 * q0.inverse()).scaled_axis() / (2.0 * dt);
        let omega = d.sample(t).shank_angular_velocity;
        assert!((omega_fd - omega).norm() < 1e-6 * omega.norm(), "{omega_fd} vs {omega}");
    }
}
