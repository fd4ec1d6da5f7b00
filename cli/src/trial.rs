//! The bundled walking trial (`data/walking-overground`): foot kinematics (the FMU's inputs),
//! the measured force plate, and the stance definitions of the data README.

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Sample interval of the trial (2000 Hz) and the co-simulation communication step.
pub const STEP: f64 = 0.0005;

/// Tolerance for comparing sample times (the CSV holds 4-decimal times).
pub const TIME_TOLERANCE: f64 = 1e-9;

/// A right-foot stance as the data README defines it (Fy > 20 N).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stance {
    pub name: &'static str,
    pub start: f64,
    pub end: f64,
}

impl Stance {
    /// Whether `t` lies in [start, end] (inclusive, to the time tolerance).
    pub fn contains(&self, t: f64) -> bool {
        t >= self.start - TIME_TOLERANCE && t <= self.end + TIME_TOLERANCE
    }
}

/// Stance 1 (the calibration stance) and stance 2 (held out).
pub const STANCES: [Stance; 2] = [
    Stance { name: "stance 1", start: 0.2670, end: 1.0235 },
    Stance { name: "stance 2", start: 1.4115, end: 2.1675 },
];
pub const CALIBRATION: usize = 0;
pub const HELD_OUT: usize = 1;

/// The 13 kinematic columns of one segment.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SegmentColumns {
    pub position: [Vec<f64>; 3],
    /// w, x, y, z (scalar first), body-to-ground.
    pub orientation: [Vec<f64>; 4],
    pub velocity: [Vec<f64>; 3],
    pub angular_velocity: [Vec<f64>; 3],
}

impl SegmentColumns {
    /// The 13 values of sample `k`, in the FMU's input order (position, orientation w..z,
    /// velocity, angular velocity).
    pub fn sample(&self, k: usize) -> [f64; 13] {
        let mut out = [0.0; 13];
        let cols = self.position.iter().chain(&self.orientation).chain(&self.velocity).chain(&self.angular_velocity);
        for (o, c) in out.iter_mut().zip(cols) {
            *o = c[k];
        }
        out
    }
}

/// Measured force plate, ground frame (X forward, Y up, Z right).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ForcePlate {
    pub fx: Vec<f64>,
    pub fy: Vec<f64>,
    pub fz: Vec<f64>,
    /// NaN where Fy ≤ 20 N.
    pub copx: Vec<f64>,
    pub copy: Vec<f64>,
    pub copz: Vec<f64>,
    pub mfree: Vec<f64>,
    pub in_stance: Vec<bool>,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trial {
    pub time: Vec<f64>,
    /// Hindfoot (OpenSim `calcn_r`).
    pub calcn: SegmentColumns,
    pub toes: SegmentColumns,
    pub grf: ForcePlate,
}

/// The FMU input names in the order of [`Trial::inputs`]: hindfoot.* from `calcn_*`, toes.*
/// from `toes_*`.
pub fn input_names() -> Vec<String> {
    // The contact mode's inputs: the table's inputs that belong to a segment, in its order.
    model_description::variables()
        .iter()
        .filter(|v| v.causality == model_description::Causality::Input && model_description::input_segment(v.key).is_some())
        .map(|v| v.name.clone())
        .collect()
}

/// The CSV column names of a segment (`calcn` or `toes`) in the same order.
fn segment_column_names(prefix: &str) -> Vec<String> {
    let mut names = Vec::with_capacity(13);
    for a in ["x", "y", "z"] {
        names.push(format!("{prefix}_p{a}"));
    }
    for q in ["w", "x", "y", "z"] {
        names.push(format!("{prefix}_q{q}"));
    }
    for a in ["x", "y", "z"] {
        names.push(format!("{prefix}_v{a}"));
    }
    for a in ["x", "y", "z"] {
        names.push(format!("{prefix}_w{a}"));
    }
    names
}

fn parse_number(s: &str) -> Option<f64> {
    let t = s.trim();
    if t.eq_ignore_ascii_case("nan") {
        return Some(f64::NAN);
    }
    t.parse::<f64>().ok()
}

