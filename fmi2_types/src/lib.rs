//! The C types of FMI 2.0 Co-Simulation, as `fmi2TypesPlatform.h` ("default") and
//! `fmi2FunctionTypes.h` declare them: the one set that the FMU's exported functions and the
//! host's function pointers are both written with, so the two sides cannot drift apart.
//! Declarations only; no behaviour.
#![forbid(unsafe_code)]

use std::ffi::{c_char, c_int, c_uint, c_void};

pub type Fmi2Component = *mut c_void;
pub type Fmi2ComponentEnvironment = *mut c_void;
pub type Fmi2FmuState = *mut c_void;
pub type Fmi2ValueReference = c_uint;
pub type Fmi2Real = f64;
pub type Fmi2Integer = c_int;
pub type Fmi2Boolean = c_int;
pub type Fmi2Char = c_char;
pub type Fmi2String = *const Fmi2Char;
pub type Fmi2Byte = c_char;

pub const FMI2_TRUE: Fmi2Boolean = 1;
pub const FMI2_FALSE: Fmi2Boolean = 0;

/// `fmi2Status`. A C enum crosses the ABI as an `int`, and either side may receive a value
/// outside the six enumerators from a faulty peer: a Rust `enum` holding such a value would be
/// undefined behaviour, so this is an `int` with the enumerators as constants.
#[repr(transparent)]
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Fmi2Status(pub c_int);

impl Fmi2Status {
    pub const OK: Fmi2Status = Fmi2Status(0);
    pub const WARNING: Fmi2Status = Fmi2Status(1);
    pub const DISCARD: Fmi2Status = Fmi2Status(2);
    pub const ERROR: Fmi2Status = Fmi2Status(3);
    pub const FATAL: Fmi2Status = Fmi2Status(4);
    pub const PENDING: Fmi2Status = Fmi2Status(5);
}

/// The enumerator's C name (`fmi2Error`), or `invalid(7)` for a value that is none of them.
impl std::fmt::Debug for Fmi2Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = match *self {
            Fmi2Status::OK => "fmi2OK",
            Fmi2Status::WARNING => "fmi2Warning",
            Fmi2Status::DISCARD => "fmi2Discard",
            Fmi2Status::ERROR => "fmi2Error",
            Fmi2Status::FATAL => "fmi2Fatal",
            Fmi2Status::PENDING => "fmi2Pending",
            Fmi2Status(other) => return write!(f, "invalid({other})"),
        };
        f.write_str(name)
    }
}

impl std::fmt::Display for Fmi2Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Debug::fmt(self, f)
    }
}

/// `fmi2Type`: an `int` from the host, which the FMU checks.
pub type Fmi2Type = c_int;
pub const FMI2_MODEL_EXCHANGE: Fmi2Type = 0;
pub const FMI2_CO_SIMULATION: Fmi2Type = 1;

/// `fmi2StatusKind`: an `int` from the host, which the FMU checks.
pub type Fmi2StatusKind = c_int;
pub const FMI2_DO_STEP_STATUS: Fmi2StatusKind = 0;
pub const FMI2_PENDING_STATUS: Fmi2StatusKind = 1;
pub const FMI2_LAST_SUCCESSFUL_TIME: Fmi2StatusKind = 2;
pub const FMI2_TERMINATED: Fmi2StatusKind = 3;

/// `fmi2CallbackLogger`, C-variadic: `(..., fmi2String message, ...)` where `message` is a
/// `printf` format.
pub type Fmi2CallbackLogger = unsafe extern "C" fn(
    component_environment: Fmi2ComponentEnvironment,
    instance_name: Fmi2String,
    status: Fmi2Status,
    category: Fmi2String,
    message: Fmi2String,
    ...
);
pub type Fmi2CallbackAllocateMemory = unsafe extern "C" fn(nobj: usize, size: usize) -> *mut c_void;
pub type Fmi2CallbackFreeMemory = unsafe extern "C" fn(obj: *mut c_void);
pub type Fmi2StepFinished = unsafe extern "C" fn(component_environment: Fmi2ComponentEnvironment, status: Fmi2Status);

