//! The FMI 2.0 Co-Simulation C ABI: the 34 `fmi2*` functions and nothing else. Each one
//! checks its pointers and the call sequence, translates the C call into an engine call,
//! logs why it refuses, and never lets a panic cross into the host.
//!
//! An `fmi2Error` from this FMU means the call was rejected in full: nothing was changed and
//! the instance stays in the state it was in (so a master may correct the input and go on, or
//! `fmi2Reset`, or free the instance).

// The exported functions are called from C with the pointers the standard defines; each one is
// checked (NULL, lengths) before use. Marking them `unsafe fn` would not change what a C host
// can pass.
#![allow(clippy::not_unsafe_ptr_arg_deref)]

mod component;
mod fmu_state;
mod resource_uri;
mod signatures;
mod state_machine;
/// The FMI 2.0 C types the functions below are declared with, shared with the host crate.
pub use fmi2_types as types;

use std::os::raw::{c_char, c_int};
use std::panic::{catch_unwind, AssertUnwindSafe};

use component::{from_c, Component};
use state_machine::{
    State, States, ANY_BUT_FATAL, GETTABLE, INITIALIZATION, INPUT_DERIVATIVES, INSTANTIATED, OUTPUT_DERIVATIVES, SAVABLE, SETTABLE,
    STATUS_QUERY, STEPPED, STEP_COMPLETE,
};
use fmu_state::SavedState;
use model_description::{Fmu, LogCategory};
use types::*;

pub use resource_uri::resource_path;

/// The GUIDs of the two FMUs this binary serves (see build.rs): the one a host passes to
/// `fmi2Instantiate` says which FMU the instance is.
pub const GUIDS: [(Fmu, &str); 2] = [(Fmu::Contact, env!("FOOTCONTACT_GUID")), (Fmu::Dynamics, env!("FOOTDYNAMICS_GUID"))];

/// The GUID of `fmu` in this binary.
pub fn guid(fmu: Fmu) -> &'static str {
    GUIDS.iter().find(|(f, _)| *f == fmu).map(|(_, g)| *g).expect("both FMUs have a GUID")
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".to_string())
}

/// Runs `body` on the instance behind `c` if the call is allowed in its state; an `Err` is
/// logged (naming the function) and returned as `fmi2Error`; a panic puts the instance into
/// the error state.
fn guarded(
    c: Fmi2Component,
    function: &'static str,
    allowed: States,
    body: impl FnOnce(&mut Component) -> Result<Fmi2Status, String>,
) -> Fmi2Status {
    guarded_call(c, function, allowed, || function.to_string(), body)
}

/// [`guarded`], with the `logCalls` line (function and arguments) from `describe`.
fn guarded_call(
    c: Fmi2Component,
    function: &'static str,
    allowed: States,
    describe: impl FnOnce() -> String,
    body: impl FnOnce(&mut Component) -> Result<Fmi2Status, String>,
) -> Fmi2Status {
    if c.is_null() {
        return Fmi2Status::ERROR;
    }
    let component = c as *mut Component;
    let outcome = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: a non-NULL fmi2Component is one that fmi2Instantiate returned and the host has
        // not freed (the standard's precondition); hosts call one instance from one thread at a time.
        let comp = unsafe { &mut *component };
        if !allowed.contains(comp.state) {
            comp.log_error(&format!("{function} is not allowed in state {:?}", comp.state));
            return Fmi2Status::ERROR;
        }
        comp.log_call(describe);
        match body(comp) {
            Ok(status) => status,
            Err(message) => {
                comp.log_error(&format!("{function}: {message}"));
                Fmi2Status::ERROR
            }
        }
    }));
    outcome.unwrap_or_else(|payload| {
        // SAFETY: as above; the closure that borrowed the instance has ended.
        let comp = unsafe { &mut *component };
        comp.state = State::Error;
        comp.log_error(&format!("{function}: internal error: {}", panic_message(payload.as_ref())));
        Fmi2Status::ERROR
    })
}

