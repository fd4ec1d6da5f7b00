//! Bad inputs through the C ABI: every one gives fmi2Error with a logged message that names the
//! variable (or argument) and the value, or a documented finite result (docs/guide.md,
//! "Robustness: bad calls and bad input"); never a crash, a hang or a NaN output, and the instance steps on afterwards.

mod common;

use common::oracle::{null_values, Function};
use common::*;
use fmi2_host::{host_logger_callback, Fmi2CallbackFunctions, Fmi2Status, Instance, FMI2_CO_SIMULATION, FMI2_MODEL_EXCHANGE};
use model_description::{variables, variables_of, Causality, Variability};

/// An instance stepping, at t = 0.2 + 0.001 after one step, with the mid-stance sample set.
fn stepping(lib: &std::sync::Arc<fmi2_host::FmuLibrary>, name: &str) -> Instance {
    let inst = instantiate(lib, name);
    assert_eq!(inst.setup_experiment(None, 0.2, None), OK);
    assert_eq!(inst.enter_initialization_mode(), OK);
    assert_eq!(inst.exit_initialization_mode(), OK);
    set_mid_stance(&inst);
    assert_eq!(inst.do_step(0.2, 0.001, true), OK);
    inst
}

fn input_vrs() -> Vec<u32> {
    vrs(&input_names().iter().map(String::as_str).collect::<Vec<_>>())
}

fn set_mid_stance(inst: &Instance) {
    assert_eq!(inst.set_real(&input_vrs(), &trial()[700].1), OK, "{}", inst.log_text());
}

/// Every Real output of FootContact.
fn real_outputs() -> Vec<u32> {
    variables_of(Fmu::Contact)
        .iter()
        .filter(|v| v.causality == Causality::Output && v.var_type == model_description::VariableType::Real)
        .map(|v| v.value_reference)
        .collect()
}

/// All outputs finite (the FMU never hands out NaN or ±inf).
fn outputs_finite(inst: &Instance) -> Result<Vec<f64>, String> {
    let outs = real_outputs();
    let (status, values) = inst.get_real(&outs);
    if status != OK {
        return Err(format!("fmi2GetReal of the outputs: {status}: {}", inst.log_text()));
    }
    match outs.iter().zip(&values).find(|(_, x)| !x.is_finite()) {
        Some((&vr, x)) => Err(format!("{} = {x}", variables()[vr as usize].name)),
        None => Ok(values),
    }
}

/// After a bad input: good inputs and a step at the current time go through, outputs finite.
fn steps_on(inst: &Instance, what: &str) {
    set_mid_stance(inst);
    let (status, t) = inst.get_real_status(2);
    assert_eq!(status, OK, "{what}");
    assert_eq!(inst.do_step(t, 0.0005, true), OK, "{what}: {}", inst.log_text());
    outputs_finite(inst).unwrap_or_else(|e| panic!("{what}: {e}"));
}

/// The call's status and one logged error that contains every piece of `expected`.
fn assert_refused(inst: &Instance, status: Fmi2Status, what: &str, expected: &[&str]) {
    assert_eq!(status, ERROR, "{what}: {}", inst.log_text());
    let logs = inst.logs();
    assert!(
        logs.iter().any(|r| r.status == ERROR && r.category == "logStatusError" && expected.iter().all(|e| r.message.contains(e))),
        "{what}: no logged error with {expected:?}: {logs:?}"
    );
    inst.clear_logs();
}

#[test]
fn nan_and_infinite_inputs_are_refused_and_nothing_is_stored() {
    let lib = library();
    let inst = stepping(&lib, "non-finite inputs");
    for (name, value, shown) in [
        ("hindfoot.position.x", f64::NAN, "NaN"),
        ("toes.velocity.y", f64::INFINITY, "inf"),
        ("hindfoot.angular_velocity.z", f64::NEG_INFINITY, "-inf"),
        ("toes.orientation.w", f64::NAN, "NaN"),
    ] {
        let before = inst.get_real(&[vr(name)]).1[0];
        inst.clear_logs();
        // In a batch with good values: all or nothing.
        let status = inst.set_real(&vrs(&["hindfoot.position.z", name]), &[0.5, value]);
        assert_refused(&inst, status, name, &[name, shown, "not a finite number"]);
        assert_eq!(inst.get_real(&[vr(name)]).1[0].to_bits(), before.to_bits(), "{name} kept");
        assert_ne!(inst.get_real(&[vr("hindfoot.position.z")]).1[0], 0.5, "{name}: the good value of the batch was not stored");
        steps_on(&inst, name);
    }
}

