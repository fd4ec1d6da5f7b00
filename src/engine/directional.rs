//! Directional derivatives of the outputs with respect to the inputs at the current point
//! (`fmi2GetDirectionalDerivative`, FMI 2.0 Co-Simulation: Δunknowns = J · Δknowns, with the
//! knowns inputs and the unknowns Real outputs).
//!
//! **Contact mode**: analytic, from [`ContactModel::foot_jacobian`] (every per-sphere result, the
//! segment wrenches, GRF, COP, free moment; from the committed contact state, as the outputs).
//! The orientation inputs are raw quaternion components normalised on input, so their columns go
//! through the normalisation: with q̂ = (w, u) = q/|q|, a change Δq rotates the segment by
//! δθ = (2/|q|) [−u | w I + [u]×] Δq about the ground axes (the radial part of Δq does nothing).
//! The partials are computed once per point and reused while inputs, parameters and contact
//! state stay the same, so a master reading the Jacobian column by column pays for it once.
//! Step-averaged outputs are constant between communication points: derivative 0 (before the
//! first step they read the current values, and take their derivatives); the dynamics mode's
//! outputs read 0 in this mode: derivative 0.
//!
//! **Dynamics mode**: the outputs depend on the driving inputs through the re-attached chain;
//! there the derivative is the central difference of the outputs along the seed (±1e-6 in its
//! largest component), not analytic.
use nalgebra::{Matrix3, SMatrix};

use model_description::{Causality, Key, Segment, VariableType};

use crate::contact::jacobian::{spread, FootJacobian, Row12, Row24};
use crate::contact::{ContactModel, ContactState, FootKinematics};
use crate::dynamics::FootOutputs;

use super::cosimulation::{input_index, inputs, Engine, INPUT_COUNT};
use super::dynamics_mode::{drive_sample, output_real as dynamics_output, DRIVE_INPUTS};
use super::outputs::{is_step_mean, output_real};
use super::variables::variable;
use super::EngineError;

/// Inputs of the contact mode: 13 per segment.
const CONTACT_INPUTS: usize = 26;

/// Half-width of the dynamics mode's central difference, in the seed's largest component.
pub const DYNAMICS_DIFFERENCE_STEP: f64 = 1e-6;

/// The contact partials and the point they hold for.
#[derive(Debug, Clone)]
pub struct JacobianCache {
    inputs: [f64; CONTACT_INPUTS],
    state: Option<ContactState>,
    model: ContactModel,
    jacobian: FootJacobian,
    /// ∂δθ/∂(w, x, y, z) of each segment's raw orientation input.
    quaternion: [SMatrix<f64, 3, 4>; 2],
}

/// The instantaneous output a step-averaged one reads before the first step.
fn instantaneous(key: Key) -> Key {
    match key {
        Key::MeanGrfForce(a) => Key::GrfForce(a),
        Key::MeanGrfMoment(a) => Key::GrfMoment(a),
        Key::MeanSegmentForce(s, a) => Key::SegmentForce(s, a),
        Key::MeanSegmentMoment(s, a) => Key::SegmentMoment(s, a),
        other => other,
    }
}

/// ∂δθ/∂q for the raw quaternion `q` (w, x, y, z), see the module documentation.
fn quaternion_map(q: [f64; 4]) -> SMatrix<f64, 3, 4> {
    let norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let (w, u) = (q[0] / norm, nalgebra::Vector3::new(q[1], q[2], q[3]) / norm);
    let mut g = SMatrix::<f64, 3, 4>::zeros();
    g.fixed_view_mut::<3, 1>(0, 0).copy_from(&(-u));
    g.fixed_view_mut::<3, 3>(0, 1).copy_from(&(Matrix3::identity() * w + u.cross_matrix()));
    g * (2.0 / norm)
}

