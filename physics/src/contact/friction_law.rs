//! Friction laws (DESIGN §1.4). The force opposes the slip velocity; all are regularised at 0.
//!
//! With v = |v_t| the slip speed and t = v_t / v its direction, every law gives
//! f_t = −|F(v)| t on the foot, and |F| is split into the terms the friction study plots
//! (Coulomb, Stribeck, viscous; they sum to |F|). Friction acts only where the normal force is
//! positive: with f_n ≤ 0 every term is zero, including the viscous ones that do not scale
//! with f_n (a sphere off the floor cannot be dragged). At v = 0 the force is zero. The smooth
//! law ([`FrictionLaw::Smooth`], OpenSim's `SmoothSphereHalfSpaceForce`) follows its normal
//! force wherever that is non-zero, also when it is slightly negative, as OpenSim does.
//!
//! What the regularised laws (1–3) cannot represent: sticking. Under a steady tangential load
//! the contact must slip (creep) at the speed where F(v) balances the load, so a standing foot
//! slowly slides. The stateful elastic-anchor law ([`FrictionLaw::ElasticAnchor`], see
//! [`super::anchor_friction`]) holds still; evaluated without its state (here) it acts as at
//! contact onset.
use super::anchor_friction::ElasticAnchor;
use super::{ParameterError, Vec3};

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FrictionLaw {
    /// Coulomb + viscous (foot-model paper, Moreira, Silva & Flores 2010):
    /// f_t = −(μ_c f_n r(v) + μ_d v) t, with r(v) = min(v / v_tr, 1).
    ///
    /// Units: μ_c dimensionless, μ_d in N·s/m (a force per slip speed, independent of f_n),
    /// v_tr in m/s. The paper prints the law without regularisation; r(v) is ours, so that the
    /// force is continuous at v = 0. Terms: coulomb = μ_c f_n r(v), stribeck = 0, viscous = μ_d v.
    CoulombViscous { coulomb: f64, viscous: f64, transition_velocity: f64 },
    /// Stribeck with break-away (friction study, "Analysis of friction models applied to the
    /// ground reaction forces during human gait", Eq. 2):
    /// F(v) = F_C + (F_brk − F_C) e^{−(v/v_str)²} + c_v v, with F_C = μ f_n and
    /// F_brk = breakaway_ratio · F_C; below the threshold velocity v_th the law is linear,
    /// F(v) = F(v_th) v / v_th (each term scaled by v/v_th at its v_th value, so F is
    /// continuous at v_th).
    ///
    /// Units: μ and breakaway_ratio dimensionless, v_str and v_th in m/s, c_v in N·s/m.
    /// Table 1: μ = 0.25, F_brk = 1.2 F_C, v_str = 0.85, v_th = 1e-6, c_v = 0.1, σ = 1
    /// ([`friction_study_table_1`]). `sigma` is stored but has no effect: the study prints
    /// σ = 1 without defining it (it may be a LuGre bristle stiffness or a shape exponent;
    /// neither is guessed). With v_th = 1e-6 m/s the slope below v_th is ~μ f_n/1e-6 N·s/m,
    /// a friction time constant of ~1e-8 s for a foot: stiff, needs implicit treatment.
    Stribeck { coulomb: f64, breakaway_ratio: f64, stribeck_velocity: f64, threshold_velocity: f64, viscous: f64, sigma: f64 },
    /// OpenSim-compatible (Simbody `HuntCrossleyForce`, after Hollars):
    /// f_t = f_n [min(v/v_t0, 1)(μ_d + 2(μ_s − μ_d)/(1 + (v/v_t0)²)) + μ_v v].
    ///
    /// Units: μ_s, μ_d dimensionless, μ_v in s/m (scaled by f_n), v_t0 in m/s. The static
    /// peak is reached at v = v_t0 (value μ_s f_n); above, the friction decays towards μ_d.
    /// Terms: coulomb = f_n min(..) μ_d, stribeck = f_n min(..) 2(μ_s − μ_d)/(1 + (v/v_t0)²),
    /// viscous = f_n μ_v v.
    OpenSim { static_coefficient: f64, dynamic_coefficient: f64, viscous_coefficient: f64, transition_velocity: f64 },
    /// Elastic anchor (stateful, no drift): a damped tangential spring to an anchor on the
    /// floor that slides beyond μ_s f_n with the kinetic force μ_k f_n. The whole magnitude is
    /// reported as the Coulomb (static or kinetic) term. See [`super::anchor_friction`].
    ElasticAnchor(ElasticAnchor),
    /// OpenSim's `SmoothSphereHalfSpaceForce` friction (Simbody): the Hollars law of
    /// [`FrictionLaw::OpenSim`] on the regularised slip speed v_s = √(|v_t|² + ε), directed
    /// along v_t / v_s:
    /// f_t = −f_n [min(v_s/v_t0, 1)(μ_d + 2(μ_s − μ_d)/(1 + (v_s/v_t0)²)) + μ_v v_s] v_t / v_s.
    ///
    /// Units as [`FrictionLaw::OpenSim`]; ε (m²/s² here) is the normal law's
    /// constant_contact_force, which OpenSim uses for both. Smooth at v_t = 0 (slope
    /// −f_n F(√ε)/√ε), but not at v_s = v_t0, where min(·, 1) switches: the slope of |f_t| in
    /// v_s jumps by μ_s f_n / v_t0 there. Terms: those of the Hollars law at v_s, each scaled by
    /// |v_t| / v_s (they sum to |f_t| where f_n > 0, to −|f_t| where f_n < 0).
    Smooth { static_coefficient: f64, dynamic_coefficient: f64, viscous_coefficient: f64, transition_velocity: f64, constant_contact_force: f64 },
}

