//! One FMU instance: the engine, the call-sequence state machine of FMI 2.0 Co-Simulation,
//! and the logger. Nothing here is unsafe but the logger call.

use std::ffi::{CStr, CString};
use std::path::PathBuf;

use model_description::{Fmu, LogCategory};

use crate::engine::Engine;

use super::fmu_state::SavedStates;
use super::state_machine::State;
use super::types::{Fmi2CallbackFunctions, Fmi2Status};

pub struct Component {
    pub instance_name: String,
    /// The FMU the host instantiated (by its GUID): FootContact or FootDynamics.
    pub fmu: Fmu,
    instance_name_c: CString,
    callbacks: Fmi2CallbackFunctions,
    /// The categories switched on (all or none from `loggingOn` at instantiation, then by
    /// `fmi2SetDebugLogging`); errors and warnings are reported whatever the filter.
    enabled_categories: Vec<&'static str>,
    pub state: State,
    pub engine: Engine,
    pub resource_dir: Option<PathBuf>,
    /// Keeps the strings returned by `fmi2GetString` alive until the next call.
    pub string_values: Vec<CString>,
    pub saved_states: SavedStates,
}

impl Component {
    pub fn new(
        instance_name: &str,
        callbacks: Fmi2CallbackFunctions,
        logging_on: bool,
        fmu: Fmu,
    ) -> Component {
        Component {
            instance_name: instance_name.to_string(),
            fmu,
            instance_name_c: c_string(instance_name),
            callbacks,
            enabled_categories: if logging_on { declared_categories() } else { Vec::new() },
            state: State::Instantiated,
            engine: Engine::new(fmu),
            resource_dir: None,
            string_values: Vec::new(),
            saved_states: SavedStates::default(),
        }
    }

    /// `fmi2SetDebugLogging`: with no categories, `on` applies to all; otherwise to the listed
    /// ones only (the others keep their setting). Unknown names change nothing.
    pub fn set_debug_logging(&mut self, on: bool, categories: &[String]) -> Result<(), String> {
        let known = declared_categories();
        let mut selected = Vec::new();
        for name in categories {
            let found = known.iter().find(|k| **k == name.as_str()).ok_or_else(|| {
                format!("log category \"{name}\" is not declared (declared: {})", known.join(", "))
            })?;
            selected.push(*found);
        }
        if selected.is_empty() {
            self.enabled_categories = if on { known } else { Vec::new() };
        } else if on {
            for s in selected {
                if !self.enabled_categories.contains(&s) {
                    self.enabled_categories.push(s);
                }
            }
        } else {
            self.enabled_categories.retain(|c| !selected.contains(c));
        }
        Ok(())
    }

    pub fn category_enabled(&self, category: &str) -> bool {
        self.enabled_categories.contains(&category)
    }

    pub fn log(&self, status: Fmi2Status, category: &'static str, message: &str) {
        let always = matches!(status, Fmi2Status::ERROR | Fmi2Status::FATAL | Fmi2Status::WARNING);
        if !(always || self.category_enabled(category)) {
            return;
        }
        let Some(logger) = self.callbacks.logger else { return };
        let category = c_string(category);
        let message = c_string(message);
        #[allow(unsafe_code)]
        // SAFETY: the host gave this logger for this instance; every pointer passed lives for
        // the call, and the format "%s" consumes exactly the one string argument.
        unsafe {
            logger(
                self.callbacks.component_environment,
                self.instance_name_c.as_ptr(),
                status,
                category.as_ptr(),
                c"%s".as_ptr(),
                message.as_ptr(),
            );
        }
    }

    pub fn log_error(&self, message: &str) {
        self.log(Fmi2Status::ERROR, LogCategory::StatusError.name(), message);
    }

    /// Logs under `logStatusDiscard` with status fmi2Discard (the logger is called only when
    /// that category is on, as the standard asks for fmi2Discard).
    pub fn log_discard(&self, message: &str) {
        self.log(Fmi2Status::DISCARD, LogCategory::StatusDiscard.name(), message);
    }

    pub fn log_call(&self, message: impl FnOnce() -> String) {
        if self.category_enabled(LogCategory::Calls.name()) {
            self.log(Fmi2Status::OK, LogCategory::Calls.name(), &message());
        }
    }
}

fn declared_categories() -> Vec<&'static str> {
    model_description::LOG_CATEGORIES.iter().map(|c| c.0).collect()
}

/// A C string from Rust text; interior NULs (never produced here) are replaced.
pub fn c_string(s: &str) -> CString {
    CString::new(s.replace('\0', "\u{FFFD}")).expect("no NUL left")
}

/// Text from a C string the host passed; None for NULL.
pub fn from_c(s: *const std::os::raw::c_char) -> Option<String> {
    if s.is_null() {
        return None;
    }
    #[allow(unsafe_code)]
    // SAFETY: the standard requires a NUL-terminated string; NULL was handled above.
    Some(unsafe { CStr::from_ptr(s) }.to_string_lossy().into_owned())
}