/// `fmi2CallbackFunctions`, field for field; a NULL callback is `None`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct Fmi2CallbackFunctions {
    pub logger: Option<Fmi2CallbackLogger>,
    pub allocate_memory: Option<Fmi2CallbackAllocateMemory>,
    pub free_memory: Option<Fmi2CallbackFreeMemory>,
    pub step_finished: Option<Fmi2StepFinished>,
    pub component_environment: Fmi2ComponentEnvironment,
}

// The 34 function types of fmi2FunctionTypes.h (common and Co-Simulation).
pub type Fmi2GetTypesPlatformFn = unsafe extern "C" fn() -> *const c_char;
pub type Fmi2GetVersionFn = unsafe extern "C" fn() -> *const c_char;
pub type Fmi2SetDebugLoggingFn =
    unsafe extern "C" fn(Fmi2Component, Fmi2Boolean, usize, *const Fmi2String) -> Fmi2Status;
pub type Fmi2InstantiateFn = unsafe extern "C" fn(
    Fmi2String,
    Fmi2Type,
    Fmi2String,
    Fmi2String,
    *const Fmi2CallbackFunctions,
    Fmi2Boolean,
    Fmi2Boolean,
) -> Fmi2Component;
pub type Fmi2FreeInstanceFn = unsafe extern "C" fn(Fmi2Component);
pub type Fmi2SetupExperimentFn =
    unsafe extern "C" fn(Fmi2Component, Fmi2Boolean, Fmi2Real, Fmi2Real, Fmi2Boolean, Fmi2Real) -> Fmi2Status;
/// `fmi2EnterInitializationMode`, `fmi2ExitInitializationMode`, `fmi2Terminate`, `fmi2Reset`,
/// `fmi2CancelStep`.
pub type Fmi2ComponentFn = unsafe extern "C" fn(Fmi2Component) -> Fmi2Status;
pub type Fmi2GetRealFn =
    unsafe extern "C" fn(Fmi2Component, *const Fmi2ValueReference, usize, *mut Fmi2Real) -> Fmi2Status;
pub type Fmi2GetIntegerFn =
    unsafe extern "C" fn(Fmi2Component, *const Fmi2ValueReference, usize, *mut Fmi2Integer) -> Fmi2Status;
pub type Fmi2GetBooleanFn =
    unsafe extern "C" fn(Fmi2Component, *const Fmi2ValueReference, usize, *mut Fmi2Boolean) -> Fmi2Status;
pub type Fmi2GetStringFn =
    unsafe extern "C" fn(Fmi2Component, *const Fmi2ValueReference, usize, *mut Fmi2String) -> Fmi2Status;
pub type Fmi2SetRealFn =
    unsafe extern "C" fn(Fmi2Component, *const Fmi2ValueReference, usize, *const Fmi2Real) -> Fmi2Status;
pub type Fmi2SetIntegerFn =
    unsafe extern "C" fn(Fmi2Component, *const Fmi2ValueReference, usize, *const Fmi2Integer) -> Fmi2Status;
pub type Fmi2SetBooleanFn =
    unsafe extern "C" fn(Fmi2Component, *const Fmi2ValueReference, usize, *const Fmi2Boolean) -> Fmi2Status;
pub type Fmi2SetStringFn =
    unsafe extern "C" fn(Fmi2Component, *const Fmi2ValueReference, usize, *const Fmi2String) -> Fmi2Status;
pub type Fmi2GetFmuStateFn = unsafe extern "C" fn(Fmi2Component, *mut Fmi2FmuState) -> Fmi2Status;
pub type Fmi2SetFmuStateFn = unsafe extern "C" fn(Fmi2Component, Fmi2FmuState) -> Fmi2Status;
pub type Fmi2FreeFmuStateFn = unsafe extern "C" fn(Fmi2Component, *mut Fmi2FmuState) -> Fmi2Status;
pub type Fmi2SerializedFmuStateSizeFn =
    unsafe extern "C" fn(Fmi2Component, Fmi2FmuState, *mut usize) -> Fmi2Status;
