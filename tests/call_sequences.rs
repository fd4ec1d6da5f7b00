//! Every call of the FMI 2.0 Co-Simulation API in every reachable state, through the real C ABI
//! (the .so from the built .fmu, loaded with dlopen): the status the standard's state table
//! and the FMU's documented behaviour give (see `common/oracle.rs`), a logged error naming the
//! function for every fmi2Error, and an instance that afterwards still runs a whole simulation
//! from the state the call left it in.

mod common;

use common::oracle::{allowed, c_name, check, Call, Damage, Function, Model, Slots, State, FUNCTIONS, STATES};
use common::*;
use fmi2_host::Instance;

/// A legal, typical call of `f` (legal in some state, that is).
fn typical(f: Function, model: &Model) -> Call {
    use common::oracle::{DO_STEP_STATUS, LAST_SUCCESSFUL_TIME, PENDING_STATUS, TERMINATED};
    match f {
        Function::SetDebugLogging => Call::SetDebugLogging { on: true, categories: vec!["logEvents".into()] },
        Function::SetupExperiment => Call::SetupExperiment { start: 0.2, stop: Some(2.25) },
        Function::EnterInitializationMode => Call::EnterInitializationMode,
        Function::ExitInitializationMode => Call::ExitInitializationMode,
        Function::Terminate => Call::Terminate,
        Function::Reset => Call::Reset,
        Function::GetReal => Call::GetReal(vrs(&["grf.force.y", "hindfoot.position.y", "floor.height"])),
        Function::GetInteger => Call::GetInteger(vrs(&["contacts", "contact.normal_law"])),
        Function::GetBoolean => Call::GetBoolean(vrs(&["grf.cop_valid"])),
        Function::GetString => Call::GetString(vrs(&["spheres.preset"])),
        Function::SetReal => Call::SetReal(vrs(&["hindfoot.position.x", "floor.height"]), vec![0.1, -0.005]),
        Function::SetInteger => Call::SetInteger(vrs(&["contact.friction_law"]), vec![3]),
        // No Boolean variable can be set: the empty call is the legal one.
        Function::SetBoolean => Call::SetBoolean(vec![], vec![]),
        Function::SetString => Call::SetString(vrs(&["spheres.preset"]), vec!["opensim-moco-6".into()]),
        Function::GetFMUstate => Call::GetFMUstate(0),
        Function::SetFMUstate => Call::SetFMUstate(0),
        Function::FreeFMUstate => Call::FreeFMUstate(0),
        Function::SerializedFMUstateSize => Call::SerializedFMUstateSize(0),
        Function::SerializeFMUstate => Call::SerializeFMUstate(0),
        Function::DeSerializeFMUstate => Call::DeSerializeFMUstate { from: 0, into: 1, damage: Damage::None },
        Function::GetDirectionalDerivative => Call::GetDirectionalDerivative {
            unknowns: vrs(&["grf.force.y"]),
            knowns: vrs(&["hindfoot.position.y"]),
            seed: vec![1.0],
        },
        Function::SetRealInputDerivatives => {
            Call::SetRealInputDerivatives { vrs: vrs(&["hindfoot.position.y"]), orders: vec![1], values: vec![0.1] }
        }
        Function::GetRealOutputDerivatives => Call::GetRealOutputDerivatives { vrs: vrs(&["grf.force.y"]), orders: vec![1] },
        Function::DoStep => Call::DoStep { current: model.time, step: 0.001 },
        Function::CancelStep => Call::CancelStep,
        Function::GetStatus => Call::GetStatus(DO_STEP_STATUS),
        Function::GetRealStatus => Call::GetRealStatus(LAST_SUCCESSFUL_TIME),
        Function::GetIntegerStatus => Call::GetIntegerStatus(DO_STEP_STATUS),
        Function::GetBooleanStatus => Call::GetBooleanStatus(TERMINATED),
        Function::GetStringStatus => Call::GetStringStatus(PENDING_STATUS),
    }
}

