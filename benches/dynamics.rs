//! Speed of the forward-dynamics mode's library: one simulated stance (stance 1 of the bundled
//! trial, 0.267–1.0235 s = 0.7565 s) of the foot-model paper's model driven by the trial's
//! shank, in both formulations, at the accuracy of the convergence check. Prints, per
//! configuration, wall time (median of 21 runs), real-time factor, internal steps and the
//! convergence figure: the RMS change of the vertical GRF over the stance when the internal
//! step is halved, in % of its peak (the check asks < 0.5 %). Then the same stance through the
//! FootDynamics fmi2 functions (set the 15 driving inputs, fmi2DoStep, get 12
//! outputs per communication step). `cargo bench --bench dynamics`.
use std::hint::black_box;
use std::time::Instant;

use criterion::{criterion_group, Criterion};
use footcontact::dynamics::presets::{paper_model, FootType};
use footcontact::dynamics::{FootDynamics, FootModel, Formulation, IntegratorSettings, Statistics};
use footcontact::fmi2::{self, types::*};

#[path = "common/shank_trial.rs"]
mod shank_trial;
use shank_trial::{drive_inputs, trial, Trial, FIRST, FLOOR};

/// The first stance's last sample.
const LAST: usize = 1647;

/// How the stance is stepped: the integrator settings and the communication points (every
/// `stride`-th trial sample, 0.5 ms apart, and the stance's end).
#[derive(Clone, Copy)]
struct Configuration {
    name: &'static str,
    formulation: Formulation,
    settings: IntegratorSettings,
    stride: usize,
}

impl Configuration {
    fn fixed(name: &'static str, h: f64) -> Self {
        let stride = (h / 5e-4).round() as usize;
        Configuration { name, formulation: Formulation::Minimal, settings: IntegratorSettings { max_step: h, tolerance: f64::INFINITY, ..Default::default() }, stride }
    }

    fn model(&self) -> FootModel {
        let mut model = paper_model(FootType::Normal, FLOOR).expect("paper model");
        model.parameters.integrator = self.settings;
        model.parameters.formulation = self.formulation;
        FootModel::new(model.parameters, model.contact).expect("model")
    }

    /// The same with the internal step halved (fixed steps: half of it; adaptive: a fixed
    /// step of half the largest).
    fn halved(&self) -> Self {
        Configuration { settings: IntegratorSettings { max_step: 0.5 * self.settings.max_step, tolerance: f64::INFINITY, ..self.settings }, ..*self }
    }
}

fn communication_points(stride: usize) -> Vec<usize> {
    let mut points: Vec<usize> = (FIRST..=LAST).step_by(stride).collect();
    if *points.last().expect("one") != LAST {
        points.push(LAST);
    }
    points
}

/// At the communication points: vertical GRF and the toes' part of it; the integrator's counts.
fn stance(model: &FootModel, trial: &Trial, stride: usize) -> (Vec<[f64; 2]>, Statistics) {
    let points = communication_points(stride);
    let mut foot = FootDynamics::new(model.clone(), trial.time[FIRST], &trial.trajectory, trial.mtp.0, trial.mtp.1).expect("start");
    let record = |f: &FootDynamics| [f.contact().ground.force.y, f.contact().toes.force.y];
    let mut forces = Vec::with_capacity(points.len());
    forces.push(record(&foot));
    for &k in &points[1..] {
        foot.advance(&trial.trajectory, trial.time[k]).expect("step");
        forces.push(record(&foot));
    }
    (forces, foot.integrator.statistics)
}

/// RMS difference of component `i` in % of its peak in `fine`, and the peak.
fn change(coarse: &[[f64; 2]], fine: &[[f64; 2]], i: usize) -> (f64, f64) {
    let peak = fine.iter().fold(0.0_f64, |a, b| a.max(b[i].abs()));
    let rms = (coarse.iter().zip(fine).map(|(a, b)| (a[i] - b[i]).powi(2)).sum::<f64>() / fine.len() as f64).sqrt();
    (100.0 * rms / peak, peak)
}

