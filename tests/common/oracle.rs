//! A test oracle for the FMI 2.0 Co-Simulation calling sequence of FootContact: the standard's
//! state table, and a model of one instance that predicts the status (and the values) of every
//! call. The table-driven sequence test and the randomized call fuzzer both check the FMU
//! against it, through the real C ABI.
//!
//! What the model knows of FootContact beyond the standard (each documented in docs/guide.md,
//! "Robustness: bad calls and bad input"):
//! - a rejected call (`fmi2Error`) changes nothing, the instance stays in its state;
//! - values are checked against the variable table (type, causality, variability, finiteness,
//!   bounds), all or nothing per call;
//! - outputs need a valid sphere set and two non-zero orientation quaternions (at both ends of
//!   a step when input derivatives move them); the step-averaged outputs exist after a step;
//! - an input derivative holds until the input is set, and a step leaves the inputs at their
//!   extrapolated values (docs/guide.md, "Co-simulation contract");
//! - an FMU state holds the whole instance, its place in the state machine included.
#![allow(dead_code)]

use fmi2_host::{Fmi2FmuState, Fmi2Status, FmuState, Instance};
use footcontact::engine::COMMUNICATION_POINT_TOLERANCE;
use model_description::{variables, Causality, Start, Variability, VariableType, CO_SIMULATION, LOG_CATEGORIES};

/// The states of the FMI 2.0 Co-Simulation state machine this FMU can be in. `stepInProgress`
/// is never entered (fmi2DoStep never returns fmi2Pending: canRunAsynchronuously = false) and
/// neither is `fatal`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum State {
    Instantiated,
    InitializationMode,
    StepComplete,
    StepFailed,
    StepCanceled,
    Terminated,
    Error,
}

pub const STATES: [State; 7] = [
    State::Instantiated,
    State::InitializationMode,
    State::StepComplete,
    State::StepFailed,
    State::StepCanceled,
    State::Terminated,
    State::Error,
];

/// The fmi2 functions that act on an instance (fmi2Instantiate and fmi2FreeInstance bracket
/// every case; fmi2GetVersion and fmi2GetTypesPlatform take no instance).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Function {
    SetDebugLogging,
    SetupExperiment,
    EnterInitializationMode,
    ExitInitializationMode,
    Terminate,
    Reset,
    GetReal,
    GetInteger,
    GetBoolean,
    GetString,
    SetReal,
    SetInteger,
    SetBoolean,
    SetString,
    GetFMUstate,
    SetFMUstate,
    FreeFMUstate,
    SerializedFMUstateSize,
    SerializeFMUstate,
    DeSerializeFMUstate,
    GetDirectionalDerivative,
    SetRealInputDerivatives,
    GetRealOutputDerivatives,
    DoStep,
    CancelStep,
    GetStatus,
    GetRealStatus,
    GetIntegerStatus,
    GetBooleanStatus,
    GetStringStatus,
}

use Function::*;

/// FMI 2.0 standard, section 4.2.4 (state machine of the Co-Simulation calling sequence), the
/// table of which function may be called in which state: `x` allowed, `-` not. The columns
/// stepInProgress and fatal are left out (see [`State`]); fmi2CancelStep is allowed only in
/// stepInProgress, so nowhere here.
#[rustfmt::skip]
pub const TABLE: [(Function, &str, &str); 30] = [
    //                                                                  Inst Init Cmpl Fail Canc Term Err
    (SetDebugLogging,          "fmi2SetDebugLogging",                    "x    x    x    x    x    x    x"),
    (SetupExperiment,          "fmi2SetupExperiment",                    "x    -    -    -    -    -    -"),
    (EnterInitializationMode,  "fmi2EnterInitializationMode",            "x    -    -    -    -    -    -"),
    (ExitInitializationMode,   "fmi2ExitInitializationMode",             "-    x    -    -    -    -    -"),
    (Terminate,                "fmi2Terminate",                          "-    -    x    x    -    -    -"),
    (Reset,                    "fmi2Reset",                              "x    x    x    x    x    x    x"),
    (GetReal,                  "fmi2GetReal",                            "-    x    x    x    x    x    x"),
    (GetInteger,               "fmi2GetInteger",                         "-    x    x    x    x    x    x"),
    (GetBoolean,               "fmi2GetBoolean",                         "-    x    x    x    x    x    x"),
    (GetString,                "fmi2GetString",                          "-    x    x    x    x    x    x"),
    (SetReal,                  "fmi2SetReal",                            "x    x    x    -    -    -    -"),
    (SetInteger,               "fmi2SetInteger",                         "x    x    x    -    -    -    -"),
    (SetBoolean,               "fmi2SetBoolean",                         "x    x    x    -    -    -    -"),
    (SetString,                "fmi2SetString",                          "x    x    x    -    -    -    -"),
    (GetFMUstate,              "fmi2GetFMUstate",                        "x    x    x    x    x    x    x"),
    (SetFMUstate,              "fmi2SetFMUstate",                        "x    x    x    x    x    x    x"),
    (FreeFMUstate,             "fmi2FreeFMUstate",                       "x    x    x    x    x    x    x"),
    (SerializedFMUstateSize,   "fmi2SerializedFMUstateSize",             "x    x    x    x    x    x    x"),
    (SerializeFMUstate,        "fmi2SerializeFMUstate",                  "x    x    x    x    x    x    x"),
    (DeSerializeFMUstate,      "fmi2DeSerializeFMUstate",                "x    x    x    x    x    x    x"),
    (GetDirectionalDerivative, "fmi2GetDirectionalDerivative",           "-    x    x    x    x    x    x"),
    (SetRealInputDerivatives,  "fmi2SetRealInputDerivatives",            "x    x    x    -    -    -    -"),
    (GetRealOutputDerivatives, "fmi2GetRealOutputDerivatives",           "-    -    x    x    x    x    x"),
    (DoStep,                   "fmi2DoStep",                             "-    -    x    -    -    -    -"),
    (CancelStep,               "fmi2CancelStep",                         "-    -    -    -    -    -    -"),
    (GetStatus,                "fmi2GetStatus",                          "-    -    x    x    -    x    -"),
    (GetRealStatus,            "fmi2GetRealStatus",                      "-    -    x    x    -    x    -"),
    (GetIntegerStatus,         "fmi2GetIntegerStatus",                   "-    -    x    x    -    x    -"),
    (GetBooleanStatus,         "fmi2GetBooleanStatus",                   "-    -    x    x    -    x    -"),
    (GetStringStatus,          "fmi2GetStringStatus",                    "-    -    x    x    -    x    -"),
];