/// 1e300 is a finite number: the FMU takes it, and either the result is finite or the
/// evaluation is refused, naming the output that overflows and the largest input.
#[test]
fn huge_finite_inputs_give_finite_outputs_or_a_clear_error() {
    let lib = library();
    for (name, value, overflows) in [
        // Far above the floor: no contact of the hindfoot, the toes carry on.
        ("hindfoot.position.y", 1e300, false),
        // A sphere 1e300 m deep: the normal force overflows.
        ("hindfoot.position.y", -1e300, true),
        ("toes.position.y", -1e100, true),
        // Slip of 1e300 m/s overflows the velocity norm.
        ("hindfoot.velocity.y", -1e300, false),
        ("hindfoot.position.x", 1e300, false),
        ("hindfoot.orientation.w", 1e300, false),
        ("toes.angular_velocity.z", 1e300, false),
    ] {
        let what = format!("{name} = {value:e}");
        let inst = stepping(&lib, &what);
        assert_eq!(inst.set_real(&[vr(name)], &[value]), OK, "{what}: finite inputs are taken");
        let result = outputs_finite(&inst);
        if overflows {
            assert!(result.is_err(), "{what}: {result:?}");
            assert_refused(&inst, inst.get_real(&[vr("grf.force.y")]).0, &what, &["fmi2GetReal", "overflow", &format!("{name} = {value:?}")]);
            let (_, t) = inst.get_real_status(2);
            assert_refused(&inst, inst.do_step(t, 0.0005, true), &what, &["fmi2DoStep", "overflow"]);
        } else if let Err(e) = result {
            // Not a documented overflow: every output must stay finite.
            panic!("{what}: {e}");
        }
        steps_on(&inst, &what);
    }
}

/// A foot 1 m below the floor is no error: the force laws have no saturation, the result is
/// large and finite (documented in docs/guide.md).
#[test]
fn a_foot_one_metre_below_the_floor_gives_a_large_finite_force() {
    let lib = library();
    let inst = stepping(&lib, "1 m below");
    let sample = trial()[700].1;
    let mut deep = sample;
    deep[1] -= 1.0;
    deep[14] -= 1.0;
    assert_eq!(inst.set_real(&input_vrs(), &deep), OK);
    let values = outputs_finite(&inst).unwrap();
    let fy = values[real_outputs().iter().position(|&v| v == vr("grf.force.y")).unwrap()];
    // 6 Hertz spheres about 1 m deep: F = (√2/3) E √R δ^1.5 ≈ 8.8e4 N each.
    assert!(fy > 3e5 && fy < 1e6, "grf.force.y = {fy}");
    let (_, t) = inst.get_real_status(2);
    assert_eq!(inst.do_step(t, 0.0005, true), OK, "{}", inst.log_text());
}

/// Zero quaternions are taken when set (a master may set the four parts in separate calls) and
/// refused when used: the step and the outputs say which segment.
#[test]
fn zero_quaternion_is_refused_when_used_and_a_scaled_one_is_normalised() {
    let lib = library();
    let inst = stepping(&lib, "quaternions");
    let q = vrs(&["hindfoot.orientation.w", "hindfoot.orientation.x", "hindfoot.orientation.y", "hindfoot.orientation.z"]);
    let good = trial()[700].1[3..7].to_vec();
    assert_eq!(inst.set_real(&q, &[0.0; 4]), OK);
    inst.clear_logs();
    assert_refused(&inst, inst.do_step(0.201, 0.0005, true), "zero quaternion, step", &["fmi2DoStep", "hindfoot.orientation", "zero norm"]);
    assert_refused(&inst, inst.get_real(&[vr("grf.force.y")]).0, "zero quaternion, output", &["fmi2GetReal", "hindfoot.orientation"]);
    assert_eq!(inst.get_real(&[vr("floor.height")]).0, OK, "parameters stay readable");
    let reference = {
        assert_eq!(inst.set_real(&q, &good), OK);
        outputs_finite(&inst).unwrap()
    };
    let scaled: Vec<f64> = good.iter().map(|x| 3.0 * x).collect();
    assert_eq!(inst.set_real(&q, &scaled), OK);
    let got = outputs_finite(&inst).unwrap();
    for (a, b) in got.iter().zip(&reference) {
        assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "a scaled quaternion is normalised: {a} vs {b}");
    }
    steps_on(&inst, "quaternions");
}

