//! `footcontact dynamics`: the foot-model paper's application (Moreira, Silva & Flores 2010)
//! on the bundled trial, through the forward-dynamics library (no FMU).
//!
//! The shank of the trial (`shank_right.csv`: knee joint centre, tibia orientation, ankle
//! angle, with their speeds) drives the chain; the toes move freely on the MTP spring–damper
//! under the contact of the paper's nine spheres (Hunt–Crossley, K read from the paper's table,
//! Coulomb + viscous friction). The knee trajectory can be pre-filtered as the paper did (2nd-
//! order low-pass Butterworth, 2.5 Hz; causal or zero-lag). The floor height is fitted on
//! stance 1 (vertical RMS error of the normal foot); stance 2 is held out.
use std::path::Path;
use std::time::Instant;

use footcontact::contact::{ContactModel, ContactResult, Vec3};
use footcontact::dynamics::presets::{self, FootType, PAPER_COULOMB, PAPER_DAMPING, PAPER_MTP, PAPER_STIFFNESS, PAPER_VISCOUS};
use footcontact::dynamics::{unit_quaternion, DriveSample, FootDynamics, FootModel, FootParameters, Formulation, Hermite};
use serde::Serialize;

use crate::butterworth::Butterworth2;
use crate::plot::{plot_lines, LinePanel, Series};
use crate::stats::{rms_error, scan_then_golden};
use crate::trial::{read_columns, Stance, Trial, STANCES, STEP};

/// Knee-trajectory pre-filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum KneeFilter {
    None,
    Causal,
    ZeroLag,
}

impl KneeFilter {
    pub fn from_name(name: &str) -> Result<KneeFilter, String> {
        match name {
            "none" => Ok(KneeFilter::None),
            "causal" => Ok(KneeFilter::Causal),
            "zero-lag" => Ok(KneeFilter::ZeroLag),
            other => Err(format!("--knee-filter {other}: expected none, causal or zero-lag")),
        }
    }
}

/// The paper's cut-off, Hz.
pub const KNEE_CUTOFF: f64 = 2.5;
/// The paper's instants, % of the gait cycle (right heel strike to the next).
pub const TABLE_PERCENTS: [f64; 4] = [10.0, 27.0, 49.0, 68.0];
/// The sphere whose damping-force hysteresis the paper plots.
pub const HYSTERESIS_SPHERE: usize = 5;

/// The driving columns of `shank_right.csv`.
pub struct ShankTrial {
    pub time: Vec<f64>,
    pub samples: Vec<DriveSample>,
    pub mtp_angle: Vec<f64>,
    pub mtp_speed: Vec<f64>,
}

impl ShankTrial {
    pub fn load(dir: &Path, filter: KneeFilter) -> Result<ShankTrial, String> {
        let mut names = vec!["time", "tibia_qw", "tibia_qx", "tibia_qy", "tibia_qz", "ankle_angle", "ankle_speed", "mtp_angle", "mtp_speed"];
        let vectors = ["knee_px", "knee_py", "knee_pz", "knee_vx", "knee_vy", "knee_vz", "tibia_wx", "tibia_wy", "tibia_wz"];
        names.extend(vectors);
        let mut c = read_columns(&dir.join("shank_right.csv"), &names)?;
        if filter != KneeFilter::None {
            let butterworth = Butterworth2::low_pass(KNEE_CUTOFF, 1.0 / STEP)?;
            // Positions and speeds through the same linear filter stay consistent.
            for n in &vectors[..6] {
                let x = c.remove(*n).expect("read");
                c.insert(n.to_string(), if filter == KneeFilter::ZeroLag { butterworth.filtfilt(&x) } else { butterworth.filter(&x) });
            }
        }
        let col = |n: &str| &c[n];
        let n = col("time").len();
        let v = |p: &str, k: usize| Vec3::new(col(&format!("{p}x"))[k], col(&format!("{p}y"))[k], col(&format!("{p}z"))[k]);
        let samples = (0..n)
            .map(|k| {
                let q = unit_quaternion(col("tibia_qw")[k], col("tibia_qx")[k], col("tibia_qy")[k], col("tibia_qz")[k]).ok_or_else(|| format!("shank_right.csv row {}: zero tibia quaternion", k + 2))?;
                Ok(DriveSample::new(v("knee_p", k), v("knee_v", k), q, v("tibia_w", k), col("ankle_angle")[k], col("ankle_speed")[k]))
            })
            .collect::<Result<Vec<_>, String>>()?;
        Ok(ShankTrial { time: col("time").clone(), samples, mtp_angle: col("mtp_angle").clone(), mtp_speed: col("mtp_speed").clone() })
    }

