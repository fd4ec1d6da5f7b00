//! Speed of the contact evaluation (6 and 9 spheres, all in contact), of one co-simulation
//! step through the C ABI (set 26 inputs, fmi2DoStep, get 12 outputs; also with the stateful
//! friction law and with input derivatives), of the full 12 × 26 Jacobian of the segment
//! wrenches (fmi2GetDirectionalDerivative, next to the step it is compared with), of saving and
//! restoring the FMU state, and the memory one instance holds. `cargo bench --bench contact`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::hint::black_box;
use std::sync::atomic::{AtomicIsize, Ordering};

use criterion::{criterion_group, Criterion};
use footcontact::contact::presets::sphere_preset;
use footcontact::contact::{ContactModel, ContactResult, FootKinematics, Quaternion, SegmentKinematics, Vec3};
use footcontact::engine::ParameterSet;
use footcontact::fmi2::{self, types::*};

/// Counts the bytes live on the heap, to measure what an instance holds.
struct CountingAllocator;

static LIVE_BYTES: AtomicIsize = AtomicIsize::new(0);

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LIVE_BYTES.fetch_add(layout.size() as isize, Ordering::Relaxed);
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE_BYTES.fetch_sub(layout.size() as isize, Ordering::Relaxed);
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// A foot standing still and level, the floor raised so that every sphere penetrates.
fn all_in_contact(preset: &str) -> (ContactModel, FootKinematics) {
    let mut parameters = ParameterSet::from_start_values();
    let spheres = sphere_preset(preset).expect("preset");
    let mtp = Vec3::new(0.1788, -0.002, 0.00108);
    let toes_offset = |s: &footcontact::contact::Sphere| match s.segment {
        footcontact::contact::Segment::Hindfoot => Vec3::zeros(),
        footcontact::contact::Segment::Toes => mtp,
    };
    let highest_bottom = spheres
        .iter()
        .map(|s| (s.center + toes_offset(s)).y - s.radius)
        .fold(f64::NEG_INFINITY, f64::max);
    parameters.set_real("floor.height", highest_bottom + 0.002).unwrap();
    let mut model = parameters.contact_model().unwrap();
    model.spheres = spheres;
    if preset == "friction-study-5" {
        model.normal_law = footcontact::contact::NormalLaw::LinearSpring { stiffness: 1.5e4, damping: 1e4, damping_exponent: 1.0 };
    }
    let segment = |origin: Vec3| SegmentKinematics {
        position: origin,
        orientation: Quaternion::identity(),
        velocity: Vec3::new(0.02, -0.05, 0.01),
        angular_velocity: Vec3::new(0.1, 0.2, -0.5),
    };
    (model, FootKinematics { hindfoot: segment(Vec3::zeros()), toes: segment(mtp) })
}

fn contact_evaluation(c: &mut Criterion) {
    for (preset, n) in [("opensim-moco-6", 6), ("foot-model-paper-9", 9)] {
        let (model, kinematics) = all_in_contact(preset);
        let mut result = ContactResult::default();
        model.evaluate_into(&kinematics, &mut result);
        assert_eq!(result.contacts, n, "{preset}: all spheres in contact");
        c.bench_function(&format!("contact evaluation, {n} spheres in contact ({preset})"), |b| {
            b.iter(|| model.evaluate_into(black_box(&kinematics), &mut result))
        });
    }
}

fn instantiate() -> Fmi2Component {
    let callbacks = Fmi2CallbackFunctions {
        logger: None,
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: std::ptr::null_mut(),
    };
    let guid = std::ffi::CString::new(fmi2::guid(model_description::Fmu::Contact)).unwrap();
    let c = fmi2::fmi2Instantiate(c"bench".as_ptr(), FMI2_CO_SIMULATION, guid.as_ptr(), std::ptr::null(), &callbacks, 0, 0);
    assert!(!c.is_null());
    c
}

/// An initialised instance with `friction_law`, and the trial's mid-stance inputs (t = 0.55 s:
/// heel and forefoot on the floor), the input and output value references.
struct Stepping {
    component: Fmi2Component,
    inputs: Vec<u32>,
    values: Vec<f64>,
    outputs: Vec<u32>,
}

