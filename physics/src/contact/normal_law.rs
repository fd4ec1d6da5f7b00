//! Normal force laws (DESIGN §1.3). All give f_n ≥ 0.
//!
//! Each law maps the penetration δ (m), its rate δ̇ (m/s, > 0 while penetrating deeper) and
//! the sphere radius R (m) to the magnitude of the normal force (N) on the foot, along the
//! floor normal. None of them is a volumetric model: a sphere carries one point force, so the
//! pressure distribution under the sole is represented only by the number and placement of
//! spheres, and the spheres do not interact with each other. All but the smooth law are clamped
//! at zero: the floor only pushes (no adhesion), which makes the force non-smooth where the
//! damping term would pull during fast withdrawal. The smooth law ([`NormalLaw::Smooth`],
//! OpenSim's `SmoothSphereHalfSpaceForce`) replaces every switch by a tanh blend, as OpenSim
//! does: it acts (weakly) before contact and pulls slightly during fast withdrawal.
use super::ParameterError;

/// How the Hunt–Crossley hysteresis damping χ is obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DampingModel {
    /// χ is given directly.
    Direct,
    /// Hunt & Crossley 1975: χ = 3K(1−e)/(2 v0). Derived for e near 1.
    HuntCrossley,
    /// Lankarani & Nikravesh 1990: χ = 3K(1−e²)/(4 v0). Valid only for e near 1 (≳ 0.8).
    LankaraniNikravesh,
    /// Flores et al. 2011: χ = 8K(1−e)/(5 e v0). Meant for soft contacts and the whole range
    /// of e; still an approximation (at e = 0.5 and m = 1.5 the simulated restitution is 0.470).
    Flores,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NormalLaw {
    /// Hunt–Crossley (foot-model paper, Moreira, Silva & Flores 2010):
    /// f_n = K δ^m + χ δ^m δ̇ = δ^m (K + χ δ̇).
    ///
    /// Units: K in N/m^m, m dimensionless (1.5 = Hertz for a sphere), χ in N·s/m^(m+1).
    /// The damping vanishes with δ, so the force is continuous at contact onset (no impact
    /// jump), and the energy lost per impact grows with the impact velocity, as restitution
    /// models assume (see [`hysteresis_damping`]). Cannot represent: the radius dependence of
    /// Hertz stiffness (K is per sphere-independent, unlike [`NormalLaw::OpenSimHertz`]),
    /// adhesion, viscoelastic creep of the heel pad.
    HuntCrossley { stiffness: f64, exponent: f64, damping: f64 },
    /// Linear spring, penetration-dependent damping (friction study, Eq. 1):
    /// f_n = max(0, k δ + χ δ^p δ̇).
    ///
    /// Units: k in N/m, χ in N·s/m^(p+1), p dimensionless (the study's "c a nonlinear function
    /// of the pseudo-penetration"; p = 1 by default, p = 0 gives a plain Kelvin–Voigt damper,
    /// which jumps at contact onset). Study's Table 1: k = 1.5e4 N/m. Cannot represent the
    /// stiffening of soft tissue with depth, nor any radius dependence.
    LinearSpring { stiffness: f64, damping: f64, damping_exponent: f64 },
    /// OpenSim-compatible Hertz with Hunt–Crossley dissipation (Simbody `HuntCrossleyForce`,
    /// used by OpenSim's `HuntCrossleyForce`):
    /// f = (√2/3) E √R δ^1.5 (1 + 1.5 c δ̇).
    ///
    /// Units: E the plane-strain modulus in N/m² (Pa), c the dissipation in s/m, R in m.
    /// Simbody combines two surfaces as k = k1 k2/(k1 + k2) with k_i = E_i^(2/3) and evaluates
    /// fH = 4/3 k δ √(R k δ); with the same E on sphere and floor (as OpenSim assigns) this is
    /// the formula above. Where f ≤ 0 the sphere carries neither normal nor friction force.
    /// Cannot represent point contacts (f ∝ √R: R = 0 carries nothing; `ContactModel::new`
    /// rejects it) nor different materials on foot and floor (one E for both).
    OpenSimHertz { modulus: f64, dissipation: f64 },
    /// OpenSim's `SmoothSphereHalfSpaceForce` (Simbody, after Serrancolí et al. 2019; used by
    /// Moco's examples and Falisse's predictive simulations), written as Simbody computes it:
    /// with k = E^(2/3)/2, ε the constant_contact_force, b_d the hertz_smoothing and b_v the
    /// hunt_crossley_smoothing,
    /// f_H = (4/3) k √(R k) (δ² + ε)^(3/4) · (1 + tanh(b_d δ))/2,
    /// f = f_H (1 + 1.5 c δ̇) · (1 + tanh(b_v (δ̇ + 2/(3c))))/2.
    ///
    /// Units: E in Pa, c in s/m, ε in m² (despite its OpenSim name, it is added to δ²), b_d in
    /// 1/m, b_v in s/m. With equal E this is [`NormalLaw::OpenSimHertz`] smoothed: the same
    /// (√2/3) E √R δ^1.5 deep in contact. Evaluated at every δ (no contact switch, no clamp):
    /// √ε ≈ 3.2 mm of effective depth at the default ε (7.5 N at δ = 0 for E = 1e6, R = 0.035),
    /// 0.2 N at 1 cm clearance; during withdrawal faster than 2/(3c) the force turns slightly
    /// negative (at most ~0.8 % of f_H with the defaults), as in OpenSim.
    Smooth { stiffness: f64, dissipation: f64, constant_contact_force: f64, hertz_smoothing: f64, hunt_crossley_smoothing: f64 },
}

