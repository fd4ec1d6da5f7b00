//! FMU state, reset, status queries, debug logging and input/output derivatives through the
//! C ABI of the built FMU.

mod common;

use std::sync::Arc;

use common::*;
use fmi2_host::{FmuLibrary, FmuState, Instance};
use model_description::{Causality, Start, VariableType};

fn started(lib: &Arc<FmuLibrary>, name: &str, friction_law: i32) -> Instance {
    let inst = instantiate(lib, name);
    assert_eq!(inst.set_integer(&[vr("contact.friction_law")], &[friction_law]), OK);
    assert_eq!(inst.set_real(&[vr("floor.height")], &[-0.0076]), OK);
    assert_eq!(inst.setup_experiment(None, trial()[0].0, None), OK);
    assert_eq!(inst.enter_initialization_mode(), OK);
    assert_eq!(inst.exit_initialization_mode(), OK, "{}", inst.log_text());
    inst
}

fn input_vrs() -> Vec<u32> {
    vrs(&input_names().iter().map(String::as_str).collect::<Vec<_>>())
}

const WATCHED: [&str; 8] = [
    "grf.force.x", "grf.force.y", "grf.force.z", "grf.mean_force.x", "grf.mean_moment.y", "toes.mean_force.y",
    "sphere[1].friction.x", "hindfoot.moment.z",
];

/// Steps the trial from sample `from` to `to` (inputs set at each point), returning the bits
/// of the watched outputs at every point.
fn run(inst: &Instance, from: usize, to: usize) -> Vec<u64> {
    let (inputs, outputs) = (input_vrs(), vrs(&WATCHED));
    let mut bits = Vec::new();
    for k in from..to {
        let (t, values) = &trial()[k];
        assert_eq!(inst.set_real(&inputs, values), OK);
        let (status, y) = inst.get_real(&outputs);
        assert_eq!(status, OK, "{}", inst.log_text());
        bits.extend(y.iter().map(|x| x.to_bits()));
        assert_eq!(inst.do_step(*t, trial()[k + 1].0 - t, true), OK, "{}", inst.log_text());
    }
    bits
}

#[test]
fn a_restored_state_continues_bit_identically_in_memory_and_from_bytes() {
    let lib = library();
    // Elastic-anchor friction: the anchors are state that the FMU state must carry.
    let a = started(&lib, "original", 4);
    run(&a, 0, 150);
    let (status, state) = a.get_fmu_state();
    assert_eq!(status, OK, "{}", a.log_text());
    let (status, bytes) = a.serialize_fmu_state(state);
    assert_eq!(status, OK, "{}", a.log_text());
    eprintln!("serialized FMU state: {} bytes", bytes.len());
    assert!(bytes.len() < 4096, "{} bytes", bytes.len());
    let reference = run(&a, 150, 400);

    assert_eq!(a.set_fmu_state(state), OK, "{}", a.log_text());
    assert_eq!(run(&a, 150, 400), reference, "in-memory state");

    // Another instance, never initialised, takes the serialized state and continues the same.
    let b = instantiate(&lib, "restored");
    let (status, restored) = b.deserialize_fmu_state(&bytes);
    assert_eq!(status, OK, "{}", b.log_text());
    assert_eq!(b.set_fmu_state(restored), OK, "{}", b.log_text());
    assert_eq!(b.get_real_status(2), (OK, trial()[150].0));
    assert_eq!(run(&b, 150, 400), reference, "state from bytes");

    // A state taken later and reused in place; freeing nulls the handle.
    let mut state = state;
    assert_eq!(a.get_fmu_state_into(&mut state), OK);
    assert_eq!(a.free_fmu_state(&mut state), OK);
    assert_eq!(state, FmuState(std::ptr::null_mut()));
    assert_eq!(a.free_fmu_state(&mut state), OK, "freeing NULL is a no-op");
}