pub const FUNCTIONS: [Function; 30] = {
    let mut all = [SetDebugLogging; 30];
    let mut i = 0;
    while i < 30 {
        all[i] = TABLE[i].0;
        i += 1;
    }
    all
};

fn row(f: Function) -> &'static (Function, &'static str, &'static str) {
    TABLE.iter().find(|r| r.0 == f).expect("every function has a row")
}

pub fn c_name(f: Function) -> &'static str {
    row(f).1
}

/// Whether the standard allows calling `f` in state `s`.
pub fn allowed(f: Function, s: State) -> bool {
    let column = STATES.iter().position(|&x| x == s).expect("a state of the table");
    row(f).2.split_whitespace().nth(column) == Some("x")
}

/// `fmi2StatusKind`
pub const DO_STEP_STATUS: i32 = 0;
pub const PENDING_STATUS: i32 = 1;
pub const LAST_SUCCESSFUL_TIME: i32 = 2;
pub const TERMINATED: i32 = 3;

/// One call with its arguments. FMU states live in numbered slots of the harness ([`Slots`]);
/// serialized states in numbered byte buffers.
#[derive(Debug, Clone)]
pub enum Call {
    SetDebugLogging { on: bool, categories: Vec<String> },
    SetupExperiment { start: f64, stop: Option<f64> },
    EnterInitializationMode,
    ExitInitializationMode,
    Terminate,
    Reset,
    GetReal(Vec<u32>),
    GetInteger(Vec<u32>),
    GetBoolean(Vec<u32>),
    GetString(Vec<u32>),
    SetReal(Vec<u32>, Vec<f64>),
    SetInteger(Vec<u32>, Vec<i32>),
    SetBoolean(Vec<u32>, Vec<bool>),
    SetString(Vec<u32>, Vec<String>),
    /// The get/set function `f` with valid value references but a NULL value array (nvr > 0).
    NullValues(Function, Vec<u32>),
    GetFMUstate(usize),
    SetFMUstate(usize),
    FreeFMUstate(usize),
    SerializedFMUstateSize(usize),
    /// Serializes the state of a slot into the byte buffer of the same number.
    SerializeFMUstate(usize),
    /// Deserializes byte buffer `from` (damaged as given) into state slot `into`.
    DeSerializeFMUstate { from: usize, into: usize, damage: Damage },
    GetDirectionalDerivative { unknowns: Vec<u32>, knowns: Vec<u32>, seed: Vec<f64> },
    SetRealInputDerivatives { vrs: Vec<u32>, orders: Vec<i32>, values: Vec<f64> },
    GetRealOutputDerivatives { vrs: Vec<u32>, orders: Vec<i32> },
    DoStep { current: f64, step: f64 },
    CancelStep,
    GetStatus(i32),
    GetRealStatus(i32),
    GetIntegerStatus(i32),
    GetBooleanStatus(i32),
    GetStringStatus(i32),
}

/// How a serialized FMU state is damaged before it is deserialized.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Damage {
    None,
    /// The last byte cut off.
    Truncated,
    /// One byte in the middle flipped.
    Flipped,
    /// Bytes that were never a state of this FMU.
    Foreign,
}