pub type Fmi2SerializeFmuStateFn =
    unsafe extern "C" fn(Fmi2Component, Fmi2FmuState, *mut Fmi2Byte, usize) -> Fmi2Status;
pub type Fmi2DeSerializeFmuStateFn =
    unsafe extern "C" fn(Fmi2Component, *const Fmi2Byte, usize, *mut Fmi2FmuState) -> Fmi2Status;
pub type Fmi2GetDirectionalDerivativeFn = unsafe extern "C" fn(
    Fmi2Component,
    *const Fmi2ValueReference,
    usize,
    *const Fmi2ValueReference,
    usize,
    *const Fmi2Real,
    *mut Fmi2Real,
) -> Fmi2Status;
pub type Fmi2SetRealInputDerivativesFn = unsafe extern "C" fn(
    Fmi2Component,
    *const Fmi2ValueReference,
    usize,
    *const Fmi2Integer,
    *const Fmi2Real,
) -> Fmi2Status;
pub type Fmi2GetRealOutputDerivativesFn = unsafe extern "C" fn(
    Fmi2Component,
    *const Fmi2ValueReference,
    usize,
    *const Fmi2Integer,
    *mut Fmi2Real,
) -> Fmi2Status;
pub type Fmi2DoStepFn = unsafe extern "C" fn(Fmi2Component, Fmi2Real, Fmi2Real, Fmi2Boolean) -> Fmi2Status;
pub type Fmi2GetStatusFn = unsafe extern "C" fn(Fmi2Component, Fmi2StatusKind, *mut Fmi2Status) -> Fmi2Status;
pub type Fmi2GetRealStatusFn = unsafe extern "C" fn(Fmi2Component, Fmi2StatusKind, *mut Fmi2Real) -> Fmi2Status;
pub type Fmi2GetIntegerStatusFn =
    unsafe extern "C" fn(Fmi2Component, Fmi2StatusKind, *mut Fmi2Integer) -> Fmi2Status;
pub type Fmi2GetBooleanStatusFn =
    unsafe extern "C" fn(Fmi2Component, Fmi2StatusKind, *mut Fmi2Boolean) -> Fmi2Status;
pub type Fmi2GetStringStatusFn =
    unsafe extern "C" fn(Fmi2Component, Fmi2StatusKind, *mut Fmi2String) -> Fmi2Status;

/// The names of the 34 FMI 2.0 common + Co-Simulation functions, in `fmi2Functions.h` order.
pub const FMI2_CS_FUNCTIONS: [&str; 34] = [
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2SetDebugLogging",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2GetReal",
    "fmi2GetInteger",
    "fmi2GetBoolean",
    "fmi2GetString",
    "fmi2SetReal",
    "fmi2SetInteger",
    "fmi2SetBoolean",
    "fmi2SetString",
    "fmi2GetFMUstate",
    "fmi2SetFMUstate",
    "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2DoStep",
    "fmi2CancelStep",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
];

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, size_of};

    #[test]
    fn the_types_have_the_c_layout() {
        assert_eq!(size_of::<Fmi2Status>(), size_of::<c_int>());
        assert_eq!(align_of::<Fmi2Status>(), align_of::<c_int>());
        // Four nullable function pointers and the environment pointer, no padding.
        assert_eq!(size_of::<Fmi2CallbackFunctions>(), 5 * size_of::<*mut c_void>());
        assert_eq!(size_of::<Option<Fmi2CallbackLogger>>(), size_of::<*mut c_void>());
    }

    #[test]
    fn a_status_reads_as_its_c_name() {
        assert_eq!(format!("{:?}", Fmi2Status::OK), "fmi2OK");
        assert_eq!(Fmi2Status::DISCARD.to_string(), "fmi2Discard");
        assert_eq!(format!("{:?}", Fmi2Status(7)), "invalid(7)");
    }
}