fn stepping(friction_law: i32) -> Stepping {
    let component = instantiate();
    let vr = |name: &str| model_description::value_reference(name).unwrap();
    let law = [vr("contact.friction_law")];
    assert_eq!(fmi2::fmi2SetInteger(component, law.as_ptr(), 1, &friction_law), Fmi2Status::OK);
    assert_eq!(fmi2::fmi2SetupExperiment(component, 0, 0.0, 0.0, 0, 0.0), Fmi2Status::OK);
    assert_eq!(fmi2::fmi2EnterInitializationMode(component), Fmi2Status::OK);
    assert_eq!(fmi2::fmi2ExitInitializationMode(component), Fmi2Status::OK);
    let names: Vec<String> = ["hindfoot", "toes"]
        .iter()
        .flat_map(|s| {
            ["position.x", "position.y", "position.z", "orientation.w", "orientation.x", "orientation.y", "orientation.z", "velocity.x", "velocity.y", "velocity.z", "angular_velocity.x", "angular_velocity.y", "angular_velocity.z"]
                .map(|p| format!("{s}.{p}"))
        })
        .collect();
    let inputs: Vec<u32> = names.iter().map(|n| vr(n)).collect();
    let outputs: Vec<u32> = ["grf.force.x", "grf.force.y", "grf.force.z", "grf.moment.x", "grf.moment.y", "grf.moment.z", "grf.cop.x", "grf.cop.y", "grf.cop.z", "grf.free_moment", "hindfoot.force.y", "toes.force.y"]
        .iter()
        .map(|n| vr(n))
        .collect();
    let csv = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/walking-overground/foot_kinematics_right.csv")).unwrap();
    let row: Vec<f64> = csv.lines().nth(1 + 700).unwrap().split(',').map(|x| x.parse().unwrap()).collect();
    Stepping { component, inputs, values: row[1..27].to_vec(), outputs }
}

fn step_through_the_c_abi(c: &mut Criterion) {
    // (name, friction law, input slopes set: then the 0.5 ms step is 5 sub-steps of 0.1 ms)
    let cases = [
        ("fmi2SetReal(26 inputs) + fmi2DoStep + fmi2GetReal(12 outputs)", 3, false),
        ("same, elastic-anchor friction (stateful)", 4, false),
        ("same + fmi2SetRealInputDerivatives(26), 5 sub-steps", 3, true),
        ("same + fmi2SetRealInputDerivatives(26), 5 sub-steps, elastic-anchor friction", 4, true),
    ];
    for (name, law, slopes) in cases {
        let s = stepping(law);
        // Slow drifts, so that the pose stays near mid-stance over the iterations.
        let rates: Vec<f64> = s.values.iter().map(|_| 1e-3).collect();
        let orders = vec![1; s.inputs.len()];
        let mut out = vec![0.0; s.outputs.len()];
        let mut k = 0u64;
        c.bench_function(name, |b| {
            b.iter(|| {
                let t = k as f64 * 0.0005;
                k += 1;
                fmi2::fmi2SetReal(s.component, s.inputs.as_ptr(), s.inputs.len(), s.values.as_ptr());
                if slopes {
                    fmi2::fmi2SetRealInputDerivatives(s.component, s.inputs.as_ptr(), s.inputs.len(), orders.as_ptr(), rates.as_ptr());
                }
                assert_eq!(fmi2::fmi2DoStep(s.component, t, 0.0005, 1), Fmi2Status::OK);
                fmi2::fmi2GetReal(s.component, s.outputs.as_ptr(), s.outputs.len(), out.as_mut_ptr());
                black_box(&out);
            })
        });
        fmi2::fmi2FreeInstance(s.component);
    }
}