/// Friction on the foot: the vector, and its magnitude split into the law's terms
/// (coulomb + stribeck + viscous = |force|; −|force| under the smooth law's small pull).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrictionForce {
    pub force: Vec3,
    pub coulomb: f64,
    pub stribeck: f64,
    pub viscous: f64,
}

impl FrictionForce {
    /// |F| = coulomb + stribeck + viscous.
    pub fn magnitude(&self) -> f64 {
        self.coulomb + self.stribeck + self.viscous
    }

    /// Power dissipated at slip velocity `slip`, W: −f·v (≥ 0 for a force opposing the slip).
    pub fn dissipated_power(&self, slip: &Vec3) -> f64 {
        -self.force.dot(slip)
    }
}

/// The friction study's Table 1 (SI): μ = 0.25, F_brk = 1.2 F_C, v_str = 0.85 m/s,
/// v_th = 1e-6 m/s, c_v = 0.1 N·s/m, σ = 1 (undefined in the study, unused).
pub fn friction_study_table_1() -> FrictionLaw {
    FrictionLaw::Stribeck {
        coulomb: 0.25,
        breakaway_ratio: 1.2,
        stribeck_velocity: 0.85,
        threshold_velocity: 1e-6,
        viscous: 0.1,
        sigma: 1.0,
    }
}

fn check(ok: bool, parameter: &str, value: f64, allowed: &str) -> Result<(), ParameterError> {
    if ok {
        Ok(())
    } else {
        Err(ParameterError::new(parameter, value, allowed))
    }
}

fn non_negative(parameter: &str, value: f64) -> Result<(), ParameterError> {
    check(value.is_finite() && value >= 0.0, parameter, value, "finite and >= 0")
}

fn positive(parameter: &str, value: f64) -> Result<(), ParameterError> {
    check(value.is_finite() && value > 0.0, parameter, value, "finite and > 0")
}

impl FrictionLaw {
    /// Coulomb + viscous law, checked (see [`FrictionLaw::validate`]).
    pub fn coulomb_viscous(coulomb: f64, viscous: f64, transition_velocity: f64) -> Result<Self, ParameterError> {
        let law = FrictionLaw::CoulombViscous { coulomb, viscous, transition_velocity };
        law.validate().map(|_| law)
    }