impl Call {
    pub fn function(&self) -> Function {
        match self {
            Call::SetDebugLogging { .. } => SetDebugLogging,
            Call::SetupExperiment { .. } => SetupExperiment,
            Call::EnterInitializationMode => EnterInitializationMode,
            Call::ExitInitializationMode => ExitInitializationMode,
            Call::Terminate => Terminate,
            Call::Reset => Reset,
            Call::GetReal(_) => GetReal,
            Call::GetInteger(_) => GetInteger,
            Call::GetBoolean(_) => GetBoolean,
            Call::GetString(_) => GetString,
            Call::SetReal(..) => SetReal,
            Call::SetInteger(..) => SetInteger,
            Call::SetBoolean(..) => SetBoolean,
            Call::SetString(..) => SetString,
            Call::NullValues(f, _) => *f,
            Call::GetFMUstate(_) => GetFMUstate,
            Call::SetFMUstate(_) => SetFMUstate,
            Call::FreeFMUstate(_) => FreeFMUstate,
            Call::SerializedFMUstateSize(_) => SerializedFMUstateSize,
            Call::SerializeFMUstate(_) => SerializeFMUstate,
            Call::DeSerializeFMUstate { .. } => DeSerializeFMUstate,
            Call::GetDirectionalDerivative { .. } => GetDirectionalDerivative,
            Call::SetRealInputDerivatives { .. } => SetRealInputDerivatives,
            Call::GetRealOutputDerivatives { .. } => GetRealOutputDerivatives,
            Call::DoStep { .. } => DoStep,
            Call::CancelStep => CancelStep,
            Call::GetStatus(_) => GetStatus,
            Call::GetRealStatus(_) => GetRealStatus,
            Call::GetIntegerStatus(_) => GetIntegerStatus,
            Call::GetBooleanStatus(_) => GetBooleanStatus,
            Call::GetStringStatus(_) => GetStringStatus,
        }
    }
}

/// What a call returned besides its status.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub status: Fmi2Status,
    pub reals: Vec<f64>,
    pub integers: Vec<i32>,
    pub booleans: Vec<i32>,
    pub strings: Vec<String>,
    pub size: usize,
}

impl Default for Outcome {
    /// Every outcome sets its status; -1 is none of fmi2Status's values.
    fn default() -> Outcome {
        Outcome { status: Fmi2Status(-1), reals: Vec::new(), integers: Vec::new(), booleans: Vec::new(), strings: Vec::new(), size: 0 }
    }
}

/// The FMU states and serialized buffers a harness holds for one instance.
#[derive(Debug, Default)]
pub struct Slots {
    pub states: Vec<FmuState>,
    pub bytes: Vec<Vec<u8>>,
}

pub const SLOTS: usize = 3;

impl Slots {
    pub fn new() -> Slots {
        Slots { states: vec![FmuState(std::ptr::null_mut()); SLOTS], bytes: vec![Vec::new(); SLOTS] }
    }

    /// Frees what the FMU still holds (before fmi2FreeInstance).
    pub fn free_all(&mut self, inst: &Instance) {
        for s in &mut self.states {
            if !s.0.is_null() {
                inst.free_fmu_state(s);
                s.0 = std::ptr::null_mut();
            }
        }
    }
}

fn damaged(bytes: &[u8], damage: Damage) -> Vec<u8> {
    let mut b = bytes.to_vec();
    match damage {
        Damage::None => {}
        Damage::Truncated => {
            b.pop();
        }
        Damage::Flipped => {
            if !b.is_empty() {
                let i = b.len() / 2;
                b[i] ^= 0x5a;
            }
        }
        Damage::Foreign => b = b"not a FootContact state, just some bytes".to_vec(),
    }
    b
}