/// Reads the named numeric columns of a CSV file with a header row.
pub fn read_columns(path: &Path, names: &[&str]) -> Result<HashMap<String, Vec<f64>>, String> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_path(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let header = reader.headers().map_err(|e| format!("{}: bad header: {e}", path.display()))?.clone();
    let mut index = Vec::with_capacity(names.len());
    for &n in names {
        let i = header
            .iter()
            .position(|h| h.trim() == n)
            .ok_or_else(|| format!("{}: no column \"{n}\"", path.display()))?;
        index.push(i);
    }
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for (row, rec) in reader.records().enumerate() {
        let rec = rec.map_err(|e| format!("{}: row {}: {e}", path.display(), row + 2))?;
        for (c, &i) in index.iter().enumerate() {
            let field = rec.get(i).ok_or_else(|| format!("{}: row {} is short", path.display(), row + 2))?;
            let v = parse_number(field).ok_or_else(|| {
                format!("{}: row {}, column {}: \"{field}\" is not a number", path.display(), row + 2, names[c])
            })?;
            cols[c].push(v);
        }
    }
    Ok(names.iter().map(|n| n.to_string()).zip(cols).collect())
}

impl Trial {
    /// `data/walking-overground` of the workspace.
    pub fn bundled_dir() -> PathBuf {
        crate::workspace_root().join("data").join("walking-overground")
    }

    pub fn load_bundled() -> Result<Trial, String> {
        Trial::load(&Trial::bundled_dir())
    }

    /// Loads `foot_kinematics_right.csv` and `grf_right.csv` from `dir` and checks that they
    /// share one uniform time base with step [`STEP`].
    pub fn load(dir: &Path) -> Result<Trial, String> {
        let kin_path = dir.join("foot_kinematics_right.csv");
        let grf_path = dir.join("grf_right.csv");

        let calcn_names = segment_column_names("calcn");
        let toes_names = segment_column_names("toes");
        let mut kin_names: Vec<&str> = vec!["time"];
        kin_names.extend(calcn_names.iter().map(String::as_str));
        kin_names.extend(toes_names.iter().map(String::as_str));
        let mut kin = read_columns(&kin_path, &kin_names)?;

        let grf_names = ["time", "Fx", "Fy", "Fz", "COPx", "COPy", "COPz", "Mfree", "in_stance"];
        let mut grf = read_columns(&grf_path, &grf_names)?;

        let take = |m: &mut HashMap<String, Vec<f64>>, n: &str| m.remove(n).expect("column was read");
        let segment = |m: &mut HashMap<String, Vec<f64>>, names: &[String]| {
            let mut it = names.iter().map(|n| m.remove(n).expect("column was read"));
            let mut next = || it.next().expect("13 columns");
            SegmentColumns {
                position: [next(), next(), next()],
                orientation: [next(), next(), next(), next()],
                velocity: [next(), next(), next()],
                angular_velocity: [next(), next(), next()],
            }
        };
        let time = take(&mut kin, "time");
        let calcn = segment(&mut kin, &calcn_names);
        let toes = segment(&mut kin, &toes_names);
        let grf_time = take(&mut grf, "time");
        let plate = ForcePlate {
            fx: take(&mut grf, "Fx"),
            fy: take(&mut grf, "Fy"),
            fz: take(&mut grf, "Fz"),
            copx: take(&mut grf, "COPx"),
            copy: take(&mut grf, "COPy"),
            copz: take(&mut grf, "COPz"),
            mfree: take(&mut grf, "Mfree"),
            in_stance: take(&mut grf, "in_stance").into_iter().map(|v| v > 0.5).collect(),
        };

        if time.len() < 2 {
            return Err(format!("{}: fewer than two samples", kin_path.display()));
        }
        if grf_time.len() != time.len() {
            return Err(format!(
                "{} has {} samples but {} has {}",
                kin_path.display(),
                time.len(),
                grf_path.display(),
                grf_time.len()
            ));
        }
        for (k, (&a, &b)) in time.iter().zip(&grf_time).enumerate() {
            if (a - b).abs() > TIME_TOLERANCE {
                return Err(format!("sample {k}: kinematics time {a} but force-plate time {b}"));
            }
            let expected = time[0] + k as f64 * STEP;
            if (a - expected).abs() > TIME_TOLERANCE {
                return Err(format!("sample {k}: time {a}, expected {expected} (uniform {STEP} s step)"));
            }
            if !a.is_finite() {
                return Err(format!("sample {k}: time is not finite"));
            }
        }
        for (what, seg) in [("calcn", &calcn), ("toes", &toes)] {
            for k in 0..time.len() {
                if seg.sample(k).iter().any(|v| !v.is_finite()) {
                    return Err(format!("{}: sample {k} of {what} is not finite", kin_path.display()));
                }
            }
        }
        Ok(Trial { time, calcn, toes, grf: plate })
    }

    pub fn len(&self) -> usize {
        self.time.len()
    }

