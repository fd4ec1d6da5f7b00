//! The FootContact variable table: the single source of truth for `modelDescription.xml`
//! (see [`xml`]), for the value-reference dispatch of the FMU (the engine matches on
//! [`Key`]), and for the GUID (see [`guid`]).
//!
//! Value reference = index of the variable in [`variables()`]. Names are the public interface.

pub mod capabilities;
pub mod enumerations;
pub mod table;
pub mod units;
pub mod xml;

pub use capabilities::{
    CoSimulationCapabilities, CO_SIMULATION, DEFAULT_START_TIME, DEFAULT_STEP_SIZE, DEFAULT_STOP_TIME,
    GENERATION_TOOL, LOG_CATEGORIES, LogCategory,
};
pub use enumerations::{
    enumerations, Choice, DampingModelChoice, Enumeration, FootSideChoice, FormulationChoice, FrictionLawChoice, ModeChoice,
    NormalLawChoice, UpAxisChoice,
};
pub use table::{input_segment, output_depends_on_input, parameter_affects_initial_outputs};

pub use table::{
    variables, Axis, Causality, Initial, Key, QuaternionPart, Segment, Start,
    Variability, Variable, VariableType, MAX_SPHERES, MOBILITY_SIZE, segment_code, segment_from_code,
    mobility_coordinate,
};
// --- forward dynamics
pub use table::{ChainBody, DynamicsKey, InertiaPart};

/// FMI model identifier: the name of the shared library in `binaries/linux64/`.
pub const MODEL_IDENTIFIER: &str = "FootContact";
pub const MODEL_NAME: &str = "FootContact";
pub const FMI_VERSION: &str = "2.0";
/// The `description` attribute of `fmiModelDescription`.
pub const MODEL_DESCRIPTION: &str =
    "Biomechanical foot-ground contact model: segment poses in, ground reaction forces out";

/// Deterministic GUID: a UUID v5 over the canonical text of the table (every field that the
/// XML carries), so a change to any variable changes the GUID of both XML and binary.
pub fn guid() -> String {
    let mut canonical = String::new();
    for v in variables() {
        canonical.push_str(&v.canonical_line());
        canonical.push('\n');
    }
    for e in enumerations() {
        canonical.push_str(&format!("{e:?}\n"));
    }
    let namespace = uuid::Uuid::NAMESPACE_URL;
    let id = uuid::Uuid::new_v5(&namespace, canonical.as_bytes());
    format!("{{{}}}", id.hyphenated())
}

/// Index of a variable by its name (value reference), for tests and tools.
pub fn value_reference(name: &str) -> Option<u32> {
    variables().iter().find(|v| v.name == name).map(|v| v.value_reference)
}

/// Value reference of the variable that means `key`. Every [`Key`] the engine uses is in the
/// table; a missing one is a programming error caught by the table's own tests.
pub fn value_reference_of(key: Key) -> u32 {
    use std::collections::HashMap;
    use std::sync::OnceLock;
    static BY_KEY: OnceLock<HashMap<Key, u32>> = OnceLock::new();
    let map = BY_KEY.get_or_init(|| variables().iter().map(|v| (v.key, v.value_reference)).collect());
    *map.get(&key).unwrap_or_else(|| panic!("{key:?} is not in the variable table"))
}