#[test]
fn unknown_value_references_are_refused_by_every_get_and_set() {
    let lib = library();
    let inst = stepping(&lib, "unknown vr");
    let n = variables().len() as u32;
    for bad in [n, n + 1, 99_999, u32::MAX] {
        let shown = format!("unknown value reference {bad}");
        let v = [bad];
        let cases: [(&str, Fmi2Status); 8] = [
            ("fmi2GetReal", inst.get_real(&v).0),
            ("fmi2GetInteger", inst.get_integer(&v).0),
            ("fmi2GetBoolean", inst.get_boolean(&v).0),
            ("fmi2GetString", inst.get_string(&v).0),
            ("fmi2SetReal", inst.set_real(&v, &[0.0])),
            ("fmi2SetInteger", inst.set_integer(&v, &[1])),
            ("fmi2SetBoolean", inst.set_boolean(&v, &[true])),
            ("fmi2SetString", inst.set_string(&v, &["x"])),
        ];
        for (function, status) in cases {
            assert_eq!(status, ERROR, "{function}({bad})");
        }
        let logs = inst.logs();
        assert_eq!(logs.iter().filter(|r| r.status == ERROR && r.message.contains(&shown)).count(), 8, "{logs:?}");
        inst.clear_logs();
    }
    steps_on(&inst, "unknown vr");
}

/// The other FMU's variables share the binary's table but not the instance's interface: each
/// get and set of one is refused, naming it and the FMU, and changes nothing.
#[test]
fn the_other_fmus_value_references_are_refused_by_every_get_and_set() {
    let (contact, dynamics) = (library(), library_of(Fmu::Dynamics));
    let foot_contact = stepping(&contact, "FootContact");
    let foot_dynamics = instantiate_fmu(&dynamics, Fmu::Dynamics, "FootDynamics");
    assert_eq!(foot_dynamics.setup_experiment(None, 0.0, None), OK);
    assert_eq!(foot_dynamics.enter_initialization_mode(), OK);
    assert_eq!(foot_dynamics.exit_initialization_mode(), OK, "{}", foot_dynamics.log_text());
    assert_eq!(foot_dynamics.do_step(0.0, 0.001, true), OK, "{}", foot_dynamics.log_text());
    let cases = [
        (&foot_contact, ["knee.position.x", "mtp.angle", "dynamics.formulation", "chain.mtp_axis.x"], "FootContact"),
        (&foot_dynamics, ["hindfoot.position.x", "toes.angular_velocity.z", "coupling.mobility[1,1]", "cosimulation.max_substep"], "FootDynamics"),
    ];
    for (inst, names, fmu) in cases {
        for name in names {
            let v = [vr(name)];
            let shown = format!("value reference {} ({name}) is not a variable of {fmu}", v[0]);
            let statuses = [
                ("fmi2GetReal", inst.get_real(&v).0),
                ("fmi2GetInteger", inst.get_integer(&v).0),
                ("fmi2SetReal", inst.set_real(&v, &[0.5])),
                ("fmi2SetInteger", inst.set_integer(&v, &[1])),
                ("fmi2SetRealInputDerivatives", inst.set_real_input_derivatives(&v, &[1], &[1.0])),
                ("fmi2GetRealOutputDerivatives", inst.get_real_output_derivatives(&v, &[1]).0),
                ("fmi2GetDirectionalDerivative", inst.get_directional_derivative(&v, &v, &[1.0]).0),
            ];
            for (function, status) in statuses {
                assert_eq!(status, ERROR, "{fmu}: {function}({name})");
            }
            let logs = inst.logs();
            assert_eq!(logs.iter().filter(|r| r.status == ERROR && r.message.contains(&shown)).count(), statuses.len(), "{shown}: {logs:?}");
            inst.clear_logs();
        }
        // A batch with one such value reference sets none of the others.
        let floor = [vr("floor.height")];
        let before = inst.get_real(&floor).1[0];
        assert_eq!(inst.set_real(&[floor[0], vr(names[0])], &[before + 0.01, 0.0]), ERROR);
        assert_eq!(inst.get_real(&floor), (OK, vec![before]), "{fmu}");
    }
    steps_on(&foot_contact, "the other FMU's value references");
}