impl JacobianCache {
    /// The row of output `key` over the 24 segment coordinates; None: derivative 0.
    fn row(&self, key: Key) -> Option<Row24> {
        let j = &self.jacobian;
        let sphere = |i: usize, pick: &dyn Fn(&crate::contact::SphereJacobian) -> Row12| (i < j.sphere_count).then(|| j.sphere_row(i, &pick(&j.spheres[i])));
        let segment_block = |s: Segment| if s == Segment::Hindfoot { &j.hindfoot } else { &j.toes };
        Some(match key {
            Key::GrfForce(a) => j.grf_force.row(a.index()).into_owned(),
            Key::GrfMoment(a) => j.grf_moment.row(a.index()).into_owned(),
            Key::GrfCop(a) => j.cop.row(a.index()).into_owned(),
            Key::GrfFreeMoment => j.free_moment,
            Key::SegmentForce(s, a) => spread(s, &segment_block(s).row(a.index()).into_owned()),
            Key::SegmentMoment(s, a) => spread(s, &segment_block(s).row(3 + a.index()).into_owned()),
            Key::SpherePenetration(i) => return sphere(i, &|s| s.penetration),
            Key::SpherePenetrationRate(i) => return sphere(i, &|s| s.penetration_rate),
            Key::SphereNormalForce(i) => return sphere(i, &|s| s.normal_force),
            Key::SphereFriction(i, a) => return sphere(i, &|s| s.friction.row(a.index()).into_owned()),
            Key::SphereFrictionCoulomb(i) => return sphere(i, &|s| s.terms[0]),
            Key::SphereFrictionStribeck(i) => return sphere(i, &|s| s.terms[1]),
            Key::SphereFrictionViscous(i) => return sphere(i, &|s| s.terms[2]),
            _ => return None,
        })
    }

    /// ∂output/∂input for `row` and contact input `input` (0..26, the table's order: per
    /// segment position, orientation w..z, velocity, angular velocity).
    fn entry(&self, row: &Row24, input: usize) -> f64 {
        let (segment, local) = (input / 13, input % 13);
        let c = 12 * segment;
        match local {
            0..=2 => row[c + local],
            3..=6 => (0..3).map(|k| row[c + 3 + k] * self.quaternion[segment][(k, local - 3)]).sum(),
            7..=9 => row[c + 6 + local - 7],
            _ => row[c + 9 + local - 10],
        }
    }
}

impl Engine {
    /// Δunknowns = (∂unknowns/∂knowns) · Δknowns at the current point: `unknowns` Real outputs,
    /// `knowns` inputs, `seed` the Δknowns; fills `values` (the Δunknowns). Refused (nothing
    /// written) for anything else, a non-finite seed, or where the outputs are undefined.
    pub fn directional_derivative(&mut self, unknowns: &[u32], knowns: &[u32], seed: &[f64], values: &mut [f64]) -> Result<(), EngineError> {
        if knowns.len() != seed.len() || unknowns.len() != values.len() {
            return Err(EngineError::new(format!(
                "{} knowns with {} seed values, {} unknowns with {} result values",
                knowns.len(),
                seed.len(),
                unknowns.len(),
                values.len()
            )));
        }
        for &vr in unknowns {
            let v = variable(vr)?;
            if v.causality != Causality::Output || v.var_type != VariableType::Real {
                return Err(EngineError::new(format!("{} (value reference {vr}) is not a Real output: no directional derivative", v.name)));
            }
        }
        let mut known_inputs = Vec::with_capacity(knowns.len());
        for (&vr, &dv) in knowns.iter().zip(seed) {
            let v = variable(vr)?;
            let Some(index) = input_index(vr) else {
                return Err(EngineError::new(format!(
                    "{} (value reference {vr}) is not an input: in Co-Simulation the directional derivatives are taken with respect to inputs",
                    v.name
                )));
            };
            if !dv.is_finite() {
                return Err(EngineError::new(format!("the seed of {} is {dv}: a finite number is required", v.name)));
            }
            known_inputs.push(index);
        }
        // No derivative where the outputs themselves are undefined (a zero quaternion, an overflow).
        self.result()?;
        let derivatives = if self.dynamics.is_some() {
            self.dynamics_directional(unknowns, &known_inputs, seed)?
        } else {
            let stepped = self.step_mean.is_some();
            let cache = self.contact_jacobian()?;
            unknowns
                .iter()
                .map(|&vr| {
                    let v = variable(vr).expect("checked above");
                    match cache.row(instantaneous(v.key)) {
                        Some(row) if !(stepped && is_step_mean(v.key)) => known_inputs
                            .iter()
                            .zip(seed)
                            .filter(|(&i, _)| i < CONTACT_INPUTS)
                            .map(|(&i, &dv)| cache.entry(&row, i) * dv)
                            .sum(),
                        _ => 0.0,
                    }
                })
                .collect::<Vec<f64>>()
        };
        if let Some((k, d)) = derivatives.iter().enumerate().find(|(_, d)| !d.is_finite()) {
            let name = &variable(unknowns[k])?.name;
            return Err(EngineError::new(format!("the directional derivative of {name} overflows ({d}) for these inputs and seed")));
        }
        values.copy_from_slice(&derivatives);
        Ok(())
    }