/// The host's array as a slice; NULL is allowed only for an empty array.
fn input_slice<'a, T>(ptr: *const T, n: usize, what: &str) -> Result<&'a [T], String> {
    if n == 0 {
        return Ok(&[]);
    }
    if ptr.is_null() {
        return Err(format!("{what} is NULL but its length is {n}"));
    }
    // SAFETY: the standard requires `ptr` to point to `n` valid elements.
    Ok(unsafe { std::slice::from_raw_parts(ptr, n) })
}

fn output_slice<'a, T>(ptr: *mut T, n: usize, what: &str) -> Result<&'a mut [T], String> {
    if n == 0 {
        return Ok(&mut []);
    }
    if ptr.is_null() {
        return Err(format!("{what} is NULL but its length is {n}"));
    }
    // SAFETY: the standard requires `ptr` to point to `n` writable elements.
    Ok(unsafe { std::slice::from_raw_parts_mut(ptr, n) })
}

fn out_value<'a, T>(ptr: *mut T, what: &str) -> Result<&'a mut T, String> {
    output_slice(ptr, 1, what).map(|s| &mut s[0])
}

/// Refuses, before anything is changed, a value reference the instance's FMU does not declare
/// (the other FMU's variables share the binary's table, not the instance's interface).
fn declared(comp: &Component, vrs: &[Fmi2ValueReference]) -> Result<(), String> {
    let store = comp.engine.variables();
    // Every get and set passes here: one lookup per value reference, the message only on a refusal.
    let mask = store.declared_mask();
    if vrs.iter().all(|&vr| mask.get(vr as usize) == Some(&true)) {
        return Ok(());
    }
    vrs.iter().try_for_each(|&vr| store.declared(vr).map(|_| ()).map_err(|e| e.message))
}

// ---------------------------------------------------------------- inquiry and logging

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2SetDebugLogging(
    c: Fmi2Component,
    logging_on: Fmi2Boolean,
    n_categories: usize,
    categories: *const Fmi2String,
) -> Fmi2Status {
    guarded(c, "fmi2SetDebugLogging", ANY_BUT_FATAL, |comp| {
        let pointers = input_slice(categories, n_categories, "categories")?;
        let names = pointers
            .iter()
            .enumerate()
            .map(|(i, &p)| from_c(p).ok_or_else(|| format!("categories[{i}] is NULL")))
            .collect::<Result<Vec<_>, _>>()?;
        comp.set_debug_logging(logging_on != FMI2_FALSE, &names)?;
        Ok(Fmi2Status::OK)
    })
}

// ---------------------------------------------------------------- life cycle

#[no_mangle]
pub extern "C" fn fmi2Instantiate(
    instance_name: Fmi2String,
    fmu_type: c_int,
    fmu_guid: Fmi2String,
    fmu_resource_location: Fmi2String,
    functions: *const Fmi2CallbackFunctions,
    _visible: Fmi2Boolean,
    logging_on: Fmi2Boolean,
) -> Fmi2Component {
    if functions.is_null() {
        return std::ptr::null_mut();
    }
    catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: checked non-NULL; the standard requires a valid fmi2CallbackFunctions.
        let callbacks = unsafe { *functions };
        let name = from_c(instance_name);
        let guid = from_c(fmu_guid).unwrap_or_default();
        // A refused instance still needs a component to log through (it is then dropped).
        let fmu = GUIDS.iter().find(|(_, g)| *g == guid).map(|(f, _)| *f);
        let comp = Component::new(name.as_deref().unwrap_or(""), callbacks, logging_on != FMI2_FALSE, fmu.unwrap_or(Fmu::Contact));
        let Some(_) = name else {
            comp.log_error("fmi2Instantiate: instanceName is NULL");
            return std::ptr::null_mut();
        };
        if fmu_type != FMI2_CO_SIMULATION {
            comp.log_error(&format!(
                "fmi2Instantiate: fmuType = {fmu_type} is not supported: this FMU is Co-Simulation only (fmi2CoSimulation = 1)"
            ));
            return std::ptr::null_mut();
        }
        if fmu.is_none() {
            let [(_, contact), (_, dynamics)] = GUIDS;
            comp.log_error(&format!(
                "fmi2Instantiate: fmuGUID = \"{guid}\" does not match this binary's GUIDs, {contact} (FootContact) and {dynamics} (FootDynamics): modelDescription.xml and binary are from different builds"
            ));
            return std::ptr::null_mut();
        }
        let mut comp = comp;
        match from_c(fmu_resource_location).filter(|s| !s.is_empty()) {
            None => {}
            Some(uri) => match resource_path(&uri) {
                Ok(path) => {
                    comp.log(Fmi2Status::OK, LogCategory::Events.name(), &format!("fmi2Instantiate: resources in {}", path.display()));
                    comp.engine.set_resource_dir(Some(path.clone()));
                    comp.resource_dir = Some(path);
                }
                // Only a relative parameters.file needs the resources, so an unusable location
                // is reported here and fails only such a file.
                Err(message) => comp.log(Fmi2Status::WARNING, LogCategory::StatusWarning.name(), &format!("fmi2Instantiate: {message}")),
            },
        }
        comp.log_call(|| format!("fmi2Instantiate: instance \"{}\" of {}", comp.instance_name, comp.fmu.model_identifier()));
        Box::into_raw(Box::new(comp)) as Fmi2Component
    }))
    .unwrap_or(std::ptr::null_mut())
}