/// Makes the call on the instance through the C ABI.
pub fn execute(inst: &Instance, slots: &mut Slots, call: &Call) -> Outcome {
    let only = |status| Outcome { status, ..Outcome::default() };
    match call {
        Call::SetDebugLogging { on, categories } => {
            let c: Vec<&str> = categories.iter().map(String::as_str).collect();
            only(inst.set_debug_logging(*on, &c))
        }
        Call::SetupExperiment { start, stop } => only(inst.setup_experiment(None, *start, *stop)),
        Call::EnterInitializationMode => only(inst.enter_initialization_mode()),
        Call::ExitInitializationMode => only(inst.exit_initialization_mode()),
        Call::Terminate => only(inst.terminate()),
        Call::Reset => only(inst.reset()),
        Call::GetReal(vrs) => {
            let (status, reals) = inst.get_real(vrs);
            Outcome { status, reals, ..Outcome::default() }
        }
        Call::GetInteger(vrs) => {
            let (status, integers) = inst.get_integer(vrs);
            Outcome { status, integers, ..Outcome::default() }
        }
        Call::GetBoolean(vrs) => {
            let (status, booleans) = inst.get_boolean_raw(vrs);
            Outcome { status, booleans, ..Outcome::default() }
        }
        Call::GetString(vrs) => {
            let (status, strings) = inst.get_string(vrs);
            Outcome { status, strings, ..Outcome::default() }
        }
        Call::SetReal(vrs, values) => only(inst.set_real(vrs, values)),
        Call::SetInteger(vrs, values) => only(inst.set_integer(vrs, values)),
        Call::SetBoolean(vrs, values) => only(inst.set_boolean(vrs, values)),
        Call::SetString(vrs, values) => {
            let v: Vec<&str> = values.iter().map(String::as_str).collect();
            only(inst.set_string(vrs, &v))
        }
        Call::NullValues(f, vrs) => only(null_values(inst, *f, vrs)),
        Call::GetFMUstate(slot) => only(inst.get_fmu_state_into(&mut slots.states[*slot])),
        Call::SetFMUstate(slot) => only(inst.set_fmu_state(slots.states[*slot])),
        Call::FreeFMUstate(slot) => only(inst.free_fmu_state(&mut slots.states[*slot])),
        Call::SerializedFMUstateSize(slot) => {
            let (status, size) = inst.serialized_fmu_state_size(slots.states[*slot]);
            Outcome { status, size, ..Outcome::default() }
        }
        Call::SerializeFMUstate(slot) => {
            let state = slots.states[*slot];
            let (_, size) = inst.serialized_fmu_state_size(state);
            let mut bytes = vec![0u8; size];
            // SAFETY: `bytes` holds `size` bytes; `state` is null or a state of this instance.
            let status = unsafe {
                (inst.library().fmi2SerializeFMUstate)(inst.raw_component(), state.0, bytes.as_mut_ptr().cast(), size)
            };
            if status == Fmi2Status::OK {
                slots.bytes[*slot] = bytes;
            }
            only(status)
        }
        Call::DeSerializeFMUstate { from, into, damage } => {
            let bytes = damaged(&slots.bytes[*from], *damage);
            let mut st: Fmi2FmuState = slots.states[*into].0;
            // SAFETY: `bytes` holds bytes.len() bytes; `st` is null or a state of this instance.
            let status = unsafe {
                (inst.library().fmi2DeSerializeFMUstate)(inst.raw_component(), bytes.as_ptr().cast(), bytes.len(), &mut st)
            };
            slots.states[*into] = FmuState(st);
            only(status)
        }
        Call::GetDirectionalDerivative { unknowns, knowns, seed } => {
            let (status, reals) = inst.get_directional_derivative(unknowns, knowns, seed);
            Outcome { status, reals, ..Outcome::default() }
        }
        Call::SetRealInputDerivatives { vrs, orders, values } => only(inst.set_real_input_derivatives(vrs, orders, values)),
        Call::GetRealOutputDerivatives { vrs, orders } => {
            let (status, reals) = inst.get_real_output_derivatives(vrs, orders);
            Outcome { status, reals, ..Outcome::default() }
        }
        Call::DoStep { current, step } => only(inst.do_step(*current, *step, true)),
        Call::CancelStep => only(inst.cancel_step()),
        Call::GetStatus(kind) => {
            let (status, value) = inst.get_status(*kind);
            Outcome { status, integers: vec![value.0], ..Outcome::default() }
        }
        Call::GetRealStatus(kind) => {
            let (status, value) = inst.get_real_status(*kind);
            Outcome { status, reals: vec![value], ..Outcome::default() }
        }
        Call::GetIntegerStatus(kind) => only(inst.get_integer_status(*kind).0),
        Call::GetBooleanStatus(kind) => {
            let (status, value) = inst.get_boolean_status(*kind);
            Outcome { status, booleans: vec![value as i32], ..Outcome::default() }
        }
        Call::GetStringStatus(kind) => only(inst.get_string_status(*kind).0),
    }
}

/// A get or set with a NULL value array and `vrs.len()` > 0 (raw: the host wrappers never pass NULL).
pub fn null_values(inst: &Instance, f: Function, vrs: &[u32]) -> Fmi2Status {
    let lib = inst.library();
    let c = inst.raw_component();
    let (vr, n) = (vrs.as_ptr(), vrs.len());
    // SAFETY: `vr` holds n value references; the NULL value array is what is being tested.
    unsafe {
        match f {
            GetReal => (lib.fmi2GetReal)(c, vr, n, std::ptr::null_mut()),
            GetInteger => (lib.fmi2GetInteger)(c, vr, n, std::ptr::null_mut()),
            GetBoolean => (lib.fmi2GetBoolean)(c, vr, n, std::ptr::null_mut()),
            GetString => (lib.fmi2GetString)(c, vr, n, std::ptr::null_mut()),
            SetReal => (lib.fmi2SetReal)(c, vr, n, std::ptr::null()),
            SetInteger => (lib.fmi2SetInteger)(c, vr, n, std::ptr::null()),
            SetBoolean => (lib.fmi2SetBoolean)(c, vr, n, std::ptr::null()),
            SetString => (lib.fmi2SetString)(c, vr, n, std::ptr::null()),
            other => panic!("{other:?} has no value array"),
        }
    }
}

// ------------------------------------------------------------------------------------------
// The model of one instance
// ------------------------------------------------------------------------------------------

const PRESETS: [&str; 3] = ["opensim-moco-6", "foot-model-paper-9", "friction-study-5"];

/// What a FootContact instance holds, as far as the statuses of calls depend on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Values {
    reals: Vec<f64>,
    integers: Vec<i32>,
    strings: Vec<String>,
    /// du/dt of the inputs from fmi2SetRealInputDerivatives (0: held), by value reference.
    slopes: Vec<f64>,
}

impl Values {
    fn start() -> Values {
        let n = variables().len();
        let mut v = Values { reals: vec![0.0; n], integers: vec![0; n], strings: vec![String::new(); n], slopes: vec![0.0; n] };
        for var in variables() {
            let i = var.value_reference as usize;
            match &var.start {
                Some(Start::Real(x)) => v.reals[i] = *x,
                Some(Start::Integer(x)) => v.integers[i] = *x,
                Some(Start::String(s)) => v.strings[i] = s.to_string(),
                _ => {}
            }
        }
        v
    }
}

