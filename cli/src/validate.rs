//! `footcontact validate`: the validation protocol of contact-parameter identification.
//! Identify on stance 1 only (library), then run the bundled trial through the FMU with the
//! written parameter file and report stance 1 (calibration) and stance 2 (held out), beside the
//! un-identified default (plate height), the default with only the floor height fitted on
//! stance 1, and OpenSim's figures from the data README. Also measures two properties of the
//! data that bound what any such model can reach (see [`Evidence`]).

use std::path::PathBuf;
use std::time::Instant;

use footcontact::contact::{sphere_plane, ContactModel};
use serde::Serialize;

use crate::direct::foot_kinematics;
use crate::identify::{self, FmuCheck, Identified, Overrides};
use crate::outputs::Prediction;
use crate::plot;
use crate::trial::{Stance, Trial, CALIBRATION, HELD_OUT, STANCES};
use crate::walk::{self, FloorFit, FmuRunner, Reference, StanceStats};

/// The targets on the held-out stance.
pub const TARGET_VERTICAL_PCT_OF_PEAK: f64 = 7.0;
pub const TARGET_AP_PCT_OF_PEAK_TO_PEAK: f64 = 15.0;
pub const TARGET_COP_CM: f64 = 2.0;

pub struct ValidateOptions {
    pub config: PathBuf,
    pub overrides: Overrides,
    pub out: PathBuf,
    pub fmu: Option<PathBuf>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RunStats {
    pub name: String,
    pub label: String,
    pub calibration: StanceStats,
    pub held_out: StanceStats,
}

/// Properties of the measured data, per stance, that limit any contact model driven by it.
#[derive(Debug, Clone, Serialize)]
pub struct StanceEvidence {
    pub stance: String,
    /// Mean height of the identified spheres' lowest point above the identified floor while the
    /// measured vertical force exceeds 500 N (mm; negative: below, i.e. penetrating).
    pub sole_clearance_mm_loaded: f64,
    /// Mean measured vertical force over those samples (N).
    pub mean_vertical_loaded: f64,
    /// Force-weighted mean AP slip velocity of the loaded contact points while the plate
    /// measures braking (Fx < -50 N), cm/s (> 0: forward over the floor).
    pub braking_slip_cm_s: f64,
    /// The same while the plate measures propulsion (Fx > 50 N).
    pub propulsion_slip_cm_s: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Evidence {
    pub note: String,
    pub stances: Vec<StanceEvidence>,
    /// Stance 2 minus stance 1 sole clearance under load (mm): how much deeper the kinematic
    /// foot sits in the held-out stance at the same load.
    pub between_stance_offset_mm: f64,
    /// Diagnostic only (it uses stance 2): the identified model's stance-2 vertical RMS (N) with
    /// the floor moved by that offset, i.e. had the two stances' kinematics agreed.
    pub held_out_vertical_rms_offset_removed: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct ValidateSummary {
    pub identified: Identified,
    pub parameter_file: String,
    pub start_values_file: String,
    pub fmu_check: FmuCheck,
    pub floor_fit: FloorFit,
    pub runs: Vec<RunStats>,
    pub opensim_reference: Reference,
    pub evidence: Evidence,
    pub targets_met: Vec<(String, bool)>,
    pub plot: String,
    pub wall_time_s: f64,
}

/// The measured data's consistency as the identified model sees it (see [`StanceEvidence`]).
pub fn evidence(trial: &Trial, model: &ContactModel) -> Result<Evidence, String> {
    let g = &trial.grf;
    let stances: Vec<StanceEvidence> = STANCES
        .iter()
        .map(|s: &Stance| {
            let (mut clearance, mut fy, mut n) = (0.0, 0.0, 0usize);
            let (mut brake, mut brake_w, mut push, mut push_w) = (0.0, 0.0, 0.0, 0.0);
            let mut result = footcontact::contact::ContactResult::default();
            for k in trial.samples_in(s) {
                let Ok(kin) = foot_kinematics(trial, k) else { continue };
                if g.fy[k] > 500.0 {
                    let lowest = model
                        .spheres
                        .iter()
                        .map(|sp| -sphere_plane(sp, kin.segment(sp.segment), &model.floor).penetration)
                        .fold(f64::INFINITY, f64::min);
                    clearance += lowest;
                    fy += g.fy[k];
                    n += 1;
                }
                if g.fx[k].abs() > 50.0 {
                    model.evaluate_into(&kin, &mut result);
                    for r in result.sphere_results().iter().filter(|r| r.normal_force > 0.0) {
                        let (v, w) = (r.contact.slip_velocity.x, r.normal_force);
                        if g.fx[k] < 0.0 {
                            brake += w * v;
                            brake_w += w;
                        } else {
                            push += w * v;
                            push_w += w;
                        }
                    }
                }
            }
            StanceEvidence {
                stance: s.name.to_string(),
                sole_clearance_mm_loaded: 1000.0 * clearance / n as f64,
                mean_vertical_loaded: fy / n as f64,
                braking_slip_cm_s: 100.0 * brake / brake_w,
                propulsion_slip_cm_s: 100.0 * push / push_w,
            }
        })
        .collect();
    let offset = stances[HELD_OUT].sole_clearance_mm_loaded - stances[CALIBRATION].sole_clearance_mm_loaded;
    let mut shifted = model.clone();
    shifted.floor.height += 1e-3 * offset;
    let held_out: Vec<usize> = trial.samples_in(&STANCES[HELD_OUT]).collect();
    let p = crate::direct::evaluate(&shifted, trial, held_out[0]..held_out[held_out.len() - 1] + 1)?;
    let st = walk::stance_stats(trial, &p, STANCES[HELD_OUT].name, "diagnostic", &held_out);
    Ok(Evidence {
        between_stance_offset_mm: offset,
        held_out_vertical_rms_offset_removed: st.vertical.rms_error,
        note: "A friction force opposes the slip, so where the measured kinematics slip backward (< 0) while the plate measures braking (Fx < 0), no velocity-based friction law can give the braking force; the sole clearance under load shows how far the kinematic foot sits differently on the floor in the two stances for similar loads (the model's elastic force follows the penetration).".into(),
        stances,
    })
}

fn run_stats(trial: &Trial, name: &str, label: &str, p: &Prediction) -> RunStats {
    let idx = |i: usize| trial.samples_in(&STANCES[i]).collect::<Vec<_>>();
    RunStats {
        name: name.into(),
        label: label.into(),
        calibration: walk::stance_stats(trial, p, STANCES[CALIBRATION].name, "calibration", &idx(CALIBRATION)),
        held_out: walk::stance_stats(trial, p, STANCES[HELD_OUT].name, "held-out", &idx(HELD_OUT)),
    }
}

pub fn run(opts: &ValidateOptions) -> Result<ValidateSummary, String> {
    let t0 = Instant::now();
    let trial = Trial::load_bundled()?;
    let mut overrides = opts.overrides.clone();
    overrides.stances = Some(vec![STANCES[CALIBRATION].name.to_string()]);
    let config = identify::load_config(&opts.config, &overrides)?;
    let fmu = walk::fmu_or_build(&opts.fmu)?;
    std::fs::create_dir_all(&opts.out).map_err(|e| format!("cannot create {}: {e}", opts.out.display()))?;
    let runner = FmuRunner::open(&fmu, &opts.out.join("fmu"))?;
    let all = 0..trial.len();

    println!("un-identified default: plate height, and floor.height fitted on {} (FMU) ...", STANCES[CALIBRATION].name);
    let plate = runner.run("plate_height", &trial, all.clone(), &[("floor.height", 0.0)])?;
    let floor_fit = walk::fit_floor(&runner, &trial)?;
    let floor = runner.run("fitted_floor", &trial, all.clone(), &[("floor.height", floor_fit.floor_height)])?;

    println!("identifying on {} only (library, {} starts) ...", STANCES[CALIBRATION].name, config.optimiser.starts);
    let id = identify::identify(&trial, &config)?;
    identify::print_identified(&id);
    let (parameter_file, start_values) = identify::write_outputs(&opts.out, &id, &opts.config)?;
    let (fmu_check, identified) = identify::check_through_fmu(&runner, &trial, &id, &parameter_file, all)?;

    let runs = vec![
        run_stats(&trial, "plate_height", "default, plate height", &plate),
        run_stats(&trial, "fitted_floor", &format!("default, floor {:+.2} mm (stance 1)", 1000.0 * floor_fit.floor_height), &floor),
        run_stats(&trial, "identified", "identified on stance 1", &identified),
    ];
    let model = id.parameters.contact_model().map_err(|e| e.to_string())?;
    let evidence = evidence(&trial, &model)?;
    let h = &runs[2].held_out;
    let targets_met = vec![
        (format!("vertical RMS <= {TARGET_VERTICAL_PCT_OF_PEAK} % of peak"), h.vertical_pct_of_peak_vertical <= TARGET_VERTICAL_PCT_OF_PEAK),
        (format!("AP RMS <= {TARGET_AP_PCT_OF_PEAK_TO_PEAK} % of peak-to-peak"), h.ap.pct_of_peak_to_peak <= TARGET_AP_PCT_OF_PEAK_TO_PEAK),
        (format!("COP RMS <= {TARGET_COP_CM} cm"), h.cop.rms_cm <= TARGET_COP_CM),
    ];
    let svg = opts.out.join("validate_grf.svg");
    plot::plot_grf(
        &svg,
        &trial,
        &[
            plot::Run { label: "default, plate height".into(), prediction: &plate },
            plot::Run { label: format!("default, floor {:+.1} mm fitted on stance 1", 1000.0 * floor_fit.floor_height), prediction: &floor },
            plot::Run { label: "identified on stance 1".into(), prediction: &identified },
        ],
        &STANCES,
    )?;
    let summary = ValidateSummary {
        identified: id,
        parameter_file: parameter_file.display().to_string(),
        start_values_file: start_values.display().to_string(),
        fmu_check,
        floor_fit,
        runs,
        opensim_reference: walk::opensim_reference(),
        evidence,
        targets_met,
        plot: svg.display().to_string(),
        wall_time_s: t0.elapsed().as_secs_f64(),
    };
    let path = opts.out.join("validate_summary.json");
    let json = serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())?;
    std::fs::write(&path, json + "\n").map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    print_summary(&summary);
    println!("wrote {}, {}, {}, {}", summary.parameter_file, summary.start_values_file, svg.display(), path.display());
    Ok(summary)
}

pub fn print_summary(s: &ValidateSummary) {
    println!();
    println!("Validation: identified on stance 1, reported on stance 2 (held out), all runs through the FMU.");
    println!("%pk = % of the measured peak vertical force; %p2p = % of the component's measured peak-to-peak.");
    println!(
        "{:<34} {:<10} {:>16} {:>16} {:>16} {:>8} {:>15}",
        "run", "stance", "vertical N %pk", "AP N %p2p", "ML N %p2p", "COP cm", "peak Fy pred/meas"
    );
    for r in &s.runs {
        for st in [&r.calibration, &r.held_out] {
            println!(
                "{:<34} {:<10} {:>8.1} {:>6.1}% {:>8.1} {:>6.1}% {:>8.1} {:>6.1}% {:>8.2} {:>7.0} / {:<6.0}",
                r.label,
                st.stance,
                st.vertical.rms_error,
                st.vertical_pct_of_peak_vertical,
                st.ap.rms_error,
                st.ap.pct_of_peak_to_peak,
                st.ml.rms_error,
                st.ml.pct_of_peak_to_peak,
                st.cop.rms_cm,
                st.peak_vertical_predicted,
                st.peak_vertical_measured
            );
        }
    }
    let r = &s.opensim_reference;
    println!(
        "{:<34} {:<10} {:>8.0} (plate height, peak {:.0} N); {:.0} N = {:.1} % with floor {:+.1} mm (AP {:.0} N, ML {:.0} N)",
        "OpenSim SmoothSphereHalfSpaceForce",
        "both",
        r.plate_height_vertical_rms,
        r.plate_height_peak_vertical,
        r.fitted_floor_vertical_rms,
        r.fitted_floor_vertical_pct_of_peak,
        1000.0 * r.fitted_floor_offset,
        r.fitted_floor_ap_rms,
        r.fitted_floor_ml_rms
    );
    println!();
    for (target, met) in &s.targets_met {
        println!("target on stance 2: {target}: {}", if *met { "met" } else { "NOT met" });
    }
    println!("Evidence (identified model on the measured kinematics):");
    for e in &s.evidence.stances {
        println!(
            "  {}: lowest sphere point {:+.1} mm from the floor at mean Fy {:.0} N (Fy > 500 N); AP slip while braking {:+.1} cm/s, while propelling {:+.1} cm/s",
            e.stance, e.sole_clearance_mm_loaded, e.mean_vertical_loaded, e.braking_slip_cm_s, e.propulsion_slip_cm_s
        );
    }
    println!(
        "  stance 2 sits {:+.1} mm from stance 1; with the floor moved by that (diagnostic, uses stance 2) the identified model's stance-2 vertical RMS would be {:.1} N",
        s.evidence.between_stance_offset_mm, s.evidence.held_out_vertical_rms_offset_removed
    );
    println!(
        "FMU (parameters.file) vs library: max |difference| {:.3e}; identification {:.1} s; validation {:.1} s in all",
        s.fmu_check.fmu_vs_library_max_abs_diff, s.identified.optimum.wall_time_s, s.wall_time_s
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The test command's check of the protocol: a short identification (2 starts, 120
    /// generations, the config's fixed seed) on stance 1 must beat the un-identified default by a wide margin
    /// on the held-out stance 2, through the real FMU and its parameter file.
    #[test]
    fn identification_beats_the_default_on_the_held_out_stance() {
        let fmu = crate::walk::built_contact_fmu();
        let out = std::env::temp_dir().join(format!("footcontact_cli_validate_{}", std::process::id()));
        let overrides = Overrides { stances: None, starts: Some(2), generations: Some(120), seed: None };
        let s = run(&ValidateOptions { config: identify::default_config_path(), overrides, out: out.clone(), fmu: Some(fmu) }).unwrap();
        let (default, identified) = (&s.runs[0].held_out, &s.runs[2].held_out);
        assert_eq!(identified.role, "held-out");
        assert_eq!(s.identified.stances, vec![STANCES[CALIBRATION]]);
        assert!(identified.vertical.rms_error < 0.6 * default.vertical.rms_error, "{} vs {}", identified.vertical.rms_error, default.vertical.rms_error);
        assert!(identified.ap.rms_error < 0.6 * default.ap.rms_error, "{} vs {}", identified.ap.rms_error, default.ap.rms_error);
        assert!(identified.ml.rms_error < 0.3 * default.ml.rms_error, "{} vs {}", identified.ml.rms_error, default.ml.rms_error);
        assert!(identified.cop.rms_cm < 0.8 * default.cop.rms_cm, "{} vs {}", identified.cop.rms_cm, default.cop.rms_cm);
        // On the stance it was fitted on, it beats the floor-only fit too.
        assert!(s.runs[2].calibration.vertical.rms_error < s.runs[1].calibration.vertical.rms_error);
        // The FMU reads the written file and gives the library's numbers.
        assert_eq!(s.fmu_check.fmu_vs_library_max_abs_diff, 0.0);
        assert!(s.fmu_check.file_model_is_identified_model);
        // The objective the optimiser saw is the error the FMU run reports on stance 1.
        let cal = &s.runs[2].calibration;
        assert!((cal.vertical.rms_error - s.identified.errors.vertical).abs() < 1e-6 * cal.vertical.rms_error);
        assert!((cal.cop.rms_cm - 100.0 * s.identified.errors.cop).abs() < 1e-6 * cal.cop.rms_cm);
        for f in [identify::PARAMETER_FILE, identify::START_VALUES_FILE, "validate_grf.svg", "validate_summary.json"] {
            assert!(out.join(f).is_file(), "{f}");
        }
        std::fs::remove_dir_all(&out).unwrap();
    }
}