#[test]
fn null_arrays_with_a_length_are_refused() {
    let lib = library();
    let inst = stepping(&lib, "null arrays");
    let x = [vr("hindfoot.position.x")];
    for f in [Function::GetReal, Function::GetInteger, Function::GetBoolean, Function::GetString, Function::SetReal, Function::SetInteger, Function::SetBoolean, Function::SetString] {
        assert_refused(&inst, null_values(&inst, f, &x), &format!("{f:?} value NULL"), &["value is NULL but its length is 1"]);
    }
    let lib = inst.library();
    let c = inst.raw_component();
    let mut real = 0.0;
    let one = 1.0;
    let mut state = std::ptr::null_mut();
    // SAFETY: the NULL arrays are what is tested; every other pointer is valid.
    let statuses = unsafe {
        [
            ("vr NULL (get)", (lib.fmi2GetReal)(c, std::ptr::null(), 3, &mut real)),
            ("vr NULL (set)", (lib.fmi2SetReal)(c, std::ptr::null(), 2, &one)),
            ("categories NULL", (lib.fmi2SetDebugLogging)(c, 1, 2, std::ptr::null())),
            ("status value NULL", (lib.fmi2GetRealStatus)(c, 2, std::ptr::null_mut())),
            ("status value NULL", (lib.fmi2GetStatus)(c, 0, std::ptr::null_mut())),
            ("state NULL", (lib.fmi2GetFMUstate)(c, std::ptr::null_mut())),
            ("bytes NULL", (lib.fmi2DeSerializeFMUstate)(c, std::ptr::null(), 16, &mut state)),
        ]
    };
    for (what, status) in statuses {
        assert_eq!(status, ERROR, "{what}: {}", inst.log_text());
    }
    // A NULL string among the values of fmi2SetString / fmi2SetDebugLogging.
    let null_string: [*const std::ffi::c_char; 1] = [std::ptr::null()];
    let preset = [vr("spheres.preset")];
    let fresh = instantiate(&lib_arc(&inst), "null string");
    // SAFETY: one value reference, one (NULL) string.
    let status = unsafe { (lib.fmi2SetString)(fresh.raw_component(), preset.as_ptr(), 1, null_string.as_ptr()) };
    assert_refused(&fresh, status, "NULL string", &["fmi2SetString", "value[0] is NULL"]);
    // SAFETY: one (NULL) category.
    let status = unsafe { (lib.fmi2SetDebugLogging)(fresh.raw_component(), 1, 1, null_string.as_ptr()) };
    assert_refused(&fresh, status, "NULL category", &["fmi2SetDebugLogging", "categories[0] is NULL"]);
    assert_eq!(fresh.setup_experiment(None, 0.2, None), OK);
    assert_eq!(fresh.enter_initialization_mode(), OK);
    assert_eq!(fresh.get_string(&preset).1, vec!["opensim-moco-6".to_string()], "nothing was stored");
    steps_on(&inst, "null arrays");
}

fn lib_arc(inst: &Instance) -> std::sync::Arc<fmi2_host::FmuLibrary> {
    std::sync::Arc::clone(inst.library())
}