    fn segment(&self, k: usize) -> Hermite {
        Hermite { start: self.time[k], end: self.time[k + 1], a: self.samples[k], b: self.samples[k + 1] }
    }
}

/// The paper's model for a foot type on a floor at `floor_height`, integrated in `formulation`.
pub fn paper_model(foot: FootType, floor_height: f64, formulation: Formulation) -> Result<FootModel, String> {
    let model = presets::paper_model(foot, floor_height).map_err(|e| e.to_string())?;
    let parameters = FootParameters { formulation, ..model.parameters };
    FootModel::new(parameters, model.contact).map_err(|e| e.to_string())
}

/// One simulated sample.
#[derive(Debug, Clone, Copy)]
pub struct Row {
    pub time: f64,
    pub contact: ContactResult,
    pub mtp_angle: f64,
    pub knee_force: Vec3,
    pub residual: f64,
}

pub struct Run {
    pub first: usize,
    pub rows: Vec<Row>,
    pub steps: u64,
    pub seconds: f64,
}

/// Simulates samples `first..=last` of the trial.
pub fn simulate(model: FootModel, trial: &ShankTrial, first: usize, last: usize) -> Result<Run, String> {
    let started = Instant::now();
    let mut foot = FootDynamics::new(model, trial.time[first], &trial.segment(first), trial.mtp_angle[first], trial.mtp_speed[first]).map_err(|e| e.to_string())?;
    let mut rows = Vec::with_capacity(last - first + 1);
    let row = |f: &FootDynamics| {
        let o = f.outputs();
        Row { time: f.time(), contact: o.contact, mtp_angle: o.mtp_angle, knee_force: o.knee_force, residual: o.constraint_residual }
    };
    rows.push(row(&foot));
    for k in first..last {
        foot.advance(&trial.segment(k), trial.time[k + 1]).map_err(|e| format!("t = {}: {e}", trial.time[k]))?;
        rows.push(row(&foot));
    }
    Ok(Run { first, rows, steps: foot.integrator.statistics.steps, seconds: started.elapsed().as_secs_f64() })
}

fn index_of(trial: &ShankTrial, t: f64) -> usize {
    ((t - trial.time[0]) / STEP).round() as usize
}

fn stance_indices(trial: &ShankTrial, run: &Run, stance: &Stance) -> Vec<usize> {
    (index_of(trial, stance.start)..=index_of(trial, stance.end)).filter(|&k| k >= run.first && k - run.first < run.rows.len()).collect()
}

#[derive(Debug, Serialize)]
pub struct StanceSummary {
    pub stance: &'static str,
    pub measured_peak_fy: f64,
    pub simulated_peak_fy: f64,
    pub vertical_rms: f64,
    pub vertical_rms_percent: f64,
    pub ap_rms: f64,
    pub cop_x_rms_cm: f64,
    pub mtp_angle_rms_deg: f64,
    pub mtp_angle_measured_range_deg: [f64; 2],
    pub mtp_angle_simulated_range_deg: [f64; 2],
}

fn summarize(trial: &ShankTrial, plate: &Trial, run: &Run, stance: &Stance) -> StanceSummary {
    let idx = stance_indices(trial, run, stance);
    let at = |k: usize| &run.rows[k - run.first];
    let g = &plate.grf;
    let fy: Vec<f64> = (0..trial.time.len()).map(|k| if k >= run.first && k - run.first < run.rows.len() { at(k).contact.ground.force.y } else { f64::NAN }).collect();
    let fx: Vec<f64> = (0..trial.time.len()).map(|k| if k >= run.first && k - run.first < run.rows.len() { at(k).contact.ground.force.x } else { f64::NAN }).collect();
    let measured_peak = idx.iter().map(|&k| g.fy[k]).fold(0.0, f64::max);
    let vertical = rms_error(&fy, &g.fy, idx.iter().copied());
    let cop: Vec<usize> = idx.iter().copied().filter(|&k| at(k).contact.ground.cop_valid && g.copx[k].is_finite()).collect();
    let cop_x_rms = (cop.iter().map(|&k| (at(k).contact.ground.cop.x - g.copx[k]).powi(2)).sum::<f64>() / cop.len().max(1) as f64).sqrt();
    let mtp_rms = (idx.iter().map(|&k| (at(k).mtp_angle - trial.mtp_angle[k]).powi(2)).sum::<f64>() / idx.len() as f64).sqrt();
    let range = |v: &mut dyn Iterator<Item = f64>| {
        let values: Vec<f64> = v.collect();
        [values.iter().copied().fold(f64::INFINITY, f64::min).to_degrees(), values.iter().copied().fold(f64::NEG_INFINITY, f64::max).to_degrees()]
    };
    StanceSummary {
        stance: stance.name,
        measured_peak_fy: measured_peak,
        simulated_peak_fy: idx.iter().map(|&k| fy[k]).fold(0.0, f64::max),
        vertical_rms: vertical,
        vertical_rms_percent: 100.0 * vertical / measured_peak,
        ap_rms: rms_error(&fx, &g.fx, idx.iter().copied()),
        cop_x_rms_cm: 100.0 * cop_x_rms,
        mtp_angle_rms_deg: mtp_rms.to_degrees(),
        mtp_angle_measured_range_deg: range(&mut idx.iter().map(|&k| trial.mtp_angle[k])),
        mtp_angle_simulated_range_deg: range(&mut idx.iter().map(|&k| at(k).mtp_angle)),
    }
}

