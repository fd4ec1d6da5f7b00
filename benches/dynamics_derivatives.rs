//! Speed of the dynamics mode's directional derivatives, old (central differences of the
//! re-attached outputs, as the engine answered before: two re-attachments per call) and new
//! (the analytic partials, computed once per point), side by side, at a mid-stance point of the
//! bundled trial (t = 0.5665 s of the first stance) with the foot-model paper's model, both
//! formulations. Library: one column by central differences (what one call cost), all 15
//! columns by central differences, the analytic partials of every output over all 15 columns.
//! Through the FMU's fmi2 functions: one fmi2GetDirectionalDerivative of 12 outputs at a new
//! point, all 15 columns (15 calls) at a new point, 15 calls at an unchanged point, and one
//! fmi2DoStep to compare with. `cargo bench --bench dynamics_derivatives`.
use std::hint::black_box;

use criterion::{criterion_group, Criterion};
use footcontact::contact::Vec3;
use footcontact::dynamics::presets::{paper_model, FootType};
use footcontact::dynamics::{unit_quaternion, DriveSample, Extrapolated, FootDynamics, FootModel, FootOutputs, Formulation, OutputPartials};
use footcontact::fmi2::{self, types::*};

#[path = "common/shank_trial.rs"]
mod shank_trial;
use shank_trial::{drive_inputs, trial, Trial, FIRST, FLOOR};

/// The point: mid-stance.
const POINT: usize = 733;
/// The old central differences' half-width.
const STEP: f64 = 1e-6;

const OUTPUT_NAMES: [&str; 12] = [
    "grf.force.x", "grf.force.y", "grf.force.z", "grf.cop.x", "grf.cop.z", "grf.free_moment", "mtp.angle", "mtp.speed", "knee.force.x", "knee.force.y", "knee.force.z", "knee.moment.z",
];

/// The drive sample of the 15 inputs (accelerations 0: no input derivatives set).
fn sample(x: &[f64; 15]) -> DriveSample {
    let v = |k: usize| Vec3::new(x[k], x[k + 1], x[k + 2]);
    DriveSample::new(v(0), v(3), unit_quaternion(x[6], x[7], x[8], x[9]).expect("unit quaternion"), v(10), x[13], x[14])
}

/// The foot stepped along the trial from the first stance's start to the point.
fn foot_at_point(trial: &Trial, formulation: Formulation) -> FootDynamics {
    let model = paper_model(FootType::Normal, FLOOR).expect("paper model");
    let mut parameters = model.parameters.clone();
    parameters.formulation = formulation;
    let model = FootModel::new(parameters, model.contact).expect("model");
    let mut foot = FootDynamics::new(model, trial.time[FIRST], &trial.trajectory, trial.mtp.0, trial.mtp.1).expect("start");
    foot.advance(&trial.trajectory, trial.time[POINT]).expect("stepping");
    foot
}

/// The outputs re-attached to `sample` (what the engine's `outputs_for` did).
fn reattached(foot: &FootDynamics, sample: &DriveSample) -> FootOutputs {
    let mut foot = foot.clone();
    foot.reattach(&Extrapolated { start: foot.time(), sample: *sample }).expect("re-attached");
    foot.outputs()
}

/// `sample` moved by `h` along input `input` of the 15 (the orientation's raw components
/// normalised, as the FMU does).
fn moved(x: &[f64; 15], input: usize, h: f64) -> DriveSample {
    let mut x = *x;
    x[input] += h;
    sample(&x)
}

/// Old: one column by central differences, the 12 outputs' (two re-attachments).
#[inline(never)]
fn central_difference_column(foot: &FootDynamics, x: &[f64; 15], input: usize) -> [f64; 12] {
    let (ahead, behind) = (reattached(foot, &moved(x, input, STEP)), reattached(foot, &moved(x, input, -STEP)));
    let value = |o: &FootOutputs| {
        let g = &o.contact.ground;
        [g.force.x, g.force.y, g.force.z, g.cop.x, g.cop.z, g.free_moment, o.mtp_angle, o.mtp_speed, o.knee_force.x, o.knee_force.y, o.knee_force.z, o.knee_moment.z]
    };
    let (a, b) = (value(&ahead), value(&behind));
    std::array::from_fn(|k| (a[k] - b[k]) / (2.0 * STEP))
}

/// New: the analytic partials of every output over the 15 drive inputs.
#[inline(never)]
fn analytic_partials(foot: &FootDynamics, sample: &DriveSample, out: &mut OutputPartials) {
    black_box(foot.output_partials_into(sample, out));
}

fn vr(name: &str) -> u32 {
    model_description::value_reference(name).expect("variable")
}

