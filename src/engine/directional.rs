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
//! state stay the same, so a master reading the Jacobian column by column pays for it once; a
//! request for segment wrenches alone (what interface-Jacobian coupling reads) computes only the
//! segment Jacobians, the per-sphere and ground-reaction partials when first asked for.
//! Step-averaged outputs are constant between communication points: derivative 0 (before the
//! first step they read the current values, and take their derivatives); the dynamics mode's
//! outputs read 0 in this mode: derivative 0.
//!
//! **Dynamics mode**: the outputs depend on the driving inputs through the re-attached chain;
//! there the derivative is the central difference of the outputs along the seed (±1e-6 in its
//! largest component), not analytic.
use std::sync::OnceLock;

use nalgebra::{Matrix3, SMatrix};

use model_description::{variables, Causality, Key, Segment, VariableType};

use crate::contact::jacobian::{FootJacobian, Row12};
use crate::contact::{ContactState, FootKinematics};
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

/// The contact partials and the point they hold for: the evaluation of the result (a new one
/// for every change of inputs or parameters through the setters), the inputs (a step moves them
/// along their slopes without one) and, for the stateful law, the contact state.
#[derive(Debug, Clone)]
pub struct JacobianCache {
    evaluation: u64,
    /// The bits of the 26 inputs (bits: a cheap and exact test that the point is the same).
    inputs: [u64; CONTACT_INPUTS],
    state: Option<ContactState>,
    jacobian: FootJacobian,
    /// ∂δθ/∂(w, x, y, z) of each segment's raw orientation input.
    quaternion: [SMatrix<f64, 3, 4>; 2],
    /// The segment wrenches' rows over the 26 raw inputs (what coupling masters read most),
    /// hindfoot force x, y, z, moment x, y, z, then the toes'.
    wrenches: [[f64; CONTACT_INPUTS]; 12],
    /// `jacobian` holds this point's partials of every output (computed when first asked for:
    /// the wrenches alone come from the cheaper segment Jacobians).
    full: bool,
}

/// The row of a segment-wrench output in [`JacobianCache::wrenches`].
fn wrench_index(key: Key) -> Option<usize> {
    let segment = |s: Segment| if s == Segment::Hindfoot { 0 } else { 6 };
    match key {
        Key::SegmentForce(s, a) => Some(segment(s) + a.index()),
        Key::SegmentMoment(s, a) => Some(segment(s) + 3 + a.index()),
        _ => None,
    }
}

/// What a value reference is as an unknown, looked up once per process (the variable table
/// is indexed by value reference): per call, checking and dispatching the unknowns is then an
/// index, not a walk through the table's entries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Unknown {
    /// Not a Real output: no directional derivative.
    Refused,
    /// A segment-wrench output (`mean`: its step mean), its row in [`JacobianCache::wrenches`].
    Wrench { row: usize, mean: bool },
    /// Any other Real output (`mean`: step-averaged).
    Other { mean: bool },
}

fn unknowns_table() -> &'static [Unknown] {
    static TABLE: OnceLock<Vec<Unknown>> = OnceLock::new();
    TABLE.get_or_init(|| {
        variables()
            .iter()
            .map(|v| {
                if v.causality != Causality::Output || v.var_type != VariableType::Real {
                    return Unknown::Refused;
                }
                let mean = is_step_mean(v.key);
                match wrench_index(instantaneous(v.key)) {
                    Some(row) => Unknown::Wrench { row, mean },
                    None => Unknown::Other { mean },
                }
            })
            .collect()
    })
}

/// The checks of a request with their messages (taken only when the table lookups refuse it).
fn check_request(unknowns: &[u32], knowns: &[u32], seed: &[f64], values: &[f64]) -> Result<(), EngineError> {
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
    for (&vr, &dv) in knowns.iter().zip(seed) {
        let v = variable(vr)?;
        if input_index(vr).is_none() {
            return Err(EngineError::new(format!(
                "{} (value reference {vr}) is not an input: in Co-Simulation the directional derivatives are taken with respect to inputs",
                v.name
            )));
        }
        if !dv.is_finite() {
            return Err(EngineError::new(format!("the seed of {} is {dv}: a finite number is required", v.name)));
        }
    }
    Ok(())
}