/// Every fixed parameter of the table: settable until fmi2ExitInitializationMode, refused
/// (and kept) afterwards.
#[test]
fn fixed_parameters_are_refused_after_initialization() {
    let lib = library();
    let inst = stepping(&lib, "fixed");
    let fixed: Vec<_> = variables_of(Fmu::Contact).iter().filter(|v| v.causality == Causality::Parameter && v.variability == Variability::Fixed).collect();
    assert!(fixed.len() >= 6 + model_description::MAX_SPHERES, "{}", fixed.len());
    for v in fixed {
        let r = [v.value_reference];
        let status = match v.var_type.access() {
            model_description::VariableType::Integer => {
                let before = inst.get_integer(&r).1[0];
                let s = inst.set_integer(&r, &[before]);
                assert_eq!(inst.get_integer(&r).1[0], before);
                s
            }
            model_description::VariableType::String => inst.set_string(&r, &["custom"]),
            model_description::VariableType::Real => inst.set_real(&r, &[0.0]),
            model_description::VariableType::Boolean => inst.set_boolean(&r, &[true]),
            other => panic!("{other:?}"),
        };
        assert_refused(&inst, status, &v.name, &[&v.name, "fixed parameter", "fmi2ExitInitializationMode"]);
    }
    assert_eq!(inst.get_string(&[vr("spheres.preset")]).1[0], "opensim-moco-6");
    // Before the end of initialization the same calls are legal.
    let init = instantiate(&lib, "fixed, in initialization");
    assert_eq!(init.setup_experiment(None, 0.2, None), OK);
    assert_eq!(init.enter_initialization_mode(), OK);
    assert_eq!(init.set_integer(&[vr("contact.normal_law")], &[1]), OK);
    assert_eq!(init.set_string(&[vr("spheres.preset")], &["foot-model-paper-9"]), OK);
    assert_eq!(init.exit_initialization_mode(), OK, "{}", init.log_text());
    steps_on(&inst, "fixed");
    steps_on(&init, "fixed, in initialization");
}

#[test]
fn wrong_types_outputs_and_out_of_range_values_are_refused() {
    let lib = library();
    let inst = instantiate(&lib, "types");
    assert_refused(&inst, inst.set_real(&[vr("spheres.count")], &[3.0]), "Integer via fmi2SetReal", &["fmi2SetReal", "spheres.count", "is Integer, not Real"]);
    assert_refused(&inst, inst.set_real(&[vr("contact.normal_law")], &[1.0]), "Enumeration via fmi2SetReal", &["contact.normal_law", "not Real"]);
    assert_refused(&inst, inst.set_real(&[vr("spheres.preset")], &[1.0]), "String via fmi2SetReal", &["spheres.preset", "is String, not Real"]);
    assert_refused(&inst, inst.set_integer(&[vr("floor.height")], &[0]), "Real via fmi2SetInteger", &["fmi2SetInteger", "floor.height", "is Real, not Integer"]);
    assert_refused(&inst, inst.set_boolean(&[vr("floor.height")], &[true]), "Real via fmi2SetBoolean", &["fmi2SetBoolean", "floor.height", "not Boolean"]);
    assert_refused(&inst, inst.set_string(&[vr("spheres.count")], &["3"]), "Integer via fmi2SetString", &["fmi2SetString", "spheres.count", "not String"]);
    assert_refused(&inst, inst.set_real(&[vr("grf.force.y")], &[1.0]), "output via fmi2SetReal", &["grf.force.y", "is an output"]);
    assert_refused(&inst, inst.set_integer(&[vr("contacts")], &[1]), "output via fmi2SetInteger", &["contacts", "is an output"]);
    assert_refused(&inst, inst.set_real(&[vr("floor.height")], &[11.0]), "out of range", &["floor.height = 11", "outside its range [-10, 10]"]);
    assert_refused(&inst, inst.set_real(&[vr("normal.opensim.stiffness")], &[1e300]), "1e300 parameter", &["normal.opensim.stiffness", "outside its range"]);
    assert_refused(&inst, inst.set_real(&[vr("sphere[2].radius")], &[-0.01]), "negative radius", &["sphere[2].radius = -0.01", "outside"]);
    assert_refused(&inst, inst.set_integer(&[vr("contact.friction_law")], &[7]), "not an enumeration item", &["contact.friction_law = 7"]);
    assert_refused(&inst, inst.set_integer(&[vr("spheres.count")], &[17]), "count out of range", &["spheres.count = 17", "outside its range [0, 16]"]);
    assert_eq!(inst.setup_experiment(None, 0.2, None), OK);
    assert_eq!(inst.enter_initialization_mode(), OK);
    assert_refused(&inst, inst.get_real(&[vr("grf.cop_valid")]).0, "Boolean via fmi2GetReal", &["fmi2GetReal", "grf.cop_valid", "not Real"]);
    assert_refused(&inst, inst.get_integer(&[vr("grf.force.y")]).0, "Real via fmi2GetInteger", &["fmi2GetInteger", "grf.force.y", "not Integer"]);
    assert_refused(&inst, inst.get_boolean(&[vr("contacts")]).0, "Integer via fmi2GetBoolean", &["fmi2GetBoolean", "contacts", "not Boolean"]);
    assert_refused(&inst, inst.get_string(&[vr("floor.height")]).0, "Real via fmi2GetString", &["fmi2GetString", "floor.height", "not String"]);
    // The good calls still go through, with the start values kept.
    assert_eq!(inst.get_real(&[vr("floor.height")]), (OK, vec![0.0]));
    assert_eq!(inst.get_integer(&[vr("contact.friction_law")]).1, vec![3]);
    assert_eq!(inst.exit_initialization_mode(), OK, "{}", inst.log_text());
    set_mid_stance(&inst);
    assert_eq!(inst.do_step(0.2, 0.0005, true), OK);
}