    /// Stribeck law, checked.
    pub fn stribeck(
        coulomb: f64,
        breakaway_ratio: f64,
        stribeck_velocity: f64,
        threshold_velocity: f64,
        viscous: f64,
        sigma: f64,
    ) -> Result<Self, ParameterError> {
        let law = FrictionLaw::Stribeck { coulomb, breakaway_ratio, stribeck_velocity, threshold_velocity, viscous, sigma };
        law.validate().map(|_| law)
    }

    /// OpenSim (Hollars) law, checked.
    pub fn opensim(
        static_coefficient: f64,
        dynamic_coefficient: f64,
        viscous_coefficient: f64,
        transition_velocity: f64,
    ) -> Result<Self, ParameterError> {
        let law = FrictionLaw::OpenSim { static_coefficient, dynamic_coefficient, viscous_coefficient, transition_velocity };
        law.validate().map(|_| law)
    }

    /// Checks the coefficients; the error names the FMU parameter. Coefficients finite and
    /// ≥ 0, velocities finite and > 0, break-away ratio ≥ 1, μ_s ≥ μ_d.
    pub fn validate(&self) -> Result<(), ParameterError> {
        match *self {
            FrictionLaw::CoulombViscous { coulomb, viscous, transition_velocity } => {
                non_negative("friction.coulomb_viscous.coulomb", coulomb)?;
                non_negative("friction.coulomb_viscous.viscous", viscous)?;
                positive("friction.coulomb_viscous.transition_velocity", transition_velocity)
            }
            FrictionLaw::Stribeck { coulomb, breakaway_ratio, stribeck_velocity, threshold_velocity, viscous, sigma } => {
                non_negative("friction.stribeck.coulomb", coulomb)?;
                check(
                    breakaway_ratio.is_finite() && breakaway_ratio >= 1.0,
                    "friction.stribeck.breakaway_ratio",
                    breakaway_ratio,
                    "finite and >= 1 (the break-away force is at least the Coulomb force)",
                )?;
                positive("friction.stribeck.stribeck_velocity", stribeck_velocity)?;
                positive("friction.stribeck.threshold_velocity", threshold_velocity)?;
                non_negative("friction.stribeck.viscous", viscous)?;
                non_negative("friction.stribeck.sigma", sigma)
            }
            FrictionLaw::OpenSim { static_coefficient, dynamic_coefficient, viscous_coefficient, transition_velocity } => {
                non_negative("friction.opensim.static", static_coefficient)?;
                non_negative("friction.opensim.dynamic", dynamic_coefficient)?;
                if static_coefficient < dynamic_coefficient {
                    return Err(ParameterError::new(
                        "friction.opensim.static",
                        static_coefficient,
                        format!(">= friction.opensim.dynamic = {dynamic_coefficient}"),
                    ));
                }
                non_negative("friction.opensim.viscous", viscous_coefficient)?;
                positive("friction.opensim.transition_velocity", transition_velocity)
            }
            FrictionLaw::ElasticAnchor(law) => law.validate(),
            FrictionLaw::Smooth { static_coefficient, dynamic_coefficient, viscous_coefficient, transition_velocity, constant_contact_force } => {
                non_negative("friction.smooth.static_friction", static_coefficient)?;
                non_negative("friction.smooth.dynamic_friction", dynamic_coefficient)?;
                non_negative("friction.smooth.viscous_friction", viscous_coefficient)?;
                positive("friction.smooth.transition_velocity", transition_velocity)?;
                positive("normal.smooth.constant_contact_force", constant_contact_force)
            }
        }
    }

    /// Whether the law carries state from one evaluation to the next.
    pub fn is_stateful(&self) -> bool {
        matches!(self, FrictionLaw::ElasticAnchor(_))
    }