#[no_mangle]
pub extern "C" fn fmi2FreeInstance(c: Fmi2Component) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(|| {
        // SAFETY: `c` came from fmi2Instantiate (Box::into_raw) and is freed once, by the host.
        drop(unsafe { Box::from_raw(c as *mut Component) });
    });
}

#[no_mangle]
pub extern "C" fn fmi2SetupExperiment(
    c: Fmi2Component,
    _tolerance_defined: Fmi2Boolean,
    _tolerance: Fmi2Real,
    start_time: Fmi2Real,
    stop_time_defined: Fmi2Boolean,
    stop_time: Fmi2Real,
) -> Fmi2Status {
    guarded(c, "fmi2SetupExperiment", INSTANTIATED, |comp| {
        let stop = (stop_time_defined != FMI2_FALSE).then_some(stop_time);
        comp.engine.setup_experiment(start_time, stop).map_err(|e| e.message)?;
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2EnterInitializationMode(c: Fmi2Component) -> Fmi2Status {
    guarded(c, "fmi2EnterInitializationMode", INSTANTIATED, |comp| {
        comp.state = State::InitializationMode;
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2ExitInitializationMode(c: Fmi2Component) -> Fmi2Status {
    guarded(c, "fmi2ExitInitializationMode", INITIALIZATION, |comp| {
        comp.engine.exit_initialization().map_err(|e| e.message)?;
        comp.state = State::StepComplete;
        if let Ok(model) = comp.engine.contact_model() {
            let message = format!(
                "initialized: {} spheres, {:?}, {:?}, floor {:?}",
                model.spheres.len(),
                model.normal_law,
                model.friction_law,
                model.floor
            );
            comp.log(Fmi2Status::OK, LogCategory::Events.name(), &message);
        }
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2Terminate(c: Fmi2Component) -> Fmi2Status {
    guarded(c, "fmi2Terminate", STEPPED, |comp| {
        comp.state = State::Terminated;
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2Reset(c: Fmi2Component) -> Fmi2Status {
    guarded(c, "fmi2Reset", ANY_BUT_FATAL, |comp| {
        // As if just instantiated: every variable at its start value, time 0, no contact state.
        // The host's logging choices and the FMU states it holds are the host's, and stay.
        comp.engine = crate::engine::Engine::new(comp.fmu);
        comp.engine.set_resource_dir(comp.resource_dir.clone());
        comp.string_values.clear();
        comp.state = State::Instantiated;
        comp.log(Fmi2Status::OK, LogCategory::Events.name(), "reset: all variables at their start values");
        Ok(Fmi2Status::OK)
    })
}

// ---------------------------------------------------------------- getting and setting values

#[no_mangle]
pub extern "C" fn fmi2GetReal(c: Fmi2Component, vr: *const Fmi2ValueReference, nvr: usize, value: *mut Fmi2Real) -> Fmi2Status {
    guarded(c, "fmi2GetReal", GETTABLE, |comp| {
        let vrs = input_slice(vr, nvr, "vr")?;
        declared(comp, vrs)?;
        let values = output_slice(value, nvr, "value")?;
        for (out, &r) in values.iter_mut().zip(vrs) {
            *out = comp.engine.get_real(r).map_err(|e| e.message)?;
        }
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetInteger(c: Fmi2Component, vr: *const Fmi2ValueReference, nvr: usize, value: *mut Fmi2Integer) -> Fmi2Status {
    guarded(c, "fmi2GetInteger", GETTABLE, |comp| {
        let vrs = input_slice(vr, nvr, "vr")?;
        declared(comp, vrs)?;
        let values = output_slice(value, nvr, "value")?;
        for (out, &r) in values.iter_mut().zip(vrs) {
            *out = comp.engine.get_integer(r).map_err(|e| e.message)?;
        }
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetBoolean(c: Fmi2Component, vr: *const Fmi2ValueReference, nvr: usize, value: *mut Fmi2Boolean) -> Fmi2Status {
    guarded(c, "fmi2GetBoolean", GETTABLE, |comp| {
        let vrs = input_slice(vr, nvr, "vr")?;
        declared(comp, vrs)?;
        let values = output_slice(value, nvr, "value")?;
        for (out, &r) in values.iter_mut().zip(vrs) {
            *out = if comp.engine.get_boolean(r).map_err(|e| e.message)? { FMI2_TRUE } else { FMI2_FALSE };
        }
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetString(c: Fmi2Component, vr: *const Fmi2ValueReference, nvr: usize, value: *mut Fmi2String) -> Fmi2Status {
    guarded(c, "fmi2GetString", GETTABLE, |comp| {
        let vrs = input_slice(vr, nvr, "vr")?;
        declared(comp, vrs)?;
        let values = output_slice(value, nvr, "value")?;
        let strings = vrs
            .iter()
            .map(|&r| comp.engine.get_string(r).map(component::c_string).map_err(|e| e.message))
            .collect::<Result<Vec<_>, _>>()?;
        comp.string_values = strings;
        for (out, s) in values.iter_mut().zip(&comp.string_values) {
            *out = s.as_ptr();
        }
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2SetReal(c: Fmi2Component, vr: *const Fmi2ValueReference, nvr: usize, value: *const Fmi2Real) -> Fmi2Status {
    guarded(c, "fmi2SetReal", SETTABLE, |comp| {
        let vrs = input_slice(vr, nvr, "vr")?;
        declared(comp, vrs)?;
        let values = input_slice(value, nvr, "value")?;
        comp.engine.set_reals(vrs, values).map_err(|e| e.message)?;
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2SetInteger(c: Fmi2Component, vr: *const Fmi2ValueReference, nvr: usize, value: *const Fmi2Integer) -> Fmi2Status {
    guarded(c, "fmi2SetInteger", SETTABLE, |comp| {
        let vrs = input_slice(vr, nvr, "vr")?;
        declared(comp, vrs)?;
        let values = input_slice(value, nvr, "value")?;
        comp.engine.set_integers(vrs, values).map_err(|e| e.message)?;
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2SetBoolean(c: Fmi2Component, vr: *const Fmi2ValueReference, nvr: usize, value: *const Fmi2Boolean) -> Fmi2Status {
    guarded(c, "fmi2SetBoolean", SETTABLE, |comp| {
        let vrs = input_slice(vr, nvr, "vr")?;
        declared(comp, vrs)?;
        let values: Vec<bool> = input_slice(value, nvr, "value")?.iter().map(|&b| b != FMI2_FALSE).collect();
        comp.engine.set_booleans(vrs, &values).map_err(|e| e.message)?;
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2SetString(c: Fmi2Component, vr: *const Fmi2ValueReference, nvr: usize, value: *const Fmi2String) -> Fmi2Status {
    guarded(c, "fmi2SetString", SETTABLE, |comp| {
        let vrs = input_slice(vr, nvr, "vr")?;
        declared(comp, vrs)?;
        let values = input_slice(value, nvr, "value")?
            .iter()
            .enumerate()
            .map(|(i, &p)| from_c(p).ok_or_else(|| format!("value[{i}] is NULL")))
            .collect::<Result<Vec<_>, _>>()?;
        let values: Vec<&str> = values.iter().map(String::as_str).collect();
        comp.engine.set_strings(vrs, &values).map_err(|e| e.message)?;
        Ok(Fmi2Status::OK)
    })
}

// ---------------------------------------------------------------- FMU state

#[no_mangle]
pub extern "C" fn fmi2GetFMUstate(c: Fmi2Component, state: *mut Fmi2FmuState) -> Fmi2Status {
    guarded(c, "fmi2GetFMUstate", SAVABLE, |comp| {
        let slot = out_value(state, "FMUstate")?;
        let saved = SavedState { machine: comp.state, engine: comp.engine.clone() };
        if slot.is_null() {
            *slot = comp.saved_states.insert(saved);
        } else {
            // The standard lets the host hand back a state of this instance for reuse.
            comp.saved_states.replace(*slot, saved)?;
        }
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2SetFMUstate(c: Fmi2Component, state: Fmi2FmuState) -> Fmi2Status {
    guarded(c, "fmi2SetFMUstate", ANY_BUT_FATAL, |comp| {
        let saved = comp.saved_states.get(state)?;
        let (machine, engine) = (saved.machine, saved.engine.clone());
        comp.engine = engine;
        // Where the resources are is the instance's, not part of a (possibly foreign) state.
        comp.engine.set_resource_dir(comp.resource_dir.clone());
        comp.state = machine;
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2FreeFMUstate(c: Fmi2Component, state: *mut Fmi2FmuState) -> Fmi2Status {
    guarded(c, "fmi2FreeFMUstate", ANY_BUT_FATAL, |comp| {
        let slot = out_value(state, "FMUstate")?;
        if !slot.is_null() {
            comp.saved_states.free(*slot)?;
            *slot = std::ptr::null_mut();
        }
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2SerializedFMUstateSize(c: Fmi2Component, state: Fmi2FmuState, size: *mut usize) -> Fmi2Status {
    guarded(c, "fmi2SerializedFMUstateSize", ANY_BUT_FATAL, |comp| {
        let size = out_value(size, "size")?;
        *size = comp.saved_states.get(state)?.to_bytes().len();
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2SerializeFMUstate(c: Fmi2Component, state: Fmi2FmuState, bytes: *mut Fmi2Byte, size: usize) -> Fmi2Status {
    guarded(c, "fmi2SerializeFMUstate", ANY_BUT_FATAL, |comp| {
        let serialized = comp.saved_states.get(state)?.to_bytes();
        if size != serialized.len() {
            return Err(format!(
                "size = {size}, but this state serializes to {} bytes (fmi2SerializedFMUstateSize)",
                serialized.len()
            ));
        }
        let out = output_slice(bytes as *mut u8, size, "serializedState")?;
        out.copy_from_slice(&serialized);
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2DeSerializeFMUstate(c: Fmi2Component, bytes: *const Fmi2Byte, size: usize, state: *mut Fmi2FmuState) -> Fmi2Status {
    guarded(c, "fmi2DeSerializeFMUstate", ANY_BUT_FATAL, |comp| {
        let slot = out_value(state, "FMUstate")?;
        let input = input_slice(bytes as *const u8, size, "serializedState")?;
        let saved = SavedState::from_bytes(input)?;
        let fmu = saved.engine.variables().fmu();
        if fmu != comp.fmu {
            return Err(format!("the state is one of {}, this instance is {}", fmu.model_identifier(), comp.fmu.model_identifier()));
        }
        *slot = comp.saved_states.insert(saved);
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetDirectionalDerivative(
    c: Fmi2Component,
    unknown: *const Fmi2ValueReference,
    n_unknown: usize,
    known: *const Fmi2ValueReference,
    n_known: usize,
    dv_known: *const Fmi2Real,
    dv_unknown: *mut Fmi2Real,
) -> Fmi2Status {
    guarded(c, "fmi2GetDirectionalDerivative", GETTABLE, |comp| {
        let unknowns = input_slice(unknown, n_unknown, "vUnknown_ref")?;
        let knowns = input_slice(known, n_known, "vKnown_ref")?;
        // The engine refuses what the instance's FMU does not declare (it keeps what it checked).
        let seed = input_slice(dv_known, n_known, "dvKnown")?;
        let values = output_slice(dv_unknown, n_unknown, "dvUnknown")?;
        comp.engine.directional_derivative(unknowns, knowns, seed, values).map_err(|e| e.message)?;
        Ok(Fmi2Status::OK)
    })
}

// ---------------------------------------------------------------- co-simulation

#[no_mangle]
pub extern "C" fn fmi2SetRealInputDerivatives(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    order: *const Fmi2Integer,
    value: *const Fmi2Real,
) -> Fmi2Status {
    guarded(c, "fmi2SetRealInputDerivatives", INPUT_DERIVATIVES, |comp| {
        let vrs = input_slice(vr, nvr, "vr")?;
        declared(comp, vrs)?;
        let orders = input_slice(order, nvr, "order")?;
        let values = input_slice(value, nvr, "value")?;
        comp.engine.set_input_derivatives(vrs, orders, values).map_err(|e| e.message)?;
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetRealOutputDerivatives(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    order: *const Fmi2Integer,
    value: *mut Fmi2Real,
) -> Fmi2Status {
    guarded(c, "fmi2GetRealOutputDerivatives", OUTPUT_DERIVATIVES, |comp| {
        let vrs = input_slice(vr, nvr, "vr")?;
        declared(comp, vrs)?;
        let orders = input_slice(order, nvr, "order")?;
        let values = output_slice(value, nvr, "value")?;
        comp.engine.output_derivatives(vrs, orders, values).map_err(|e| e.message)?;
        Ok(Fmi2Status::OK)
    })
}

#[no_mangle]
pub extern "C" fn fmi2DoStep(
    c: Fmi2Component,
    current_communication_point: Fmi2Real,
    communication_step_size: Fmi2Real,
    _no_set_fmu_state_prior_to_current_point: Fmi2Boolean,
) -> Fmi2Status {
    let describe = || format!("fmi2DoStep(currentCommunicationPoint = {current_communication_point}, communicationStepSize = {communication_step_size})");
    guarded_call(c, "fmi2DoStep", STEP_COMPLETE, describe, |comp| {
        if communication_step_size == 0.0 {
            // FMI 2.0 requires a step > 0; some masters send 0 to propagate values.
            comp.engine.zero_step(current_communication_point).map_err(|e| e.message)?;
            let message = format!(
                "fmi2DoStep: communicationStepSize = 0 is not allowed by FMI 2.0; the outputs were evaluated at t = {current_communication_point} for the current inputs, time not advanced"
            );
            comp.log(Fmi2Status::WARNING, LogCategory::StatusWarning.name(), &message);
            return Ok(Fmi2Status::WARNING);
        }
        comp.engine
            .do_step(current_communication_point, communication_step_size)
            .map_err(|e| e.message)?;
        if comp.category_enabled(LogCategory::ContactEvents.name()) {
            log_contact_events(comp);
        }
        if let Some(warning) = comp.engine.step_warning().map(str::to_owned) {
            comp.log(Fmi2Status::WARNING, LogCategory::StatusWarning.name(), &format!("fmi2DoStep: {warning}"));
            return Ok(Fmi2Status::WARNING);
        }
        Ok(Fmi2Status::OK)
    })
}

fn log_contact_events(comp: &mut Component) {
    let events = comp.engine.contact_events().to_vec();
    let Ok(model) = comp.engine.contact_model() else { return };
    let names: Vec<String> = model.spheres.iter().map(|s| s.name.clone()).collect();
    for e in events {
        let what = if e.onset { "touches down (contact onset)" } else { "lifts off" };
        let message = format!("t = {} s: sphere[{}] ({}) {what}", e.time, e.sphere + 1, names[e.sphere]);
        comp.log(Fmi2Status::OK, LogCategory::ContactEvents.name(), &message);
    }
}

/// No step is ever pending: `fmi2DoStep` completes before it returns, so the state machine's
/// "step in progress", the only state where cancelling is allowed, is never entered.
#[no_mangle]
pub extern "C" fn fmi2CancelStep(c: Fmi2Component) -> Fmi2Status {
    guarded(c, "fmi2CancelStep", ANY_BUT_FATAL, |_| {
        Err("no step is in progress: fmi2DoStep of this FMU completes before it returns (never fmi2Pending, canRunAsynchronuously = false); nothing was changed".into())
    })
}

/// What the `fmi2Get*Status` functions answer, by `fmi2StatusKind`:
/// - `fmi2LastSuccessfulTime` (Real): the end of the last completed step (the FMU's time);
/// - `fmi2Terminated` (Boolean): false, the foot never asks the master to stop;
/// - `fmi2DoStepStatus`, `fmi2PendingStatus`: only defined while a step is pending, which never
///   happens here: fmi2Discard (the standard's answer when the status cannot be given);
/// - a kind asked of the wrong type (e.g. `fmi2Terminated` from `fmi2GetRealStatus`), or a value
///   that is no `fmi2StatusKind`: fmi2Discard.
///
/// Every fmi2Discard is explained under `logStatusDiscard`.
fn status_query(comp: &Component, function: &str, kind: c_int) {
    let (name, why) = match kind {
        FMI2_DO_STEP_STATUS => ("fmi2DoStepStatus", "it is only defined while fmi2DoStep is pending, and this FMU never returns fmi2Pending"),
        FMI2_PENDING_STATUS => ("fmi2PendingStatus", "it is only defined while fmi2DoStep is pending, and this FMU never returns fmi2Pending"),
        FMI2_LAST_SUCCESSFUL_TIME => ("fmi2LastSuccessfulTime", "this status is a Real (fmi2GetRealStatus)"),
        FMI2_TERMINATED => ("fmi2Terminated", "this status is a Boolean (fmi2GetBooleanStatus)"),
        _ => ("an unknown kind", "fmi2StatusKind has the values 0..3"),
    };
    comp.log_discard(&format!("{function}(kind = {kind}, {name}): {why}"));
}

#[no_mangle]
pub extern "C" fn fmi2GetStatus(c: Fmi2Component, kind: c_int, value: *mut Fmi2Status) -> Fmi2Status {
    guarded(c, "fmi2GetStatus", STATUS_QUERY, |comp| {
        out_value(value, "value")?;
        status_query(comp, "fmi2GetStatus", kind);
        Ok(Fmi2Status::DISCARD)
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetRealStatus(c: Fmi2Component, kind: c_int, value: *mut Fmi2Real) -> Fmi2Status {
    guarded(c, "fmi2GetRealStatus", STATUS_QUERY, |comp| {
        let value = out_value(value, "value")?;
        if kind == FMI2_LAST_SUCCESSFUL_TIME {
            *value = comp.engine.time();
            return Ok(Fmi2Status::OK);
        }
        status_query(comp, "fmi2GetRealStatus", kind);
        Ok(Fmi2Status::DISCARD)
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetIntegerStatus(c: Fmi2Component, kind: c_int, value: *mut Fmi2Integer) -> Fmi2Status {
    guarded(c, "fmi2GetIntegerStatus", STATUS_QUERY, |comp| {
        out_value(value, "value")?;
        // FMI 2.0 defines no Integer status.
        status_query(comp, "fmi2GetIntegerStatus", kind);
        Ok(Fmi2Status::DISCARD)
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetBooleanStatus(c: Fmi2Component, kind: c_int, value: *mut Fmi2Boolean) -> Fmi2Status {
    guarded(c, "fmi2GetBooleanStatus", STATUS_QUERY, |comp| {
        let value = out_value(value, "value")?;
        if kind == FMI2_TERMINATED {
            // The foot never asks the master to end the simulation.
            *value = FMI2_FALSE;
            return Ok(Fmi2Status::OK);
        }
        status_query(comp, "fmi2GetBooleanStatus", kind);
        Ok(Fmi2Status::DISCARD)
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetStringStatus(c: Fmi2Component, kind: c_int, value: *mut Fmi2String) -> Fmi2Status {
    guarded(c, "fmi2GetStringStatus", STATUS_QUERY, |comp| {
        out_value(value, "value")?;
        status_query(comp, "fmi2GetStringStatus", kind);
        Ok(Fmi2Status::DISCARD)
    })
}
