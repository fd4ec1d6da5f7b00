//! `footcontact walk`: the bundled walking trial through the FMU, as a co-simulation master
//! would run it: plate height (default parameters) and a floor height fitted on stance 1 only,
//! judged on both stances.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use fmi2_host::{self as host, Fmi2Status, FmuLibrary, Instance};
use model_description::Fmu;
use serde::Serialize;

use crate::outputs::{self, csv_writer, num, real_outputs, write_row, Prediction, REAL_OUTPUT_COUNT};
use crate::plot;
use crate::stats::{self, ComponentStats, CopStats, Minimum};
use crate::trial::{input_names, Stance, Trial, CALIBRATION, HELD_OUT, STANCES, STEP};

/// Search bracket of the floor height (m).
pub const FLOOR_BRACKET: (f64, f64) = (-0.03, 0.01);
/// Grid points over the bracket before the golden-section refinement (2 mm spacing).
pub const FLOOR_GRID: usize = 21;
/// Final bracket width of the golden-section search (m).
pub const FLOOR_TOLERANCE: f64 = 1e-5;

pub struct WalkOptions {
    pub out: PathBuf,
    pub fmu: Option<PathBuf>,
}

fn vr(name: &str) -> Result<u32, String> {
    model_description::value_reference(name).ok_or_else(|| format!("{name} is not a variable of the FMU"))
}