fn report(configuration: &Configuration, trial: &Trial) {
    let model = configuration.model();
    let (coarse, statistics) = stance(&model, trial, configuration.stride);
    let steps = statistics.steps;
    let (fine, _) = stance(&configuration.halved().model(), trial, configuration.stride);
    let (grf, peak) = change(&coarse, &fine, 0);
    let (toes, toes_peak) = change(&coarse, &fine, 1);
    let mut walls: Vec<f64> = (0..21)
        .map(|_| {
            let started = Instant::now();
            black_box(stance(&model, trial, configuration.stride));
            started.elapsed().as_secs_f64()
        })
        .collect();
    walls.sort_by(f64::total_cmp);
    let wall = walls[walls.len() / 2];
    let simulated = trial.time[LAST] - trial.time[FIRST];
    println!(
        "{}: {steps} internal steps ({:.1} force evaluations per step), {:.3} ms wall, {:.0}x real time, {:.2} us per step; halving the step changes (RMS) the vertical GRF by {grf:.1e} % of its {peak:.0} N peak, the toes' vertical force by {toes:.1e} % of its {toes_peak:.0} N peak",
        configuration.name,
        statistics.force_evaluations as f64 / steps as f64,
        1e3 * wall,
        simulated / wall,
        1e6 * wall / steps as f64,
    );
}

/// The trial's columns of the dynamics mode's 15 inputs, in the table's order (knee position
/// and velocity, shank orientation w..z and angular velocity, ankle angle and speed).
const OUTPUT_NAMES: [&str; 12] = [
    "grf.force.x", "grf.force.y", "grf.force.z", "grf.cop.x", "grf.cop.z", "grf.free_moment", "mtp.angle", "mtp.speed", "knee.force.x", "knee.force.y", "knee.force.z", "knee.moment.z",
];

fn vr(name: &str) -> u32 {
    model_description::value_reference(name).expect("variable")
}

/// One stance through the fmi2 functions of a FootDynamics instance with the paper's model (as the
/// README's FMU example), communication every `stride` samples, `dynamics.max_step` and
/// `dynamics.tolerance` = `integration`. Returns the peak vertical GRF, the wall time of the
/// stepping loop alone and the internal steps.
fn fmu_stance(trial: &Trial, stride: usize, integration: (f64, f64)) -> (f64, f64, i32) {
    let callbacks = Fmi2CallbackFunctions { logger: None, allocate_memory: None, free_memory: None, step_finished: None, component_environment: std::ptr::null_mut() };
    let guid = std::ffi::CString::new(fmi2::guid(model_description::Fmu::Dynamics)).expect("guid");
    let c = fmi2::fmi2Instantiate(c"bench".as_ptr(), FMI2_CO_SIMULATION, guid.as_ptr(), std::ptr::null(), &callbacks, 0, 0);
    assert!(!c.is_null());
    let ok = |status: Fmi2Status| assert_eq!(status, Fmi2Status::OK);
    let integers = [(vr("contact.normal_law"), 1), (vr("contact.friction_law"), 1)];
    for (r, v) in integers {
        ok(fmi2::fmi2SetInteger(c, &r, 1, &v));
    }
    let preset = c"foot-model-paper-9";
    ok(fmi2::fmi2SetString(c, &vr("spheres.preset"), 1, &preset.as_ptr()));
    let reals = [
        (vr("normal.hunt_crossley.stiffness"), 4.0e4),
        (vr("normal.hunt_crossley.damping"), 1.0e3),
        (vr("floor.height"), FLOOR),
        (vr("dynamics.max_step"), integration.0),
        (vr("dynamics.tolerance"), integration.1),
        (vr("mtp.start_angle"), trial.mtp.0),
        (vr("mtp.start_speed"), trial.mtp.1),
    ];
    for (r, v) in reals {
        ok(fmi2::fmi2SetReal(c, &r, 1, &v));
    }
    let inputs = drive_inputs();
    let outputs = OUTPUT_NAMES.map(vr);
    ok(fmi2::fmi2SetupExperiment(c, 0, 0.0, trial.time[FIRST], 0, 0.0));
    ok(fmi2::fmi2EnterInitializationMode(c));
    ok(fmi2::fmi2SetReal(c, inputs.as_ptr(), inputs.len(), trial.inputs[FIRST].as_ptr()));
    ok(fmi2::fmi2ExitInitializationMode(c));
    let mut out = [0.0; 12];
    let mut peak = 0.0_f64;
    let points = communication_points(stride);
    let started = Instant::now();
    for w in points.windows(2) {
        ok(fmi2::fmi2SetReal(c, inputs.as_ptr(), inputs.len(), trial.inputs[w[0]].as_ptr()));
        ok(fmi2::fmi2DoStep(c, trial.time[w[0]], trial.time[w[1]] - trial.time[w[0]], 1));
        ok(fmi2::fmi2GetReal(c, outputs.as_ptr(), outputs.len(), out.as_mut_ptr()));
        peak = peak.max(out[1]);
    }
    let stepping = started.elapsed().as_secs_f64();
    let mut steps = 0;
    ok(fmi2::fmi2GetInteger(c, &vr("dynamics.steps"), 1, &mut steps));
    fmi2::fmi2FreeInstance(c);
    (peak, stepping, steps)
}