/// χ from a restitution coefficient `e` and impact velocity `v0` for stiffness `k`; `direct`
/// is returned for [`DampingModel::Direct`]. The caller guarantees e in (0, 1] and v0 > 0
/// (the engine floors a measured v0, e.g. at 0.01 m/s).
///
/// Units follow the Hunt–Crossley law: K in N/m^m, v0 in m/s, χ in N·s/m^(m+1).
pub fn hysteresis_damping(model: DampingModel, stiffness: f64, restitution: f64, impact_velocity: f64, direct: f64) -> f64 {
    let (k, e, v0) = (stiffness, restitution, impact_velocity);
    match model {
        DampingModel::Direct => direct,
        DampingModel::HuntCrossley => 3.0 * k * (1.0 - e) / (2.0 * v0),
        DampingModel::LankaraniNikravesh => 3.0 * k * (1.0 - e * e) / (4.0 * v0),
        DampingModel::Flores => 8.0 * k * (1.0 - e) / (5.0 * e * v0),
    }
}

/// δ^m with exact fast paths for the common exponents (powf costs ~20 ns; the model is benchmarked).
#[inline]
fn power(delta: f64, exponent: f64) -> f64 {
    if exponent == 1.5 {
        delta * delta.sqrt()
    } else if exponent == 1.0 {
        delta
    } else if exponent == 0.0 {
        1.0
    } else if exponent == 2.0 {
        delta * delta
    } else {
        delta.powf(exponent)
    }
}

/// (√2/3): the Simbody Hertz factor for equal materials on sphere and plane.
const OPENSIM_HERTZ_FACTOR: f64 = std::f64::consts::SQRT_2 / 3.0;

fn check(ok: bool, parameter: &str, value: f64, allowed: &str) -> Result<(), ParameterError> {
    if ok {
        Ok(())
    } else {
        Err(ParameterError::new(parameter, value, allowed))
    }
}

impl NormalLaw {
    /// Hunt–Crossley law, checked (see [`NormalLaw::validate`]).
    pub fn hunt_crossley(stiffness: f64, exponent: f64, damping: f64) -> Result<Self, ParameterError> {
        let law = NormalLaw::HuntCrossley { stiffness, exponent, damping };
        law.validate().map(|_| law)
    }

    /// Linear-spring law, checked.
    pub fn linear_spring(stiffness: f64, damping: f64, damping_exponent: f64) -> Result<Self, ParameterError> {
        let law = NormalLaw::LinearSpring { stiffness, damping, damping_exponent };
        law.validate().map(|_| law)
    }

    /// OpenSim Hertz law, checked.
    pub fn opensim_hertz(modulus: f64, dissipation: f64) -> Result<Self, ParameterError> {
        let law = NormalLaw::OpenSimHertz { modulus, dissipation };
        law.validate().map(|_| law)
    }