#[test]
fn bad_experiment_and_step_arguments_are_refused() {
    let lib = library();
    let inst = instantiate(&lib, "experiment");
    assert_refused(&inst, inst.setup_experiment(None, f64::NAN, None), "NaN start", &["fmi2SetupExperiment", "startTime = NaN"]);
    assert_refused(&inst, inst.setup_experiment(None, 1.0, Some(0.5)), "stop before start", &["stopTime = 0.5", "before startTime = 1"]);
    assert_refused(&inst, inst.setup_experiment(None, f64::INFINITY, None), "infinite start", &["startTime = inf"]);
    let inst = stepping(&lib, "steps");
    for (current, step, expected) in [
        (f64::NAN, 0.001, "currentCommunicationPoint = NaN"),
        (0.201, -0.001, "communicationStepSize = -0.001"),
        (0.201, f64::INFINITY, "communicationStepSize = inf"),
        (0.201, f64::NAN, "communicationStepSize = NaN"),
        (0.5, 0.001, "does not match the FMU's time"),
        (0.2, 0.001, "does not match"),
    ] {
        assert_refused(&inst, inst.do_step(current, step, true), expected, &["fmi2DoStep", expected]);
    }
    steps_on(&inst, "steps");
    let bounded = instantiate(&lib, "stop time");
    assert_eq!(bounded.setup_experiment(None, 0.0, Some(0.001)), OK);
    assert_eq!(bounded.enter_initialization_mode(), OK);
    assert_eq!(bounded.exit_initialization_mode(), OK);
    assert_refused(&bounded, bounded.do_step(0.0, 0.01, true), "past the stop time", &["fmi2DoStep", "stopTime = 0.001"]);
    assert_eq!(bounded.do_step(0.0, 0.001, true), OK);
}

