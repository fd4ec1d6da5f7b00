//! The table's Real inputs as the modes read them: their order, the current values with their
//! slopes ([`InputPoint`]) and what follows from them over a step (the segment kinematics, the
//! extrapolated end values), and the overflow check that names the largest input.

use std::sync::OnceLock;

use model_description::{Causality, Segment};

use crate::contact::{ContactResult, FootKinematics, Quaternion, SegmentKinematics, Vec3};

use super::outputs::non_finite_output;
use super::variables::variable;
use super::{EngineError, VariableStore};

/// Number of the table's Real inputs (13 kinematic values per segment for the contact mode, then
/// the 15 driving values of the dynamics mode): the size of the engine's input arrays; checked
/// against the table where the inputs are first listed.
pub const INPUT_COUNT: usize = 41;

/// The value references of the table's inputs, in its order, and the input index of every value
/// reference.
pub(super) struct Inputs {
    pub(super) vrs: [u32; INPUT_COUNT],
    index_of: Vec<Option<usize>>,
    /// Each input's declared range (±∞ where it has none).
    ranges: [(f64, f64); INPUT_COUNT],
}

pub(super) fn inputs() -> &'static Inputs {
    static INPUTS: OnceLock<Inputs> = OnceLock::new();
    INPUTS.get_or_init(|| {
        // The table's inputs, in its order (the FMU state stores the slopes in this order).
        let vrs: [u32; INPUT_COUNT] = model_description::variables()
            .iter()
            .filter(|v| v.causality == Causality::Input)
            .map(|v| v.value_reference)
            .collect::<Vec<_>>()
            .try_into()
            .unwrap_or_else(|v: Vec<u32>| panic!("the table has {} inputs, INPUT_COUNT is {INPUT_COUNT}", v.len()));
        let mut index_of = vec![None; model_description::variables().len()];
        for (i, &vr) in vrs.iter().enumerate() {
            index_of[vr as usize] = Some(i);
        }
        let ranges = vrs.map(|vr| {
            let v = &model_description::variables()[vr as usize];
            (v.min.unwrap_or(f64::NEG_INFINITY), v.max.unwrap_or(f64::INFINITY))
        });
        Inputs { vrs, index_of, ranges }
    })
}

pub(super) fn input_index(vr: u32) -> Option<usize> {
    inputs().index_of.get(vr as usize).copied().flatten()
}

/// The input index of `vr` if it is an input and `value` a finite number within its range
/// (what setting an input checks; [`VariableStore::check_real`] says why where it is not).
pub(super) fn acceptable_input(vr: u32, value: f64) -> Option<usize> {
    let inputs = inputs();
    let i = inputs.index_of.get(vr as usize).copied().flatten()?;
    let (min, max) = inputs.ranges[i];
    (value.is_finite() && value >= min && value <= max).then_some(i)
}

/// Segment kinematics from the raw input components; the quaternion is normalised here.
pub fn segment_kinematics(
    segment: &str,
    position: [f64; 3],
    orientation_wxyz: [f64; 4],
    velocity: [f64; 3],
    angular_velocity: [f64; 3],
) -> Result<SegmentKinematics, EngineError> {
    let [w, x, y, z] = orientation_wxyz;
    let q = nalgebra::Quaternion::new(w, x, y, z);
    let norm = q.norm();
    if !(norm > 1e-9) {
        return Err(EngineError::new(format!(
            "{segment}.orientation = ({w}, {x}, {y}, {z}) has zero norm: a unit quaternion (w, x, y, z) is required"
        )));
    }
    Ok(SegmentKinematics {
        position: Vec3::from(position),
        orientation: Quaternion::from_quaternion(q),
        velocity: Vec3::from(velocity),
        angular_velocity: Vec3::from(angular_velocity),
    })
}

/// The inputs at the current communication point: the values (with the parameters) and their
/// slopes du/dt, in [`inputs()`] order (0: held).
#[derive(Clone, Copy)]
pub(super) struct InputPoint<'a> {
    pub store: &'a VariableStore,
    pub slopes: &'a [f64; INPUT_COUNT],
}

impl InputPoint<'_> {
    pub fn has_slopes(&self) -> bool {
        self.slopes.iter().any(|&s| s != 0.0)
    }

    /// The kinematics at `tau` after the current point, along the input slopes.
    pub fn kinematics_at(&self, tau: f64) -> Result<FootKinematics, EngineError> {
        let vrs = &inputs().vrs;
        let value = |i: usize| {
            let u = self.store.real_at(vrs[i]);
            if tau == 0.0 {
                u
            } else {
                u + self.slopes[i] * tau
            }
        };
        let segment = |offset: usize, name: &str| {
            let x = |k: usize| value(offset + k);
            segment_kinematics(
                name,
                [x(0), x(1), x(2)],
                [x(3), x(4), x(5), x(6)],
                [x(7), x(8), x(9)],
                [x(10), x(11), x(12)],
            )
        };
        Ok(FootKinematics { hindfoot: segment(0, Segment::Hindfoot.name())?, toes: segment(13, Segment::Toes.name())? })
    }

    /// The values and slopes of the last `N` inputs (the dynamics mode's driving inputs).
    pub fn last<const N: usize>(&self) -> ([f64; N], [f64; N]) {
        let first = INPUT_COUNT - N;
        (std::array::from_fn(|i| self.store.real_at(inputs().vrs[first + i])), std::array::from_fn(|i| self.slopes[first + i]))
    }

    /// u(t) + u̇ h for every input, checked finite; None when all are held.
    pub fn extrapolated(&self, step: f64) -> Result<Option<[f64; INPUT_COUNT]>, EngineError> {
        if !self.has_slopes() {
            return Ok(None);
        }
        let mut values = [0.0; INPUT_COUNT];
        for (i, (&vr, out)) in inputs().vrs.iter().zip(values.iter_mut()).enumerate() {
            *out = self.store.real_at(vr) + self.slopes[i] * step;
            if !out.is_finite() {
                let name = &variable(vr)?.name;
                return Err(EngineError::new(format!(
                    "{name} extrapolated over the step ({} + {} * {step}) is not a finite number",
                    self.store.real_at(vr),
                    self.slopes[i]
                )));
            }
        }
        Ok(Some(values))
    }

    /// Inputs far outside a foot's range overflow the force laws: refused, never ±inf or NaN out.
    pub fn check_finite(&self, result: &ContactResult) -> Result<(), EngineError> {
        let Some((name, value)) = non_finite_output(result) else { return Ok(()) };
        let (input, x) = self.largest();
        Err(EngineError::new(format!(
            "{name} = {value:?}: the contact forces overflow for these inputs, far outside a foot's range (largest: {input} = {x:?})"
        )))
    }

    /// The input of the largest magnitude (name, value), for overflow messages.
    pub fn largest(&self) -> (&'static str, f64) {
        inputs()
            .vrs
            .iter()
            .map(|&vr| (model_description::variables()[vr as usize].name.as_str(), self.store.real_at(vr)))
            .fold(("", 0.0_f64), |a, b| if b.1.abs() > a.1.abs() { b } else { a })
    }
}
