//! The FMU through its C ABI, loaded from the built `.fmu` with dlopen, the way hosts load it.

mod common;

use std::sync::{mpsc, Arc};

use common::*;
use footcontact::contact::FootKinematics;
use footcontact::engine::{segment_kinematics, ParameterSet};
use fmi2_host::{exported_symbols, imported_libraries, library_is_loaded, Fmi2Status, Instance};

const FMI2_FUNCTIONS: [&str; 34] = [
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset",
    "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal", "fmi2SetInteger",
    "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus",
    "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus",
];

const OUTPUTS: [&str; 13] = [
    "grf.force.x", "grf.force.y", "grf.force.z", "grf.moment.x", "grf.moment.y", "grf.moment.z",
    "grf.cop.x", "grf.cop.y", "grf.cop.z", "grf.free_moment", "hindfoot.force.y", "toes.force.y", "hindfoot.moment.z",
];

fn started(lib: &Arc<fmi2_host::FmuLibrary>, name: &str) -> Instance {
    let inst = instantiate(lib, name);
    assert_eq!(inst.setup_experiment(None, 0.2, Some(2.25)), OK);
    assert_eq!(inst.enter_initialization_mode(), OK);
    assert_eq!(inst.exit_initialization_mode(), OK, "{}", inst.log_text());
    inst
}

fn library_outputs(model: &footcontact::contact::ContactModel, inputs: &[f64; 26]) -> Vec<f64> {
    let seg = |name: &str, x: &[f64]| {
        segment_kinematics(name, [x[0], x[1], x[2]], [x[3], x[4], x[5], x[6]], [x[7], x[8], x[9]], [x[10], x[11], x[12]]).unwrap()
    };
    let r = model.evaluate(&FootKinematics { hindfoot: seg("hindfoot", &inputs[..13]), toes: seg("toes", &inputs[13..]) });
    let g = r.ground;
    vec![
        g.force.x, g.force.y, g.force.z, g.moment.x, g.moment.y, g.moment.z, g.cop.x, g.cop.y, g.cop.z, g.free_moment,
        r.hindfoot.force.y, r.toes.force.y, r.hindfoot.moment.z,
    ]
}

#[test]
fn exports_exactly_the_34_fmi2_functions() {
    let mut exported = exported_symbols(&so_path()).unwrap();
    exported.sort();
    let mut expected: Vec<String> = FMI2_FUNCTIONS.iter().map(|s| s.to_string()).collect();
    expected.sort();
    assert_eq!(exported, expected);
}

#[test]
#[cfg(unix)]
fn depends_on_nothing_beyond_the_c_runtime() {
    let needed = imported_libraries(&so_path()).unwrap();
    assert!(!needed.is_empty());
    // libgcc_s carries the unwinder that catch_unwind needs; the rest is glibc.
    let allowed = ["libc.so.6", "libm.so.6", "libgcc_s.so.1", "libpthread.so.0", "libdl.so.2", "ld-linux-x86-64.so.2"];
    for lib in needed {
        assert!(allowed.contains(&lib.as_str()), "unexpected dynamic dependency {lib}");
    }
    let out = std::process::Command::new("readelf").arg("-d").arg(so_path()).output().expect("readelf");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("NODELETE"), "the library must be linked -z nodelete:\n{text}");
}

#[test]
#[cfg(windows)]
fn depends_on_nothing_beyond_the_c_runtime() {
    let needed = imported_libraries(&so_path()).unwrap();
    assert!(!needed.is_empty());
    for lib in needed {
        assert!(WINDOWS_SYSTEM_DLLS.contains(&lib.to_ascii_lowercase().as_str()), "unexpected DLL dependency {lib}");
    }
}