/// The model's instance: the FMI state, the experiment, and the values set.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub state: State,
    /// The last call was a step with the mobility coupling on: where its fixed point is not
    /// fully resolved it goes through with `fmi2Warning` (the FMU's own judgement, which this
    /// model does not repeat), otherwise `fmi2OK`.
    coupled_step: bool,
    /// A step went through: the step-averaged outputs hold its means whatever the inputs now.
    stepped: bool,
    /// After fmi2ExitInitializationMode (until fmi2Reset): fixed parameters are frozen.
    stepping: bool,
    pub time: f64,
    stop: Option<f64>,
    values: Values,
    /// The model snapshots behind the harness's FMU state slots.
    saved: Vec<Option<Box<Model>>>,
    /// Serialized buffers: the snapshot each one holds.
    serialized: Vec<Option<Box<Model>>>,
}

/// Value references the model looks at on every call (looked up by name once).
struct Known {
    preset: u32,
    count: u32,
    normal_law: u32,
    hindfoot_q: [u32; 4],
    toes_q: [u32; 4],
    /// `mobility[i][j - i]` is `coupling.mobility[i+1,j+1]` (j >= i).
    mobility: Vec<Vec<u32>>,
}

fn known() -> &'static Known {
    static KNOWN: std::sync::OnceLock<Known> = std::sync::OnceLock::new();
    KNOWN.get_or_init(|| {
        let q = |segment: &str| ["w", "x", "y", "z"].map(|p| vr_of(&format!("{segment}.orientation.{p}")));
        Known {
            preset: vr_of("spheres.preset"),
            count: vr_of("spheres.count"),
            normal_law: vr_of("contact.normal_law"),
            hindfoot_q: q("hindfoot"), toes_q: q("toes"),
            mobility: (0..model_description::MOBILITY_SIZE)
                .map(|i| (i..model_description::MOBILITY_SIZE).map(|j| vr_of(&format!("coupling.mobility[{},{}]", i + 1, j + 1))).collect())
                .collect(),
        }
    })
}

fn vr_of(name: &str) -> u32 {
    model_description::value_reference(name).unwrap_or_else(|| panic!("no variable {name}"))
}

/// The variable of FootContact (the FMU this model is of) with value reference `vr`; None for
/// any other (FootDynamics' variables are refused like unknown value references).
fn var(vr: u32) -> Option<&'static model_description::Variable> {
    variables().get(vr as usize).filter(|v| v.is_in(model_description::Fmu::Contact))
}

/// The step-averaged outputs (`grf.mean_force.x`, ...): the table's discrete Real outputs.
fn is_step_mean(v: &model_description::Variable) -> bool {
    v.causality == Causality::Output && v.var_type == VariableType::Real && v.variability == Variability::Discrete
}

impl Default for Model {
    fn default() -> Self {
        Model::new()
    }
}

impl Model {
    /// A freshly instantiated FMU.
    pub fn new() -> Model {
        Model {
            state: State::Instantiated,
            coupled_step: false,
            stepped: false,
            stepping: false,
            time: 0.0,
            stop: None,
            values: Values::start(),
            saved: vec![None; SLOTS],
            serialized: vec![None; SLOTS],
        }
    }

    pub fn real(&self, name: &str) -> f64 {
        self.values.reals[vr_of(name) as usize]
    }

    fn sphere_set_valid(&self) -> bool {
        let k = known();
        let preset = &self.values.strings[k.preset as usize];
        if preset == "friction-study-5" {
            // Point contacts (radius 0) carry no force under the OpenSim Hertz law (= 3): refused.
            return self.values.integers[k.normal_law as usize] != 3;
        }
        if PRESETS.contains(&preset.as_str()) {
            return true;
        }
        let count = self.values.integers[k.count as usize];
        preset == "custom" && (1..=model_description::MAX_SPHERES as i32).contains(&count)
    }

    /// The inputs `tau` into the coming step, extrapolated along their slopes as the FMU does.
    fn input_at(&self, vr: u32, tau: f64) -> f64 {
        let u = self.values.reals[vr as usize];
        if tau == 0.0 {
            u
        } else {
            u + self.values.slopes[vr as usize] * tau
        }
    }

    fn quaternion_valid(&self, parts: &[u32; 4], tau: f64) -> bool {
        let norm = parts.iter().map(|&vr| self.input_at(vr, tau).powi(2)).sum::<f64>().sqrt();
        norm > 1e-9
    }

    /// Whether the outputs can be computed `tau` into the coming step (a valid model and
    /// valid inputs).
    fn outputs_defined_at(&self, tau: f64) -> bool {
        let k = known();
        self.sphere_set_valid() && self.quaternion_valid(&k.hindfoot_q, tau) && self.quaternion_valid(&k.toes_q, tau)
    }