/// The full Jacobian of the 12 segment-wrench outputs with respect to the 26 inputs, column by
/// column through `fmi2GetDirectionalDerivative` (26 calls, as a master reads it), at a point
/// that changes every iteration (so nothing is reused from the last), next to one step; and the
/// library's `segment_wrench_jacobian` for both segments next to one evaluation.
fn wrench_jacobian(c: &mut Criterion) {
    for (name, normal, friction) in [("default laws", 3, 3), ("smooth laws", 4, 5)] {
        let s = stepping(friction);
        let vr = |n: &str| model_description::value_reference(n).unwrap();
        assert_eq!(fmi2::fmi2Reset(s.component), Fmi2Status::OK);
        let laws = [vr("contact.normal_law"), vr("contact.friction_law")];
        assert_eq!(fmi2::fmi2SetInteger(s.component, laws.as_ptr(), 2, [normal, friction].as_ptr()), Fmi2Status::OK);
        if normal == 4 {
            let names = ["normal.smooth.stiffness", "normal.smooth.dissipation", "friction.smooth.static_friction", "friction.smooth.dynamic_friction", "friction.smooth.viscous_friction", "friction.smooth.transition_velocity"];
            let refs: Vec<u32> = names.iter().map(|n| vr(n)).collect();
            assert_eq!(fmi2::fmi2SetReal(s.component, refs.as_ptr(), refs.len(), [1e6, 2.0, 0.8, 0.8, 0.5, 0.2].as_ptr()), Fmi2Status::OK);
        }
        assert_eq!(fmi2::fmi2SetupExperiment(s.component, 0, 0.0, 0.0, 0, 0.0), Fmi2Status::OK);
        assert_eq!(fmi2::fmi2EnterInitializationMode(s.component), Fmi2Status::OK);
        assert_eq!(fmi2::fmi2ExitInitializationMode(s.component), Fmi2Status::OK);
        let wrenches: Vec<u32> = ["hindfoot", "toes"]
            .iter()
            .flat_map(|seg| ["force.x", "force.y", "force.z", "moment.x", "moment.y", "moment.z"].map(|q| vr(&format!("{seg}.{q}"))))
            .collect();
        let mut values = s.values.clone();
        let mut out = vec![0.0; 12];
        let mut jacobian = vec![0.0; 12 * 26];
        let mut k = 0u64;
        c.bench_function(&format!("{name}: fmi2SetReal(26) + fmi2DoStep + fmi2GetReal(12 wrenches)"), |b| {
            b.iter(|| {
                values[0] = s.values[0] + 1e-9 * (k % 2) as f64;
                fmi2::fmi2SetReal(s.component, s.inputs.as_ptr(), 26, values.as_ptr());
                assert_eq!(fmi2::fmi2DoStep(s.component, k as f64 * 0.0005, 0.0005, 1), Fmi2Status::OK);
                k += 1;
                fmi2::fmi2GetReal(s.component, wrenches.as_ptr(), 12, out.as_mut_ptr());
                black_box(&out);
            })
        });
        c.bench_function(&format!("{name}: fmi2SetReal(26) + 12 x 26 wrench Jacobian (26 fmi2GetDirectionalDerivative)"), |b| {
            b.iter(|| {
                values[0] = s.values[0] + 1e-9 * (k % 2) as f64;
                k += 1;
                fmi2::fmi2SetReal(s.component, s.inputs.as_ptr(), 26, values.as_ptr());
                for (j, column) in jacobian.chunks_mut(12).enumerate() {
                    let status = fmi2::fmi2GetDirectionalDerivative(s.component, wrenches.as_ptr(), 12, &s.inputs[j], 1, &1.0, column.as_mut_ptr());
                    assert_eq!(status, Fmi2Status::OK);
                }
                black_box(&jacobian);
            })
        });
        c.bench_function(&format!("{name}: fmi2SetReal(26) + one fmi2GetDirectionalDerivative (the wrench partials computed)"), |b| {
            b.iter(|| {
                values[0] = s.values[0] + 1e-9 * (k % 2) as f64;
                k += 1;
                fmi2::fmi2SetReal(s.component, s.inputs.as_ptr(), 26, values.as_ptr());
                fmi2::fmi2GetDirectionalDerivative(s.component, wrenches.as_ptr(), 12, &s.inputs[0], 1, &1.0, jacobian.as_mut_ptr());
                black_box(&jacobian);
            })
        });
        // A segment's wrench does not depend on the other segment's inputs (ModelStructure): one
        // seed on hindfoot input i and toes input i gives column i of both blocks.
        let pairs: Vec<[u32; 2]> = (0..13).map(|i| [s.inputs[i], s.inputs[13 + i]]).collect();
        c.bench_function(&format!("{name}: fmi2SetReal(26) + 12 x 26 wrench Jacobian (13 paired-seed calls)"), |b| {
            b.iter(|| {
                values[0] = s.values[0] + 1e-9 * (k % 2) as f64;
                k += 1;
                fmi2::fmi2SetReal(s.component, s.inputs.as_ptr(), 26, values.as_ptr());
                for (pair, column) in pairs.iter().zip(jacobian.chunks_mut(12)) {
                    fmi2::fmi2GetDirectionalDerivative(s.component, wrenches.as_ptr(), 12, pair.as_ptr(), 2, [1.0, 1.0].as_ptr(), column.as_mut_ptr());
                }
                black_box(&jacobian);
            })
        });
        c.bench_function(&format!("{name}: the same 26 calls at an unchanged point (partials reused)"), |b| {
            b.iter(|| {
                for (j, column) in jacobian.chunks_mut(12).enumerate() {
                    fmi2::fmi2GetDirectionalDerivative(s.component, wrenches.as_ptr(), 12, &s.inputs[j], 1, &1.0, column.as_mut_ptr());
                }
                black_box(&jacobian);
            })
        });
        fmi2::fmi2FreeInstance(s.component);
    }
    let (model, kinematics) = all_in_contact("opensim-moco-6");
    c.bench_function("library: foot_jacobian (every output)", |b| b.iter(|| black_box(model.foot_jacobian(black_box(&kinematics), None))));
    let mut result = ContactResult::default();
    c.bench_function("library: contact evaluation, 6 spheres in contact", |b| b.iter(|| model.evaluate_into(black_box(&kinematics), &mut result)));
    c.bench_function("library: segment_wrench_jacobian, hindfoot + toes (2 x 6x12)", |b| {
        b.iter(|| {
            black_box(model.segment_wrench_jacobian(footcontact::contact::Segment::Hindfoot, black_box(&kinematics.hindfoot), None));
            black_box(model.segment_wrench_jacobian(footcontact::contact::Segment::Toes, black_box(&kinematics.toes), None));
        })
    });
}