#[test]
fn full_call_sequence_matches_the_library_called_directly() {
    let lib = library();
    let inst = instantiate(&lib, "right foot");
    assert_eq!(lib.version(), "2.0");
    assert_eq!(lib.types_platform(), "default");
    assert_eq!(inst.setup_experiment(None, 0.2, Some(2.25)), OK);
    assert_eq!(inst.enter_initialization_mode(), OK);
    assert_eq!(inst.set_real(&[vr("floor.height")], &[-0.005]), OK);
    assert_eq!(inst.exit_initialization_mode(), OK, "{}", inst.log_text());

    let mut parameters = ParameterSet::from_start_values();
    parameters.set_real("floor.height", -0.005).unwrap();
    let model = parameters.contact_model().unwrap();

    let inputs = vrs(&input_names().iter().map(String::as_str).collect::<Vec<_>>());
    let outputs = vrs(&OUTPUTS);
    let h = 0.0005;
    let mut peak = 0.0f64;
    for (k, (time, values)) in trial().iter().enumerate().step_by(7) {
        if k > 0 {
            // Every 7th sample: variable steps are the master's business, the FMU only checks them.
            let (status, t) = inst.get_real_status(2);
            assert_eq!(status, OK);
            assert!((t - time).abs() < 1e-9, "{t} vs {time}");
        }
        assert_eq!(inst.set_real(&inputs, values), OK);
        let (status, got) = inst.get_real(&outputs);
        assert_eq!(status, OK, "{}", inst.log_text());
        assert_eq!(got, library_outputs(&model, values), "at t = {time}");
        peak = peak.max(got[1]);
        let next = trial().get(k + 7).map_or(time + h, |s| s.0);
        assert_eq!(inst.do_step(*time, next - time, true), OK, "{}", inst.log_text());
    }
    assert!(peak > 300.0, "a stance was stepped through: peak vertical force {peak} N");
    let (status, contacts) = inst.get_integer(&[vr("contacts")]);
    assert_eq!(status, OK);
    assert!(contacts[0] >= 0);
    assert_eq!(inst.terminate(), OK);
    inst.free();
}

/// Each row: what to call, in which state, and the expected status.
#[test]
fn illegal_call_sequences_return_error_and_say_why() {
    let lib = library();
    type Call = fn(&Instance) -> Fmi2Status;
    let do_step: Call = |i| i.do_step(0.2, 0.001, true);
    let exit: Call = |i| i.exit_initialization_mode();
    let enter: Call = |i| i.enter_initialization_mode();
    let setup: Call = |i| i.setup_experiment(None, 0.2, None);
    let terminate: Call = |i| i.terminate();
    let get: Call = |i| i.get_real(&[vr("grf.force.y")]).0;
    let set_input: Call = |i| i.set_real(&[vr("hindfoot.position.x")], &[0.1]);
    let cancel: Call = |i| i.cancel_step();
    let status: Call = |i| i.get_status(0).0;
    // (preparation calls, illegal call, name)
    let cases: Vec<(Vec<Call>, Call, &str)> = vec![
        (vec![], do_step, "fmi2DoStep before initialization"),
        (vec![], exit, "fmi2ExitInitializationMode without enter"),
        (vec![], terminate, "fmi2Terminate in instantiated"),
        (vec![], get, "fmi2GetReal in instantiated"),
        (vec![], status, "fmi2GetStatus in instantiated"),
        (vec![setup, enter], enter, "fmi2EnterInitializationMode twice"),
        (vec![setup, enter], setup, "fmi2SetupExperiment in initialization mode"),
        (vec![setup, enter], do_step, "fmi2DoStep in initialization mode"),
        (vec![setup, enter, exit], exit, "fmi2ExitInitializationMode twice"),
        (vec![setup, enter, exit], setup, "fmi2SetupExperiment after initialization"),
        (vec![setup, enter, exit], cancel, "fmi2CancelStep without a pending step"),
        (vec![setup, enter, exit, terminate], do_step, "fmi2DoStep after terminate"),
        (vec![setup, enter, exit, terminate], set_input, "fmi2SetReal after terminate"),
        (vec![setup, enter, exit, terminate], terminate, "fmi2Terminate twice"),
    ];
    for (preparation, call, name) in cases {
        let inst = instantiate(&lib, name);
        for p in &preparation {
            assert_eq!(p(&inst), OK, "{name}: preparation failed: {}", inst.log_text());
        }
        inst.clear_logs();
        assert_eq!(call(&inst), ERROR, "{name}");
        let logs = inst.logs();
        assert_eq!(logs.len(), 1, "{name}: {logs:?}");
        assert_eq!(logs[0].status, ERROR, "{name}");
        assert_eq!(logs[0].category, "logStatusError", "{name}");
        assert!(logs[0].message.starts_with("fmi2"), "{name}: {}", logs[0].message);
    }
}