    /// The contact partials at the current point, computed again only when inputs, parameters
    /// or contact state changed since.
    fn contact_jacobian(&mut self) -> Result<&JacobianCache, EngineError> {
        let model = self.model.as_ref().expect("built by result");
        let raw: [f64; CONTACT_INPUTS] = std::array::from_fn(|i| self.store.real_at(inputs().vrs[i]));
        let state = model.friction_law.is_stateful().then_some(self.contact_state);
        let fresh = self.jacobian_cache.as_ref().is_some_and(|c| c.inputs == raw && c.state == state && &c.model == model);
        if !fresh {
            let kinematics: FootKinematics = self.foot_kinematics()?;
            let quaternion = [0, 13].map(|o| quaternion_map([raw[o + 3], raw[o + 4], raw[o + 5], raw[o + 6]]));
            let jacobian = model.foot_jacobian(&kinematics, state.as_ref());
            self.jacobian_cache = Some(Box::new(JacobianCache { inputs: raw, state, model: model.clone(), jacobian, quaternion }));
        }
        Ok(self.jacobian_cache.as_ref().expect("set above"))
    }

    /// The dynamics mode: central differences of the re-attached outputs along the seed.
    fn dynamics_directional(&self, unknowns: &[u32], known_inputs: &[usize], seed: &[f64]) -> Result<Vec<f64>, EngineError> {
        let first = INPUT_COUNT - DRIVE_INPUTS;
        let mut direction = [0.0; DRIVE_INPUTS];
        for (&i, &dv) in known_inputs.iter().zip(seed) {
            if i >= first {
                direction[i - first] += dv;
            }
        }
        let largest = direction.iter().fold(0.0_f64, |m, d| m.max(d.abs()));
        if largest == 0.0 {
            return Ok(vec![0.0; unknowns.len()]);
        }
        let h = DYNAMICS_DIFFERENCE_STEP / largest;
        let dynamics = self.dynamics.as_ref().expect("dynamics mode");
        let values: [f64; DRIVE_INPUTS] = std::array::from_fn(|i| self.store.real_at(inputs().vrs[first + i]));
        let slopes: [f64; DRIVE_INPUTS] = std::array::from_fn(|i| self.input_slopes[first + i]);
        let at = |sign: f64| -> Result<FootOutputs, EngineError> {
            let moved = std::array::from_fn(|i| values[i] + sign * h * direction[i]);
            let outputs = dynamics.outputs_for(&drive_sample(&moved, &slopes)?)?;
            self.check_dynamics_finite(&outputs)?;
            Ok(outputs)
        };
        let (ahead, behind) = (at(1.0)?, at(-1.0)?);
        let stepped = self.step_mean.is_some();
        Ok(unknowns
            .iter()
            .map(|&vr| {
                let v = variable(vr).expect("checked above");
                let value = |o: &FootOutputs| match instantaneous(v.key) {
                    Key::Dynamics(key) => dynamics_output(key, o),
                    key => output_real(key, &o.contact),
                };
                if stepped && is_step_mean(v.key) {
                    0.0
                } else {
                    (value(&ahead) - value(&behind)) / (2.0 * h)
                }
            })
            .collect())
    }
}
