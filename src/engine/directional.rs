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
//! **Dynamics mode**: the outputs depend on the driving inputs through the re-attached chain
//! (the toes' MTP state and the friction anchors held): analytic, from
//! [`FootDynamics::output_partials_into`](crate::dynamics::FootDynamics::output_partials_into)
//! (kinematics, contact, the toes' equation, knee load, energies; both formulations), computed
//! once per point and reused while inputs, slopes, parameters and state stay the same; the shank
//! orientation's columns through the normalisation as above. A call takes the seed to the
//! segments' kinematics once, then each contact output is a row of the contact's partials. The MTP state, spring energy and
//! dissipated totals are held (0), and so is the constraint residual (0 by construction).
use std::sync::OnceLock;

use nalgebra::{Matrix3, SMatrix};

use model_description::{variables, Causality, DynamicsKey, Key, Segment, VariableType};

use crate::contact::jacobian::{FootJacobian, Row12};
use crate::contact::FootKinematics;
use crate::dynamics::derivatives::DriveRow;
use crate::dynamics::{OutputPartials, PartialsPoint, DRIVE_COORDINATES};

use super::contact_mode::ContactStage;
use super::dynamics_mode::{drive_sample, DynamicsStage, DRIVE_INPUTS};
use super::inputs::{input_index, inputs, InputPoint, INPUT_COUNT};
use super::mode::Mode;
use super::outputs::is_step_mean;
use super::variables::variable;
use super::{EngineError, VariableStore};

/// Inputs of the contact mode: 13 per segment.
const CONTACT_INPUTS: usize = 26;

/// The contact partials and the result they hold for (the contact stage names each result it
/// computes: new inputs, parameters or contact state, or a step, give a new one).
#[derive(Debug, Clone)]
pub struct JacobianCache {
    result_id: u64,
    jacobian: FootJacobian,
    /// ∂δθ/∂(w, x, y, z) of each segment's raw orientation input.
    quaternion: [SMatrix<f64, 3, 4>; 2],
    /// The segment wrenches' partials (what coupling masters read most) by raw input (a master
    /// reads a column per call): of hindfoot force x, y, z, moment x, y, z, then the toes'.
    wrenches: [[f64; 12]; CONTACT_INPUTS],
    /// Σ|entry| of each of `wrenches`' columns (not finite where an entry is not): a column
    /// times a seed overflows nowhere if this times the seed's magnitude is finite.
    bounds: [f64; CONTACT_INPUTS],
    /// `jacobian` holds this point's partials of every output (computed when first asked for:
    /// the wrenches alone come from the cheaper segment Jacobians).
    full: bool,
    /// The last request of segment wrenches alone, decoded (independent of the point).
    request: WrenchRequest,
}

/// The most segment-wrench unknowns one request answered from the reused partials can name
/// (the 12 wrenches and their 12 step means).
const MOST_WRENCHES: usize = 24;

/// Segment-wrench unknowns decoded to their rows in [`JacobianCache::wrenches`]' columns (kept: a master
/// asks for the same unknowns column after column, and comparing them costs less than looking
/// each up again).
#[derive(Debug, Clone)]
struct WrenchRequest {
    unknowns: [u32; MOST_WRENCHES],
    count: usize,
    /// Whether the step means read 0 (after the first step).
    stepped: bool,
    /// The row of each unknown; past the rows (derivative 0) for a step mean after the first step.
    rows: [usize; MOST_WRENCHES],
    /// The first row where the rows are consecutive (the unknowns in the table's order, as a
    /// master asks for a segment's or both segments' wrenches): then a column is one slice.
    consecutive_from: Option<usize>,
}

impl WrenchRequest {
    const EMPTY: WrenchRequest = WrenchRequest { unknowns: [0; MOST_WRENCHES], count: 0, stepped: false, rows: [0; MOST_WRENCHES], consecutive_from: None };