/// A zero communication step (forbidden by FMI 2.0, sent by masters that propagate values that
/// way): fmi2Warning saying so, the outputs of the current inputs at the current time, time and
/// state not advanced; at a wrong time, or with inputs that leave the outputs undefined, fmi2Error.
#[test]
fn a_zero_step_evaluates_in_place_with_a_warning() {
    let lib = library();
    let inst = stepping(&lib, "zero step");
    let (_, t) = inst.get_real_status(2);
    let mut moved = trial()[760].1;
    moved[1] -= 0.002;
    assert_eq!(inst.set_real(&input_vrs(), &moved), OK);
    let expected = outputs_finite(&inst).unwrap();
    inst.clear_logs();
    assert_eq!(inst.do_step(t, 0.0, true), WARNING, "{}", inst.log_text());
    let logs = inst.logs();
    assert!(
        logs.iter().any(|r| r.status == WARNING
            && r.category == "logStatusWarning"
            && r.message.contains("communicationStepSize = 0")
            && r.message.contains("not allowed by FMI 2.0")
            && r.message.contains("time not advanced")),
        "{logs:?}"
    );
    assert_eq!(inst.get_real_status(2), (OK, t), "the time stays");
    assert_eq!(outputs_finite(&inst).unwrap(), expected, "the outputs of the current inputs");
    inst.clear_logs();
    assert_refused(&inst, inst.do_step(t + 0.01, 0.0, true), "zero step at a wrong time", &["fmi2DoStep", "does not match the FMU's time"]);
    let w = vrs(&["toes.orientation.w", "toes.orientation.x", "toes.orientation.y", "toes.orientation.z"]);
    assert_eq!(inst.set_real(&w, &[0.0; 4]), OK);
    assert_refused(&inst, inst.do_step(t, 0.0, true), "zero step, zero quaternion", &["fmi2DoStep", "toes.orientation"]);
    steps_on(&inst, "after zero steps");
}

#[test]
fn bad_instantiate_arguments_give_null_and_no_crash() {
    let lib = library();
    let guid = std::ffi::CString::new(guid()).unwrap();
    let name = c"bad instantiate";
    let wrong_guid = c"{00000000-0000-0000-0000-000000000000}";
    let callbacks = Fmi2CallbackFunctions {
        logger: Some(host_logger_callback()),
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: std::ptr::null_mut(),
    };
    let silent = Fmi2CallbackFunctions { logger: None, ..callbacks };
    let null = std::ptr::null();
    // SAFETY: every pointer is valid or NULL; NULL and wrong arguments are what is tested.
    unsafe {
        let cases = [
            ("NULL instanceName", (lib.fmi2Instantiate)(null, FMI2_CO_SIMULATION, guid.as_ptr(), null, &callbacks, 0, 0)),
            ("NULL GUID", (lib.fmi2Instantiate)(name.as_ptr(), FMI2_CO_SIMULATION, null, null, &callbacks, 0, 0)),
            ("wrong GUID", (lib.fmi2Instantiate)(name.as_ptr(), FMI2_CO_SIMULATION, wrong_guid.as_ptr(), null, &callbacks, 0, 0)),
            ("Model Exchange", (lib.fmi2Instantiate)(name.as_ptr(), FMI2_MODEL_EXCHANGE, guid.as_ptr(), null, &callbacks, 0, 0)),
            ("fmuType 7", (lib.fmi2Instantiate)(name.as_ptr(), 7, guid.as_ptr(), null, &callbacks, 0, 0)),
            ("NULL callbacks", (lib.fmi2Instantiate)(name.as_ptr(), FMI2_CO_SIMULATION, guid.as_ptr(), null, std::ptr::null(), 0, 0)),
        ];
        for (what, component) in cases {
            assert!(component.is_null(), "{what}");
        }
        // No logger at all: the FMU works and reports nothing.
        let c = (lib.fmi2Instantiate)(name.as_ptr(), FMI2_CO_SIMULATION, guid.as_ptr(), null, &silent, 0, 1);
        assert!(!c.is_null());
        assert_eq!((lib.fmi2DoStep)(c, 0.0, 0.1, 1), ERROR, "refused, silently");
        assert_eq!((lib.fmi2SetupExperiment)(c, 0, 0.0, 0.0, 0, 0.0), OK);
        (lib.fmi2FreeInstance)(c);
    }
    let messages: Vec<String> = fmi2_host::stray_logs().into_iter().map(|r| r.message).collect();
    for expected in ["instanceName is NULL", "does not match this binary's GUID", "fmuType = 0", "fmuType = 7"] {
        assert!(messages.iter().any(|m| m.contains(expected)), "{expected}: {messages:?}");
    }
    // The wrong GUID's message names it and the GUIDs of both FMUs the binary serves.
    let [contact, dynamics] = Fmu::ALL.map(model_description::guid);
    let wrong = wrong_guid.to_str().unwrap();
    assert!(messages.iter().any(|m| m.contains(wrong) && m.contains(&contact) && m.contains(&dynamics)), "{messages:?}");
}