    /// Friction for normal force `normal_force` (> 0) and tangential slip velocity `slip`.
    /// Zero (all terms) for `normal_force` ≤ 0 and for zero slip.
    #[inline(always)]
    pub fn friction(&self, normal_force: f64, slip: &Vec3) -> FrictionForce {
        if let FrictionLaw::Smooth { constant_contact_force, .. } = *self {
            // Any finite f_n ≠ 0, any slip: v_s > 0 always.
            if normal_force == 0.0 {
                return FrictionForce::default();
            }
            let slip_speed = (slip.norm_squared() + constant_contact_force).sqrt();
            let (coulomb, stribeck, viscous) = self.terms(normal_force, slip_speed);
            let scale = slip.norm() / slip_speed;
            return FrictionForce {
                force: slip * (-(coulomb + stribeck + viscous) / slip_speed),
                coulomb: coulomb * scale,
                stribeck: stribeck * scale,
                viscous: viscous * scale,
            };
        }
        let speed = slip.norm();
        // Written as a positive test so that NaN fails it; a zero or non-finite slip has no direction.
        let loaded_and_slipping = normal_force > 0.0 && speed > 0.0 && speed.is_finite();
        if !loaded_and_slipping {
            return FrictionForce::default();
        }
        if let FrictionLaw::ElasticAnchor(law) = self {
            return law.onset_friction(normal_force, slip);
        }
        let (coulomb, stribeck, viscous) = self.terms(normal_force, speed);
        let magnitude = coulomb + stribeck + viscous;
        FrictionForce { force: slip * (-magnitude / speed), coulomb, stribeck, viscous }
    }