    /// Decodes `unknowns` (unless they are the last ones): false where one is not a segment
    /// wrench the instance's FMU declares (`declared`), or there are too many.
    fn decode(&mut self, unknowns: &[u32], stepped: bool, declared: &[bool]) -> bool {
        if self.count == unknowns.len() && self.stepped == stepped && self.unknowns[..self.count] == *unknowns {
            return true;
        }
        self.count = 0;
        if unknowns.len() > MOST_WRENCHES {
            return false;
        }
        let table = unknowns_table();
        for (k, &vr) in unknowns.iter().enumerate() {
            if declared.get(vr as usize) != Some(&true) {
                return false;
            }
            self.rows[k] = match table.get(vr as usize) {
                Some(Unknown::Wrench { mean: true, .. }) if stepped => usize::MAX,
                Some(&Unknown::Wrench { row, .. }) => row,
                _ => return false,
            };
            self.unknowns[k] = vr;
        }
        (self.count, self.stepped) = (unknowns.len(), stepped);
        let rows = self.rows();
        self.consecutive_from = rows.first().copied().filter(|&first| rows.iter().enumerate().all(|(k, &row)| row == first + k && row < 12));
        true
    }

    fn rows(&self) -> &[usize] {
        &self.rows[..self.count]
    }
}

/// The row of a segment-wrench output in [`JacobianCache::wrenches`]' columns.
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
    /// A segment-wrench output (`mean`: its step mean), its row in [`JacobianCache::wrenches`]' columns.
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
fn check_request(store: &VariableStore, unknowns: &[u32], knowns: &[u32], seed: &[f64], values: &[f64]) -> Result<(), EngineError> {
    for &vr in unknowns.iter().chain(knowns) {
        store.declared(vr)?;
    }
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

/// The row of contact output `key` over the 24 segment coordinates; None: derivative 0. (Copied
/// element by element: nalgebra's `into_owned` of a view goes through an iterator.)
fn contact_row(j: &FootJacobian, key: Key) -> Option<[f64; 24]> {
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

impl JacobianCache {
    fn row(&self, key: Key) -> Option<[f64; 24]> {
        contact_row(&self.jacobian, key)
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

/// The dynamics mode's partials and the point they hold for (the drive sample from the inputs
/// and slopes, the held MTP state and anchors, the model).
#[derive(Debug, Clone)]
pub struct DynamicsJacobianCache {
    point: PartialsPoint,
    partials: OutputPartials,
}

impl DynamicsJacobianCache {
    /// The derivative of output `key` along `delta` (the drive coordinates), with `moved` the
    /// segments' 24 kinematic coordinates along it (the partials' `kinematics` times `delta`).
    fn derivative(&self, key: Key, delta: &[f64; DRIVE_COORDINATES], moved: &[f64; 24]) -> f64 {
        let p = &self.partials;
        let offset = |s: Segment| if s == Segment::Hindfoot { 0 } else { 12 };
        let along = |row: &DriveRow| row.iter().zip(delta).map(|(r, d)| r * d).sum::<f64>();
        match key {
            Key::Dynamics(DynamicsKey::ComputedPosition(s, a)) => moved[offset(s) + a.index()],
            Key::Dynamics(DynamicsKey::ComputedVelocity(s, a)) => moved[offset(s) + 6 + a.index()],
            Key::Dynamics(DynamicsKey::ComputedAngularVelocity(s, a)) => moved[offset(s) + 9 + a.index()],
            Key::Dynamics(DynamicsKey::ComputedOrientation(s, part)) => {
                // exp(δθ) q ≈ (1, δθ/2) q: δw = −½ u·δθ, δu = ½ (w δθ + δθ × u).
                let q = p.orientations[usize::from(s == Segment::Toes)];
                let (w, u) = (q.w, q.imag());
                let k = offset(s) + 3;
                let turn = nalgebra::Vector3::new(moved[k], moved[k + 1], moved[k + 2]);
                match part.index() {
                    0 => -0.5 * u.dot(&turn),
                    i => 0.5 * (w * turn + turn.cross(&u))[i - 1],
                }
            }
            Key::Dynamics(DynamicsKey::KneeForce(a)) => along(&p.knee_force.row(a.index()).into_owned()),
            Key::Dynamics(DynamicsKey::KneeMoment(a)) => along(&p.knee_moment.row(a.index()).into_owned()),
            Key::Dynamics(DynamicsKey::KineticEnergy) => along(&p.kinetic_energy),
            Key::Dynamics(DynamicsKey::ContactEnergy) => along(&p.contact_energy),
            // The MTP state, spring energy and dissipated totals are the held state; the
            // constraint residual is 0 at every re-attached point.
            Key::Dynamics(_) => 0.0,
            contact => contact_row(&p.contact, contact).map_or(0.0, |row| row.iter().zip(moved).map(|(r, m)| r * m).sum()),
        }
    }
}

/// What the directional derivatives keep from one call to the next.
#[derive(Debug, Clone, Default)]
pub struct Directional {
    /// The contact mode's partials at the point they were computed for.
    cache: Option<Box<JacobianCache>>,
    /// The dynamics mode's partials at the point they were computed for.
    dynamics: Option<Box<DynamicsJacobianCache>>,
    /// Reused buffers (the knowns' input indices, the results before they are written): a
    /// master calls once per Jacobian column, and an allocation per call costs as much as
    /// answering it.
    scratch: (Vec<usize>, Vec<f64>),
}

/// The engine at the current point, as the directional derivatives read it.
pub struct Subject<'a> {
    pub mode: &'a mut Mode,
    pub point: InputPoint<'a>,
    /// A step was taken (the step-averaged outputs are then constant until the next).
    pub stepped: bool,
}

impl Subject<'_> {
    /// Which value references the instance's FMU declares (the others' are refused): checked
    /// here rather than in the fmi2 layer, so that a request answered from the kept partials
    /// checks only what changed since the last.
    fn declared(&self) -> &'static [bool] {
        self.point.store.declared_mask()
    }
}

impl Directional {
    /// Δunknowns = (∂unknowns/∂knowns) · Δknowns at the current point: `unknowns` Real outputs,
    /// `knowns` inputs, `seed` the Δknowns; fills `values` (the Δunknowns). Refused (nothing
    /// written) for anything else, a non-finite seed, or where the outputs are undefined.
    pub fn derivative(&mut self, mut subject: Subject, unknowns: &[u32], knowns: &[u32], seed: &[f64], values: &mut [f64]) -> Result<(), EngineError> {
        if let Some(outcome) = self.wrench_derivatives_from_cache(&mut subject, unknowns, knowns, seed, values) {
            return outcome;
        }
        self.general_derivative(subject, unknowns, knowns, seed, values)
    }

    /// [`Directional::derivative`] for any request. Not inlined: its frame (the dynamics
    /// partials, the per-output rows) is tens of KB, which every call of the short path would
    /// otherwise pay to set up.
    #[inline(never)]
    fn general_derivative(&mut self, subject: Subject, unknowns: &[u32], knowns: &[u32], seed: &[f64], values: &mut [f64]) -> Result<(), EngineError> {
        // Checked through the per-value-reference tables first: a master reading the Jacobian
        // column by column calls this once per input, and the variable table's lookups cost as
        // much as answering a column from the cached partials. The messages come from the
        // slower checks, only on a refusal.
        let (table, declared) = (unknowns_table(), subject.declared());
        let is_declared = |vr: u32| declared.get(vr as usize) == Some(&true);
        let valid = knowns.len() == seed.len()
            && unknowns.len() == values.len()
            && unknowns.iter().all(|&vr| is_declared(vr) && table.get(vr as usize).is_some_and(|u| *u != Unknown::Refused))
            && knowns.iter().zip(seed).all(|(&vr, dv)| is_declared(vr) && input_index(vr).is_some() && dv.is_finite());
        if !valid {
            check_request(subject.point.store, unknowns, knowns, seed, values)?;
        }
        let (mut known_inputs, mut derivatives) = std::mem::take(&mut self.scratch);
        known_inputs.clear();
        known_inputs.extend(knowns.iter().map(|&vr| input_index(vr).expect("checked above")));
        derivatives.clear();
        derivatives.resize(unknowns.len(), 0.0);
        let outcome = self.derivatives_into(subject, unknowns, &known_inputs, seed, &mut derivatives);
        if outcome.is_ok() {
            values.copy_from_slice(&derivatives);
        }
        self.scratch = (known_inputs, derivatives);
        outcome
    }

    /// The derivatives of checked `unknowns` along `seed` on the inputs `known_inputs` (their
    /// indices), into `derivatives`; refused where the outputs or a derivative are undefined.
    fn derivatives_into(&mut self, subject: Subject, unknowns: &[u32], known_inputs: &[usize], seed: &[f64], derivatives: &mut [f64]) -> Result<(), EngineError> {
        let Subject { mode, point, stepped } = subject;
        // No derivative where the outputs themselves are undefined (a zero quaternion, an overflow).
        mode.outputs(point)?;
        let table = unknowns_table();
        if let Mode::Dynamics(dynamics) = mode {
            self.dynamics_directional(dynamics, point, stepped, unknowns, known_inputs, seed, derivatives)?;
        } else if let Mode::Contact(contact) = mode {
            let need_full = unknowns.iter().any(|&vr| matches!(table[vr as usize], Unknown::Other { .. }));
            let cache = self.contact_jacobian(contact, point, need_full)?;
            let contact_seed = || known_inputs.iter().zip(seed).filter(|(&i, _)| i < CONTACT_INPUTS);
            for (d, &vr) in derivatives.iter_mut().zip(unknowns) {
                *d = match table[vr as usize] {
                    Unknown::Wrench { mean: true, .. } | Unknown::Other { mean: true } if stepped => 0.0,
                    Unknown::Wrench { row, .. } => contact_seed().map(|(&i, &dv)| cache.wrenches[i][row] * dv).sum(),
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

    /// A request of segment-wrench unknowns in the contact mode answered straight from the
    /// reused partials: a master reading the Jacobian column by column makes 25 of its 26 calls
    /// at an unchanged point with the same unknowns, and the general path's checks and
    /// bookkeeping cost several times the 12 products. The same numbers as the general path (the
    /// same sums, in the same order). None: take the general path (it checks the request and
    /// gives the messages; also before the first partials, for other unknowns, more than 4
    /// knowns, or a derivative that overflows, which it names).
    fn wrench_derivatives_from_cache(&mut self, subject: &mut Subject, unknowns: &[u32], knowns: &[u32], seed: &[f64], values: &mut [f64]) -> Option<Result<(), EngineError>> {
        // A master seeds one input (a column) or a few (paired seeds).
        const MOST_KNOWNS: usize = 4;
        if !matches!(subject.mode, Mode::Contact(_)) || knowns.len() != seed.len() || unknowns.len() != values.len() || knowns.len() > MOST_KNOWNS {
            return None;
        }
        // The seed on the contact inputs, by input index (the other inputs move no contact output).
        let declared = subject.declared();
        let mut columns = [(0, 0.0); MOST_KNOWNS];
        let mut count = 0;
        for (&vr, &dv) in knowns.iter().zip(seed) {
            let i = input_index(vr).filter(|_| dv.is_finite() && declared.get(vr as usize) == Some(&true))?;
            if i < CONTACT_INPUTS {
                columns[count] = (i, dv);
                count += 1;
            }
        }
        let columns = &columns[..count];
        if !self.cache.as_deref_mut()?.request.decode(unknowns, subject.stepped, declared) {
            return None;
        }
        let point = subject.point;
        let Mode::Contact(contact) = &mut *subject.mode else { return None };
        // At a new point the outputs are evaluated (no derivative where they are undefined) and
        // the segment Jacobians computed here (the general path would do both too).
        if !self.cache.as_deref().is_some_and(|c| partials_hold(c, contact)) {
            if let Err(e) = contact.outputs(point) {
                return Some(Err(e));
            }
            if let Err(e) = self.contact_jacobian(contact, point, false) {
                return Some(Err(e));
            }
        }
        let cache = self.cache.as_deref()?;
        let rows = cache.request.rows();
        if let (&[(i, dv)], Some(first)) = (columns, cache.request.consecutive_from) {
            // One known (a column) and the unknowns in the table's order: the sum of one product
            // is that product, bit for bit; written in place where none can overflow.
            if (cache.bounds[i] * dv.abs()).is_finite() {
                for (v, w) in values.iter_mut().zip(&cache.wrenches[i][first..]) {
                    *v = w * dv;
                }
                return Some(Ok(()));
            }
        }
        // Written to the host's array only once every derivative is finite (a refused call
        // writes nothing).
        let mut out = [0.0; MOST_WRENCHES];
        let out = &mut out[..rows.len()];
        let mut finite = true;
        if let &[(i, dv)] = columns {
            let column = &cache.wrenches[i];
            for (d, &row) in out.iter_mut().zip(rows) {
                *d = column.get(row).map_or(0.0, |w| w * dv);
                finite &= d.is_finite();
            }
        } else {
            for (d, &row) in out.iter_mut().zip(rows) {
                *d = if row < 12 { columns.iter().map(|&(i, dv)| cache.wrenches[i][row] * dv).sum() } else { 0.0 };
                finite &= d.is_finite();
            }
        }
        if !finite {
            return None;
        }
        values.copy_from_slice(out);
        Some(Ok(()))
    }

    /// The contact partials at the current point, computed again only when inputs, parameters
    /// or contact state changed since; those of every output only when `full` is asked for.
    // Not inlined: its frame (the partials built in place) would make every call pay for it.
    #[inline(never)]
    fn contact_jacobian(&mut self, contact: &ContactStage, point: InputPoint, full: bool) -> Result<&JacobianCache, EngineError> {
        let model = contact.built_model();
        let vrs = &inputs().vrs;
        let fresh = self.cache.as_deref().is_some_and(|c| partials_hold(c, contact));
        if fresh && (!full || self.cache.as_ref().is_some_and(|c| c.full)) {
            return Ok(self.cache.as_ref().expect("fresh"));
        }
        let raw: [f64; CONTACT_INPUTS] = std::array::from_fn(|i| point.store.real_at(vrs[i]));
        let state = model.friction_law.is_stateful().then_some(&contact.state);
        let kinematics: FootKinematics = point.kinematics_at(0.0)?;
        let result_id = contact.result_id;
        // Reused in place: the partials of 16 spheres are ~25 KB.
        let cache = self.cache.get_or_insert_with(|| {
            Box::new(JacobianCache {
                result_id,
                jacobian: FootJacobian::default(),
                quaternion: [SMatrix::zeros(); 2],
                wrenches: [[0.0; 12]; CONTACT_INPUTS],
                bounds: [0.0; CONTACT_INPUTS],
                full: false,
                request: WrenchRequest::EMPTY,
            })
        });
        if !fresh {
            cache.result_id = result_id;
            cache.full = false;
            cache.quaternion = [0, 13].map(|o| quaternion_map([raw[o + 3], raw[o + 4], raw[o + 5], raw[o + 6]]));
            // Over the raw inputs ([`JacobianCache::entry`]'s arithmetic for all 26 at once, zero
            // for the other segment's inputs): this runs for the 12 rows at every new point.
            for (k, segment) in Segment::ALL.into_iter().enumerate() {
                let (_, block) = model.segment_wrench_jacobian(segment, kinematics.segment(segment), state);
                let g = &cache.quaternion[k];
                for other in &mut cache.wrenches[13 * (1 - k)..13 * (2 - k)] {
                    other[6 * k..6 * k + 6].fill(0.0);
                }
                let own = &mut cache.wrenches[13 * k..13 * k + 13];
                for r in 0..6 {
                    let row = 6 * k + r;
                    for c in 0..3 {
                        own[c][row] = block[(r, c)];
                    }
                    for j in 0..4 {
                        own[3 + j][row] = (0..3).map(|m| block[(r, 3 + m)] * g[(m, j)]).sum();
                    }
                    for c in 6..12 {
                        own[c + 1][row] = block[(r, c)];
                    }
                }
            }
            for (bound, column) in cache.bounds.iter_mut().zip(&cache.wrenches) {
                // Four partial sums, which the compiler keeps in one vector register.
                let mut lanes = [0.0; 4];
                for chunk in column.chunks_exact(4) {
                    for (lane, w) in lanes.iter_mut().zip(chunk) {
                        *lane += w.abs();
                    }
                }
                *bound = lanes.iter().sum();
            }
        }
        if full && !cache.full {
            model.foot_jacobian_into(&kinematics, state, &mut cache.jacobian);
            cache.full = true;
        }
        Ok(cache)
    }

    /// The dynamics mode: the analytic partials of the re-attached outputs (computed once per
    /// point, see [`DynamicsJacobianCache`]) along the seed, into `derivatives`.
    #[allow(clippy::too_many_arguments)]
    fn dynamics_directional(&mut self, dynamics: &DynamicsStage, point: InputPoint, stepped: bool, unknowns: &[u32], known_inputs: &[usize], seed: &[f64], derivatives: &mut [f64]) -> Result<(), EngineError> {
        let first = INPUT_COUNT - DRIVE_INPUTS;
        let mut direction = [0.0; DRIVE_INPUTS];
        for (&i, &dv) in known_inputs.iter().zip(seed) {
            if i >= first {
                direction[i - first] += dv;
            }
        }
        if direction.iter().all(|&d| d == 0.0) {
            derivatives.fill(0.0);
            return Ok(());
        }
        let values: [f64; DRIVE_INPUTS] = std::array::from_fn(|i| point.store.real_at(inputs().vrs[first + i]));
        let slopes: [f64; DRIVE_INPUTS] = std::array::from_fn(|i| point.slopes[first + i]);
        let sample = drive_sample(&values, &slopes)?;
        let foot = &dynamics.foot;
        let point = foot.partials_point(&sample);
        if !self.dynamics.as_ref().is_some_and(|c| c.point == point) {
            let mut cache = self.dynamics.take().unwrap_or_else(|| Box::new(DynamicsJacobianCache { point, partials: OutputPartials::default() }));
            cache.point = foot.output_partials_into(&sample, &mut cache.partials);
            self.dynamics = Some(cache);
        }
        let cache = self.dynamics.as_ref().expect("computed above");
        // The seed in the drive coordinates (the orientation's through its normalisation), and
        // the segments' kinematics along it.
        let rotation = quaternion_map([values[6], values[7], values[8], values[9]]) * nalgebra::Vector4::new(direction[6], direction[7], direction[8], direction[9]);
        let mut delta = [0.0; DRIVE_COORDINATES];
        delta[..6].copy_from_slice(&direction[..6]);
        delta[6..9].copy_from_slice(rotation.as_slice());
        delta[9..].copy_from_slice(&direction[10..]);
        let moved: [f64; 24] = (cache.partials.kinematics * nalgebra::SVector::<f64, DRIVE_COORDINATES>::from(delta)).into();
        let table = unknowns_table();
        for (d, &vr) in derivatives.iter_mut().zip(unknowns) {
            *d = match table[vr as usize] {
                Unknown::Wrench { mean: true, .. } | Unknown::Other { mean: true } if stepped => 0.0,
                _ => cache.derivative(instantaneous(variables()[vr as usize].key), &delta, &moved),
            };
        }
        Ok(())
    }
}

/// Whether `cache` holds the partials of the contact stage's current result.
fn partials_hold(cache: &JacobianCache, contact: &ContactStage) -> bool {
    contact.fresh && cache.result_id == contact.result_id
}

#[cfg(test)]
mod tests {
    use super::*;
    use model_description::{output_depends_on_input, variables_of, Fmu};
    use crate::engine::{saved_state, Engine};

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
            let declared = variables_of(Fmu::Dynamics);
            let outputs: Vec<_> = declared.iter().filter(|v| v.causality == Causality::Output && v.var_type == VariableType::Real).collect();
            let unknowns: Vec<u32> = outputs.iter().map(|v| v.value_reference).collect();
            let mut column = vec![0.0; unknowns.len()];
            for input in declared.iter().filter(|v| v.causality == Causality::Input) {
                e.directional_derivative(&unknowns, &[input.value_reference], &[1.0], &mut column).unwrap();
                for (o, d) in outputs.iter().zip(&column) {
                    if !output_depends_on_input(o.key, input.key) {
                        assert_eq!(*d, 0.0, "formulation {formulation}: d {} / d {} = {d} but not declared", o.name, input.name);
                    }
                }
            }
            let mut d = [0.0];
            e.directional_derivative(&[vr("grf.force.y")], &[vr("knee.position.y")], &[1.0], &mut d).unwrap();
            assert!(d[0] < -1e3, "the hindfoot presses into the floor as the knee comes down: {}", d[0]);
            // The refined dependencies are not empty claims: each declared pair below moves.
            for (output, input) in [("dynamics.hindfoot.position.x", "knee.position.x"), ("dynamics.toes.orientation.w", "ankle.angle"), ("dynamics.toes.velocity.x", "knee.velocity.x"), ("dynamics.toes.angular_velocity.x", "ankle.angle"), ("energy.kinetic", "shank.angular_velocity.z"), ("knee.moment.z", "knee.position.y")] {
                e.directional_derivative(&[vr(output)], &[vr(input)], &[1.0], &mut d).unwrap();
                assert!(d[0] != 0.0, "formulation {formulation}: d {output} / d {input} = 0");
            }
        }
    }

    /// An initialised contact-mode engine with friction law `law`, the heel 1 cm into the floor
    /// and sliding forward at 5 cm/s; and the value reference of the heel's height.
    fn sliding_heel(law: i32) -> (Engine, u32) {
        let mut e = Engine::new(Fmu::Contact);
        e.set_integers(&[vr("contact.friction_law")], &[law]).unwrap();
        e.setup_experiment(0.0, None).unwrap();
        e.exit_initialization().unwrap();
        let y = vr("hindfoot.position.y");
        e.set_reals(&[y, vr("toes.position.y"), vr("hindfoot.velocity.x")], &[-0.01, 0.0, 0.05]).unwrap();
        (e, y)
    }

    /// The reused partials follow every change: a tunable parameter, inputs moved by a step
    /// along their slopes, and the friction state of the stateful law; a refused change leaves
    /// them as they were.
    #[test]
    fn reused_partials_follow_parameters_steps_and_state() {
        for law in [3, 4] {
            let (mut e, y) = sliding_heel(law);
            let column = |e: &mut Engine| {
                let unknowns = [vr("hindfoot.force.x"), vr("hindfoot.force.y"), vr("grf.cop.x")];
                let mut d = [0.0; 3];
                e.directional_derivative(&unknowns, &[y], &[1.0], &mut d).unwrap();
                let fresh = saved_state::decode(&saved_state::encode(e, 0)).unwrap().0;
                let mut reference = [0.0; 3];
                let mut fresh = fresh;
                fresh.directional_derivative(&unknowns, &[y], &[1.0], &mut reference).unwrap();
                assert_eq!(d, reference, "law {law}: the reused partials are those of a fresh instance");
                // The wrenches alone come from the segment Jacobians: the same numbers.
                let mut alone = [0.0; 2];
                let mut fresh = saved_state::decode(&saved_state::encode(e, 0)).unwrap().0;
                fresh.directional_derivative(&unknowns[..2], &[y], &[1.0], &mut alone).unwrap();
                for (a, b) in alone.iter().zip(&d) {
                    assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "law {law}: wrench alone {a} vs with the rest {b}");
                }
                d
            };
            let first = column(&mut e);
            // A refused change changes nothing, the kept partials included.
            e.set_reals(&[y, vr("floor.height")], &[0.5, f64::NAN]).unwrap_err();
            assert_eq!(column(&mut e), first);
            e.set_reals(&[vr("floor.height")], &[0.003]).unwrap();
            assert_ne!(column(&mut e), first);
            e.set_input_derivatives(&[y], &[1], &[0.5]).unwrap();
            e.do_step(0.0, 0.001).unwrap();
            column(&mut e);
            e.do_step(0.001, 0.001).unwrap();
            column(&mut e);
        }
    }

    /// Segment wrenches alone take the short path from the kept partials: the general path's
    /// numbers (asked for with another output, a request takes the general path), column by
    /// column and with paired seeds, before and after a step (then the step means read 0) and
    /// after the inputs move (then the short path computes the new partials).
    #[test]
    fn segment_wrenches_alone_read_the_general_paths_numbers() {
        let mut wrenches = Vec::new();
        for s in ["hindfoot", "toes"] {
            for q in ["force", "moment", "mean_force", "mean_moment"] {
                for a in ["x", "y", "z"] {
                    wrenches.push(vr(&format!("{s}.{q}.{a}")));
                }
            }
        }
        let with_other: Vec<u32> = wrenches.iter().copied().chain([vr("grf.cop.x")]).collect();
        let knowns = &inputs().vrs[..CONTACT_INPUTS];
        for law in [3, 4] {
            let (mut e, y) = sliding_heel(law);
            let compare = |e: &mut Engine, stepped: bool| {
                for (j, &known) in knowns.iter().enumerate() {
                    let paired = [known, knowns[(j + 13) % CONTACT_INPUTS]];
                    for (k, seed) in [(&paired[..1], &[1.0][..]), (&paired[..], &[0.5, -2.0][..])] {
                        let mut short = vec![f64::NAN; wrenches.len()];
                        e.directional_derivative(&wrenches, k, seed, &mut short).unwrap();
                        assert_eq!(e.directional().cache.as_ref().map(|c| c.request.count), Some(wrenches.len()), "the short path decoded the request");
                        let mut general = vec![f64::NAN; with_other.len()];
                        e.directional_derivative(&with_other, k, seed, &mut general).unwrap();
                        assert_eq!(short[..], general[..wrenches.len()], "law {law}, knowns {k:?}");
                        for segment in short.chunks(12) {
                            // Before the first step a step mean reads the current value.
                            let means: &[f64] = if stepped { &[0.0; 6] } else { &segment[..6] };
                            assert_eq!(segment[6..], *means, "law {law}, knowns {k:?}: the step means");
                        }
                    }
                }
            };
            // The 12 instantaneous wrenches in the table's order: a column is one slice of the
            // kept partials, written in place.
            let in_order: Vec<u32> = wrenches.chunks(12).flat_map(|segment| segment[..6].to_vec()).collect();
            let in_order_with_other: Vec<u32> = in_order.iter().copied().chain([vr("grf.cop.x")]).collect();
            let consecutive = |e: &mut Engine| {
                for &known in knowns {
                    let mut short = [f64::NAN; 12];
                    e.directional_derivative(&in_order, &[known], &[-3.0], &mut short).unwrap();
                    assert_eq!(e.directional().cache.as_ref().and_then(|c| c.request.consecutive_from), Some(0));
                    let mut general = [f64::NAN; 13];
                    e.directional_derivative(&in_order_with_other, &[known], &[-3.0], &mut general).unwrap();
                    assert_eq!(short[..], general[..12], "law {law}, known {known}");
                }
                // A seed that overflows a product is refused, naming the output, and writes nothing.
                let mut kept = [7.0; 12];
                let refused = e.directional_derivative(&in_order, &[y], &[f64::MAX], &mut kept).unwrap_err();
                assert!(refused.message.contains("overflows"), "{}", refused.message);
                assert_eq!(kept, [7.0; 12]);
            };
            // The first request computes the partials; the rest read them.
            let mut column = [0.0; 1];
            e.directional_derivative(&[vr("grf.force.y")], &[y], &[1.0], &mut column).unwrap();
            consecutive(&mut e);
            compare(&mut e, false);
            e.set_input_derivatives(&[y], &[1], &[0.5]).unwrap();
            e.do_step(0.0, 0.001).unwrap();
            compare(&mut e, true);
            e.set_reals(&[vr("hindfoot.velocity.x")], &[0.04]).unwrap();
            compare(&mut e, true);
            consecutive(&mut e);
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