#[test]
fn unknown_log_categories_are_refused_naming_them() {
    let lib = library();
    let inst = instantiate(&lib, "categories");
    assert_refused(&inst, inst.set_debug_logging(true, &["logEvents", "logEverything"]), "unknown category", &["fmi2SetDebugLogging", "\"logEverything\" is not declared"]);
    assert_eq!(inst.set_debug_logging(true, &["logEvents"]), OK);
    assert_eq!(inst.set_debug_logging(false, &[]), OK);
}

/// A batch whose parameter change the contact model refuses while stepping is undone in full,
/// the inputs of the same call too (fmi2Error changes nothing).
#[test]
fn a_batch_refused_by_the_model_changes_no_input() {
    let lib = library();
    let inst = instantiate(&lib, "undone batch");
    assert_eq!(inst.set_string(&[vr("spheres.preset")], &["custom"]), OK);
    assert_eq!(inst.set_integer(&[vr("spheres.count")], &[1]), OK);
    assert_eq!(inst.setup_experiment(None, 0.2, None), OK);
    assert_eq!(inst.enter_initialization_mode(), OK);
    assert_eq!(inst.exit_initialization_mode(), OK);
    set_mid_stance(&inst);
    let x = vr("hindfoot.position.x");
    let before = inst.get_real(&[x]).1[0];
    // The OpenSim Hertz law refuses a point contact (radius 0).
    let status = inst.set_real(&[x, vr("sphere[1].radius")], &[before + 0.3, 0.0]);
    assert_refused(&inst, status, "radius 0 with an input", &["sphere[1].radius"]);
    assert_eq!(inst.get_real(&[x]).1[0], before, "the input of the refused batch was stored");
    assert_eq!(inst.get_real(&[vr("sphere[1].radius")]).1[0], 0.035);
    steps_on(&inst, "undone batch");
}

/// Output derivatives exist only where the outputs do: a zero quaternion refuses them too.
#[test]
fn output_derivatives_need_defined_outputs() {
    if model_description::CO_SIMULATION.max_output_derivative_order < 1 {
        return;
    }
    let lib = library();
    let inst = stepping(&lib, "derivatives");
    let q = vrs(&["toes.orientation.w", "toes.orientation.x", "toes.orientation.y", "toes.orientation.z"]);
    assert_eq!(inst.set_real(&q, &[0.0; 4]), OK);
    inst.clear_logs();
    let (status, _) = inst.get_real_output_derivatives(&[vr("grf.force.y")], &[1]);
    assert_refused(&inst, status, "zero quaternion, output derivative", &["fmi2GetRealOutputDerivatives", "toes.orientation"]);
    steps_on(&inst, "derivatives");
    let (status, d) = inst.get_real_output_derivatives(&[vr("grf.force.y")], &[1]);
    assert_eq!((status, d), (OK, vec![0.0]), "held inputs: nothing moves");
}

/// A value that is no fmi2StatusKind gets fmi2Discard (the status cannot be given), explained
/// under logStatusDiscard when that category is on; the out-value is left alone.
#[test]
fn unknown_status_kinds_are_discarded_and_explained() {
    let lib = library();
    let inst = stepping(&lib, "status kinds");
    for kind in [42, -1, i32::MAX] {
        let (status, value) = inst.get_real_status(kind);
        assert_eq!(status, DISCARD, "kind {kind}");
        assert!(value.is_nan(), "kind {kind}: the host's value was overwritten with {value}");
        assert_eq!(inst.get_boolean_status(kind).0, DISCARD);
        assert_eq!(inst.get_status(kind).0, DISCARD);
    }
    assert!(inst.logs().is_empty(), "fmi2Discard is logged only under logStatusDiscard: {}", inst.log_text());
    assert_eq!(inst.set_debug_logging(true, &["logStatusDiscard"]), OK);
    assert_eq!(inst.get_real_status(42).0, DISCARD);
    let logs = inst.logs();
    assert!(
        logs.iter().any(|r| r.status == DISCARD && r.category == "logStatusDiscard" && r.message.contains("kind = 42")),
        "{logs:?}"
    );
}
