//! `footcontact direct`: the Rust library evaluated directly (no FFI, no FMU) on the bundled
//! trial with the FMU's default parameters, for comparing FMU hosts (FMPy, this CLI's host)
//! against the library.

use std::ops::Range;
use std::path::Path;

use footcontact::contact::{ContactModel, ContactResult, ContactState, FootKinematics};
use footcontact::engine::{output_real, segment_kinematics, ParameterSet};

use crate::outputs::{real_outputs, Prediction, REAL_OUTPUT_COUNT};
use crate::trial::Trial;

/// The FMU's default model, with `floor.height` set when given (with the FMU's checks).
pub fn default_model(floor_height: Option<f64>) -> Result<ContactModel, String> {
    let mut params = ParameterSet::from_start_values();
    if let Some(h) = floor_height {
        params.set_real("floor.height", h).map_err(|e| e.to_string())?;
    }
    params.contact_model().map_err(|e| e.to_string())
}

/// The FMU's kinematics of sample `k`: the engine's own conversion, so the quaternion is
/// normalised exactly as the FMU normalises its inputs.
pub fn foot_kinematics(trial: &Trial, k: usize) -> Result<FootKinematics, String> {
    let i = trial.inputs(k);
    let seg = |name: &str, v: &[f64]| {
        segment_kinematics(
            name,
            [v[0], v[1], v[2]],
            [v[3], v[4], v[5], v[6]],
            [v[7], v[8], v[9]],
            [v[10], v[11], v[12]],
        )
        .map_err(|e| format!("sample {k} (t = {}): {e}", trial.time[k]))
    };
    Ok(FootKinematics { hindfoot: seg("hindfoot", &i[..13])?, toes: seg("toes", &i[13..])? })
}

/// The recorded outputs of one contact result, in [`real_outputs`] order, as the FMU maps them.
pub fn recorded_values(r: &ContactResult) -> [f64; REAL_OUTPUT_COUNT] {
    let mut values = [0.0; REAL_OUTPUT_COUNT];
    for (value, &(_, key)) in values.iter_mut().zip(real_outputs()) {
        *value = output_real(key, r);
    }
    values
}

/// Evaluates `model` at every sample of `samples`; a stateful friction law (elastic anchor)
/// carries its state from sample to sample from none at the first, as the FMU does over a run
/// with held inputs.
pub fn evaluate(model: &ContactModel, trial: &Trial, samples: Range<usize>) -> Result<Prediction, String> {
    let mut p = Prediction::new(samples.start, samples.len());
    let mut result = ContactResult::default();
    let mut state = ContactState::default();
    let stateful = model.friction_law.is_stateful();
    for k in samples {
        let kin = foot_kinematics(trial, k)?;
        if stateful {
            model.evaluate_stateful(&kin, &mut state, &mut result);
        } else {
            model.evaluate_into(&kin, &mut result);
        }
        p.push(trial.sample_time(k), recorded_values(&result), result.ground.cop_valid, result.contacts as i32);
    }
    Ok(p)
}