#[derive(Debug, Serialize)]
pub struct SphereRow {
    pub sphere: usize,
    pub name: String,
    pub vertical_force: f64,
    pub ap_force: f64,
    pub penetration_mm: f64,
}

#[derive(Debug, Serialize)]
pub struct Instant_ {
    pub percent_of_gait_cycle: f64,
    pub time: f64,
    /// True when the instant falls after this trial's toe-off (reported at the last sample of
    /// stance 1 with a sphere in contact).
    pub after_toe_off: bool,
    pub spheres: Vec<SphereRow>,
}

/// The per-sphere table (spheres in contact) at the paper's instants of stance 1.
fn sphere_table(trial: &ShankTrial, run: &Run, model: &ContactModel) -> Vec<Instant_> {
    let cycle = STANCES[1].start - STANCES[0].start;
    TABLE_PERCENTS
        .iter()
        .map(|&p| {
            let t = STANCES[0].start + p / 100.0 * cycle;
            let after_toe_off = t > STANCES[0].end;
            // Past this trial's toe-off: the last sample of stance 1 where the model still
            // touches the floor.
            let k = if after_toe_off {
                stance_indices(trial, run, &STANCES[0]).into_iter().rev().find(|&k| run.rows[k - run.first].contact.contacts > 0).unwrap_or(index_of(trial, STANCES[0].end))
            } else {
                index_of(trial, t)
            };
            let r = &run.rows[k - run.first];
            let spheres = model
                .spheres
                .iter()
                .zip(r.contact.sphere_results())
                .enumerate()
                .filter(|(_, (_, s))| s.normal_force > 0.0)
                .map(|(i, (sphere, s))| SphereRow { sphere: i + 1, name: sphere.name.clone(), vertical_force: s.force.y, ap_force: s.force.x, penetration_mm: 1e3 * s.contact.penetration })
                .collect();
            Instant_ { percent_of_gait_cycle: p, time: trial.time[k], after_toe_off, spheres }
        })
        .collect()
}

#[derive(Debug, Serialize)]
struct Summary {
    knee_filter: KneeFilter,
    knee_cutoff_hz: f64,
    floor_height_fitted_on_stance_1: f64,
    contact: String,
    stances: Vec<StanceSummary>,
    per_sphere_stance_1: Vec<Instant_>,
    hysteresis_sphere: usize,
    hysteresis_peak_damping_force: f64,
    hysteresis_max_penetration_mm: f64,
    foot_types_peak_fy_stance_1: Vec<(String, f64)>,
    max_constraint_residual_m: f64,
    whole_trial_internal_steps: u64,
    whole_trial_wall_seconds: f64,
    real_time_factor: f64,
}