fn report_fmu(trial: &Trial, name: &str, stride: usize, integration: (f64, f64)) {
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let runs: Vec<(f64, f64)> = (0..21)
        .map(|_| {
            let started = Instant::now();
            let (_, stepping, _) = black_box(fmu_stance(trial, stride, integration));
            (started.elapsed().as_secs_f64(), stepping)
        })
        .collect();
    let wall = median(runs.iter().map(|r| r.0).collect());
    let stepping = median(runs.iter().map(|r| r.1).collect());
    let calls = communication_points(stride).len() - 1;
    let simulated = trial.time[LAST] - trial.time[FIRST];
    let (peak, _, steps) = fmu_stance(trial, stride, integration);
    println!(
        "FMU, {name}: {calls} fmi2DoStep calls, {steps} internal steps, {:.3} ms wall instantiate to free ({:.0}x real time), stepping alone {:.3} ms ({:.0}x, {:.2} us per call); peak Fy {peak:.0} N",
        1e3 * wall,
        simulated / wall,
        1e3 * stepping,
        simulated / stepping,
        1e6 * stepping / calls as f64,
    );
}

fn dynamics(c: &mut Criterion) {
    let trial = trial();
    let default = IntegratorSettings::default();
    let configurations = [
        Configuration { name: "minimal, default settings, 0.5 ms communication", formulation: Formulation::Minimal, settings: default, stride: 1 },
        Configuration { name: "natural, default settings, 0.5 ms communication", formulation: Formulation::Natural, settings: default, stride: 1 },
        Configuration::fixed("minimal, fixed 1 ms steps, 1 ms communication", 1e-3),
        Configuration::fixed("minimal, fixed 2 ms steps, 2 ms communication", 2e-3),
    ];
    println!("one stance ({:.4} s simulated), paper model:", trial.time[LAST] - trial.time[FIRST]);
    for configuration in &configurations {
        report(configuration, &trial);
    }
    // (name, communication stride, (dynamics.max_step, dynamics.tolerance)); tolerance 1 m (its
    // largest value) switches the error control off: fixed steps, as the library's fixed rows.
    let defaults = (1e-3, 1e-6);
    let fmu_cases = [
        ("0.5 ms communication, defaults (adaptive, at most 1 ms)", 1, defaults),
        ("1 ms communication, defaults", 2, defaults),
        ("2 ms communication, defaults", 4, defaults),
        ("1 ms communication, fixed 1 ms steps", 2, (1e-3, 1.0)),
        ("2 ms communication, fixed 2 ms steps", 4, (2e-3, 1.0)),
    ];
    for (name, stride, integration) in fmu_cases {
        report_fmu(&trial, name, stride, integration);
    }
    let mut group = c.benchmark_group("dynamics stance");
    group.sample_size(10);
    for configuration in &configurations {
        let model = configuration.model();
        group.bench_function(configuration.name, |b| b.iter(|| black_box(stance(&model, &trial, configuration.stride))));
    }
    for (name, stride, integration) in fmu_cases {
        group.bench_function(format!("FMU, {name}"), |b| b.iter(|| black_box(fmu_stance(&trial, stride, integration))));
    }
    group.finish();
}

criterion_group!(benches, dynamics);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