/// `footcontact direct --out FILE [--floor-height H]`.
pub fn run(out: &Path, floor_height: Option<f64>) -> Result<(), String> {
    let trial = Trial::load_bundled()?;
    let model = default_model(floor_height)?;
    let p = evaluate(&model, &trial, 0..trial.len())?;
    p.write_csv(out)?;
    println!(
        "footcontact direct: {} samples, {:.4}–{:.4} s, floor.height = {} m, library evaluated without the FMU -> {}",
        p.len(),
        trial.start_time(),
        trial.end_time(),
        floor_height.unwrap_or(0.0),
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trial::SegmentColumns;

    /// The trial seen in a mirror at z = 0: positions and velocities z → −z; rotations
    /// R → M R M (M = diag(1, 1, −1)), i.e. quaternion (w, x, y, z) → (w, −x, −y, z); angular
    /// velocities, axial vectors, (x, y, z) → (−x, −y, z).
    fn mirrored(s: &SegmentColumns) -> SegmentColumns {
        let neg = |v: &Vec<f64>| v.iter().map(|x| -x).collect::<Vec<_>>();
        let mut m = s.clone();
        m.position[2] = neg(&s.position[2]);
        m.velocity[2] = neg(&s.velocity[2]);
        m.orientation[1] = neg(&s.orientation[1]);
        m.orientation[2] = neg(&s.orientation[2]);
        m.angular_velocity[0] = neg(&s.angular_velocity[0]);
        m.angular_velocity[1] = neg(&s.angular_velocity[1]);
        m
    }

    /// Sign of each recorded output under the mirror: forces and COP (polar vectors) flip z;
    /// moments (axial vectors) flip x and y; the free moment (an up component of a moment) flips.
    fn mirror_sign(name: &str) -> f64 {
        let flips = name.ends_with("force.z")
            || name.ends_with("cop.z")
            || (name.contains("moment.") && !name.ends_with(".z"))
            || name == "grf.free_moment";
        if flips {
            -1.0
        } else {
            1.0
        }
    }

    #[test]
    fn left_foot_on_the_mirrored_trial_gives_the_mirrored_reaction() {
        let trial = Trial::load_bundled().unwrap();
        let mut left_trial = trial.clone();
        left_trial.calcn = mirrored(&trial.calcn);
        left_trial.toes = mirrored(&trial.toes);
        for preset in ["opensim-moco-6", "foot-model-paper-9", "friction-study-5"] {
            let model = |side: i32| {
                let mut p = ParameterSet::from_start_values();
                p.set_string("spheres.preset", preset).unwrap();
                // The point contacts of friction-study-5 need a law without sqrt(R).
                p.set_integer("contact.normal_law", if preset == "friction-study-5" { 2 } else { 3 }).unwrap();
                // The Moco spheres reach 29 mm below the sole (a lower floor, as fitted); the others
                // sit on the sole, which stays 5-9 mm above the plate in mid-stance (data README).
                p.set_real("floor.height", if preset == "opensim-moco-6" { -0.008 } else { 0.008 }).unwrap();
                p.set_integer("foot.side", side).unwrap();
                p.contact_model().unwrap()
            };
            let right = evaluate(&model(1), &trial, 0..trial.len()).unwrap();
            let left = evaluate(&model(2), &left_trial, 0..trial.len()).unwrap();
            assert_eq!(right.contacts, left.contacts, "{preset}");
            assert_eq!(right.cop_valid, left.cop_valid, "{preset}");
            assert!(right.contacts.iter().sum::<i32>() > 1000, "{preset}: the trial must load the foot");
            let mut worst: f64 = 0.0;
            for (r, l) in right.reals.iter().zip(&left.reals) {
                for (i, name) in real_outputs().iter().map(|(name, _)| name).enumerate() {
                    let scale = r[i].abs().max(1.0);
                    worst = worst.max((l[i] - mirror_sign(name) * r[i]).abs() / scale);
                }
            }
            // The same operations on sign-flipped numbers: equal up to rounding.
            assert!(worst <= 1e-12, "{preset}: largest relative difference {worst:e}");
            // And it is a mirror, not the identity: the lateral force changes sign.
            let fz = right.column("grf.force.z");
            let fz_max = fz.iter().fold(0.0f64, |m, f| m.max(f.abs()));
            assert!(fz_max > 1.0, "{preset}: max |Fz| {fz_max}");
        }
    }

    /// Treadmill: the overground trial seen from a frame moving at u = (−1.3, 0, 0.04) m/s is
    /// a walk on a belt moving at u. Positions gain u (t − t0), velocities u; with
    /// floor.belt_velocity = u the slip, hence every force, is the same, and the COP moves with
    /// the frame.
    #[test]
    fn a_galilean_shift_with_a_matching_belt_gives_the_same_forces() {
        let trial = Trial::load_bundled().unwrap();
        let u = [-1.3, 0.0, 0.04];
        let mut shifted = trial.clone();
        for seg in [&mut shifted.calcn, &mut shifted.toes] {
            for (a, &shift) in u.iter().enumerate() {
                for k in 0..trial.len() {
                    seg.position[a][k] += shift * (trial.time[k] - trial.time[0]);
                    seg.velocity[a][k] += shift;
                }
            }
        }
        let model = |belt: [f64; 3]| {
            let mut p = ParameterSet::from_start_values();
            p.set_real("floor.height", -0.008).unwrap();
            for (a, v) in ["x", "y", "z"].iter().zip(belt) {
                p.set_real(&format!("floor.belt_velocity.{a}"), v).unwrap();
            }
            p.contact_model().unwrap()
        };
        let overground = evaluate(&model([0.0; 3]), &trial, 0..trial.len()).unwrap();
        let treadmill = evaluate(&model(u), &shifted, 0..trial.len()).unwrap();
        let still_floor = evaluate(&model([0.0; 3]), &shifted, 0..trial.len()).unwrap();
        assert_eq!(overground.contacts, treadmill.contacts);
        assert_eq!(overground.cop_valid, treadmill.cop_valid);
        let mut worst: f64 = 0.0;
        for (k, (o, t)) in overground.reals.iter().zip(&treadmill.reals).enumerate() {
            let dt = trial.time[k] - trial.time[0];
            for (i, name) in real_outputs().iter().map(|(name, _)| name).enumerate() {
                // Moments about the ground origin change with the origin; the COP moves with the frame.
                let expected = match *name {
                    "grf.moment.x" | "grf.moment.y" | "grf.moment.z" => continue,
                    "grf.cop.x" if overground.cop_valid[k] => o[i] + u[0] * dt,
                    "grf.cop.z" if overground.cop_valid[k] => o[i] + u[2] * dt,
                    // Unloaded: the COP is the hindfoot projection and the free moment is taken
                    // about the ground origin's floor point, which does not move with the frame.
                    "grf.cop.x" | "grf.cop.z" | "grf.free_moment" if !overground.cop_valid[k] => continue,
                    _ => o[i],
                };
                let scale = if name.starts_with("grf.cop") { 1e-3 } else { 1.0 };
                worst = worst.max((t[i] - expected).abs() / expected.abs().max(scale));
            }
        }
        assert!(worst <= 1e-9, "largest relative difference {worst:e}");
        // Without the belt the shifted foot slides over the floor: large false shear.
        let fx_o = overground.column("grf.force.x");
        let fx_s = still_floor.column("grf.force.x");
        let largest = fx_o.iter().zip(&fx_s).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(largest > 100.0, "{largest}");
    }
}