    /// Checks the coefficients; the error names the FMU parameter. Stiffnesses finite and
    /// positive, damping finite and ≥ 0, Hunt–Crossley exponent in [1, 3], damping exponent in [0, 3];
    /// the smooth law's constant_contact_force and smoothings finite and positive (ε = 0 would
    /// make the slip speed of its friction partner 0/0 at rest).
    pub fn validate(&self) -> Result<(), ParameterError> {
        const POSITIVE: &str = "finite and > 0";
        const NON_NEGATIVE: &str = "finite and >= 0";
        match *self {
            NormalLaw::HuntCrossley { stiffness, exponent, damping } => {
                check(stiffness.is_finite() && stiffness > 0.0, "normal.hunt_crossley.stiffness", stiffness, POSITIVE)?;
                check((1.0..=3.0).contains(&exponent), "normal.hunt_crossley.exponent", exponent, "in [1, 3]")?;
                check(damping.is_finite() && damping >= 0.0, "normal.hunt_crossley.damping", damping, NON_NEGATIVE)
            }
            NormalLaw::LinearSpring { stiffness, damping, damping_exponent } => {
                check(stiffness.is_finite() && stiffness > 0.0, "normal.linear.stiffness", stiffness, POSITIVE)?;
                check(damping.is_finite() && damping >= 0.0, "normal.linear.damping", damping, NON_NEGATIVE)?;
                check((0.0..=3.0).contains(&damping_exponent), "normal.linear.damping_exponent", damping_exponent, "in [0, 3]")
            }
            NormalLaw::OpenSimHertz { modulus, dissipation } => {
                check(modulus.is_finite() && modulus > 0.0, "normal.opensim.stiffness", modulus, POSITIVE)?;
                check(dissipation.is_finite() && dissipation >= 0.0, "normal.opensim.dissipation", dissipation, NON_NEGATIVE)
            }
            NormalLaw::Smooth { stiffness, dissipation, constant_contact_force, hertz_smoothing, hunt_crossley_smoothing } => {
                check(stiffness.is_finite() && stiffness > 0.0, "normal.smooth.stiffness", stiffness, POSITIVE)?;
                check(dissipation.is_finite() && dissipation >= 0.0, "normal.smooth.dissipation", dissipation, NON_NEGATIVE)?;
                check(constant_contact_force.is_finite() && constant_contact_force > 0.0, "normal.smooth.constant_contact_force", constant_contact_force, POSITIVE)?;
                check(hertz_smoothing.is_finite() && hertz_smoothing > 0.0, "normal.smooth.hertz_smoothing", hertz_smoothing, POSITIVE)?;
                check(hunt_crossley_smoothing.is_finite() && hunt_crossley_smoothing > 0.0, "normal.smooth.hunt_crossley_smoothing", hunt_crossley_smoothing, POSITIVE)
            }
        }
    }

    /// True when the law's force is proportional to √R, so a point contact (R = 0) carries nothing.
    pub fn needs_radius(&self) -> bool {
        matches!(self, NormalLaw::OpenSimHertz { .. } | NormalLaw::Smooth { .. })
    }

    /// True for the smooth law: it acts at every penetration, also before contact (δ ≤ 0).
    pub fn is_smooth(&self) -> bool {
        matches!(self, NormalLaw::Smooth { .. })
    }

    /// Normal force for penetration δ, rate δ̇ and sphere radius R. The non-smooth laws give
    /// 0 for δ ≤ 0 (NaN counts as no contact) and where they would give ≤ 0; the smooth law
    /// its value at every δ.
    /// The same value as [`NormalLaw::normal_force_partials`]`.0`, bit for bit, without the
    /// partials: the contact model evaluates it for every sphere of every step.
    #[inline]
    pub fn normal_force(&self, penetration: f64, penetration_rate: f64, radius: f64) -> f64 {
        let (delta, rate) = (penetration, penetration_rate);
        let f = match *self {
            NormalLaw::Smooth { .. } => return self.normal_force_partials(delta, rate, radius).0,
            _ if delta.is_nan() || delta <= 0.0 => return 0.0,
            NormalLaw::HuntCrossley { stiffness, exponent, damping } => power(delta, exponent) * (stiffness + damping * rate),
            NormalLaw::LinearSpring { stiffness, damping, damping_exponent } => stiffness * delta + damping * power(delta, damping_exponent) * rate,
            NormalLaw::OpenSimHertz { modulus, dissipation } => {
                OPENSIM_HERTZ_FACTOR * modulus * radius.max(0.0).sqrt() * delta * delta.sqrt() * (1.0 + 1.5 * dissipation * rate)
            }
        };
        if f > 0.0 {
            f
        } else {
            0.0
        }
    }