/// What `f` needs done first in the same state (an FMU state to set, free or serialize).
fn preparation(f: Function) -> Vec<Call> {
    match f {
        Function::SetFMUstate | Function::FreeFMUstate | Function::SerializedFMUstateSize | Function::SerializeFMUstate => {
            vec![Call::GetFMUstate(0)]
        }
        Function::DeSerializeFMUstate => vec![Call::GetFMUstate(0), Call::SerializeFMUstate(0)],
        _ => vec![],
    }
}

fn mid_stance() -> Call {
    let names = input_names();
    Call::SetReal(vrs(&names.iter().map(String::as_str).collect::<Vec<_>>()), trial()[700].1.to_vec())
}

/// The legal calls that bring a new instance into `state`; None if this FMU never gets there.
fn path_to(state: State) -> Option<Vec<Call>> {
    let setup = Call::SetupExperiment { start: 0.2, stop: Some(2.25) };
    let step = Call::DoStep { current: 0.2, step: 0.001 };
    Some(match state {
        State::Instantiated => vec![],
        State::InitializationMode => vec![setup, Call::EnterInitializationMode],
        State::StepComplete => vec![setup, Call::EnterInitializationMode, Call::ExitInitializationMode, mid_stance(), step],
        State::Terminated => {
            vec![setup, Call::EnterInitializationMode, Call::ExitInitializationMode, mid_stance(), step, Call::Terminate]
        }
        // stepFailed needs fmi2DoStep to return fmi2Discard, stepCanceled a pending step, error
        // an internal failure: FootContact rejects bad calls with fmi2Error and keeps its state.
        State::StepFailed | State::StepCanceled | State::Error => return None,
    })
}

/// From any state, the calls that finish a simulation (each must return fmi2OK).
fn run_to_the_end(model: &Model) -> Vec<Call> {
    let mut calls = match model.state {
        State::Instantiated => vec![Call::SetupExperiment { start: 0.2, stop: Some(2.25) }, Call::EnterInitializationMode, Call::ExitInitializationMode],
        State::InitializationMode => vec![Call::ExitInitializationMode],
        State::StepComplete => vec![],
        State::Terminated => vec![
            Call::Reset,
            Call::SetupExperiment { start: 0.2, stop: Some(2.25) },
            Call::EnterInitializationMode,
            Call::ExitInitializationMode,
        ],
        other => panic!("no way on from {other:?}"),
    };
    calls.push(mid_stance());
    calls.push(Call::GetReal(vrs(&["grf.force.y"])));
    calls.push(Call::Terminate);
    calls
}

fn run(inst: &Instance, slots: &mut Slots, model: &mut Model, calls: &[Call], what: &str) {
    for call in calls {
        let out = check(inst, slots, model, call).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(out.status, OK, "{what}: {call:?} must succeed: {}", inst.log_text());
    }
}

/// The state × function table: 30 functions in the 4 reachable states, each in a new instance.
#[test]
fn every_function_in_every_reachable_state() {
    let lib = library();
    let mut illegal = 0;
    let mut legal = 0;
    for state in STATES {
        let Some(path) = path_to(state) else { continue };
        for f in FUNCTIONS {
            let what = format!("{} in {state:?}", c_name(f));
            let inst = instantiate(&lib, &what);
            let mut slots = Slots::new();
            let mut model = Model::new();
            run(&inst, &mut slots, &mut model, &path, &what);
            assert_eq!(model.state, state);
            for p in preparation(f) {
                check(&inst, &mut slots, &mut model, &p).unwrap_or_else(|e| panic!("{what}: preparation: {e}"));
            }
            let call = typical(f, &model);
            let out = check(&inst, &mut slots, &mut model, &call).unwrap_or_else(|e| panic!("{what}: {e}"));
            if allowed(f, state) {
                legal += 1;
            } else {
                illegal += 1;
                assert_eq!(out.status, ERROR, "{what}");
                assert_eq!(model.state, state, "{what}: a refused call changes no state");
                let logs = inst.logs();
                assert!(
                    logs.iter().any(|r| r.message.contains(c_name(f)) && r.status == ERROR),
                    "{what}: {logs:?}"
                );
            }
            // Whatever the call did, the instance goes on to the end of a simulation.
            let rest = run_to_the_end(&model);
            run(&inst, &mut slots, &mut model, &rest, &format!("{what}, then on to the end"));
            slots.free_all(&inst);
            inst.free();
        }
    }
    // 4 states × 30 functions; the standard forbids 41 of these 120 calls.
    assert_eq!(legal + illegal, 120);
    assert_eq!(illegal, 41, "{legal} legal");
}

