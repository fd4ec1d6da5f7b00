//! The bundled trial's right shank (`data/walking-overground/shank_right.csv`) as the dynamics
//! benches drive FootDynamics with it: the first stance, its floor, and the FMU's driving inputs.
use std::collections::HashMap;

use footcontact::contact::Vec3;
use footcontact::dynamics::{unit_quaternion, DriveSample, Trajectory};
use model_description::{Causality, Fmu};

/// The floor height `footcontact dynamics` fits on stance 1, m.
pub const FLOOR: f64 = 0.03523;
/// The first stance's first sample.
pub const FIRST: usize = 134;

/// The trial's columns of FootDynamics' 15 inputs, in the table's order.
const INPUT_COLUMNS: [&str; 15] = [
    "knee_px", "knee_py", "knee_pz", "knee_vx", "knee_vy", "knee_vz", "tibia_qw", "tibia_qx", "tibia_qy", "tibia_qz", "tibia_wx", "tibia_wy", "tibia_wz", "ankle_angle", "ankle_speed",
];

pub struct Trial {
    pub time: Vec<f64>,
    /// The FMU's 15 driving inputs per sample (knee position and velocity, shank orientation
    /// and angular velocity, ankle angle and speed).
    pub inputs: Vec<[f64; 15]>,
    pub trajectory: Trajectory,
    /// The MTP angle and speed at [`FIRST`].
    pub mtp: (f64, f64),
}

pub fn trial() -> Trial {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/walking-overground/shank_right.csv")).expect("bundled trial");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().expect("number")).collect()).collect();
    let index: HashMap<&str, usize> = header.iter().enumerate().map(|(i, h)| (*h, i)).collect();
    let c = |row: &Vec<f64>, n: &str| row[index[n]];
    let v = |row: &Vec<f64>, p: &str| Vec3::new(c(row, &format!("{p}x")), c(row, &format!("{p}y")), c(row, &format!("{p}z")));
    let samples: Vec<DriveSample> = rows
        .iter()
        .map(|r| {
            let q = unit_quaternion(c(r, "tibia_qw"), c(r, "tibia_qx"), c(r, "tibia_qy"), c(r, "tibia_qz")).expect("unit quaternion");
            DriveSample::new(v(r, "knee_p"), v(r, "knee_v"), q, v(r, "tibia_w"), c(r, "ankle_angle"), c(r, "ankle_speed"))
        })
        .collect();
    let time: Vec<f64> = rows.iter().map(|r| c(r, "time")).collect();
    let mtp = (c(&rows[FIRST], "mtp_angle"), c(&rows[FIRST], "mtp_speed"));
    let inputs = rows.iter().map(|r| INPUT_COLUMNS.map(|n| c(r, n))).collect();
    Trial { trajectory: Trajectory::new(time.clone(), samples).expect("increasing times"), time, inputs, mtp }
}

/// The value references of FootDynamics' inputs, in the table's order (the columns' order).
pub fn drive_inputs() -> Vec<u32> {
    let inputs: Vec<u32> = model_description::variables_of(Fmu::Dynamics).iter().filter(|v| v.causality == Causality::Input).map(|v| v.value_reference).collect();
    assert_eq!(inputs.len(), INPUT_COLUMNS.len());
    inputs
}