    /// (f, ∂f/∂δ, ∂f/∂δ̇) at (δ, δ̇, R). Where a non-smooth law is switched off (δ ≤ 0, or the
    /// clamp at f ≤ 0) the partials are those of the zero branch (0, 0); at δ = 0 exactly, too.
    /// The linear spring's force is continuous at onset but its slope jumps from 0 to k there;
    /// Hunt–Crossley (m > 1) and Hertz have continuous slopes at onset, and all jump at the clamp.
    #[inline]
    pub fn normal_force_partials(&self, penetration: f64, penetration_rate: f64, radius: f64) -> (f64, f64, f64) {
        let (delta, rate) = (penetration, penetration_rate);
        let (f, d_delta, d_rate) = match *self {
            NormalLaw::Smooth { stiffness, dissipation, constant_contact_force, hertz_smoothing, hunt_crossley_smoothing } => {
                // Not clamped and not switched: OpenSim's value and slopes at every δ.
                let (f_hertz, d_hertz) = smooth_hertz(stiffness, constant_contact_force, hertz_smoothing, delta, radius);
                let c = dissipation;
                let damping = 1.0 + 1.5 * c * rate;
                // With c = 0 the blend is tanh(+∞) = 1 and its slope 0, as in Simbody.
                let t = (hunt_crossley_smoothing * (rate + 2.0 / (3.0 * c))).tanh();
                let blend = 0.5 + 0.5 * t;
                let d_blend = 0.5 * hunt_crossley_smoothing * (1.0 - t * t);
                return (f_hertz * damping * blend, d_hertz * damping * blend, f_hertz * (1.5 * c * blend + damping * d_blend));
            }
            _ if delta.is_nan() || delta <= 0.0 => return (0.0, 0.0, 0.0),
            NormalLaw::HuntCrossley { stiffness, exponent, damping } => {
                let p = power(delta, exponent);
                (p * (stiffness + damping * rate), exponent * p / delta * (stiffness + damping * rate), damping * p)
            }
            NormalLaw::LinearSpring { stiffness, damping, damping_exponent } => {
                let p = power(delta, damping_exponent);
                (stiffness * delta + damping * p * rate, stiffness + damping * damping_exponent * p / delta * rate, damping * p)
            }
            NormalLaw::OpenSimHertz { modulus, dissipation } => {
                let a = OPENSIM_HERTZ_FACTOR * modulus * radius.max(0.0).sqrt();
                let root = delta.sqrt();
                let damping = 1.0 + 1.5 * dissipation * rate;
                (a * delta * root * damping, 1.5 * a * root * damping, a * delta * root * 1.5 * dissipation)
            }
        };
        if f > 0.0 {
            (f, d_delta, d_rate)
        } else {
            (0.0, 0.0, 0.0)
        }
    }

    /// Power dissipated by the damping part at (δ, δ̇) when the law gives `normal_force` there,
    /// W: (f − f(δ, 0)) δ̇, the force beyond the elastic one times the rate. Its integral over a
    /// closed cycle is the energy [`NormalLaw::potential_energy`] does not give back.
    pub fn dissipated_power(&self, penetration: f64, penetration_rate: f64, normal_force: f64, radius: f64) -> f64 {
        (normal_force - self.normal_force(penetration, 0.0, radius)) * penetration_rate
    }

    /// Elastic energy stored at penetration δ (the integral of the spring part), J:
    /// K δ^(m+1)/(m+1); k δ²/2; (√2/3) E √R δ^2.5 / 2.5. Zero for δ ≤ 0. The smooth law has no
    /// closed-form integral; it gives OpenSim's approximation (2/5) f_H δ (negative for δ < 0,
    /// as in OpenSim).
    pub fn potential_energy(&self, penetration: f64, radius: f64) -> f64 {
        let delta = penetration;
        match *self {
            NormalLaw::Smooth { stiffness, constant_contact_force, hertz_smoothing, .. } => {
                0.4 * smooth_hertz(stiffness, constant_contact_force, hertz_smoothing, delta, radius).0 * delta
            }
            _ if delta.is_nan() || delta <= 0.0 => 0.0,
            NormalLaw::HuntCrossley { stiffness, exponent, .. } => stiffness * power(delta, exponent) * delta / (exponent + 1.0),
            NormalLaw::LinearSpring { stiffness, .. } => 0.5 * stiffness * delta * delta,
            NormalLaw::OpenSimHertz { modulus, .. } => {
                OPENSIM_HERTZ_FACTOR * modulus * radius.max(0.0).sqrt() * delta * delta * delta.sqrt() / 2.5
            }
        }
    }

