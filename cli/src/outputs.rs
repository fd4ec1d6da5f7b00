//! The FMU outputs the CLI records, and a time series of them ([`Prediction`]), shared by the
//! FMU run (`walk`) and the direct library evaluation (`direct`).

use std::path::Path;
use std::sync::OnceLock;

use model_description::{variables, Causality, Key};

/// Number of Real outputs recorded (see [`real_outputs`]).
pub const REAL_OUTPUT_COUNT: usize = 22;

/// Whether a table output is one the CLI records: the ground reaction (force, moment about the
/// origin, centre of pressure, free moment) and both segments' contact wrenches.
fn recorded(key: Key) -> bool {
    matches!(key, Key::GrfForce(_) | Key::GrfMoment(_) | Key::GrfCop(_) | Key::GrfFreeMoment | Key::SegmentForce(..) | Key::SegmentMoment(..))
}

/// The recorded Real outputs, in the table's order (the column order): names and keys.
pub fn real_outputs() -> &'static [(&'static str, Key)] {
    static OUTPUTS: OnceLock<Vec<(&'static str, Key)>> = OnceLock::new();
    OUTPUTS.get_or_init(|| {
        let outputs: Vec<(&'static str, Key)> = variables()
            .iter()
            .filter(|v| v.causality == Causality::Output && recorded(v.key))
            .map(|v| (v.name.as_str(), v.key))
            .collect();
        assert_eq!(outputs.len(), REAL_OUTPUT_COUNT, "the table's recorded outputs");
        outputs
    })
}

pub const COP_VALID: &str = "grf.cop_valid";
pub const CONTACTS: &str = "contacts";

/// Index of a real output in [`real_outputs`].
pub fn real_index(name: &str) -> usize {
    real_outputs().iter().position(|(n, _)| *n == name).unwrap_or_else(|| panic!("{name} is not a recorded output"))
}

/// Outputs at a run of consecutive trial samples, starting at sample `first`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Prediction {
    pub first: usize,
    pub time: Vec<f64>,
    /// One row per sample, [`real_outputs`] order.
    pub reals: Vec<[f64; REAL_OUTPUT_COUNT]>,
    pub cop_valid: Vec<bool>,
    pub contacts: Vec<i32>,
}

impl Prediction {
    pub fn new(first: usize, capacity: usize) -> Prediction {
        Prediction {
            first,
            time: Vec::with_capacity(capacity),
            reals: Vec::with_capacity(capacity),
            cop_valid: Vec::with_capacity(capacity),
            contacts: Vec::with_capacity(capacity),
        }
    }

    pub fn push(&mut self, time: f64, reals: [f64; REAL_OUTPUT_COUNT], cop_valid: bool, contacts: i32) {
        self.time.push(time);
        self.reals.push(reals);
        self.cop_valid.push(cop_valid);
        self.contacts.push(contacts);
    }

    pub fn len(&self) -> usize {
        self.time.len()
    }

    #[allow(dead_code)]
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }

    /// One real output as a column of this run.
    pub fn column(&self, name: &str) -> Vec<f64> {
        let i = real_index(name);
        self.reals.iter().map(|r| r[i]).collect()
    }

    /// One real output indexed by trial sample (length `n`, NaN outside this run).
    pub fn full_column(&self, name: &str, n: usize) -> Vec<f64> {
        let mut out = vec![f64::NAN; n];
        let i = real_index(name);
        for (j, r) in self.reals.iter().enumerate() {
            if let Some(o) = out.get_mut(self.first + j) {
                *o = r[i];
            }
        }
        out
    }

    /// `grf.cop_valid` indexed by trial sample (false outside this run).
    pub fn full_cop_valid(&self, n: usize) -> Vec<bool> {
        let mut out = vec![false; n];
        for (j, &v) in self.cop_valid.iter().enumerate() {
            if let Some(o) = out.get_mut(self.first + j) {
                *o = v;
            }
        }
        out
    }

    /// CSV: `time`, the real outputs, `grf.cop_valid` (0/1), `contacts`; FMU variable names as
    /// headers, numbers in shortest round-trip form.
    pub fn write_csv(&self, path: &Path) -> Result<(), String> {
        let mut w = csv_writer(path)?;
        let mut header = vec!["time"];
        header.extend(real_outputs().iter().map(|(name, _)| *name));
        header.push(COP_VALID);
        header.push(CONTACTS);
        write_row(&mut w, path, header.iter().map(|s| s.to_string()))?;
        for j in 0..self.len() {
            let mut row = vec![num(self.time[j])];
            row.extend(self.reals[j].iter().map(|&v| num(v)));
            row.push(u8::from(self.cop_valid[j]).to_string());
            row.push(self.contacts[j].to_string());
            write_row(&mut w, path, row)?;
        }
        w.flush().map_err(|e| format!("cannot write {}: {e}", path.display()))
    }
}