/// The first value reference of the 26 contact inputs where they are consecutive (then the
/// test that the point is unchanged reads one slice of the store).
fn contact_inputs_from() -> Option<u32> {
    static FIRST: OnceLock<Option<u32>> = OnceLock::new();
    *FIRST.get_or_init(|| {
        let vrs = &inputs().vrs[..CONTACT_INPUTS];
        vrs.iter().enumerate().all(|(i, &vr)| vr == vrs[0] + i as u32).then_some(vrs[0])
    })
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
    /// The row of output `key` over the 24 segment coordinates; None: derivative 0. (Copied
    /// element by element: nalgebra's `into_owned` of a view goes through an iterator.)
    fn row(&self, key: Key) -> Option<[f64; 24]> {
        let j = &self.jacobian;
        let mut out = [0.0; 24];
        let mut from = |m: &dyn Fn(usize) -> f64, offset: usize, count: usize| {
            for c in 0..count {
                out[offset + c] = m(c);
            }
        };
        let offset = |s: Segment| if s == Segment::Hindfoot { 0 } else { 12 };
        let segment_block = |s: Segment| if s == Segment::Hindfoot { &j.hindfoot } else { &j.toes };
        match key {
            Key::GrfForce(a) => from(&|c| j.grf_force[(a.index(), c)], 0, 24),
            Key::GrfMoment(a) => from(&|c| j.grf_moment[(a.index(), c)], 0, 24),
            Key::GrfCop(a) => from(&|c| j.cop[(a.index(), c)], 0, 24),
            Key::GrfFreeMoment => from(&|c| j.free_moment[c], 0, 24),
            Key::SegmentForce(s, a) => from(&|c| segment_block(s)[(a.index(), c)], offset(s), 12),
            Key::SegmentMoment(s, a) => from(&|c| segment_block(s)[(3 + a.index(), c)], offset(s), 12),
            Key::SpherePenetration(i)
            | Key::SpherePenetrationRate(i)
            | Key::SphereNormalForce(i)
            | Key::SphereFriction(i, _)
            | Key::SphereFrictionCoulomb(i)
            | Key::SphereFrictionStribeck(i)
            | Key::SphereFrictionViscous(i) => {
                if i >= j.sphere_count {
                    return None;
                }
                let s = &j.spheres[i];
                let row: &Row12 = match key {
                    Key::SpherePenetration(_) => &s.penetration,
                    Key::SpherePenetrationRate(_) => &s.penetration_rate,
                    Key::SphereNormalForce(_) => &s.normal_force,
                    Key::SphereFrictionCoulomb(_) => &s.terms[0],
                    Key::SphereFrictionStribeck(_) => &s.terms[1],
                    Key::SphereFrictionViscous(_) => &s.terms[2],
                    Key::SphereFriction(_, a) => {
                        from(&|c| s.friction[(a.index(), c)], offset(j.segments[i]), 12);
                        return Some(out);
                    }
                    _ => return None,
                };
                from(&|c| row[c], offset(j.segments[i]), 12);
            }
            _ => return None,
        }
        Some(out)
    }

    /// [`JacobianCache::entry`] for all 26 inputs at once (the same arithmetic, without the
    /// dispatch per entry: this runs for the 12 wrench rows at every new point).
    fn columns(&self, row: &[f64; 24]) -> [f64; CONTACT_INPUTS] {
        let mut out = [0.0; CONTACT_INPUTS];
        for (segment, (out, row)) in out.chunks_exact_mut(13).zip(row.chunks_exact(12)).enumerate() {
            let g = &self.quaternion[segment];
            out[..3].copy_from_slice(&row[..3]);
            for (j, o) in out[3..7].iter_mut().enumerate() {
                *o = (0..3).map(|k| row[3 + k] * g[(k, j)]).sum();
            }
            out[7..].copy_from_slice(&row[6..]);
        }
        out
    }

    /// ∂output/∂input for `row` and contact input `input` (0..26, the table's order: per
    /// segment position, orientation w..z, velocity, angular velocity).
    fn entry(&self, row: &[f64; 24], input: usize) -> f64 {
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
        // Checked through the per-value-reference tables first: a master reading the Jacobian
        // column by column calls this once per input, and the variable table's lookups cost as
        // much as answering a column from the cached partials. The messages come from the
        // slower checks, only on a refusal.
        let table = unknowns_table();
        let valid = knowns.len() == seed.len()
            && unknowns.len() == values.len()
            && unknowns.iter().all(|&vr| table.get(vr as usize).is_some_and(|u| *u != Unknown::Refused))
            && knowns.iter().zip(seed).all(|(&vr, dv)| input_index(vr).is_some() && dv.is_finite());
        if !valid {
            check_request(unknowns, knowns, seed, values)?;
        }
        let (mut known_inputs, mut derivatives) = std::mem::take(&mut self.directional_scratch);
        known_inputs.clear();
        known_inputs.extend(knowns.iter().map(|&vr| input_index(vr).expect("checked above")));
        derivatives.clear();
        derivatives.resize(unknowns.len(), 0.0);
        let outcome = self.derivatives_into(unknowns, &known_inputs, seed, &mut derivatives);
        if outcome.is_ok() {
            values.copy_from_slice(&derivatives);
        }
        self.directional_scratch = (known_inputs, derivatives);
        outcome
    }

    /// The derivatives of checked `unknowns` along `seed` on the inputs `known_inputs` (their
    /// indices), into `derivatives`; refused where the outputs or a derivative are undefined.
    fn derivatives_into(&mut self, unknowns: &[u32], known_inputs: &[usize], seed: &[f64], derivatives: &mut [f64]) -> Result<(), EngineError> {
        // No derivative where the outputs themselves are undefined (a zero quaternion, an overflow).
        self.result()?;
        let table = unknowns_table();
        if self.dynamics.is_some() {
            derivatives.copy_from_slice(&self.dynamics_directional(unknowns, known_inputs, seed)?);
        } else {
            let stepped = self.step_mean.is_some();
            let need_full = unknowns.iter().any(|&vr| matches!(table[vr as usize], Unknown::Other { .. }));
            let cache = self.contact_jacobian(need_full)?;
            let contact_seed = || known_inputs.iter().zip(seed).filter(|(&i, _)| i < CONTACT_INPUTS);
            for (d, &vr) in derivatives.iter_mut().zip(unknowns) {
                *d = match table[vr as usize] {
                    Unknown::Wrench { mean: true, .. } | Unknown::Other { mean: true } if stepped => 0.0,
                    Unknown::Wrench { row, .. } => {
                        let row = &cache.wrenches[row];
                        contact_seed().map(|(&i, &dv)| row[i] * dv).sum()
                    }
                    Unknown::Other { .. } => match cache.row(instantaneous(variables()[vr as usize].key)) {
                        Some(row) => contact_seed().map(|(&i, &dv)| cache.entry(&row, i) * dv).sum(),
                        _ => 0.0,
                    },
                    Unknown::Refused => unreachable!("checked by the caller"),
                };
            }
        }
        if let Some((k, d)) = derivatives.iter().enumerate().find(|(_, d)| !d.is_finite()) {
            let name = &variable(unknowns[k])?.name;
            return Err(EngineError::new(format!("the directional derivative of {name} overflows ({d}) for these inputs and seed")));
        }
        Ok(())
    }

    /// The contact partials at the current point, computed again only when inputs, parameters
    /// or contact state changed since; those of every output only when `full` is asked for.
    fn contact_jacobian(&mut self, full: bool) -> Result<&JacobianCache, EngineError> {
        let model = self.model.as_ref().expect("built by result");
        let vrs = &inputs().vrs;
        let stateful = model.friction_law.is_stateful();
        let same_inputs = |c: &JacobianCache| match contact_inputs_from() {
            Some(first) => self.store.reals_from(first, CONTACT_INPUTS).iter().zip(&c.inputs).all(|(x, &b)| x.to_bits() == b),
            None => vrs[..CONTACT_INPUTS].iter().zip(&c.inputs).all(|(&vr, &b)| self.store.real_at(vr).to_bits() == b),
        };
        let fresh = self.jacobian_cache.as_ref().is_some_and(|c| {
            c.evaluation == self.evaluations && same_inputs(c) && c.state.as_ref() == stateful.then_some(&self.contact_state)
        });
        if fresh && (!full || self.jacobian_cache.as_ref().is_some_and(|c| c.full)) {
            return Ok(self.jacobian_cache.as_ref().expect("fresh"));
        }
        let raw: [f64; CONTACT_INPUTS] = std::array::from_fn(|i| self.store.real_at(vrs[i]));
        let bits = raw.map(f64::to_bits);
        let state = stateful.then_some(self.contact_state);
        let kinematics: FootKinematics = self.foot_kinematics()?;
        let model = self.model.as_ref().expect("built by result");
        let evaluation = self.evaluations;
        // Reused in place: the partials of 16 spheres are ~25 KB.
        let cache = self.jacobian_cache.get_or_insert_with(|| {
            Box::new(JacobianCache {
                evaluation,
                inputs: bits,
                state,
                jacobian: FootJacobian::default(),
                quaternion: [SMatrix::zeros(); 2],
                wrenches: [[0.0; CONTACT_INPUTS]; 12],
                full: false,
            })
        });
        if !fresh {
            cache.evaluation = evaluation;
            cache.inputs = bits;
            cache.state = state;
            cache.full = false;
            cache.quaternion = [0, 13].map(|o| quaternion_map([raw[o + 3], raw[o + 4], raw[o + 5], raw[o + 6]]));
            for (k, segment) in Segment::ALL.into_iter().enumerate() {
                let (_, block) = model.segment_wrench_jacobian(segment, kinematics.segment(segment), state.as_ref());
                for r in 0..6 {
                    let mut row = [0.0; 24];
                    for c in 0..12 {
                        row[12 * k + c] = block[(r, c)];
                    }
                    cache.wrenches[6 * k + r] = cache.columns(&row);
                }
            }
        }
        if full && !cache.full {
            model.foot_jacobian_into(&kinematics, state.as_ref(), &mut cache.jacobian);
            cache.full = true;
        }
        Ok(cache)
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

#[cfg(test)]
mod tests {
    use super::*;
    use model_description::{output_depends_on_input, variables, Fmu};
    use crate::engine::cosimulation::RestoredParts;

    fn vr(name: &str) -> u32 {
        model_description::value_reference(name).unwrap()
    }

    /// The dynamics mode (both formulations) a few steps in: no derivative outside the declared
    /// dependencies, and the declared ones that carry load are there.
    #[test]
    fn dynamics_mode_derivatives_stay_inside_the_declared_dependencies() {
        for formulation in [1, 2] {
            let mut e = Engine::new(Fmu::Dynamics);
            e.set_integers(&[vr("dynamics.formulation")], &[formulation]).unwrap();
            e.set_reals(&[vr("mtp.start_angle"), vr("knee.position.y"), vr("knee.velocity.x")], &[0.3, 0.54, 0.2]).unwrap();
            e.setup_experiment(0.0, Some(1.0)).unwrap();
            e.exit_initialization().unwrap();
            for k in 0..20 {
                e.set_reals(&[vr("knee.position.x")], &[0.2 * 0.002 * k as f64]).unwrap();
                e.do_step(0.002 * k as f64, 0.002).unwrap();
            }
            let outputs: Vec<_> = variables().iter().filter(|v| v.causality == Causality::Output && v.var_type == VariableType::Real).collect();
            let unknowns: Vec<u32> = outputs.iter().map(|v| v.value_reference).collect();
            let mut column = vec![0.0; unknowns.len()];
            for input in variables().iter().filter(|v| v.causality == Causality::Input) {
                e.directional_derivative(&unknowns, &[input.value_reference], &[1.0], &mut column).unwrap();
                for (o, d) in outputs.iter().zip(&column) {
                    if !output_depends_on_input(o.key, input.key) {
                        // The natural coordinates recompute the MTP angle from the re-attached
                        // bodies: rounding (~1e-16 / 2e-6) is all that may show.
                        assert!(d.abs() < 1e-9, "formulation {formulation}: d {} / d {} = {d} but not declared", o.name, input.name);
                    }
                }
            }
            let mut d = [0.0];
            e.directional_derivative(&[vr("grf.force.y")], &[vr("knee.position.y")], &[1.0], &mut d).unwrap();
            assert!(d[0] < -1e3, "the hindfoot presses into the floor as the knee comes down: {}", d[0]);
        }
    }

    /// The reused partials follow every change: a tunable parameter, inputs moved by a step
    /// along their slopes, and the friction state of the stateful law.
    #[test]
    fn reused_partials_follow_parameters_steps_and_state() {
        for law in [3, 4] {
            let mut e = Engine::new(Fmu::Contact);
            e.set_integers(&[vr("contact.friction_law")], &[law]).unwrap();
            e.setup_experiment(0.0, None).unwrap();
            e.exit_initialization().unwrap();
            let (y, vx) = (vr("hindfoot.position.y"), vr("hindfoot.velocity.x"));
            e.set_reals(&[y, vr("toes.position.y"), vx], &[-0.01, 0.0, 0.05]).unwrap();
            let column = |e: &mut Engine| {
                let unknowns = [vr("hindfoot.force.x"), vr("hindfoot.force.y"), vr("grf.cop.x")];
                let mut d = [0.0; 3];
                e.directional_derivative(&unknowns, &[y], &[1.0], &mut d).unwrap();
                let fresh = Engine::restored(RestoredParts { store: e.store.clone(), phase: e.phase, contact_state: e.contact_state, input_slopes: e.input_slopes, step_mean: e.step_mean, coupling_history: e.coupling_history, time: e.time, stop_time: e.stop_time, dynamics: None }).unwrap();
                let mut reference = [0.0; 3];
                let mut fresh = fresh;
                fresh.directional_derivative(&unknowns, &[y], &[1.0], &mut reference).unwrap();
                assert_eq!(d, reference, "law {law}: the reused partials are those of a fresh instance");
                // The wrenches alone come from the segment Jacobians: the same numbers.
                let mut alone = [0.0; 2];
                let mut fresh = Engine::restored(RestoredParts { store: e.store.clone(), phase: e.phase, contact_state: e.contact_state, input_slopes: e.input_slopes, step_mean: e.step_mean, coupling_history: e.coupling_history, time: e.time, stop_time: e.stop_time, dynamics: None }).unwrap();
                fresh.directional_derivative(&unknowns[..2], &[y], &[1.0], &mut alone).unwrap();
                for (a, b) in alone.iter().zip(&d) {
                    assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "law {law}: wrench alone {a} vs with the rest {b}");
                }
                d
            };
            let first = column(&mut e);
            e.set_reals(&[vr("floor.height")], &[0.003]).unwrap();
            assert_ne!(column(&mut e), first);
            e.set_input_derivatives(&[y], &[1], &[0.5]).unwrap();
            e.do_step(0.0, 0.001).unwrap();
            column(&mut e);
            e.do_step(0.001, 0.001).unwrap();
            column(&mut e);
        }
    }

    #[test]
    fn the_quaternion_map_rotates_about_the_ground_axes() {
        // A change along q itself does nothing; along (0, u) ⊗ q it rotates by 2u.
        let q = nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.2, 0.9);
        let raw = [q.w, q.i, q.j, q.k].map(|x| 1.7 * x); // not normalised
        let g = quaternion_map(raw);
        let radial = nalgebra::Vector4::new(raw[0], raw[1], raw[2], raw[3]);
        assert!((g * radial).norm() < 1e-14);
        let u = nalgebra::Vector3::new(0.01, -0.02, 0.005);
        let dq = nalgebra::Quaternion::from_imag(u) * q.into_inner() * 1.7;
        let dtheta = g * nalgebra::Vector4::new(dq.w, dq.i, dq.j, dq.k);
        assert!((dtheta - 2.0 * u).norm() < 1e-14, "{dtheta}");
    }
}