/// Saving and restoring the FMU state (in memory, and as bytes).
fn fmu_state(c: &mut Criterion) {
    let s = stepping(4);
    fmi2::fmi2SetReal(s.component, s.inputs.as_ptr(), s.inputs.len(), s.values.as_ptr());
    assert_eq!(fmi2::fmi2DoStep(s.component, 0.0, 0.0005, 1), Fmi2Status::OK);
    let mut state: Fmi2FmuState = std::ptr::null_mut();
    assert_eq!(fmi2::fmi2GetFMUstate(s.component, &mut state), Fmi2Status::OK);
    c.bench_function("fmi2GetFMUstate (reusing the state) + fmi2SetFMUstate", |b| {
        b.iter(|| {
            fmi2::fmi2GetFMUstate(s.component, &mut state);
            fmi2::fmi2SetFMUstate(s.component, black_box(state));
        })
    });
    let mut size = 0;
    assert_eq!(fmi2::fmi2SerializedFMUstateSize(s.component, state, &mut size), Fmi2Status::OK);
    println!("serialized FMU state: {size} bytes");
    let mut bytes = vec![0 as Fmi2Byte; size];
    c.bench_function("fmi2SerializeFMUstate + fmi2DeSerializeFMUstate + fmi2FreeFMUstate", |b| {
        b.iter(|| {
            fmi2::fmi2SerializeFMUstate(s.component, state, bytes.as_mut_ptr(), size);
            let mut copy: Fmi2FmuState = std::ptr::null_mut();
            fmi2::fmi2DeSerializeFMUstate(s.component, bytes.as_ptr(), size, &mut copy);
            fmi2::fmi2FreeFMUstate(s.component, &mut copy);
        })
    });
    fmi2::fmi2FreeInstance(s.component);
}

fn report_instance_memory() {
    // The variable table is built once per process; count it apart from the instance.
    let _ = model_description::variables();
    let _ = model_description::value_reference_of(model_description::Key::FloorHeight);
    let before = LIVE_BYTES.load(Ordering::Relaxed);
    let component = instantiate();
    assert_eq!(fmi2::fmi2SetupExperiment(component, 0, 0.0, 0.0, 0, 0.0), Fmi2Status::OK);
    assert_eq!(fmi2::fmi2EnterInitializationMode(component), Fmi2Status::OK);
    assert_eq!(fmi2::fmi2ExitInitializationMode(component), Fmi2Status::OK);
    let held = LIVE_BYTES.load(Ordering::Relaxed) - before;
    fmi2::fmi2FreeInstance(component);
    let after = LIVE_BYTES.load(Ordering::Relaxed) - before;
    println!("memory held by one initialized instance: {held} bytes ({:.1} KiB); after fmi2FreeInstance: {after} bytes", held as f64 / 1024.0);
}

criterion_group!(benches, contact_evaluation, step_through_the_c_abi, wrench_jacobian, fmu_state);

fn main() {
    report_instance_memory();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
