//! The FootContact variable table: the single source of truth for the `modelDescription.xml`
//! of both FMUs made from it (see [`fmu`] and [`xml`]), for the value-reference dispatch of the
//! binary (the engine matches on [`Key`]), and for their GUIDs (see [`guid`]).
//!
//! Value reference = index of the variable in [`variables()`], the same in each FMU that
//! declares it (so an FMU's value references are not contiguous). Names are the public interface.

pub mod capabilities;
pub mod enumerations;
pub mod fmu;
pub mod table;
pub mod units;
pub mod xml;

pub use capabilities::{
    CoSimulationCapabilities, CO_SIMULATION, DEFAULT_START_TIME, DEFAULT_STEP_SIZE, DEFAULT_STOP_TIME,
    GENERATION_TOOL, LOG_CATEGORIES, LogCategory,
};
pub use enumerations::{
    enumerations, enumerations_of, Choice, DampingModelChoice, Enumeration, FootSideChoice, FormulationChoice, FrictionLawChoice,
    NormalLawChoice, UpAxisChoice,
};
pub use fmu::{Fmu, Fmus};
pub use table::{input_segment, output_depends_on_input, parameter_affects_initial_outputs};

pub use table::{
    declared_mask, variables, variables_of, Axis, Causality, Initial, Key, QuaternionPart, Segment, Start,
    Variability, Variable, VariableType, MAX_SPHERES, MOBILITY_SIZE, segment_code, segment_from_code,
    mobility_coordinate,
};
// --- forward dynamics
pub use table::{ChainBody, DynamicsKey, InertiaPart};

pub const FMI_VERSION: &str = "2.0";

/// Deterministic GUID of FMU `fmu`: a UUID v5 over its identifier and the canonical text of its
/// variables (every field that the XML carries) and enumerations, so a change to any of them
/// changes the GUID of both XML and binary, and the two FMUs never share one.
pub fn guid(fmu: Fmu) -> String {
    let mut canonical = format!("{}\n", fmu.model_identifier());
    for v in variables_of(fmu) {
        canonical.push_str(&v.canonical_line());
        canonical.push('\n');
    }
    for e in enumerations_of(fmu) {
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