#[test]
fn bad_state_bytes_and_handles_are_errors_that_say_why() {
    let lib = library();
    let a = started(&lib, "a", 4);
    run(&a, 0, 50);
    let (_, state) = a.get_fmu_state();
    let (_, bytes) = a.serialize_fmu_state(state);
    let b = instantiate(&lib, "b");
    let refuse = |data: &[u8], why: &str| {
        b.clear_logs();
        let (status, handle) = b.deserialize_fmu_state(data);
        assert_eq!(status, ERROR, "{why}");
        assert!(handle.0.is_null(), "{why}");
        assert!(b.log_text().contains(why), "{why}: {}", b.log_text());
    };
    refuse(&bytes[..bytes.len() / 2], "truncated");
    refuse(&[], "shorter than");
    let mut corrupted = bytes.clone();
    corrupted[100] ^= 1;
    refuse(&corrupted, "checksum");
    refuse(&vec![0x5a; bytes.len()], "magic");
    let mut padded = bytes.clone();
    padded.extend_from_slice(&[0; 8]);
    refuse(&padded, "padded");

    // A handle of another instance, a freed handle, NULL: errors, nothing read through them.
    b.clear_logs();
    assert_eq!(b.set_fmu_state(state), ERROR);
    assert!(b.log_text().contains("not a live state of this instance"), "{}", b.log_text());
    assert_eq!(b.set_fmu_state(FmuState(std::ptr::null_mut())), ERROR);
    let mut freed = state;
    assert_eq!(a.free_fmu_state(&mut freed), OK);
    assert_eq!(a.set_fmu_state(state), ERROR);
    assert_eq!(a.serialized_fmu_state_size(state).0, ERROR);

    // The size must be the one fmi2SerializedFMUstateSize gave.
    let (_, live) = a.get_fmu_state();
    let (_, size) = a.serialized_fmu_state_size(live);
    let mut short = vec![0u8; size - 1];
    // SAFETY: `short` holds size - 1 bytes and the FMU is told so.
    let status = unsafe { (lib.fmi2SerializeFMUstate)(a.raw_component(), live.0, short.as_mut_ptr() as *mut _, short.len()) };
    assert_eq!(status, ERROR);
    // Nothing of that disturbed the instance.
    assert_eq!(a.do_step(trial()[50].0, 0.0005, true), OK, "{}", a.log_text());
}

#[test]
fn reset_returns_every_parameter_and_input_to_its_start_value() {
    let lib = library();
    let inst = started(&lib, "reset", 4);
    run(&inst, 0, 100);
    assert_eq!(inst.set_real(&[vr("grf.cop_force_threshold")], &[7.0]), OK);
    assert_eq!(inst.reset(), OK, "{}", inst.log_text());
    assert_eq!(inst.do_step(0.0, 0.001, true), ERROR, "back in the instantiated state");
    assert_eq!(inst.setup_experiment(None, trial()[0].0, None), OK);
    assert_eq!(inst.enter_initialization_mode(), OK);
    for v in model_description::variables_of(Fmu::Contact).iter().filter(|v| v.causality != Causality::Output) {
        let vr = [v.value_reference];
        match (v.var_type.access(), v.start.clone().expect("start")) {
            (VariableType::Real, Start::Real(x)) => assert_eq!(inst.get_real(&vr), (OK, vec![x]), "{}", v.name),
            (VariableType::Integer, Start::Integer(x)) => assert_eq!(inst.get_integer(&vr), (OK, vec![x]), "{}", v.name),
            (VariableType::Boolean, Start::Boolean(x)) => assert_eq!(inst.get_boolean(&vr), (OK, vec![x]), "{}", v.name),
            (VariableType::String, Start::String(x)) => assert_eq!(inst.get_string(&vr), (OK, vec![x.to_string()]), "{}", v.name),
            other => panic!("{}: {other:?}", v.name),
        }
    }
    // From there it runs exactly like a fresh instance (no friction anchor survived the reset).
    assert_eq!(inst.set_integer(&[vr("contact.friction_law")], &[4]), OK);
    assert_eq!(inst.set_real(&[vr("floor.height")], &[-0.0076]), OK);
    assert_eq!(inst.exit_initialization_mode(), OK);
    let fresh = started(&lib, "fresh", 4);
    assert_eq!(run(&inst, 0, 200), run(&fresh, 0, 200));
}