#[test]
fn nan_input_unknown_reference_and_negative_radius_are_errors_naming_them() {
    let lib = library();
    let inst = started(&lib, "bad inputs");
    let x = vr("hindfoot.position.x");
    assert_eq!(inst.set_real(&[x], &[0.25]), OK);
    inst.clear_logs();
    assert_eq!(inst.set_real(&[x], &[f64::NAN]), ERROR);
    let message = inst.log_text();
    assert!(message.contains("hindfoot.position.x") && message.contains("NaN"), "{message}");
    assert_eq!(inst.get_real(&[x]).1, vec![0.25], "the rejected value must not be stored");

    inst.clear_logs();
    assert_eq!(inst.set_real(&[99_999], &[1.0]), ERROR);
    assert!(inst.log_text().contains("unknown value reference 99999"), "{}", inst.log_text());
    assert_eq!(inst.get_real(&[99_999]).0, ERROR);

    let custom = instantiate(&lib, "custom spheres");
    assert_eq!(custom.set_string(&[vr("spheres.preset")], &["custom"]), OK);
    assert_eq!(custom.set_integer(&[vr("spheres.count")], &[1]), OK);
    custom.clear_logs();
    assert_eq!(custom.set_real(&[vr("sphere[1].radius")], &[-0.01]), ERROR);
    let message = custom.log_text();
    assert!(message.contains("sphere[1].radius") && message.contains("-0.01"), "{message}");
}

#[test]
fn parameters_outputs_and_quaternions_are_checked() {
    let lib = library();
    let inst = started(&lib, "checks");
    inst.clear_logs();
    assert_eq!(inst.set_integer(&[vr("contact.normal_law")], &[1]), ERROR, "fixed parameter after initialization");
    assert!(inst.log_text().contains("contact.normal_law is a fixed parameter"), "{}", inst.log_text());
    assert_eq!(inst.set_real(&[vr("grf.force.y")], &[1.0]), ERROR, "outputs cannot be set");
    assert_eq!(inst.set_real(&[vr("floor.height")], &[-0.01]), OK, "tunable parameter while stepping");
    assert_eq!(inst.set_string(&[vr("spheres.preset")], &["custom"]), ERROR);

    let q = vrs(&["toes.orientation.w", "toes.orientation.x", "toes.orientation.y", "toes.orientation.z"]);
    assert_eq!(inst.set_real(&q, &[0.0; 4]), OK);
    inst.clear_logs();
    assert_eq!(inst.do_step(0.2, 0.001, true), ERROR);
    assert!(inst.log_text().contains("toes.orientation"), "{}", inst.log_text());
    assert_eq!(inst.get_real(&[vr("grf.force.y")]).0, ERROR);
    // Nothing was lost: with a valid quaternion the same step goes through.
    assert_eq!(inst.set_real(&q, &[2.0, 0.0, 0.0, 0.0]), OK);
    assert_eq!(inst.do_step(0.2, 0.001, true), OK, "{}", inst.log_text());

    let unknown = instantiate(&lib, "unknown preset");
    assert_eq!(unknown.set_string(&[vr("spheres.preset")], &["flat-foot"]), OK);
    assert_eq!(unknown.setup_experiment(None, 0.0, None), OK);
    assert_eq!(unknown.enter_initialization_mode(), OK);
    unknown.clear_logs();
    assert_eq!(unknown.exit_initialization_mode(), ERROR);
    assert!(unknown.log_text().contains("spheres.preset = \"flat-foot\""), "{}", unknown.log_text());
}

#[test]
fn instantiate_checks_guid_type_and_accepts_the_resource_uri_forms() {
    let lib = library();
    let wrong = Instance::instantiate(&lib, "wrong guid", "{00000000-0000-0000-0000-000000000000}", None, false, false);
    assert!(wrong.is_err_and(|e| e.contains("does not match")));
    // file:///..., file:/... and file://localhost/... (the Windows forms: tests/resource_location.rs).
    let uri = fmi2_host::file_uri(&std::env::temp_dir().join("with space").join("resources"));
    let path = uri.strip_prefix("file://").unwrap();
    for uri in [uri.clone(), format!("file:{path}"), format!("file://localhost{path}")] {
        let inst = Instance::instantiate(&lib, "uri", &guid(), Some(&uri), false, false).unwrap();
        assert!(inst.logs().is_empty(), "{uri}: {}", inst.log_text());
    }
    let empty = Instance::instantiate(&lib, "empty uri", &guid(), Some(""), false, false).unwrap();
    assert!(empty.logs().is_empty());
}

