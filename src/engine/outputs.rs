//! Output values from a contact result, by meaning (slots of spheres beyond the active set
//! read as zero / not in contact), and what a step of either mode outputs.

use model_description::{variables, Causality, Key, Segment, VariableType};
use serde::{Deserialize, Serialize};

use crate::contact::{ContactResult, SphereResult, Vec3};

/// Half-width of the central difference behind the output derivatives, s.
pub const OUTPUT_DERIVATIVE_STEP: f64 = 1e-6;

/// What a step of a mode leaves besides its own state: the wrenches averaged over it and what
/// it went through with but did not fully resolve (`fmi2Warning`).
pub struct StepDone {
    pub mean: Wrenches,
    pub warning: Option<String>,
}

/// The wrenches a host applies: ground reaction (force, moment about the ground origin) and
/// each segment's contact force and moment about its origin, ground axes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrenches {
    pub grf_force: [f64; 3],
    pub grf_moment: [f64; 3],
    pub hindfoot_force: [f64; 3],
    pub hindfoot_moment: [f64; 3],
    pub toes_force: [f64; 3],
    pub toes_moment: [f64; 3],
}

impl Wrenches {
    pub fn of(r: &ContactResult) -> Self {
        Wrenches {
            grf_force: r.ground.force.into(),
            grf_moment: r.ground.moment.into(),
            hindfoot_force: r.hindfoot.force.into(),
            hindfoot_moment: r.hindfoot.moment.into(),
            toes_force: r.toes.force.into(),
            toes_moment: r.toes.moment.into(),
        }
    }

    fn fields_mut(&mut self) -> [&mut [f64; 3]; 6] {
        [&mut self.grf_force, &mut self.grf_moment, &mut self.hindfoot_force, &mut self.hindfoot_moment, &mut self.toes_force, &mut self.toes_moment]
    }

    /// weight · self.
    pub fn scaled(&self, weight: f64) -> Wrenches {
        let mut out = Wrenches::default();
        out.add_scaled(self, weight);
        out
    }

    /// self += weight · other.
    pub fn add_scaled(&mut self, other: &Wrenches, weight: f64) {
        let mut other = *other;
        for (a, b) in self.fields_mut().into_iter().zip(other.fields_mut()) {
            for k in 0..3 {
                a[k] += weight * b[k];
            }
        }
    }

    /// The value of a step-averaged output (`Key::Mean*`).
    pub fn output(&self, key: Key) -> f64 {
        let pick = |v: &[f64; 3], a: model_description::Axis| v[a.index()];
        match key {
            Key::MeanGrfForce(a) => pick(&self.grf_force, a),
            Key::MeanGrfMoment(a) => pick(&self.grf_moment, a),
            Key::MeanSegmentForce(Segment::Hindfoot, a) => pick(&self.hindfoot_force, a),
            Key::MeanSegmentMoment(Segment::Hindfoot, a) => pick(&self.hindfoot_moment, a),
            Key::MeanSegmentForce(Segment::Toes, a) => pick(&self.toes_force, a),
            Key::MeanSegmentMoment(Segment::Toes, a) => pick(&self.toes_moment, a),
            other => unreachable!("{other:?} is not a step-averaged output"),
        }
    }

    pub fn grf_force(&self) -> Vec3 {
        Vec3::from(self.grf_force)
    }
}

/// Whether `key` is a step-averaged output (held between communication points).
pub fn is_step_mean(key: Key) -> bool {
    matches!(key, Key::MeanGrfForce(_) | Key::MeanGrfMoment(_) | Key::MeanSegmentForce(..) | Key::MeanSegmentMoment(..))
}


fn sphere(result: &ContactResult, i: usize) -> SphereResult {
    if i < result.sphere_count {
        result.spheres[i]
    } else {
        SphereResult::default()
    }
}

pub fn output_real(key: Key, r: &ContactResult) -> f64 {
    use model_description::Segment::*;
    match key {
        Key::GrfForce(a) => r.ground.force[a.index()],
        Key::GrfMoment(a) => r.ground.moment[a.index()],
        Key::GrfCop(a) => r.ground.cop[a.index()],
        Key::GrfFreeMoment => r.ground.free_moment,
        Key::SegmentForce(Hindfoot, a) => r.hindfoot.force[a.index()],
        Key::SegmentForce(Toes, a) => r.toes.force[a.index()],
        Key::SegmentMoment(Hindfoot, a) => r.hindfoot.moment[a.index()],
        Key::SegmentMoment(Toes, a) => r.toes.moment[a.index()],
        Key::SpherePenetration(i) => sphere(r, i).contact.penetration,
        Key::SpherePenetrationRate(i) => sphere(r, i).contact.penetration_rate,
        Key::SphereNormalForce(i) => sphere(r, i).normal_force,
        Key::SphereFriction(i, a) => sphere(r, i).friction.force[a.index()],
        Key::SphereFrictionCoulomb(i) => sphere(r, i).friction.coulomb,
        Key::SphereFrictionStribeck(i) => sphere(r, i).friction.stribeck,
        Key::SphereFrictionViscous(i) => sphere(r, i).friction.viscous,
        other => unreachable!("{other:?} is not a Real output"),
    }
}

pub fn output_integer(key: Key, r: &ContactResult) -> i32 {
    match key {
        Key::Contacts => r.contacts as i32,
        other => unreachable!("{other:?} is not an Integer output"),
    }
}

pub fn output_boolean(key: Key, r: &ContactResult) -> bool {
    match key {
        Key::GrfCopValid => r.ground.cop_valid,
        Key::SphereInContact(i) => sphere(r, i).contact.in_contact,
        other => unreachable!("{other:?} is not a Boolean output"),
    }
}

/// The first Real output that is not a finite number, with its value. Inputs far outside a
/// foot's range (a sphere 1e300 m deep, a slip of 1e150 m/s) overflow the force laws; the FMU
/// refuses them instead of handing out ±inf or NaN.
pub fn non_finite_output(r: &ContactResult) -> Option<(&'static str, f64)> {
    let finite = |v: &crate::contact::Vec3| v.x.is_finite() & v.y.is_finite() & v.z.is_finite();
    let g = &r.ground;
    let mut all = g.free_moment.is_finite() & finite(&g.force) & finite(&g.moment) & finite(&g.cop);
    all &= finite(&r.hindfoot.force) & finite(&r.hindfoot.moment) & finite(&r.toes.force) & finite(&r.toes.moment);
    for s in r.sphere_results() {
        let f = &s.friction;
        all &= s.contact.penetration.is_finite() & s.contact.penetration_rate.is_finite() & s.normal_force.is_finite();
        all &= finite(&f.force) & f.coulomb.is_finite() & f.stribeck.is_finite() & f.viscous.is_finite();
    }
    if all {
        return None;
    }
    variables()
        .iter()
        // (The dynamics mode's own outputs are checked by the dynamics mode.)
        .filter(|v| v.causality == Causality::Output && v.var_type == VariableType::Real && !matches!(v.key, Key::Dynamics(_)))
        .map(|v| (v.name.as_str(), output_real(v.key, r)))
        .find(|(_, x)| !x.is_finite())
}
