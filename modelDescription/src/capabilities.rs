//! What the FMU declares besides its variables: the Co-Simulation capability flags, the log
//! categories and the default experiment. Both the XML writer and the `fmi2` layer read these
//! constants, so a capability is switched on in one place.

/// The capability flags of the `<CoSimulation>` element (FMI 2.0, section 4.3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CoSimulationCapabilities {
    pub needs_execution_tool: bool,
    pub can_handle_variable_communication_step_size: bool,
    /// `fmi2SetRealInputDerivatives` is honoured (inputs are extrapolated inside a step).
    pub can_interpolate_inputs: bool,
    /// Highest order served by `fmi2GetRealOutputDerivatives` (0: none).
    pub max_output_derivative_order: u32,
    pub can_run_asynchronuously: bool,
    pub can_be_instantiated_only_once_per_process: bool,
    pub can_not_use_memory_management_functions: bool,
    pub can_get_and_set_fmu_state: bool,
    pub can_serialize_fmu_state: bool,
    pub provides_directional_derivative: bool,
}

/// The capabilities the FMU declares (and the `fmi2` layer must honour).
pub const CO_SIMULATION: CoSimulationCapabilities = CoSimulationCapabilities {
    needs_execution_tool: false,
    can_handle_variable_communication_step_size: true,
    can_interpolate_inputs: true,
    max_output_derivative_order: 1,
    can_run_asynchronuously: false,
    can_be_instantiated_only_once_per_process: false,
    can_not_use_memory_management_functions: true,
    can_get_and_set_fmu_state: true,
    can_serialize_fmu_state: true,
    provides_directional_derivative: true,
};

/// The log categories declared in `<LogCategories>`: (name, description). The `fmi2` layer
/// accepts exactly these in `fmi2SetDebugLogging` and logs under them.
/// Errors and warnings reach the logger whatever the filter (the standard requires the logger
/// call before fmi2Error / fmi2Warning is returned); the other categories are switched by
/// `fmi2SetDebugLogging` (all off unless `loggingOn` at instantiation).
pub const LOG_CATEGORIES: &[(&str, &str)] = &[
    ("logEvents", "Log events: initialization, parameter changes, mode switches"),
    ("logStatusWarning", "Log messages with status fmi2Warning (always delivered)"),
    ("logStatusDiscard", "Log messages with status fmi2Discard (status queries this FMU cannot answer)"),
    ("logStatusError", "Log messages with status fmi2Error: bad arguments, bad values, call-sequence errors (always delivered)"),
    ("logStatusFatal", "Log messages with status fmi2Fatal"),
    ("logCalls", "Log every call of an fmi2 function (fmi2DoStep with its communication point and step size)"),
    ("logContactEvents", "Log each sphere touching down on (onset) and lifting off the floor, with the time"),
];

/// A log category, by its place in [`LOG_CATEGORIES`] (the names are written there only).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogCategory {
    Events,
    StatusWarning,
    StatusDiscard,
    StatusError,
    StatusFatal,
    Calls,
    ContactEvents,
}

impl LogCategory {
    pub const fn name(self) -> &'static str {
        LOG_CATEGORIES[self as usize].0
    }
}

/// `<DefaultExperiment>`: the span of the bundled walking trial (0.2 s to 2.25 s, 2000 Hz).
pub const DEFAULT_START_TIME: f64 = 0.2;
pub const DEFAULT_STOP_TIME: f64 = 2.25;
pub const DEFAULT_STEP_SIZE: f64 = 0.0005;

/// `generationTool` attribute.
pub const GENERATION_TOOL: &str = "FootContact fmu_build";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_log_category_has_a_variant() {
        assert_eq!(LogCategory::ContactEvents as usize + 1, LOG_CATEGORIES.len());
        assert_eq!(LogCategory::StatusError.name(), "logStatusError");
    }
}