pub fn run(out: &Path, filter: KneeFilter, formulation: Formulation) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let dir = Trial::bundled_dir();
    let trial = ShankTrial::load(&dir, filter)?;
    let plate = Trial::load(&dir)?;
    let last = trial.time.len() - 1;

    // Floor height fitted on stance 1 (normal foot, vertical RMS error).
    let (s1, e1) = (index_of(&trial, STANCES[0].start), index_of(&trial, STANCES[0].end));
    let objective = |h: f64| -> Result<f64, String> {
        let r = simulate(paper_model(FootType::Normal, h, formulation)?, &trial, s1, e1)?;
        let fy: Vec<f64> = (0..trial.time.len()).map(|k| if k >= s1 && k <= e1 { r.rows[k - s1].contact.ground.force.y } else { f64::NAN }).collect();
        Ok(rms_error(&fy, &plate.grf.fy, s1..=e1))
    };
    let (best, _) = scan_then_golden(objective, -0.01, 0.06, 15, 1e-4)?;
    let floor = best.x;
    println!("floor height fitted on stance 1: {:.2} mm (vertical RMS {:.0} N, {} runs)", 1e3 * floor, best.value, best.evaluations);

    let model = paper_model(FootType::Normal, floor, formulation)?;
    let contact = model.contact.clone();
    let normal = simulate(model, &trial, 0, last)?;
    let stances: Vec<StanceSummary> = STANCES.iter().map(|s| summarize(&trial, &plate, &normal, s)).collect();
    for s in &stances {
        println!(
            "{} ({}): vertical RMS {:.0} N ({:.1} % of {:.0} N), AP RMS {:.0} N, COP x RMS {:.1} cm, peak Fy {:.0} N, MTP angle RMS {:.1} deg",
            s.stance,
            if s.stance == STANCES[0].name { "calibration" } else { "held out" },
            s.vertical_rms,
            s.vertical_rms_percent,
            s.measured_peak_fy,
            s.ap_rms,
            s.cop_x_rms_cm,
            s.simulated_peak_fy,
            s.mtp_angle_rms_deg
        );
    }
    let table = sphere_table(&trial, &normal, &contact);
    for instant in &table {
        println!("{:.0} % of the gait cycle (t = {:.4} s{}):", instant.percent_of_gait_cycle, instant.time, if instant.after_toe_off { ", after this trial's toe-off: last sample in contact" } else { "" });
        for s in &instant.spheres {
            println!("  sphere {} ({}): vertical {:.2} N, AP {:.2} N, penetration {:.2} mm", s.sphere, s.name, s.vertical_force, s.ap_force, s.penetration_mm);
        }
    }

    // Hysteresis of one sphere over stance 1: damping part of the normal force vs penetration.
    let hysteresis: Vec<(f64, f64)> = stance_indices(&trial, &normal, &STANCES[0])
        .iter()
        .map(|&k| {
            let s = &normal.rows[k].contact.spheres[HYSTERESIS_SPHERE];
            let elastic = contact.normal_law.normal_force(s.contact.penetration, 0.0, contact.spheres[HYSTERESIS_SPHERE].radius);
            (1e3 * s.contact.penetration.max(0.0), if s.contact.penetration > 0.0 { s.normal_force - elastic } else { 0.0 })
        })
        .collect();

    // Foot types on the same floor.
    let mut types = Vec::new();
    for foot in FootType::ALL {
        let run = if foot == FootType::Normal { None } else { Some(simulate(paper_model(foot, floor, formulation)?, &trial, 0, last)?) };
        let r = run.as_ref().unwrap_or(&normal);
        types.push((foot.name().to_string(), r.rows.iter().map(|x| (x.time, x.contact.ground.force.y)).collect::<Vec<_>>()));
    }

    write_csv(&out.join("dynamics.csv"), &trial, &plate, &normal)?;
    let time_series = |f: &dyn Fn(&Row) -> f64| normal.rows.iter().map(|r| (r.time, f(r))).collect::<Vec<_>>();
    let measured = |v: &[f64]| trial.time.iter().zip(v).filter(|(_, y)| y.is_finite()).map(|(t, y)| (*t, *y)).collect::<Vec<_>>();
    let cop_sim: Vec<(f64, f64)> = normal.rows.iter().filter(|r| r.contact.ground.cop_valid).map(|r| (r.time, 100.0 * r.contact.ground.cop.x)).collect();
    let cop_meas: Vec<f64> = plate.grf.copx.iter().map(|v| 100.0 * v).collect();
    let mtp_meas: Vec<f64> = trial.mtp_angle.iter().map(|v| v.to_degrees()).collect();
    plot_lines(
        &out.join("dynamics_grf.svg"),
        "Forward dynamics (paper's model, shank-driven): force plate vs simulation, right foot",
        &[
            LinePanel { title: "Vertical GRF", y_label: "N", series: vec![Series::new("force plate", measured(&plate.grf.fy)), Series::new("simulated", time_series(&|r| r.contact.ground.force.y))] },
            LinePanel { title: "Anterior-posterior GRF", y_label: "N", series: vec![Series::new("force plate", measured(&plate.grf.fx)), Series::new("simulated", time_series(&|r| r.contact.ground.force.x))] },
            LinePanel { title: "Centre of pressure x", y_label: "cm", series: vec![Series::new("force plate", measured(&cop_meas)), Series::new("simulated", cop_sim)] },
            LinePanel { title: "MTP angle (toes dorsiflexion)", y_label: "deg", series: vec![Series::new("measured (IK)", measured(&mtp_meas)), Series::new("simulated", time_series(&|r| r.mtp_angle.to_degrees()))] },
        ],
        "time (s)",
    )?;
    plot_lines(
        &out.join("dynamics_foot_types.svg"),
        "Vertical GRF of the three foot types (same floor, same shank motion)",
        &[LinePanel {
            title: "Vertical GRF",
            y_label: "N",
            series: std::iter::once(Series::new("force plate", measured(&plate.grf.fy))).chain(types.iter().map(|(n, v)| Series::new(&format!("{n} foot"), v.clone()))).collect(),
        }],
        "time (s)",
    )?;
    plot_lines(
        &out.join("dynamics_hysteresis.svg"),
        &format!("Damping force vs penetration of sphere {} ({}), stance 1", HYSTERESIS_SPHERE + 1, contact.spheres[HYSTERESIS_SPHERE].name),
        &[LinePanel { title: "Hunt-Crossley damping term", y_label: "N", series: vec![Series::new("damping force", hysteresis.clone())] }],
        "penetration (mm)",
    )?;

    let peak = |v: &[(f64, f64)]| v.iter().filter(|(t, _)| STANCES[0].contains(*t)).map(|x| x.1).fold(0.0, f64::max);
    let simulated_seconds = trial.time[last] - trial.time[0];
    let summary = Summary {
        knee_filter: filter,
        knee_cutoff_hz: KNEE_CUTOFF,
        floor_height_fitted_on_stance_1: floor,
        contact: format!("Hunt-Crossley K = {PAPER_STIFFNESS} N/m^1.5, m = 1.5, chi = {PAPER_DAMPING}; Coulomb + viscous mu_c = {PAPER_COULOMB}, mu_d = {PAPER_VISCOUS}; MTP {} N m/rad, {} N m s/rad", PAPER_MTP.stiffness, PAPER_MTP.damping),
        stances,
        per_sphere_stance_1: table,
        hysteresis_sphere: HYSTERESIS_SPHERE + 1,
        hysteresis_peak_damping_force: hysteresis.iter().map(|x| x.1).fold(0.0, f64::max),
        hysteresis_max_penetration_mm: hysteresis.iter().map(|x| x.0).fold(0.0, f64::max),
        foot_types_peak_fy_stance_1: types.iter().map(|(n, v)| (n.clone(), peak(v))).collect(),
        max_constraint_residual_m: normal.rows.iter().map(|r| r.residual).fold(0.0, f64::max),
        whole_trial_internal_steps: normal.steps,
        whole_trial_wall_seconds: normal.seconds,
        real_time_factor: simulated_seconds / normal.seconds,
    };
    println!(
        "whole trial ({:.2} s): {} internal steps, {:.3} s wall ({:.0}x real time), max constraint residual {:.1e} m",
        simulated_seconds, summary.whole_trial_internal_steps, summary.whole_trial_wall_seconds, summary.real_time_factor, summary.max_constraint_residual_m
    );
    let json = serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())?;
    std::fs::write(out.join("dynamics_summary.json"), json).map_err(|e| format!("cannot write summary: {e}"))?;
    println!("wrote {}", out.display());
    Ok(())
}

fn write_csv(path: &Path, trial: &ShankTrial, plate: &Trial, run: &Run) -> Result<(), String> {
    let mut w = crate::outputs::csv_writer(path)?;
    let e = |e: csv::Error| format!("cannot write {}: {e}", path.display());
    w.write_record(["time", "Fy", "Fx", "COPx", "cop_valid", "mtp_angle", "Fy_plate", "Fx_plate", "COPx_plate", "mtp_angle_measured", "knee_force_y", "constraint_residual"]).map_err(e)?;
    for (i, r) in run.rows.iter().enumerate() {
        let k = run.first + i;
        let g = &r.contact.ground;
        let fields = [r.time, g.force.y, g.force.x, g.cop.x, if g.cop_valid { 1.0 } else { 0.0 }, r.mtp_angle, plate.grf.fy[k], plate.grf.fx[k], plate.grf.copx[k], trial.mtp_angle[k], r.knee_force.y, r.residual];
        w.write_record(fields.iter().map(|v| crate::outputs::num(*v))).map_err(e)?;
    }
    w.flush().map_err(|err| format!("cannot write {}: {err}", path.display()))
}