    /// The law's terms (Coulomb, Stribeck, viscous), N, at slip speed `speed` ≥ 0 and normal
    /// force `normal_force` > 0.
    pub fn terms(&self, normal_force: f64, speed: f64) -> (f64, f64, f64) {
        let (f_n, v) = (normal_force, speed);
        match *self {
            FrictionLaw::CoulombViscous { coulomb, viscous, transition_velocity } => {
                (coulomb * f_n * (v / transition_velocity).min(1.0), 0.0, viscous * v)
            }
            FrictionLaw::Stribeck { coulomb, breakaway_ratio, stribeck_velocity, threshold_velocity, viscous, .. } => {
                let f_coulomb = coulomb * f_n;
                let f_breakaway = breakaway_ratio * f_coulomb;
                // Below v_th: the line from 0 to F(v_th), term by term.
                let (v_eval, scale) = if v < threshold_velocity { (threshold_velocity, v / threshold_velocity) } else { (v, 1.0) };
                let x = v_eval / stribeck_velocity;
                (
                    f_coulomb * scale,
                    (f_breakaway - f_coulomb) * (-x * x).exp() * scale,
                    viscous * v_eval * scale,
                )
            }
            FrictionLaw::OpenSim { static_coefficient, dynamic_coefficient, viscous_coefficient, transition_velocity }
            | FrictionLaw::Smooth { static_coefficient, dynamic_coefficient, viscous_coefficient, transition_velocity, .. } => {
                let ratio = v / transition_velocity;
                let ramp = f_n * ratio.min(1.0);
                (
                    ramp * dynamic_coefficient,
                    ramp * 2.0 * (static_coefficient - dynamic_coefficient) / (1.0 + ratio * ratio),
                    f_n * viscous_coefficient * v,
                )
            }
            FrictionLaw::ElasticAnchor(law) => (law.onset_friction(f_n, &Vec3::new(v, 0.0, 0.0)).coulomb, 0.0, 0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1.0)
    }

    const SPEEDS: [f64; 7] = [1e-9, 3e-7, 1e-3, 0.02, 0.2, 0.85, 3.0];

    /// Checks direction, sum of terms and that the force opposes the slip.
    fn check_vector(law: &FrictionLaw, f_n: f64, slip: Vec3, expected_magnitude: f64) {
        let f = law.friction(f_n, &slip);
        assert!(close(f.magnitude(), expected_magnitude, 1e-12), "{law:?} v={}: {} vs {expected_magnitude}", slip.norm(), f.magnitude());
        assert!(close(f.force.norm(), expected_magnitude, 1e-12));
        if expected_magnitude > 0.0 {
            let cos = f.force.dot(&slip) / (f.force.norm() * slip.norm());
            assert!((cos + 1.0).abs() < 1e-12, "not opposing the slip");
        }
    }

    #[test]
    fn coulomb_viscous_formula() {
        let (mu_c, mu_d, v_tr, f_n) = (0.8, 40.0, 0.05, 350.0);
        let law = FrictionLaw::CoulombViscous { coulomb: mu_c, viscous: mu_d, transition_velocity: v_tr };
        for v in SPEEDS {
            let slip = Vec3::new(0.6, 0.0, -0.8) * v;
            let expected = mu_c * f_n * (v / v_tr).min(1.0) + mu_d * v;
            check_vector(&law, f_n, slip, expected);
            let f = law.friction(f_n, &slip);
            assert_eq!(f.stribeck, 0.0);
            assert!(close(f.viscous, mu_d * v, 1e-14));
        }
    }

    /// The friction study's Eq. 2, written out: F(v) above v_th, the line below.
    fn stribeck_reference(mu: f64, ratio: f64, v_str: f64, v_th: f64, c_v: f64, f_n: f64, v: f64) -> f64 {
        let f_c = mu * f_n;
        let law = |v: f64| f_c + (ratio * f_c - f_c) * (-(v / v_str).powi(2)).exp() + c_v * v;
        if v >= v_th {
            law(v)
        } else {
            law(v_th) * v / v_th
        }
    }

    #[test]
    fn stribeck_formula_with_table_1() {
        let law = friction_study_table_1();
        let f_n = 600.0;
        for v in SPEEDS {
            let expected = stribeck_reference(0.25, 1.2, 0.85, 1e-6, 0.1, f_n, v);
            check_vector(&law, f_n, Vec3::new(0.0, 0.0, v), expected);
        }
        // At a high speed the Stribeck term has decayed: F → F_C + c_v v.
        let f = law.friction(f_n, &Vec3::new(10.0, 0.0, 0.0));
        assert!(close(f.coulomb, 150.0, 1e-14));
        assert!(f.stribeck < 1e-50);
        assert!(close(f.viscous, 1.0, 1e-14));
        // Just above v_th: F ≈ F_brk.
        let f = law.friction(f_n, &Vec3::new(2e-6, 0.0, 0.0));
        assert!(close(f.magnitude(), 180.0, 1e-6));
    }

    #[test]
    fn stribeck_is_continuous_at_the_threshold_velocity() {
        let v_th = 1e-3; // larger than Table 1, so the check is not lost in rounding
        let law = FrictionLaw::Stribeck { coulomb: 0.4, breakaway_ratio: 1.5, stribeck_velocity: 0.1, threshold_velocity: v_th, viscous: 20.0, sigma: 1.0 };
        let f_n = 500.0;
        let eps = 1e-12;
        let left = law.terms(f_n, v_th * (1.0 - eps));
        let at = law.terms(f_n, v_th);
        let right = law.terms(f_n, v_th * (1.0 + eps));
        for (l, (a, r)) in [left.0, left.1, left.2].iter().zip([at.0, at.1, at.2].iter().zip([right.0, right.1, right.2].iter())) {
            assert!((l - a).abs() < 1e-9 && (r - a).abs() < 1e-9, "{l} {a} {r}");
        }
        // Linear below v_th: half the speed, half the force.
        let half = law.terms(f_n, 0.5 * v_th);
        let sum = |t: (f64, f64, f64)| t.0 + t.1 + t.2;
        assert!(close(sum(half), 0.5 * sum(at), 1e-14));
        assert!(close(sum(at), stribeck_reference(0.4, 1.5, 0.1, v_th, 20.0, f_n, v_th), 1e-14));
    }

    /// Simbody's friction magnitude: f·(min(vrel, 1)(ud + 2(us − ud)/(1 + vrel²)) + uv·vslip).
    fn simbody_friction(f: f64, us: f64, ud: f64, uv: f64, vt: f64, vslip: f64) -> f64 {
        let vrel = vslip / vt;
        f * (vrel.min(1.0) * (ud + 2.0 * (us - ud) / (1.0 + vrel * vrel)) + uv * vslip)
    }

    #[test]
    fn opensim_formula_and_terms() {
        let (us, ud, uv, vt, f_n) = (0.9, 0.6, 0.5, 0.2, 420.0);
        let law = FrictionLaw::OpenSim { static_coefficient: us, dynamic_coefficient: ud, viscous_coefficient: uv, transition_velocity: vt };
        for v in SPEEDS {
            let expected = simbody_friction(f_n, us, ud, uv, vt, v);
            check_vector(&law, f_n, Vec3::new(-v, 0.0, 0.0), expected);
            let f = law.friction(f_n, &Vec3::new(-v, 0.0, 0.0));
            let ramp = (v / vt).min(1.0);
            assert!(close(f.coulomb, f_n * ramp * ud, 1e-13));
            assert!(close(f.viscous, f_n * uv * v, 1e-13));
        }
        // Peak μ_s f_n (+ viscous) at v = v_t0.
        let f = law.friction(f_n, &Vec3::new(vt, 0.0, 0.0));
        assert!(close(f.coulomb + f.stribeck, us * f_n, 1e-14));
    }

    #[test]
    fn zero_slip_and_unloaded_give_zero_and_no_nan() {
        let laws = [
            FrictionLaw::CoulombViscous { coulomb: 0.8, viscous: 10.0, transition_velocity: 0.05 },
            friction_study_table_1(),
            FrictionLaw::OpenSim { static_coefficient: 0.8, dynamic_coefficient: 0.8, viscous_coefficient: 0.5, transition_velocity: 0.2 },
        ];
        for law in laws {
            let f = law.friction(500.0, &Vec3::zeros());
            assert_eq!(f, FrictionForce::default());
            let f = law.friction(0.0, &Vec3::new(0.1, 0.0, 0.0));
            assert_eq!(f, FrictionForce::default());
            let f = law.friction(-5.0, &Vec3::new(0.1, 0.0, 0.0));
            assert_eq!(f, FrictionForce::default());
            let f = law.friction(500.0, &Vec3::new(f64::MIN_POSITIVE, 0.0, 0.0));
            assert!(f.force.iter().all(|x| x.is_finite()));
            // Tiny slip gives a tiny force (regularised), never a jump.
            let f = law.friction(500.0, &Vec3::new(1e-15, 0.0, 0.0));
            assert!(f.magnitude() < 1e-6, "{law:?}: {}", f.magnitude());
        }
    }

    #[test]
    fn validation_names_the_parameter() {
        assert_eq!(FrictionLaw::coulomb_viscous(0.8, 0.0, 0.0).unwrap_err().parameter, "friction.coulomb_viscous.transition_velocity");
        assert_eq!(FrictionLaw::coulomb_viscous(-0.1, 0.0, 0.1).unwrap_err().parameter, "friction.coulomb_viscous.coulomb");
        assert_eq!(FrictionLaw::stribeck(0.25, 0.9, 0.85, 1e-6, 0.1, 1.0).unwrap_err().parameter, "friction.stribeck.breakaway_ratio");
        assert_eq!(FrictionLaw::stribeck(0.25, 1.2, 0.85, 1e-6, 0.1, f64::NAN).unwrap_err().parameter, "friction.stribeck.sigma");
        let err = FrictionLaw::opensim(0.5, 0.8, 0.5, 0.2).unwrap_err();
        assert_eq!(err.parameter, "friction.opensim.static");
        assert!(err.allowed.contains("friction.opensim.dynamic"));
        assert!(friction_study_table_1().validate().is_ok());
    }
}