/// Shortest representation that parses back to the same f64 (`NaN` for NaN).
pub fn num(v: f64) -> String {
    format!("{v:?}")
}

pub fn csv_writer(path: &Path) -> Result<csv::Writer<std::fs::File>, String> {
    if let Some(parent) = path.parent() {
        if !parent.as_os_str().is_empty() {
            std::fs::create_dir_all(parent).map_err(|e| format!("cannot create {}: {e}", parent.display()))?;
        }
    }
    csv::Writer::from_path(path).map_err(|e| format!("cannot create {}: {e}", path.display()))
}

pub fn write_row(
    w: &mut csv::Writer<std::fs::File>,
    path: &Path,
    row: impl IntoIterator<Item = String>,
) -> Result<(), String> {
    w.write_record(row).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_recorded_output_is_an_fmu_output() {
        use model_description::{Causality, VariableType};
        for &(name, _) in real_outputs() {
            let vr = model_description::value_reference(name).unwrap_or_else(|| panic!("{name}"));
            let v = &model_description::variables()[vr as usize];
            assert_eq!(v.causality, Causality::Output, "{name}");
            assert_eq!(v.var_type, VariableType::Real, "{name}");
        }
        let v = &model_description::variables()[model_description::value_reference(COP_VALID).unwrap() as usize];
        assert_eq!(v.var_type, VariableType::Boolean);
        let v = &model_description::variables()[model_description::value_reference(CONTACTS).unwrap() as usize];
        assert_eq!(v.var_type, VariableType::Integer);
    }

    #[test]
    fn csv_round_trips_numbers_exactly() {
        let mut p = Prediction::new(3, 2);
        let mut r = [0.0; REAL_OUTPUT_COUNT];
        r[1] = 0.1 + 0.2;
        r[2] = 1.234_567_890_123_456_7e-12;
        r[3] = -3.0e300;
        p.push(0.2015, r, true, 4);
        p.push(0.2020, [f64::NAN; REAL_OUTPUT_COUNT], false, 0);
        let d = std::env::temp_dir().join(format!("footcontact_cli_out_{}", std::process::id()));
        let path = d.join("p.csv");
        p.write_csv(&path).unwrap();
        let mut rd = csv::Reader::from_path(&path).unwrap();
        let h = rd.headers().unwrap().clone();
        assert_eq!(&h[0], "time");
        assert_eq!(&h[2], "grf.force.y");
        assert_eq!(&h[23], "grf.cop_valid");
        assert_eq!(&h[24], "contacts");
        let rows: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
        assert_eq!(rows[0][2].parse::<f64>().unwrap(), 0.1 + 0.2);
        assert_eq!(rows[0][3].parse::<f64>().unwrap(), 1.234_567_890_123_456_7e-12);
        assert_eq!(rows[0][4].parse::<f64>().unwrap(), -3.0e300);
        assert_eq!(&rows[0][23], "1");
        assert_eq!(&rows[0][24], "4");
        assert!(rows[1][1].parse::<f64>().unwrap().is_nan());
        let full = p.full_column("grf.force.y", 6);
        assert!(full[2].is_nan() && full[5].is_nan());
        assert_eq!(full[3], 0.1 + 0.2);
        assert_eq!(p.full_cop_valid(6), vec![false, false, false, true, false, false]);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