/// A FootDynamics instance with the paper's model, stepped to the point.
fn fmu_at_point(trial: &Trial, formulation: i32) -> (Fmi2Component, Vec<u32>) {
    let callbacks = Fmi2CallbackFunctions { logger: None, allocate_memory: None, free_memory: None, step_finished: None, component_environment: std::ptr::null_mut() };
    let guid = std::ffi::CString::new(fmi2::guid(model_description::Fmu::Dynamics)).expect("guid");
    let c = fmi2::fmi2Instantiate(c"bench".as_ptr(), FMI2_CO_SIMULATION, guid.as_ptr(), std::ptr::null(), &callbacks, 0, 0);
    assert!(!c.is_null());
    let ok = |status: Fmi2Status| assert_eq!(status, Fmi2Status::OK);
    for (r, v) in [(vr("dynamics.formulation"), formulation), (vr("contact.normal_law"), 1), (vr("contact.friction_law"), 1)] {
        ok(fmi2::fmi2SetInteger(c, &r, 1, &v));
    }
    ok(fmi2::fmi2SetString(c, &vr("spheres.preset"), 1, &c"foot-model-paper-9".as_ptr()));
    for (r, v) in [(vr("normal.hunt_crossley.stiffness"), 4.0e4), (vr("normal.hunt_crossley.damping"), 1.0e3), (vr("floor.height"), FLOOR), (vr("mtp.start_angle"), trial.mtp.0), (vr("mtp.start_speed"), trial.mtp.1)] {
        ok(fmi2::fmi2SetReal(c, &r, 1, &v));
    }
    let inputs = drive_inputs();
    ok(fmi2::fmi2SetupExperiment(c, 0, 0.0, trial.time[FIRST], 0, 0.0));
    ok(fmi2::fmi2EnterInitializationMode(c));
    ok(fmi2::fmi2SetReal(c, inputs.as_ptr(), inputs.len(), trial.inputs[FIRST].as_ptr()));
    ok(fmi2::fmi2ExitInitializationMode(c));
    for k in FIRST..POINT {
        ok(fmi2::fmi2SetReal(c, inputs.as_ptr(), inputs.len(), trial.inputs[k].as_ptr()));
        ok(fmi2::fmi2DoStep(c, trial.time[k], trial.time[k + 1] - trial.time[k], 1));
    }
    ok(fmi2::fmi2SetReal(c, inputs.as_ptr(), inputs.len(), trial.inputs[POINT].as_ptr()));
    (c, inputs)
}

fn directional(c: &mut Criterion) {
    let trial = trial();
    let x = trial.inputs[POINT];
    let point = sample(&x);
    for (name, formulation, code) in [("minimal", Formulation::Minimal, 1), ("natural", Formulation::Natural, 2)] {
        let foot = foot_at_point(&trial, formulation);
        let mut partials = OutputPartials::default();
        c.bench_function(&format!("{name}, old: one column by central differences (12 outputs)"), |b| b.iter(|| black_box(central_difference_column(&foot, &x, 1))));
        c.bench_function(&format!("{name}, old: 15 columns by central differences (12 outputs)"), |b| {
            b.iter(|| {
                for input in 0..15 {
                    black_box(central_difference_column(&foot, &x, input));
                }
            })
        });
        c.bench_function(&format!("{name}, new: analytic partials (every output, 15 columns)"), |b| b.iter(|| analytic_partials(&foot, &point, &mut partials)));

        let (fmu, inputs) = fmu_at_point(&trial, code);
        let outputs = OUTPUT_NAMES.map(vr);
        let mut values = x;
        let mut jacobian = [0.0; 12 * 15];
        let mut k = 0u64;
        // The point moves by 1e-12 m every iteration: nothing is reused from the last.
        let mut new_point = |values: &mut [f64; 15]| {
            values[0] = x[0] + 1e-12 * (k % 2) as f64;
            k += 1;
            fmi2::fmi2SetReal(fmu, inputs.as_ptr(), 15, values.as_ptr());
        };
        c.bench_function(&format!("{name}, FMU: fmi2SetReal(15) + one fmi2GetDirectionalDerivative (12 outputs) at a new point"), |b| {
            b.iter(|| {
                new_point(&mut values);
                assert_eq!(fmi2::fmi2GetDirectionalDerivative(fmu, outputs.as_ptr(), 12, &inputs[1], 1, &1.0, jacobian.as_mut_ptr()), Fmi2Status::OK);
            })
        });
        c.bench_function(&format!("{name}, FMU: fmi2SetReal(15) + 12 x 15 Jacobian (15 fmi2GetDirectionalDerivative) at a new point"), |b| {
            b.iter(|| {
                new_point(&mut values);
                for (j, column) in jacobian.chunks_mut(12).enumerate() {
                    assert_eq!(fmi2::fmi2GetDirectionalDerivative(fmu, outputs.as_ptr(), 12, &inputs[j], 1, &1.0, column.as_mut_ptr()), Fmi2Status::OK);
                }
            })
        });
        c.bench_function(&format!("{name}, FMU: the same 15 calls at an unchanged point (partials reused)"), |b| {
            b.iter(|| {
                for (j, column) in jacobian.chunks_mut(12).enumerate() {
                    fmi2::fmi2GetDirectionalDerivative(fmu, outputs.as_ptr(), 12, &inputs[j], 1, &1.0, column.as_mut_ptr());
                }
                black_box(&jacobian);
            })
        });
        let mut t = trial.time[POINT];
        c.bench_function(&format!("{name}, FMU: fmi2SetReal(15) + fmi2DoStep (0.5 ms) + fmi2GetReal(12)"), |b| {
            b.iter(|| {
                fmi2::fmi2SetReal(fmu, inputs.as_ptr(), 15, values.as_ptr());
                assert_eq!(fmi2::fmi2DoStep(fmu, t, 0.0005, 1), Fmi2Status::OK);
                t += 0.0005;
                fmi2::fmi2GetReal(fmu, outputs.as_ptr(), 12, jacobian.as_mut_ptr());
            })
        });
        fmi2::fmi2FreeInstance(fmu);
    }
}

criterion_group!(benches, directional);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