/// The `guid` attribute of an extracted FMU's modelDescription.xml.
pub fn xml_guid(dir: &Path) -> Result<String, String> {
    let path = dir.join("modelDescription.xml");
    let xml = std::fs::read_to_string(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    model_description::xml::guid_of(&xml).map_err(|e| format!("{}: {e}", path.display()))
}

/// OK, or fmi2Warning (which lets the master go on; the warning is printed); anything else
/// is an error carrying the instance's log.
fn check(inst: &Instance, call: &str, s: Fmi2Status) -> Result<(), String> {
    match s {
        Fmi2Status::OK => Ok(()),
        Fmi2Status::WARNING => {
            eprintln!("warning: {call} returned fmi2Warning\n{}", inst.log_text());
            inst.clear_logs();
            Ok(())
        }
        _ => Err(format!("{call} returned {s:?}\n{}", inst.log_text())),
    }
}

/// A loaded FMU plus the value references the walk uses.
pub struct FmuRunner {
    pub lib: Arc<FmuLibrary>,
    pub dir: PathBuf,
    pub guid: String,
    pub resource_uri: String,
    input_vrs: Vec<u32>,
    real_vrs: Vec<u32>,
    cop_valid_vr: u32,
    contacts_vr: u32,
}

impl FmuRunner {
    /// Unpacks `fmu` (FootContact.fmu) into `unpack_dir` and loads its library. The FMU's GUID
    /// must be FootContact's of this build's variable table (the value references come from it).
    pub fn open(fmu: &Path, unpack_dir: &Path) -> Result<FmuRunner, String> {
        let dir = host::unpack_fmu(fmu, unpack_dir)?;
        let guid = xml_guid(&dir)?;
        let table_guid = model_description::guid(Fmu::Contact);
        if guid != table_guid {
            return Err(format!(
                "{} has GUID {guid}, but this CLI was built against the variable table whose FootContact.fmu has GUID {table_guid}: rebuild the FMU",
                fmu.display()
            ));
        }
        let lib = Arc::new(FmuLibrary::load_unpacked(&dir, Fmu::Contact.model_identifier())?);
        let resource_uri = host::resource_uri(&dir);
        Ok(FmuRunner {
            lib,
            dir,
            guid,
            resource_uri,
            input_vrs: input_names().iter().map(|n| vr(n)).collect::<Result<_, _>>()?,
            real_vrs: real_outputs().iter().map(|(n, _)| vr(n)).collect::<Result<_, _>>()?,
            cop_valid_vr: vr(outputs::COP_VALID)?,
            contacts_vr: vr(outputs::CONTACTS)?,
        })
    }

    /// One co-simulation over `samples` (consecutive trial samples): instantiate, set up the
    /// experiment from the first to the last sample time, set `parameters`, initialise, then per
    /// sample set the 26 inputs, read the outputs and step to the next sample.
    pub fn run(
        &self,
        instance_name: &str,
        trial: &Trial,
        samples: Range<usize>,
        parameters: &[(&str, f64)],
    ) -> Result<Prediction, String> {
        self.run_configured(instance_name, trial, samples, &|inst: &Instance| {
            for &(name, value) in parameters {
                check(inst, &format!("fmi2SetReal({name} = {value})"), inst.set_real(&[vr(name)?], &[value]))?;
            }
            Ok(())
        })
    }

    /// [`FmuRunner::run`] with `parameters.file = file` (and no other parameter set).
    pub fn run_with_parameter_file(&self, instance_name: &str, trial: &Trial, samples: Range<usize>, file: &Path) -> Result<Prediction, String> {
        // Absolute: the FMU resolves a relative parameters.file against its resources.
        let file = std::path::absolute(file).map_err(|e| format!("{}: {e}", file.display()))?;
        let name = file.display().to_string();
        self.run_configured(instance_name, trial, samples, &|inst: &Instance| {
            check(inst, &format!("fmi2SetString(parameters.file = {name})"), inst.set_string(&[vr("parameters.file")?], &[&name]))
        })
    }

    /// The co-simulation of [`FmuRunner::run`], with the parameters set by `configure`.
    fn run_configured(
        &self,
        instance_name: &str,
        trial: &Trial,
        samples: Range<usize>,
        configure: &dyn Fn(&Instance) -> Result<(), String>,
    ) -> Result<Prediction, String> {
        if samples.is_empty() || samples.end > trial.len() {
            return Err(format!("bad sample range {samples:?} for a trial of {} samples", trial.len()));
        }
        let inst = Instance::instantiate(&self.lib, instance_name, &self.guid, Some(&self.resource_uri), false, false)?;
        let start = trial.sample_time(samples.start);
        let stop = trial.sample_time(samples.end - 1);
        check(&inst, "fmi2SetupExperiment", inst.setup_experiment(None, start, Some(stop)))?;
        configure(&inst)?;
        check(&inst, "fmi2EnterInitializationMode", inst.enter_initialization_mode())?;
        check(&inst, "fmi2SetReal(inputs)", inst.set_real(&self.input_vrs, &trial.inputs(samples.start)))?;
        check(&inst, "fmi2ExitInitializationMode", inst.exit_initialization_mode())?;

        let mut p = Prediction::new(samples.start, samples.len());
        let mut reals = [0.0; REAL_OUTPUT_COUNT];
        for k in samples.clone() {
            let t = trial.sample_time(k);
            let at = |call: &str| format!("{call} at t = {t}");
            check(&inst, &at("fmi2SetReal(inputs)"), inst.set_real(&self.input_vrs, &trial.inputs(k)))?;
            let (s, values) = inst.get_real(&self.real_vrs);
            check(&inst, &at("fmi2GetReal(outputs)"), s)?;
            reals.copy_from_slice(&values);
            let (s, valid) = inst.get_boolean(&[self.cop_valid_vr]);
            check(&inst, &at("fmi2GetBoolean(grf.cop_valid)"), s)?;
            let (s, contacts) = inst.get_integer(&[self.contacts_vr]);
            check(&inst, &at("fmi2GetInteger(contacts)"), s)?;
            p.push(t, reals, valid[0], contacts[0]);
            if k + 1 < samples.end {
                check(&inst, &at("fmi2DoStep"), inst.do_step(t, STEP, true))?;
            }
        }
        check(&inst, "fmi2Terminate", inst.terminate())?;
        Ok(p)
    }
}

/// Errors of one run over one stance (or over both).
#[derive(Debug, Clone, Serialize)]
pub struct StanceStats {
    pub stance: String,
    /// "calibration", "held-out", or "both".
    pub role: String,
    pub start: f64,
    pub end: f64,
    pub samples: usize,
    /// Measured peak of the resultant |F| (N): the reference of the "% of peak" figures.
    pub measured_peak_force: f64,
    pub vertical: ComponentStats,
    pub ap: ComponentStats,
    pub ml: ComponentStats,
    pub cop: CopStats,
    pub peak_vertical_predicted: f64,
    pub peak_vertical_measured: f64,
    /// Vertical RMS in % of the measured peak vertical force (the data README's normalisation).
    pub vertical_pct_of_peak_vertical: f64,
}

pub fn stance_stats(trial: &Trial, p: &Prediction, name: &str, role: &str, idx: &[usize]) -> StanceStats {
    let n = trial.len();
    let g = &trial.grf;
    let resultant: Vec<f64> = (0..n).map(|k| (g.fx[k].powi(2) + g.fy[k].powi(2) + g.fz[k].powi(2)).sqrt()).collect();
    let measured_peak_force = stats::peak_abs(&resultant, idx.iter().copied());
    let fx = p.full_column("grf.force.x", n);
    let fy = p.full_column("grf.force.y", n);
    let fz = p.full_column("grf.force.z", n);
    let copx = p.full_column("grf.cop.x", n);
    let copz = p.full_column("grf.cop.z", n);
    let valid = p.full_cop_valid(n);
    let vertical = ComponentStats::new(&fy, &g.fy, idx, measured_peak_force);
    let peak_vertical_measured = stats::peak(&g.fy, idx.iter().copied());
    StanceStats {
        stance: name.to_string(),
        role: role.to_string(),
        start: idx.first().map_or(f64::NAN, |&k| trial.time[k]),
        end: idx.last().map_or(f64::NAN, |&k| trial.time[k]),
        samples: idx.len(),
        measured_peak_force,
        vertical,
        ap: ComponentStats::new(&fx, &g.fx, idx, measured_peak_force),
        ml: ComponentStats::new(&fz, &g.fz, idx, measured_peak_force),
        cop: CopStats::new(&copx, &copz, &valid, &g.copx, &g.copz, idx),
        peak_vertical_predicted: stats::peak(&fy, idx.iter().copied()),
        peak_vertical_measured,
        vertical_pct_of_peak_vertical: stats::percent(vertical.rms_error, peak_vertical_measured),
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub name: String,
    pub label: String,
    pub floor_height: f64,
    pub csv: String,
    pub wall_time_s: f64,
    /// Stance 1, stance 2, and both stances together.
    pub stances: Vec<StanceStats>,
}

#[derive(Debug, Clone, Serialize)]
pub struct FloorFit {
    pub calibration_stance: String,
    pub held_out_stance: String,
    pub objective: String,
    pub bracket: [f64; 2],
    pub grid_points: usize,
    pub tolerance: f64,
    pub floor_height: f64,
    pub objective_value: f64,
    pub fmu_runs: usize,
    pub grid: Vec<[f64; 2]>,
    pub at_bracket_edge: bool,
    pub wall_time_s: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Reference {
    pub source: String,
    pub note: String,
    pub plate_height_vertical_rms: f64,
    pub plate_height_peak_vertical: f64,
    pub fitted_floor_offset: f64,
    pub fitted_floor_vertical_rms: f64,
    pub fitted_floor_vertical_pct_of_peak: f64,
    pub fitted_floor_peak_vertical: f64,
    pub fitted_floor_ap_rms: f64,
    pub fitted_floor_ml_rms: f64,
}

pub fn opensim_reference() -> Reference {
    Reference {
        source: "OpenSim SmoothSphereHalfSpaceForce, Moco example3DWalking spheres and parameters (data/walking-overground/README.md)".into(),
        note: "RMS over the stances; the README does not split calibration and evaluation".into(),
        plate_height_vertical_rms: 804.0,
        plate_height_peak_vertical: 2204.0,
        fitted_floor_offset: -0.0094,
        fitted_floor_vertical_rms: 222.0,
        fitted_floor_vertical_pct_of_peak: 23.5,
        fitted_floor_peak_vertical: 1107.0,
        fitted_floor_ap_rms: 105.0,
        fitted_floor_ml_rms: 100.0,
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub fmu: String,
    pub unpacked: String,
    pub guid: String,
    pub fmi_version: String,
    pub start_time: f64,
    pub stop_time: f64,
    pub step: f64,
    pub samples: usize,
    pub stances: Vec<Stance>,
    pub floor_fit: FloorFit,
    pub runs: Vec<RunSummary>,
    /// Largest |FMU output − library output| over run A (the direct, FFI-free evaluation).
    pub fmu_vs_library_max_abs_diff: f64,
    pub opensim_reference: Reference,
    pub plot: String,
}

/// Stance 1, stance 2 and both, with their roles.
fn stance_sets(trial: &Trial) -> Vec<(String, String, Vec<usize>)> {
    let mut sets = Vec::new();
    let mut both = Vec::new();
    for (i, s) in STANCES.iter().enumerate() {
        let idx: Vec<usize> = trial.samples_in(s).collect();
        both.extend(&idx);
        let role = if i == CALIBRATION {
            "calibration"
        } else if i == HELD_OUT {
            "held-out"
        } else {
            "other"
        };
        sets.push((s.name.to_string(), role.to_string(), idx));
    }
    sets.push(("stances 1+2".to_string(), "both".to_string(), both));
    sets
}

/// Fits `floor.height` on the calibration stance only: minimises the vertical-force RMS over
/// stance 1 (each evaluation a full FMU run over stance 1, new instance each time) by a grid
/// over the bracket and a golden-section refinement.
pub fn fit_floor(runner: &FmuRunner, trial: &Trial) -> Result<FloorFit, String> {
    let stance = &STANCES[CALIBRATION];
    let samples = trial.samples_in(stance);
    let idx: Vec<usize> = samples.clone().collect();
    let t0 = Instant::now();
    let mut runs = 0usize;
    let objective = |h: f64| -> Result<f64, String> {
        runs += 1;
        let p = runner.run(&format!("fit_{runs}"), trial, samples.clone(), &[("floor.height", h)])?;
        let fy = p.full_column("grf.force.y", trial.len());
        Ok(stats::rms_error(&fy, &trial.grf.fy, idx.iter().copied()))
    };
    let (a, b) = FLOOR_BRACKET;
    let (m, grid): (Minimum, _) = stats::scan_then_golden(objective, a, b, FLOOR_GRID, FLOOR_TOLERANCE)?;
    let grid_step = (b - a) / (FLOOR_GRID - 1) as f64;
    Ok(FloorFit {
        calibration_stance: stance.name.to_string(),
        held_out_stance: STANCES[HELD_OUT].name.to_string(),
        objective: format!("RMS of predicted - measured Fy over {} ({}..{} s)", stance.name, stance.start, stance.end),
        bracket: [a, b],
        grid_points: FLOOR_GRID,
        tolerance: FLOOR_TOLERANCE,
        floor_height: m.x,
        objective_value: m.value,
        fmu_runs: m.evaluations,
        grid: grid.into_iter().map(|(x, f)| [x, f]).collect(),
        at_bracket_edge: m.x < a + grid_step || m.x > b - grid_step,
        wall_time_s: t0.elapsed().as_secs_f64(),
    })
}

fn write_walk_csv(path: &Path, trial: &Trial, p: &Prediction) -> Result<(), String> {
    let mut w = csv_writer(path)?;
    let header = [
        "time",
        "measured_Fx",
        "measured_Fy",
        "measured_Fz",
        "measured_COPx",
        "measured_COPz",
        "measured_Mfree",
        "predicted_Fx",
        "predicted_Fy",
        "predicted_Fz",
        "predicted_COPx",
        "predicted_COPz",
        "predicted_cop_valid",
        "predicted_free_moment",
        "contacts",
    ];
    write_row(&mut w, path, header.iter().map(|s| s.to_string()))?;
    let (fx, fy, fz) = (p.column("grf.force.x"), p.column("grf.force.y"), p.column("grf.force.z"));
    let (cx, cz, mf) = (p.column("grf.cop.x"), p.column("grf.cop.z"), p.column("grf.free_moment"));
    let g = &trial.grf;
    for j in 0..p.len() {
        let k = p.first + j;
        let row = vec![
            num(p.time[j]),
            num(g.fx[k]),
            num(g.fy[k]),
            num(g.fz[k]),
            num(g.copx[k]),
            num(g.copz[k]),
            num(g.mfree[k]),
            num(fx[j]),
            num(fy[j]),
            num(fz[j]),
            num(cx[j]),
            num(cz[j]),
            u8::from(p.cop_valid[j]).to_string(),
            num(mf[j]),
            p.contacts[j].to_string(),
        ];
        write_row(&mut w, path, row)?;
    }
    w.flush().map_err(|e| format!("cannot write {}: {e}", path.display()))
}

pub fn max_abs_diff(a: &Prediction, b: &Prediction) -> f64 {
    let mut m: f64 = 0.0;
    for (ra, rb) in a.reals.iter().zip(&b.reals) {
        for (x, y) in ra.iter().zip(rb) {
            let d = (x - y).abs();
            m = if d.is_nan() { f64::INFINITY } else { m.max(d) };
        }
    }
    for (x, y) in a.cop_valid.iter().zip(&b.cop_valid) {
        if x != y {
            m = f64::INFINITY;
        }
    }
    for (x, y) in a.contacts.iter().zip(&b.contacts) {
        if x != y {
            m = f64::INFINITY;
        }
    }
    m
}

/// The FMU to use: the one given, or FootContact.fmu as `fmu_build` builds it.
pub fn fmu_or_build(fmu: &Option<PathBuf>) -> Result<PathBuf, String> {
    match fmu {
        Some(p) => Ok(p.clone()),
        None => {
            println!("building the FMUs (fmu_build::build_fmu) ...");
            let root = crate::workspace_root();
            fmu_build::build_fmu(&root)?;
            Ok(fmu_build::fmu_path(&root, Fmu::Contact))
        }
    }
}

/// FootContact.fmu under the target directory, built by `fmu_build` if it is not there yet.
#[cfg(test)]
pub fn built_contact_fmu() -> PathBuf {
    let fmu = fmu_build::fmu_path(&crate::workspace_root(), Fmu::Contact);
    if fmu.is_file() {
        fmu
    } else {
        fmu_or_build(&None).expect("building the FMU")
    }
}

pub fn run(opts: &WalkOptions) -> Result<Summary, String> {
    let trial = Trial::load_bundled()?;
    let fmu = fmu_or_build(&opts.fmu)?;
    std::fs::create_dir_all(&opts.out).map_err(|e| format!("cannot create {}: {e}", opts.out.display()))?;
    let runner = FmuRunner::open(&fmu, &opts.out.join("fmu"))?;
    let fmi_version = runner.lib.version();
    println!("FMU {} (GUID {}, fmi2GetVersion {fmi_version}), unpacked to {}", fmu.display(), runner.guid, runner.dir.display());

    let all = 0..trial.len();

    // Run A: plate height (default parameters; floor.height set to its default 0 explicitly).
    let t0 = Instant::now();
    let plate = runner.run("walk_plate_height", &trial, all.clone(), &[("floor.height", 0.0)])?;
    let plate_time = t0.elapsed().as_secs_f64();

    // The same trial through the library directly: the FMU must add nothing.
    let library = crate::direct::evaluate(&crate::direct::default_model(Some(0.0))?, &trial, all.clone())?;
    let fmu_vs_library = max_abs_diff(&plate, &library);

    // Run B: floor height fitted on stance 1 only.
    println!(
        "fitting floor.height on {} only ({}..{} s), bracket [{}, {}] m ...",
        STANCES[CALIBRATION].name, STANCES[CALIBRATION].start, STANCES[CALIBRATION].end, FLOOR_BRACKET.0, FLOOR_BRACKET.1
    );
    let fit = fit_floor(&runner, &trial)?;
    let t0 = Instant::now();
    let fitted = runner.run("walk_fitted_floor", &trial, all, &[("floor.height", fit.floor_height)])?;
    let fitted_time = t0.elapsed().as_secs_f64();

    let sets = stance_sets(&trial);
    let summarise = |name: &str, label: &str, h: f64, p: &Prediction, csv: &Path, wall: f64| RunSummary {
        name: name.into(),
        label: label.into(),
        floor_height: h,
        csv: csv.display().to_string(),
        wall_time_s: wall,
        stances: sets.iter().map(|(n, role, idx)| stance_stats(&trial, p, n, role, idx)).collect(),
    };
    let plate_csv = opts.out.join("walk_plate_height.csv");
    let fitted_csv = opts.out.join("walk_fitted_floor.csv");
    write_walk_csv(&plate_csv, &trial, &plate)?;
    write_walk_csv(&fitted_csv, &trial, &fitted)?;
    let runs = vec![
        summarise("plate_height", "plate height", 0.0, &plate, &plate_csv, plate_time),
        summarise("fitted_floor", "fitted floor", fit.floor_height, &fitted, &fitted_csv, fitted_time),
    ];

    // The fit's objective must be reproduced by the full run (the contact model is stateless
    // in time; a difference would mean the result depends on where the run started).
    let reproduced = runs[1].stances[CALIBRATION].vertical.rms_error;
    if (reproduced - fit.objective_value).abs() > 1e-9 * fit.objective_value.abs().max(1.0) {
        eprintln!(
            "warning: the full fitted run gives {reproduced} N on {}, the fit's stance-only run {} N",
            STANCES[CALIBRATION].name, fit.objective_value
        );
    }

    let svg = opts.out.join("grf.svg");
    plot::plot_grf(
        &svg,
        &trial,
        &[
            plot::Run { label: "plate height (floor 0 mm)".into(), prediction: &plate },
            plot::Run { label: format!("fitted floor ({:+.1} mm, fitted on stance 1)", 1000.0 * fit.floor_height), prediction: &fitted },
        ],
        &STANCES,
    )?;

    let summary = Summary {
        fmu: fmu.display().to_string(),
        unpacked: runner.dir.display().to_string(),
        guid: runner.guid.clone(),
        fmi_version,
        start_time: trial.start_time(),
        stop_time: trial.end_time(),
        step: STEP,
        samples: trial.len(),
        stances: STANCES.to_vec(),
        floor_fit: fit,
        runs,
        fmu_vs_library_max_abs_diff: fmu_vs_library,
        opensim_reference: opensim_reference(),
        plot: svg.display().to_string(),
    };
    let json_path = opts.out.join("summary.json");
    let json = serde_json::to_string_pretty(&summary).map_err(|e| format!("cannot serialise the summary: {e}"))?;
    std::fs::write(&json_path, json + "\n").map_err(|e| format!("cannot write {}: {e}", json_path.display()))?;
    print_summary(&summary);
    println!("wrote {}, {}, {}, {}", plate_csv.display(), fitted_csv.display(), svg.display(), json_path.display());
    Ok(summary)
}

pub fn print_summary(s: &Summary) {
    let f = &s.floor_fit;
    println!();
    println!(
        "Bundled walking trial {:.2}-{:.2} s, {} samples, communication step {} ms, through the FMU.",
        s.start_time,
        s.stop_time,
        s.samples,
        s.step * 1000.0
    );
    println!(
        "floor.height fitted on {} (calibration) by the vertical-force RMS: {:+.2} mm ({} FMU runs over {}, {:.1} s){}; {} is held out.",
        f.calibration_stance,
        1000.0 * f.floor_height,
        f.fmu_runs,
        f.calibration_stance,
        f.wall_time_s,
        if f.at_bracket_edge { " [AT THE BRACKET EDGE]" } else { "" },
        f.held_out_stance
    );
    println!("FMU vs library (no FFI), run A: max |difference| = {:.3e}", s.fmu_vs_library_max_abs_diff);
    println!("%pk = % of the measured peak |F| over the stance; %p2p = % of the component's measured peak-to-peak.");
    println!();
    println!(
        "{:<13} {:<24} {:>15} {:>21} {:>21} {:>8} {:>16}",
        "run", "stance", "vertical RMS", "AP RMS", "ML RMS", "COP RMS", "peak Fy"
    );
    println!(
        "{:<13} {:<24} {:>15} {:>21} {:>21} {:>8} {:>16}",
        "", "", "N    %pk", "N   %pk  %p2p", "N   %pk  %p2p", "cm", "pred / meas N"
    );
    for r in &s.runs {
        for st in &r.stances {
            let stance = format!("{} ({})", st.stance, st.role);
            println!(
                "{:<13} {:<24} {:>7.1} {:>6.1}% {:>7.1} {:>5.1}% {:>5.1}% {:>7.1} {:>5.1}% {:>5.1}% {:>8.2} {:>7.0} / {:<6.0}",
                r.label,
                stance,
                st.vertical.rms_error,
                st.vertical.pct_of_peak_force,
                st.ap.rms_error,
                st.ap.pct_of_peak_force,
                st.ap.pct_of_peak_to_peak,
                st.ml.rms_error,
                st.ml.pct_of_peak_force,
                st.ml.pct_of_peak_to_peak,
                st.cop.rms_cm,
                st.peak_vertical_predicted,
                st.peak_vertical_measured
            );
        }
    }
    let r = &s.opensim_reference;
    println!();
    println!("Reference: {} ({}):", r.source, r.note);
    println!(
        "  plate height:  vertical RMS {:.0} N, peak {:.0} N",
        r.plate_height_vertical_rms, r.plate_height_peak_vertical
    );
    println!(
        "  fitted floor {:+.1} mm: vertical RMS {:.0} N = {:.1} % of peak, AP RMS {:.0} N, ML RMS {:.0} N, peak {:.0} N",
        1000.0 * r.fitted_floor_offset,
        r.fitted_floor_vertical_rms,
        r.fitted_floor_vertical_pct_of_peak,
        r.fitted_floor_ap_rms,
        r.fitted_floor_ml_rms,
        r.fitted_floor_peak_vertical
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stance_stats_of_a_perfect_prediction_are_zero() {
        let trial = Trial::load_bundled().unwrap();
        let mut p = Prediction::new(0, trial.len());
        for k in 0..trial.len() {
            let mut r = [0.0; REAL_OUTPUT_COUNT];
            r[outputs::real_index("grf.force.x")] = trial.grf.fx[k];
            r[outputs::real_index("grf.force.y")] = trial.grf.fy[k];
            r[outputs::real_index("grf.force.z")] = trial.grf.fz[k];
            let valid = !trial.grf.copx[k].is_nan();
            r[outputs::real_index("grf.cop.x")] = if valid { trial.grf.copx[k] } else { 0.0 };
            r[outputs::real_index("grf.cop.z")] = if valid { trial.grf.copz[k] } else { 0.0 };
            p.push(trial.time[k], r, valid, 0);
        }
        let sets = stance_sets(&trial);
        assert_eq!(sets.len(), 3);
        assert_eq!(sets[0].1, "calibration");
        assert_eq!(sets[1].1, "held-out");
        assert_eq!(sets[2].2.len(), sets[0].2.len() + sets[1].2.len());
        for (name, role, idx) in &sets {
            let s = stance_stats(&trial, &p, name, role, idx);
            assert_eq!(s.vertical.rms_error, 0.0);
            assert_eq!(s.ap.rms_error, 0.0);
            assert_eq!(s.cop.rms_cm, 0.0);
            assert!(s.cop.samples > 1000, "{}", s.cop.samples);
            assert_eq!(s.peak_vertical_predicted, s.peak_vertical_measured);
            assert!(s.measured_peak_force >= s.peak_vertical_measured);
        }
        // The global peak is the README's 942 N.
        let s = stance_stats(&trial, &p, "both", "both", &sets[2].2);
        assert!((s.peak_vertical_measured - 942.0).abs() < 1.0);
    }

    /// The whole job through the real FMU (built by fmu_build if it is not there yet).
    #[test]
    fn walk_runs_end_to_end_through_the_fmu() {
        let fmu = built_contact_fmu();
        let out = std::env::temp_dir().join(format!("footcontact_cli_walk_{}", std::process::id()));
        let s = run(&WalkOptions { out: out.clone(), fmu: Some(fmu) }).unwrap();
        for f in ["walk_plate_height.csv", "walk_fitted_floor.csv", "grf.svg", "summary.json"] {
            assert!(out.join(f).is_file(), "{f}");
        }
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        assert_eq!(json["floor_fit"]["calibration_stance"], "stance 1");
        assert_eq!(json["runs"][1]["stances"][1]["role"], "held-out");

        // The FMU adds nothing to the library.
        assert!(s.fmu_vs_library_max_abs_diff <= 1e-6, "{}", s.fmu_vs_library_max_abs_diff);
        // The fit lies inside the bracket, and the full run reproduces its objective.
        let fit = &s.floor_fit;
        assert!(!fit.at_bracket_edge, "{fit:?}");
        let (plate, fitted) = (&s.runs[0], &s.runs[1]);
        assert_eq!(plate.floor_height, 0.0);
        assert_eq!(fitted.floor_height, fit.floor_height);
        let cal = &fitted.stances[CALIBRATION];
        assert!((cal.vertical.rms_error - fit.objective_value).abs() <= 1e-9 * fit.objective_value);
        // The fitted floor is no worse than the plate height on the stance it was fitted on, and
        // no grid point beats it.
        assert!(cal.vertical.rms_error <= plate.stances[CALIBRATION].vertical.rms_error);
        assert!(fit.grid.iter().all(|g| g[1] >= fit.objective_value));
        for r in &s.runs {
            for st in &r.stances {
                assert!(st.vertical.rms_error.is_finite() && st.ap.rms_error.is_finite() && st.ml.rms_error.is_finite());
                assert!(st.cop.samples > 0 && st.cop.rms_cm.is_finite(), "{}: {:?}", st.stance, st.cop);
            }
        }
        // The CSV holds every sample, measured next to predicted.
        let rows = csv::Reader::from_path(out.join("walk_fitted_floor.csv")).unwrap().records().count();
        assert_eq!(rows, 4101);
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn xml_guid_reads_the_attribute() {
        let d = std::env::temp_dir().join(format!("footcontact_cli_guid_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(
            d.join("modelDescription.xml"),
            "<?xml version=\"1.0\"?>\n<fmiModelDescription fmiVersion=\"2.0\" modelName=\"X\" guid=\"{abc}\" />",
        )
        .unwrap();
        assert_eq!(xml_guid(&d).unwrap(), "{abc}");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