#[test]
fn status_queries_and_cancel_step_answer_as_the_standard_says() {
    let lib = library();
    let inst = started(&lib, "status", 3);
    assert_eq!(inst.do_step(trial()[0].0, 0.01, true), OK);
    assert_eq!(inst.get_real_status(2), (OK, trial()[0].0 + 0.01), "fmi2LastSuccessfulTime");
    assert_eq!(inst.get_boolean_status(3), (OK, false), "fmi2Terminated");
    // Only defined while a step is pending, which never happens: fmi2Discard.
    assert_eq!(inst.get_status(0).0, DISCARD, "fmi2DoStepStatus");
    assert_eq!(inst.get_string_status(1).0, DISCARD, "fmi2PendingStatus");
    assert_eq!(inst.get_integer_status(2).0, DISCARD, "no Integer status exists");
    assert_eq!(inst.get_real_status(3).0, DISCARD, "fmi2Terminated is Boolean");
    assert_eq!(inst.get_real_status(17).0, DISCARD, "not an fmi2StatusKind");
    inst.clear_logs();
    assert_eq!(inst.cancel_step(), ERROR);
    assert!(inst.log_text().contains("no step is in progress"), "{}", inst.log_text());
    assert_eq!(inst.do_step(trial()[0].0 + 0.01, 0.01, true), OK, "cancel changed nothing");
    // Discard messages reach the logger only with their category on.
    inst.clear_logs();
    inst.get_status(0);
    assert!(inst.logs().is_empty());
    assert_eq!(inst.set_debug_logging(true, &["logStatusDiscard"]), OK);
    inst.get_status(0);
    let logs = inst.logs();
    assert_eq!(logs.len(), 1, "{logs:?}");
    assert_eq!((logs[0].status, logs[0].category.as_str()), (DISCARD, "logStatusDiscard"));
}

#[test]
fn debug_logging_filters_by_category_and_reports_contact_events_per_sphere() {
    let lib = library();
    let inst = started(&lib, "events", 3);
    assert!(inst.logs().is_empty(), "logging off at instantiation: {}", inst.log_text());
    assert_eq!(inst.set_debug_logging(true, &["logContactEvents"]), OK);
    run(&inst, 0, trial().len() - 1);
    let logs = inst.logs();
    assert!(logs.iter().all(|r| r.category == "logContactEvents"), "only the category switched on: {}", inst.log_text());
    let onsets = logs.iter().filter(|r| r.message.contains("touches down")).count();
    let lift_offs = logs.iter().filter(|r| r.message.contains("lifts off")).count();
    // Two stances of six spheres: each sphere touches down and lifts off at least twice.
    assert!(onsets >= 12 && lift_offs >= 12, "{onsets} onsets, {lift_offs} lift-offs");
    let in_contact = inst.get_integer(&[vr("contacts")]).1[0] as usize;
    assert!(onsets - lift_offs <= in_contact + 1, "{onsets} vs {lift_offs}");
    assert!(logs[0].message.starts_with("t = ") && logs[0].message.contains("sphere["), "{}", logs[0].message);

    // Off for that category: silence through a reset (which keeps the host's logging choice)
    // and a heel strike; errors still arrive.
    assert_eq!(inst.set_debug_logging(false, &["logContactEvents"]), OK);
    inst.clear_logs();
    assert_eq!(inst.reset(), OK);
    assert_eq!(inst.setup_experiment(None, trial()[0].0, None), OK);
    assert_eq!(inst.enter_initialization_mode(), OK);
    assert_eq!(inst.exit_initialization_mode(), OK);
    run(&inst, 0, 400);
    assert!(inst.logs().is_empty(), "{}", inst.log_text());
    assert_eq!(inst.set_real(&[vr("floor.height")], &[f64::NAN]), ERROR);
    let logs = inst.logs();
    assert_eq!(logs.len(), 1, "{logs:?}");
    assert_eq!(logs[0].category, "logStatusError");
    // All on: calls are logged with their arguments.
    assert_eq!(inst.set_debug_logging(true, &[]), OK);
    inst.clear_logs();
    let t = inst.get_real_status(2).1;
    assert_eq!(inst.do_step(t, 0.0005, true), OK);
    assert!(inst.logs().iter().any(|r| r.category == "logCalls" && r.message.contains("communicationStepSize = 0.0005")), "{}", inst.log_text());
    // Unknown category: an error naming it, the filter unchanged.
    inst.clear_logs();
    assert_eq!(inst.set_debug_logging(true, &["logEverything"]), ERROR);
    assert!(inst.log_text().contains("\"logEverything\" is not declared"), "{}", inst.log_text());
}