/// The standard's table itself, as the FMU's layer must read it, spelled out for the
/// transitions a master uses most.
#[test]
fn the_table_is_the_standards() {
    use Function::*;
    use State::*;
    assert!(allowed(DoStep, StepComplete) && !allowed(DoStep, InitializationMode) && !allowed(DoStep, Terminated));
    assert!(allowed(SetReal, Instantiated) && !allowed(SetReal, Terminated) && !allowed(SetReal, StepFailed));
    assert!(!allowed(GetReal, Instantiated) && allowed(GetReal, Error) && allowed(GetReal, Terminated));
    assert!(allowed(Terminate, StepFailed) && !allowed(Terminate, Instantiated));
    assert!(STATES.iter().all(|&s| allowed(Reset, s) && allowed(SetDebugLogging, s) && !allowed(CancelStep, s)));
    assert!(allowed(GetRealStatus, StepFailed) && !allowed(GetRealStatus, InitializationMode));
}

/// fmi2GetVersion and fmi2GetTypesPlatform need no instance and work at any time.
#[test]
fn version_and_types_platform_before_and_between_instances() {
    let lib = library();
    assert_eq!((lib.version(), lib.types_platform()), ("2.0".into(), "default".into()));
    let inst = instantiate(&lib, "between");
    assert_eq!(inst.terminate(), ERROR);
    assert_eq!(lib.version(), "2.0");
    inst.free();
    assert_eq!(lib.types_platform(), "default");
}

/// A NULL instance is refused by every function (no dereference, no log: there is no logger).
#[test]
fn null_instance_is_refused_everywhere() {
    let lib = library();
    let null = std::ptr::null_mut();
    let mut x = 0.0;
    let mut i = 0;
    let vr = 0u32;
    // SAFETY: every pointer argument is valid or NULL; the instance is NULL on purpose.
    unsafe {
        assert_eq!((lib.fmi2SetupExperiment)(null, 0, 0.0, 0.0, 0, 0.0), ERROR);
        assert_eq!((lib.fmi2EnterInitializationMode)(null), ERROR);
        assert_eq!((lib.fmi2ExitInitializationMode)(null), ERROR);
        assert_eq!((lib.fmi2Terminate)(null), ERROR);
        assert_eq!((lib.fmi2Reset)(null), ERROR);
        assert_eq!((lib.fmi2GetReal)(null, &vr, 1, &mut x), ERROR);
        assert_eq!((lib.fmi2SetReal)(null, &vr, 1, &x), ERROR);
        assert_eq!((lib.fmi2GetInteger)(null, &vr, 1, &mut i), ERROR);
        assert_eq!((lib.fmi2DoStep)(null, 0.0, 0.001, 1), ERROR);
        assert_eq!((lib.fmi2CancelStep)(null), ERROR);
        assert_eq!((lib.fmi2GetRealStatus)(null, 2, &mut x), ERROR);
        assert_eq!((lib.fmi2SetDebugLogging)(null, 1, 0, std::ptr::null()), ERROR);
        assert_eq!((lib.fmi2GetFMUstate)(null, &mut std::ptr::null_mut()), ERROR);
        (lib.fmi2FreeInstance)(null);
    }
}