    /// ∂/∂δ of [`NormalLaw::potential_energy`]: the elastic force f(δ, 0) (0 for δ ≤ 0, the
    /// branch taken at onset); the smooth law's (2/5)(f_H + δ ∂f_H/∂δ).
    pub fn potential_energy_slope(&self, penetration: f64, radius: f64) -> f64 {
        match *self {
            NormalLaw::Smooth { stiffness, constant_contact_force, hertz_smoothing, .. } => {
                let (f, d) = smooth_hertz(stiffness, constant_contact_force, hertz_smoothing, penetration, radius);
                0.4 * (f + d * penetration)
            }
            _ => self.normal_force(penetration, 0.0, radius),
        }
    }
}

/// The smooth law's Hertz part f_H (see [`NormalLaw::Smooth`]) in Simbody's operation order,
/// and its slope ∂f_H/∂δ.
#[inline]
fn smooth_hertz(stiffness: f64, constant_contact_force: f64, hertz_smoothing: f64, penetration: f64, radius: f64) -> (f64, f64) {
    let k = 0.5 * stiffness.powf(2.0 / 3.0);
    let scale = (4.0 / 3.0) * k * (radius * k).sqrt();
    let s = penetration * penetration + constant_contact_force;
    let root = s.sqrt();
    let g = root.powf(1.5); // (δ² + ε)^(3/4)
    let d_g = 1.5 * penetration * g / s;
    let t = (hertz_smoothing * penetration).tanh();
    let blend = 0.5 + 0.5 * t;
    let d_blend = 0.5 * hertz_smoothing * (1.0 - t * t);
    (scale * g * blend, scale * (d_g * blend + g * d_blend))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-300)
    }

    #[test]
    fn hunt_crossley_against_hertz_and_its_damping_term() {
        // Hertz sphere on a rigid plane: K = (4/3) E* √R with E* = E/(1−ν²).
        let (e_modulus, nu, r) = (2.0e6_f64, 0.45_f64, 0.03_f64);
        let k = 4.0 / 3.0 * e_modulus / (1.0 - nu * nu) * r.sqrt();
        let law = NormalLaw::HuntCrossley { stiffness: k, exponent: 1.5, damping: 0.0 };
        for delta in [1e-4_f64, 1e-3, 5e-3, 0.02] {
            let analytic = 4.0 / 3.0 * e_modulus / (1.0 - nu * nu) * (r * delta.powi(3)).sqrt();
            assert!(close(law.normal_force(delta, 0.0, r), analytic, 1e-13));
        }
        let chi = 2.0e6;
        let law = NormalLaw::HuntCrossley { stiffness: 1.0e5, exponent: 1.3, damping: chi };
        let (delta, rate) = (0.004_f64, 0.7);
        let expected = 1.0e5 * delta.powf(1.3) + chi * delta.powf(1.3) * rate;
        assert!(close(law.normal_force(delta, rate, 0.0), expected, 1e-13));
    }

    #[test]
    fn the_force_alone_is_the_force_of_the_partials_bit_for_bit() {
        let laws = [
            NormalLaw::HuntCrossley { stiffness: 1e5, exponent: 1.5, damping: 1e6 },
            NormalLaw::HuntCrossley { stiffness: 3e5, exponent: 1.3, damping: 2e5 },
            NormalLaw::LinearSpring { stiffness: 1.5e4, damping: 1e5, damping_exponent: 1.0 },
            NormalLaw::LinearSpring { stiffness: 1.5e4, damping: 1e3, damping_exponent: 0.0 },
            NormalLaw::OpenSimHertz { modulus: 1e6, dissipation: 2.0 },
            NormalLaw::Smooth { stiffness: 1e6, dissipation: 2.0, constant_contact_force: 1e-5, hertz_smoothing: 300.0, hunt_crossley_smoothing: 50.0 },
        ];
        for law in laws {
            for delta in [-0.01, -1e-4, 0.0, 1e-5, 1e-3, 0.004, 0.02, f64::NAN] {
                for rate in [-100.0, -0.3, 0.0, 0.7, 3.0] {
                    let (a, b) = (law.normal_force(delta, rate, 0.03), law.normal_force_partials(delta, rate, 0.03).0);
                    assert_eq!(a.to_bits(), b.to_bits(), "{law:?} at δ = {delta}, δ̇ = {rate}: {a} against {b}");
                }
            }
        }
    }

    #[test]
    fn forces_are_clamped_and_zero_out_of_contact() {
        let laws = [
            NormalLaw::HuntCrossley { stiffness: 1e5, exponent: 1.5, damping: 1e6 },
            NormalLaw::LinearSpring { stiffness: 1.5e4, damping: 1e5, damping_exponent: 1.0 },
            NormalLaw::OpenSimHertz { modulus: 1e6, dissipation: 2.0 },
        ];
        for law in laws {
            assert_eq!(law.normal_force(0.0, 1.0, 0.03), 0.0);
            assert_eq!(law.normal_force(-0.01, 1.0, 0.03), 0.0);
            assert_eq!(law.normal_force(f64::NAN, 1.0, 0.03), 0.0);
            // Fast withdrawal: the damping would pull; the floor does not.
            assert_eq!(law.normal_force(0.001, -100.0, 0.03), 0.0);
            assert!(law.normal_force(0.001, 0.0, 0.03) > 0.0);
        }
    }

    #[test]
    fn linear_spring_formula() {
        let law = NormalLaw::LinearSpring { stiffness: 1.5e4, damping: 3e5, damping_exponent: 1.0 };
        let (delta, rate) = (0.006, -0.02);
        assert!(close(law.normal_force(delta, rate, 0.0), 1.5e4 * delta + 3e5 * delta * rate, 1e-13));
        let law = NormalLaw::LinearSpring { stiffness: 1.5e4, damping: 50.0, damping_exponent: 0.0 };
        assert!(close(law.normal_force(delta, 0.3, 0.0), 1.5e4 * delta + 50.0 * 0.3, 1e-13));
    }

    /// Simbody's HuntCrossleyForce written out as Simbody computes it: each surface stores
    /// k_i = E^(2/3); the pair stiffness is k1·s1 with s1 = k2/(k1+k2); fH = 4/3 k δ √(R k δ);
    /// f = fH (1 + 1.5 c v_n).
    fn simbody_hunt_crossley(e: f64, c: f64, radius: f64, depth: f64, vnormal: f64) -> f64 {
        let (k1, k2) = (e.powf(2.0 / 3.0), e.powf(2.0 / 3.0));
        let s1 = k2 / (k1 + k2);
        let k = k1 * s1;
        let f_hertz = 4.0 / 3.0 * k * depth * (radius * k * depth).sqrt();
        f_hertz * (1.0 + 1.5 * c * vnormal)
    }

    #[test]
    fn opensim_hertz_matches_simbody() {
        let law = NormalLaw::OpenSimHertz { modulus: 1e6, dissipation: 2.0 };
        for &(depth, rate) in &[(1e-4, 0.0), (2e-3, 0.3), (0.01, -0.2), (0.03, 1.5), (5e-3, -0.33)] {
            let ours = law.normal_force(depth, rate, 0.035);
            let simbody = simbody_hunt_crossley(1e6, 2.0, 0.035, depth, rate).max(0.0);
            assert!((ours - simbody).abs() <= 1e-12 * simbody.max(1.0), "{depth} {rate}: {ours} vs {simbody}");
        }
        // Simbody's potential energy: 2/5 fH δ.
        let depth = 0.012;
        let pe = 0.4 * simbody_hunt_crossley(1e6, 0.0, 0.035, depth, 0.0) * depth;
        assert!(close(law.potential_energy(depth, 0.035), pe, 1e-12));
    }

    #[test]
    fn potential_energy_is_the_integral_of_the_elastic_force() {
        let laws = [
            NormalLaw::HuntCrossley { stiffness: 1e5, exponent: 1.5, damping: 1e6 },
            NormalLaw::HuntCrossley { stiffness: 3e5, exponent: 2.2, damping: 0.0 },
            NormalLaw::LinearSpring { stiffness: 1.5e4, damping: 1e5, damping_exponent: 1.0 },
            NormalLaw::OpenSimHertz { modulus: 1e6, dissipation: 2.0 },
        ];
        for law in laws {
            let (depth, r, n) = (0.01, 0.03, 20_000);
            let h = depth / n as f64;
            // Midpoint rule on the elastic force (δ̇ = 0).
            let integral: f64 = (0..n).map(|i| law.normal_force((i as f64 + 0.5) * h, 0.0, r) * h).sum();
            assert!(close(law.potential_energy(depth, r), integral, 1e-6), "{law:?}");
            assert_eq!(law.potential_energy(-0.01, r), 0.0);
        }
    }

    #[test]
    fn hysteresis_damping_models() {
        let (k, e, v0) = (2.0e5, 0.6, 0.8);
        assert_eq!(hysteresis_damping(DampingModel::Direct, k, e, v0, 123.0), 123.0);
        assert!(close(hysteresis_damping(DampingModel::HuntCrossley, k, e, v0, 0.0), 3.0 * k * 0.4 / 1.6, 1e-15));
        assert!(close(hysteresis_damping(DampingModel::LankaraniNikravesh, k, e, v0, 0.0), 3.0 * k * 0.64 / 3.2, 1e-15));
        assert!(close(hysteresis_damping(DampingModel::Flores, k, e, v0, 0.0), 8.0 * k * 0.4 / (5.0 * 0.6 * 0.8), 1e-15));
        // Perfectly elastic: no damping in any model.
        for m in [DampingModel::HuntCrossley, DampingModel::LankaraniNikravesh, DampingModel::Flores] {
            assert_eq!(hysteresis_damping(m, k, 1.0, v0, 0.0), 0.0);
        }
    }

    /// Rebound of a mass on one Hunt–Crossley sphere, semi-analytic reference: RK4 with a small
    /// step from first touch (δ = 0, δ̇ = v0) to separation (δ back to 0). Returns (v_out/v0, t_c).
    fn impact(law: &NormalLaw, mass: f64, v0: f64, gravity: f64, dt: f64) -> (f64, f64) {
        // State: penetration δ and its rate; δ̈ = g − f/m (gravity pushes deeper).
        let accel = |d: f64, r: f64| gravity - law.normal_force(d, r, 0.0) / mass;
        let (mut d, mut r, mut t) = (0.0_f64, v0, 0.0_f64);
        loop {
            let (k1d, k1r) = (r, accel(d, r));
            let (k2d, k2r) = (r + 0.5 * dt * k1r, accel(d + 0.5 * dt * k1d, r + 0.5 * dt * k1r));
            let (k3d, k3r) = (r + 0.5 * dt * k2r, accel(d + 0.5 * dt * k2d, r + 0.5 * dt * k2r));
            let (k4d, k4r) = (r + dt * k3r, accel(d + dt * k3d, r + dt * k3r));
            let d_next = d + dt / 6.0 * (k1d + 2.0 * k2d + 2.0 * k3d + k4d);
            let r_next = r + dt / 6.0 * (k1r + 2.0 * k2r + 2.0 * k3r + k4r);
            if d_next <= 0.0 && t > 0.0 {
                // Interpolate the separation instant linearly within the step.
                let s = d / (d - d_next);
                return (-(r + s * (r_next - r)) / v0, t + s * dt);
            }
            d = d_next;
            r = r_next;
            t += dt;
            assert!(t < 10.0, "no separation");
        }
    }

    #[test]
    fn drop_with_flores_damping_rebounds_at_the_restitution() {
        // A 1.33 kg hindfoot-sized mass hitting at 0.8 m/s; χ from Flores with e = 0.5.
        let (k, mass, v0, e) = (2.0e6, 1.33, 0.8, 0.5);
        let chi = hysteresis_damping(DampingModel::Flores, k, e, v0, 0.0);
        let law = NormalLaw::HuntCrossley { stiffness: k, exponent: 1.5, damping: chi };
        let (ratio, contact_time) = impact(&law, mass, v0, 0.0, 1e-7);
        assert!((ratio - e).abs() <= 0.03, "rebound ratio {ratio}");
        // Flores's closed form is an approximation: at e = 0.5, m = 1.5 the exact rebound
        // ratio of this law is 0.470 (independent of K, mass and v0).
        assert!((ratio - 0.4704).abs() < 2e-3, "rebound ratio {ratio}");
        assert!(contact_time > 0.0 && contact_time < 0.1);
        // The ratio of Flores's law depends on K, m and v0 only through χ v0/K: same result
        // for another stiffness and speed.
        let (k2, v2) = (5.0e7, 2.0);
        let law2 = NormalLaw::HuntCrossley { stiffness: k2, exponent: 1.5, damping: hysteresis_damping(DampingModel::Flores, k2, e, v2, 0.0) };
        let (ratio2, _) = impact(&law2, 0.35, v2, 0.0, 1e-8);
        assert!((ratio2 - ratio).abs() < 1e-3);
        // A real drop: the weight acts during contact too and lowers the rebound, by less
        // than its impulse over the contact (g t_c / v0). The restitution coefficient
        // describes the impact alone, which is why it is checked without gravity above.
        let (ratio_g, t_g) = impact(&law, mass, v0, 9.81, 1e-7);
        assert!(ratio_g < ratio && ratio - ratio_g < 9.81 * t_g / v0, "{ratio_g} {t_g}");
        // No damping: elastic rebound.
        let elastic = NormalLaw::HuntCrossley { stiffness: k, exponent: 1.5, damping: 0.0 };
        assert!((impact(&elastic, mass, v0, 0.0, 1e-7).0 - 1.0).abs() < 1e-6);
    }

    /// A mass dropped on each law without gravity: along the simulated motion the kinetic
    /// energy, the stored energy and the integral of the reported dissipated power add up to the
    /// energy at impact (the balance's time derivative is −P), and what the rebound loses is
    /// that integral. The smooth law is left out: its stored energy is OpenSim's approximation.
    #[test]
    fn dissipated_power_closes_the_energy_balance_of_a_drop() {
        let (mass, v0, radius, dt) = (1.33, 0.8, 0.035, 1e-7);
        let laws = [
            NormalLaw::HuntCrossley { stiffness: 2e6, exponent: 1.5, damping: 1e6 },
            NormalLaw::LinearSpring { stiffness: 1.5e4, damping: 2e4, damping_exponent: 1.0 },
            NormalLaw::OpenSimHertz { modulus: 1e6, dissipation: 2.0 },
        ];
        for law in laws {
            // State: penetration δ, its rate, energy dissipated so far E; δ̈ = −f/m, Ė = P.
            let rates = |[d, r, _]: [f64; 3]| {
                let f = law.normal_force(d, r, radius);
                [r, -f / mass, law.dissipated_power(d, r, f, radius)]
            };
            let energy = |[d, r, e]: [f64; 3]| 0.5 * mass * r * r + law.potential_energy(d, radius) + e;
            let initial = 0.5 * mass * v0 * v0;
            let (mut x, mut worst, mut steps) = ([0.0, v0, 0.0], 0.0_f64, 0);
            let add = |x: [f64; 3], k: [f64; 3], h: f64| std::array::from_fn(|i| x[i] + h * k[i]);
            loop {
                let k1 = rates(x);
                let k2 = rates(add(x, k1, 0.5 * dt));
                let k3 = rates(add(x, k2, 0.5 * dt));
                let k4 = rates(add(x, k3, dt));
                let next: [f64; 3] = std::array::from_fn(|i| x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
                if next[0] <= 0.0 {
                    break;
                }
                x = next;
                worst = worst.max((energy(x) - initial).abs());
                steps += 1;
                assert!(steps < 10_000_000, "{law:?}: no separation");
            }
            assert!(worst < 1e-9 * initial, "{law:?}: the balance is off by {worst:e} J of {initial} J");
            let (lost, dissipated) = (initial - 0.5 * mass * x[1] * x[1], x[2]);
            assert!(dissipated > 0.1 * initial, "{law:?}: the damping dissipates ({dissipated} J)");
            // At the last step in contact the stored energy is all but returned.
            assert!((lost - dissipated).abs() < 1e-4 * dissipated, "{law:?}: the rebound loses {lost} J, the power integrates to {dissipated} J");
        }
    }

    #[test]
    fn validation_names_the_parameter() {
        let err = NormalLaw::hunt_crossley(1e5, 3.5, 0.0).unwrap_err();
        assert_eq!(err.parameter, "normal.hunt_crossley.exponent");
        assert_eq!(err.value, "3.5");
        assert!(NormalLaw::hunt_crossley(0.0, 1.5, 0.0).unwrap_err().parameter == "normal.hunt_crossley.stiffness");
        assert!(NormalLaw::hunt_crossley(1e5, 1.5, -1.0).unwrap_err().parameter == "normal.hunt_crossley.damping");
        assert!(NormalLaw::linear_spring(f64::NAN, 0.0, 1.0).unwrap_err().parameter == "normal.linear.stiffness");
        assert!(NormalLaw::linear_spring(1e4, 0.0, -1.0).unwrap_err().parameter == "normal.linear.damping_exponent");
        assert!(NormalLaw::opensim_hertz(1e6, f64::INFINITY).unwrap_err().parameter == "normal.opensim.dissipation");
        assert!(NormalLaw::opensim_hertz(1e6, 2.0).is_ok());
    }
}