    /// The host's interface mobility (`coupling.mobility[i,j]`, upper triangle) is positive
    /// semi-definite: Cholesky of W + εI, ε a millionth of its largest diagonal entry (an
    /// all-zero W is no coupling).
    fn mobility_valid(&self) -> bool {
        let n = model_description::MOBILITY_SIZE;
        let w = nalgebra::DMatrix::from_fn(n, n, |i, j| self.values.reals[known().mobility[i.min(j)][i.max(j) - i.min(j)] as usize]);
        let scale = (0..n).map(|i| w[(i, i)]).fold(0.0, f64::max);
        scale == 0.0 && w.iter().all(|&x| x == 0.0) || nalgebra::Cholesky::new(w + nalgebra::DMatrix::identity(n, n) * (1e-6 * scale)).is_some()
    }

    fn mobility_nonzero(&self) -> bool {
        known().mobility.iter().flatten().any(|&vr| self.values.reals[vr as usize] != 0.0)
    }

    /// Whether the outputs can be computed now.
    pub fn outputs_defined(&self) -> bool {
        self.outputs_defined_at(0.0)
    }

    fn has_slopes(&self) -> bool {
        self.values.slopes.iter().any(|&s| s != 0.0)
    }

    fn settable(&self, vr: u32, access: VariableType) -> Option<&'static model_description::Variable> {
        let v = var(vr)?;
        let fixed_frozen = v.causality == Causality::Parameter && v.variability == Variability::Fixed && self.stepping;
        (v.var_type.access() == access && v.causality != Causality::Output && !fixed_frozen).then_some(v)
    }

    fn in_bounds(v: &model_description::Variable, x: f64) -> bool {
        !(v.min.is_some_and(|m| x < m) || v.max.is_some_and(|m| x > m))
    }

    fn readable(&self, vrs: &[u32], access: VariableType) -> bool {
        vrs.iter().all(|&vr| match var(vr) {
            Some(v) => {
                let defined = v.causality != Causality::Output
                    || self.outputs_defined()
                    || (is_step_mean(v) && self.stepped);
                v.var_type.access() == access && defined
            }
            None => false,
        })
    }

    /// The status the FMU must return for `call`; updates the model as the FMU must update itself.
    pub fn apply(&mut self, call: &Call) -> Fmi2Status {
        const OK: Fmi2Status = Fmi2Status::OK;
        const ERROR: Fmi2Status = Fmi2Status::ERROR;
        const DISCARD: Fmi2Status = Fmi2Status::DISCARD;
        const WARNING: Fmi2Status = Fmi2Status::WARNING;
        self.coupled_step = false;
        let f = call.function();
        if !allowed(f, self.state) {
            return ERROR;
        }
        let ok_if = |c: bool| if c { OK } else { ERROR };
        match call {
            Call::SetDebugLogging { categories, .. } => {
                ok_if(categories.iter().all(|c| LOG_CATEGORIES.iter().any(|k| k.0 == c.as_str())))
            }
            Call::SetupExperiment { start, stop } => {
                let good = start.is_finite() && stop.is_none_or(|s| s >= *start);
                if good {
                    self.time = *start;
                    self.stop = *stop;
                }
                ok_if(good)
            }
            Call::EnterInitializationMode => {
                self.state = State::InitializationMode;
                OK
            }
            Call::ExitInitializationMode => {
                let good = self.sphere_set_valid() && self.mobility_valid();
                if good {
                    self.state = State::StepComplete;
                    self.stepping = true;
                }
                ok_if(good)
            }
            Call::Terminate => {
                self.state = State::Terminated;
                OK
            }
            Call::Reset => {
                let saved = std::mem::take(&mut self.saved);
                let serialized = std::mem::take(&mut self.serialized);
                *self = Model { saved, serialized, ..Model::new() };
                OK
            }
            Call::GetReal(vrs) => ok_if(self.readable(vrs, VariableType::Real)),
            Call::GetInteger(vrs) => ok_if(self.readable(vrs, VariableType::Integer)),
            Call::GetBoolean(vrs) => ok_if(self.readable(vrs, VariableType::Boolean)),
            Call::GetString(vrs) => ok_if(self.readable(vrs, VariableType::String)),
            Call::SetReal(vrs, values) => {
                let good = vrs.iter().zip(values).all(|(&vr, &x)| {
                    self.settable(vr, VariableType::Real).is_some_and(|v| x.is_finite() && Self::in_bounds(v, x))
                });
                if good {
                    for (&vr, &x) in vrs.iter().zip(values) {
                        self.values.reals[vr as usize] = x;
                        // A value set without a derivative is held.
                        self.values.slopes[vr as usize] = 0.0;
                    }
                }
                ok_if(good)
            }
            Call::SetInteger(vrs, values) => {
                let good = vrs.iter().zip(values).all(|(&vr, &x)| {
                    self.settable(vr, VariableType::Integer).is_some_and(|v| {
                        Self::in_bounds(v, f64::from(x))
                            && match v.var_type {
                                VariableType::Enumeration(name) => model_description::enumerations()
                                    .iter()
                                    .any(|e| e.name == name && e.items.iter().any(|i| i.0 == x)),
                                _ => true,
                            }
                    })
                });
                if good {
                    for (&vr, &x) in vrs.iter().zip(values) {
                        self.values.integers[vr as usize] = x;
                    }
                }
                ok_if(good)
            }
            Call::SetBoolean(vrs, _) => ok_if(vrs.iter().all(|&vr| self.settable(vr, VariableType::Boolean).is_some())),
            Call::SetString(vrs, values) => {
                let good = vrs.iter().all(|&vr| self.settable(vr, VariableType::String).is_some());
                if good {
                    for (&vr, x) in vrs.iter().zip(values) {
                        self.values.strings[vr as usize] = x.clone();
                    }
                }
                ok_if(good)
            }
            Call::NullValues(..) => ERROR,
            Call::GetFMUstate(slot) => {
                if !CO_SIMULATION.can_get_and_set_fmu_state {
                    return ERROR;
                }
                self.saved[*slot] = Some(Box::new(self.snapshot()));
                OK
            }
            Call::SetFMUstate(slot) => {
                if !CO_SIMULATION.can_get_and_set_fmu_state {
                    return ERROR;
                }
                match self.saved[*slot].clone() {
                    Some(m) => {
                        self.restore(&m);
                        OK
                    }
                    None => ERROR,
                }
            }
            Call::FreeFMUstate(slot) => {
                if !CO_SIMULATION.can_get_and_set_fmu_state {
                    return ERROR;
                }
                self.saved[*slot] = None;
                OK
            }
            Call::SerializedFMUstateSize(slot) => {
                ok_if(CO_SIMULATION.can_serialize_fmu_state && self.saved[*slot].is_some())
            }
            Call::SerializeFMUstate(slot) => {
                let good = CO_SIMULATION.can_serialize_fmu_state && self.saved[*slot].is_some();
                if good {
                    self.serialized[*slot] = self.saved[*slot].clone();
                }
                ok_if(good)
            }
            Call::DeSerializeFMUstate { from, into, damage } => {
                let good = CO_SIMULATION.can_serialize_fmu_state && *damage == Damage::None && self.serialized[*from].is_some();
                if good {
                    self.saved[*into] = self.serialized[*from].clone();
                }
                ok_if(good)
            }
            Call::GetDirectionalDerivative { .. } => ok_if(CO_SIMULATION.provides_directional_derivative && self.outputs_defined()),
            Call::SetRealInputDerivatives { vrs, orders, values } => {
                let good = CO_SIMULATION.can_interpolate_inputs
                    && vrs.iter().zip(orders).zip(values).all(|((&vr, &o), x)| {
                        var(vr).is_some_and(|v| v.causality == Causality::Input && v.var_type == VariableType::Real)
                            && o == 1
                            && x.is_finite()
                    });
                if good {
                    for (&vr, &x) in vrs.iter().zip(values) {
                        self.values.slopes[vr as usize] = x;
                    }
                }
                ok_if(good)
            }
            Call::GetRealOutputDerivatives { vrs, orders } => ok_if(
                CO_SIMULATION.max_output_derivative_order >= 1
                    && self.outputs_defined()
                    && vrs.iter().zip(orders).all(|(&vr, &o)| {
                        var(vr).is_some_and(|v| v.causality == Causality::Output && v.var_type == VariableType::Real)
                            && o >= 1
                            && o as u32 <= CO_SIMULATION.max_output_derivative_order
                    }),
            ),
            Call::DoStep { current, step } if *step == 0.0 => {
                // Beyond the standard (which requires a step > 0): the outputs are evaluated at
                // the current point, time stays, and the FMU says so with fmi2Warning.
                let tolerance = COMMUNICATION_POINT_TOLERANCE * self.time.abs().max(1.0);
                let good = current.is_finite() && (current - self.time).abs() <= tolerance && self.outputs_defined();
                if good { WARNING } else { ERROR }
            }
            Call::DoStep { current, step } => {
                let tolerance = COMMUNICATION_POINT_TOLERANCE * self.time.abs().max(1.0);
                let good = current.is_finite()
                    && *step > 0.0
                    && step.is_finite()
                    && (current - self.time).abs() <= tolerance
                    && self.stop.is_none_or(|stop| current + step <= stop + COMMUNICATION_POINT_TOLERANCE * stop.abs().max(1.0))
                    && self.outputs_defined()
                    // The values the fuzzer uses cannot make a quaternion pass through zero
                    // inside a step, so both ends decide.
                    && self.outputs_defined_at(*step)
                    && self.mobility_valid();
                if good {
                    self.coupled_step = self.mobility_nonzero();
                    self.time = current + step;
                    self.stepped = true;
                    if self.has_slopes() {
                        // At the end of the step the inputs hold their extrapolated values.
                        for v in variables().iter().filter(|v| v.causality == Causality::Input) {
                            let i = v.value_reference as usize;
                            self.values.reals[i] += self.values.slopes[i] * step;
                        }
                    }
                }
                ok_if(good)
            }
            Call::CancelStep => ERROR,
            // fmi2DoStepStatus is only defined while a step is pending, which never happens.
            Call::GetStatus(_) => DISCARD,
            Call::GetRealStatus(kind) => if *kind == LAST_SUCCESSFUL_TIME { OK } else { DISCARD },
            Call::GetIntegerStatus(_) => DISCARD,
            Call::GetBooleanStatus(kind) => if *kind == TERMINATED { OK } else { DISCARD },
            Call::GetStringStatus(_) => DISCARD,
        }
    }

    fn snapshot(&self) -> Model {
        Model { saved: vec![None; SLOTS], serialized: vec![None; SLOTS], ..self.clone() }
    }

    fn restore(&mut self, m: &Model) {
        let saved = std::mem::take(&mut self.saved);
        let serialized = std::mem::take(&mut self.serialized);
        *self = Model { saved, serialized, ..m.clone() };
    }

    /// Checks the values an OK call returned against the model (`Err` says what differs).
    pub fn check_values(&self, call: &Call, out: &Outcome) -> Result<(), String> {
        if out.status != Fmi2Status::OK {
            return Ok(());
        }
        match call {
            Call::GetReal(vrs) => {
                for (&vr, &x) in vrs.iter().zip(&out.reals) {
                    let v = var(vr).expect("checked");
                    if v.causality == Causality::Output {
                        if !x.is_finite() {
                            return Err(format!("{} = {x} is not finite", v.name));
                        }
                    } else if x.to_bits() != self.values.reals[vr as usize].to_bits() {
                        return Err(format!("{} = {x}, but {} was set", v.name, self.values.reals[vr as usize]));
                    }
                }
            }
            Call::GetInteger(vrs) => {
                for (&vr, &x) in vrs.iter().zip(&out.integers) {
                    let v = var(vr).expect("checked");
                    let expected = if v.causality == Causality::Output { None } else { Some(self.values.integers[vr as usize]) };
                    if let Some(e) = expected.filter(|e| *e != x) {
                        return Err(format!("{} = {x}, but {e} was set", v.name));
                    }
                    if v.name == "contacts" && !(0..=model_description::MAX_SPHERES as i32).contains(&x) {
                        return Err(format!("contacts = {x}"));
                    }
                }
            }
            Call::GetBoolean(vrs) => {
                if let Some(b) = out.booleans.iter().find(|b| !matches!(b, 0 | 1)) {
                    return Err(format!("fmi2Boolean {b} of {vrs:?} is neither fmi2True nor fmi2False"));
                }
            }
            Call::GetString(vrs) => {
                for (&vr, s) in vrs.iter().zip(&out.strings) {
                    if *s != self.values.strings[vr as usize] {
                        return Err(format!("{} = \"{s}\", but \"{}\" was set", var(vr).expect("checked").name, self.values.strings[vr as usize]));
                    }
                }
            }
            Call::GetRealStatus(LAST_SUCCESSFUL_TIME) => {
                let t = out.reals[0];
                if (t - self.time).abs() > COMMUNICATION_POINT_TOLERANCE * self.time.abs().max(1.0) {
                    return Err(format!("fmi2LastSuccessfulTime = {t}, but the model is at {}", self.time));
                }
            }
            Call::GetBooleanStatus(TERMINATED) if out.booleans[0] != 0 => {
                return Err("fmi2Terminated = true: the foot never asks to end the simulation".into());
            }
            Call::GetDirectionalDerivative { .. } | Call::GetRealOutputDerivatives { .. } => {
                if let Some(x) = out.reals.iter().find(|x| !x.is_finite()) {
                    return Err(format!("derivative {x} is not finite"));
                }
            }
            _ => {}
        }
        Ok(())
    }
}