#[test]
fn input_derivatives_extrapolate_inputs_and_output_derivatives_follow_them() {
    let lib = library();
    let inst = started(&lib, "derivatives", 3);
    // Mid-stance inputs, at the instance's start time.
    let (t0, values) = (&trial()[0].0, &trial()[700].1);
    assert_eq!(inst.set_real(&input_vrs(), values), OK);
    let y = vr("hindfoot.position.y");
    let fy = [vr("grf.force.y"), vr("grf.mean_force.y")];
    assert_eq!(inst.do_step(*t0, 0.001, true), OK);
    // Held inputs: outputs do not move.
    assert_eq!(inst.get_real_output_derivatives(&fy, &[1, 1]), (OK, vec![0.0, 0.0]));
    // Sinking by 5 cm/s: the input follows its slope over the step, the force rises.
    let f_before = inst.get_real(&fy).1[0];
    assert_eq!(inst.set_real_input_derivatives(&[y], &[1], &[-0.05]), OK);
    let (status, rate) = inst.get_real_output_derivatives(&fy, &[1, 1]);
    assert_eq!(status, OK);
    assert!(rate[0] > 0.0 && rate[1] == 0.0, "{rate:?}");
    assert_eq!(inst.do_step(t0 + 0.001, 0.002, true), OK, "{}", inst.log_text());
    assert_eq!(inst.get_real(&[y]), (OK, vec![values[1] - 0.05 * 0.002]), "the input holds its extrapolated value");
    let f = inst.get_real(&fy).1;
    assert!(f[0] > f[1] && f[1] > f_before, "end {} > mean {} > start {f_before}", f[0], f[1]);
    // The force's slope predicts the step: F(t + h) ≈ F(t) + h dF/dt.
    let predicted = f_before + 0.002 * rate[0];
    assert!((f[0] - predicted).abs() < 0.02 * (f[0] - f_before), "{} vs {predicted}", f[0]);

    inst.clear_logs();
    assert_eq!(inst.set_real_input_derivatives(&[y], &[2], &[1.0]), ERROR, "order 2 would be ignored: refused");
    assert!(inst.log_text().contains("first derivatives only"), "{}", inst.log_text());
    assert_eq!(inst.set_real_input_derivatives(&[y], &[0], &[1.0]), ERROR);
    assert_eq!(inst.set_real_input_derivatives(&[vr("floor.height")], &[1], &[1.0]), ERROR);
    assert!(inst.log_text().contains("floor.height"), "{}", inst.log_text());
    assert_eq!(inst.set_real_input_derivatives(&[y], &[1], &[f64::NAN]), ERROR);
    assert_eq!(inst.get_real_output_derivatives(&fy[..1], &[2]).0, ERROR);
    assert_eq!(inst.get_real_output_derivatives(&[vr("contacts")], &[1]).0, ERROR);
    assert_eq!(inst.get_real_output_derivatives(&[y], &[1]).0, ERROR, "inputs have no output derivative");
}