#[test]
fn two_instances_are_independent_and_the_logger_gets_the_environment() {
    let lib = library();
    let a = started(&lib, "a");
    let b = started(&lib, "b");
    let inputs = vrs(&input_names().iter().map(String::as_str).collect::<Vec<_>>());
    let mid_stance = &trial()[700].1;
    assert_eq!(a.set_real(&inputs, mid_stance), OK);
    assert_eq!(b.set_real(&inputs, mid_stance), OK);
    assert_eq!(b.set_real(&[vr("floor.height")], &[-0.004]), OK);
    let fy = [vr("grf.force.y")];
    let fa = a.get_real(&fy).1[0];
    let fb = b.get_real(&fy).1[0];
    assert!(fa > fb && fb > 0.0, "a lower floor carries less: {fa} vs {fb}");
    assert_eq!(a.get_real(&fy).1[0], fa, "b's parameter did not leak into a");

    a.clear_logs();
    assert_eq!(a.set_real(&[vr("hindfoot.velocity.x")], &[f64::INFINITY]), ERROR);
    let logs = a.logs();
    assert_eq!(logs.len(), 1);
    assert_eq!(logs[0].environment, a.environment());
    assert_eq!(logs[0].instance_name, "a");
    assert!(b.logs().iter().all(|r| r.status != ERROR));
}

/// Hosts free the library while their worker threads live on (FMPy's dlclose, libcosim's
/// pools): the threads must exit cleanly afterwards.
#[test]
fn library_unloaded_before_its_host_threads_exit() {
    // A copy of its own: the other tests of this process load the FMU's binary at the same time,
    // and the loader unloads a library only when its last handle is closed.
    let copy = std::env::temp_dir().join(format!("footcontact-unload-{}", std::process::id()));
    std::fs::create_dir_all(&copy).unwrap();
    let copy = copy.join(so_path().file_name().unwrap());
    std::fs::copy(so_path(), &copy).unwrap();
    let lib = Arc::new(fmi2_host::FmuLibrary::load(&copy).unwrap());
    let (done_tx, done_rx) = mpsc::channel();
    let mut exits = Vec::new();
    let mut workers = Vec::new();
    for n in 0..2 {
        let lib = Arc::clone(&lib);
        let done = done_tx.clone();
        let (exit_tx, exit_rx) = mpsc::channel::<()>();
        exits.push(exit_tx);
        workers.push(std::thread::spawn(move || {
            let inst = started(&lib, &format!("worker {n}"));
            let inputs = vrs(&input_names().iter().map(String::as_str).collect::<Vec<_>>());
            let mut t = 0.2;
            for (_, values) in trial().iter().take(400) {
                assert_eq!(inst.set_real(&inputs, values), OK);
                assert_eq!(inst.get_real(&[vr("grf.force.y")]).0, OK);
                assert_eq!(inst.do_step(t, 0.0005, true), OK);
                t += 0.0005;
            }
            inst.free();
            drop(lib);
            done.send(()).unwrap();
            exit_rx.recv().unwrap();
        }));
    }
    for _ in 0..2 {
        done_rx.recv().unwrap();
    }
    let lib = Arc::try_unwrap(lib).expect("the workers dropped theirs");
    lib.close().unwrap();
    // Linux keeps the code mapped (-z nodelete), so the threads' thread-local destructors
    // still have code to run. Windows unmaps the DLL: its thread-local destructors are called
    // by its TLS callback, which the loader no longer calls for an unloaded DLL, so nothing
    // of it runs when the threads exit.
    assert_eq!(library_is_loaded(&copy), cfg!(unix), "{} after unloading", copy.display());
    for e in exits {
        e.send(()).unwrap();
    }
    for w in workers {
        w.join().expect("worker thread exited cleanly after the library was unloaded");
    }
    // Loaded again, the library starts afresh and steps.
    let lib = Arc::new(fmi2_host::FmuLibrary::load(&copy).unwrap());
    let inst = started(&lib, "after unloading");
    assert_eq!(inst.set_real(&vrs(&input_names().iter().map(String::as_str).collect::<Vec<_>>()), &trial()[700].1), OK);
    assert_eq!(inst.do_step(0.2, 0.0005, true), OK, "{}", inst.log_text());
    assert!(inst.get_real(&[vr("grf.force.y")]).1[0] > 100.0);
    drop(inst);
    Arc::try_unwrap(lib).expect("one handle").close().unwrap();
    std::fs::remove_dir_all(copy.parent().unwrap()).unwrap();
}