/// Runs `call` on the FMU and in the model and checks the status, the values and the log: an
/// fmi2Error comes with a logged error naming the function, any other status with none.
pub fn check(inst: &Instance, slots: &mut Slots, model: &mut Model, call: &Call) -> Result<Outcome, String> {
    inst.clear_logs();
    let before = model.state;
    let out = execute(inst, slots, call);
    let expected = model.apply(call);
    let logs = inst.logs();
    let context = || format!("{call:?} in state {before:?}");
    let unresolved_coupling = model.coupled_step && expected == Fmi2Status::OK && out.status == Fmi2Status::WARNING;
    if out.status != expected && !unresolved_coupling {
        return Err(format!(
            "{}: status {:?} but the model expects {expected:?}; log: {logs:?}",
            context(),
            out.status,
        ));
    }
    let errors: Vec<_> = logs.iter().filter(|r| r.status == Fmi2Status::ERROR).collect();
    if out.status == Fmi2Status::ERROR {
        let name = c_name(call.function());
        if !errors.iter().any(|r| r.message.starts_with(name) && r.category == "logStatusError") {
            return Err(format!("{}: fmi2Error without a logged error naming {name}: {logs:?}", context()));
        }
    } else if !errors.is_empty() {
        return Err(format!("{}: status {:?} but errors were logged: {errors:?}", context(), out.status));
    }
    if out.status == Fmi2Status::WARNING
        && !logs.iter().any(|r| r.status == Fmi2Status::WARNING && r.category == "logStatusWarning" && r.message.starts_with(c_name(call.function())))
    {
        return Err(format!("{}: fmi2Warning without a logged warning naming the function: {logs:?}", context()));
    }
    model.check_values(call, &out).map_err(|e| format!("{}: {e}", context()))?;
    Ok(out)
}