    #[allow(dead_code)]
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }

    pub fn start_time(&self) -> f64 {
        self.time[0]
    }

    pub fn end_time(&self) -> f64 {
        *self.time.last().expect("non-empty trial")
    }

    /// Communication point of sample `k`: start + k·STEP (no accumulated rounding).
    pub fn sample_time(&self, k: usize) -> f64 {
        self.time[0] + k as f64 * STEP
    }

    /// The 26 FMU input values of sample `k`, in [`input_names`] order.
    pub fn inputs(&self, k: usize) -> [f64; 26] {
        let mut out = [0.0; 26];
        out[..13].copy_from_slice(&self.calcn.sample(k));
        out[13..].copy_from_slice(&self.toes.sample(k));
        out
    }

    /// The samples whose time lies in the stance.
    pub fn samples_in(&self, stance: &Stance) -> Range<usize> {
        let first = self.time.iter().position(|&t| stance.contains(t)).unwrap_or(self.len());
        let last = self.time.iter().rposition(|&t| stance.contains(t)).map_or(first, |i| i + 1);
        first..last.max(first)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loads_the_bundled_trial() {
        let t = Trial::load_bundled().unwrap();
        assert_eq!(t.len(), 4101);
        assert!((t.start_time() - 0.2).abs() < 1e-12);
        assert!((t.end_time() - 2.25).abs() < 1e-12);
        assert!((t.sample_time(4100) - 2.25).abs() < 1e-9);
        // First row of the CSV.
        assert_eq!(t.calcn.position[0][0], -0.148199165);
        assert_eq!(t.calcn.orientation[0][0], 0.981352278);
        assert_eq!(t.toes.angular_velocity[2][0], 7.31507434);
        let inputs = t.inputs(0);
        assert_eq!(inputs[3], 0.981352278); // hindfoot.orientation.w
        assert_eq!(inputs[13], 0.0177992257); // toes.position.x
        assert_eq!(inputs[25], 7.31507434); // toes.angular_velocity.z
        assert!(t.grf.copx[0].is_nan());
        assert!(!t.grf.in_stance[0]);
        let peak = t.grf.fy.iter().cloned().fold(0.0, f64::max);
        assert!((peak - 942.0).abs() < 1.0, "peak {peak}");
    }

    #[test]
    fn stance_samples_match_the_readme_and_the_in_stance_flag() {
        let t = Trial::load_bundled().unwrap();
        let s1 = t.samples_in(&STANCES[0]);
        let s2 = t.samples_in(&STANCES[1]);
        assert!((t.time[s1.start] - 0.2670).abs() < 1e-9);
        assert!((t.time[s1.end - 1] - 1.0235).abs() < 1e-9);
        assert!((t.time[s2.start] - 1.4115).abs() < 1e-9);
        assert!((t.time[s2.end - 1] - 2.1675).abs() < 1e-9);
        assert_eq!(s1.len(), 1514);
        // The README's stances are the in_stance (Fy > 20 N) runs.
        for k in 0..t.len() {
            let inside = s1.contains(&k) || s2.contains(&k);
            assert_eq!(inside, t.grf.in_stance[k], "sample {k} at {}", t.time[k]);
        }
    }

    #[test]
    fn input_names_are_fmu_inputs_in_order() {
        let names = input_names();
        assert_eq!(names.len(), 26);
        assert_eq!(names[0], "hindfoot.position.x");
        assert_eq!(names[3], "hindfoot.orientation.w");
        assert_eq!(names[25], "toes.angular_velocity.z");
        for n in &names {
            let vr = model_description::value_reference(n).unwrap_or_else(|| panic!("{n} is not an FMU variable"));
            let v = &model_description::variables()[vr as usize];
            assert_eq!(v.causality, model_description::Causality::Input, "{n}");
        }
    }

    #[test]
    fn loader_reports_missing_columns_and_bad_numbers() {
        let d = std::env::temp_dir().join(format!("footcontact_cli_trial_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("x.csv");
        std::fs::write(&p, "time,a\n0,1\n0.5,nan\n").unwrap();
        let cols = read_columns(&p, &["a", "time"]).unwrap();
        assert_eq!(cols["time"], vec![0.0, 0.5]);
        assert!(cols["a"][1].is_nan());
        assert!(read_columns(&p, &["b"]).unwrap_err().contains("no column \"b\""));
        std::fs::write(&p, "time,a\n0,x\n").unwrap();
        assert!(read_columns(&p, &["a"]).unwrap_err().contains("not a number"));
        assert!(Trial::load(&d).unwrap_err().contains("foot_kinematics_right.csv"));
        std::fs::remove_dir_all(&d).unwrap();
    }
}
