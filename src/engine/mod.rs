//! The co-simulation engine (no FFI): the values of the table's variables, the contact model
//! they describe, the contact result, and time. The `fmi2` layer translates C calls into calls
//! of [`Engine`]; tools use [`ParameterSet`] to get the same model without the FMU.

mod contact_mode;
mod cosimulation;
pub mod coupling;
mod directional;
// --- forward dynamics
mod dynamics_mode;
mod error;
mod inputs;
mod mode;
pub mod model_builder;
mod outputs;
pub mod parameter_file;
pub mod saved_state;
mod variables;

pub use contact_mode::{ContactEvent, MAX_SUBSTEPS};
pub use cosimulation::{Engine, COMMUNICATION_POINT_TOLERANCE};
pub use inputs::{segment_kinematics, INPUT_COUNT};
pub use error::EngineError;
pub use outputs::{output_real, Wrenches, OUTPUT_DERIVATIVE_STEP};
pub use parameter_file::{parameter_value, ParameterFile};
pub use variables::{ParameterValue, SetPhase, VariableStore};

use model_description::Fmu;

use crate::contact::ContactModel;

/// FootContact's parameters with their start values, for building the same contact model the
/// FMU builds, without the FMU.
#[derive(Debug, Clone)]
pub struct ParameterSet(VariableStore);

impl ParameterSet {
    pub fn from_start_values() -> Self {
        ParameterSet(VariableStore::from_start_values(Fmu::Contact))
    }

    /// The start values overridden by a parameter file (the FMU's `parameters.file`; here the
    /// path is used as given). Parameters set afterwards take precedence, as in the FMU.
    pub fn from_file(path: &std::path::Path) -> Result<Self, EngineError> {
        let file = ParameterFile::load(path)?;
        let mut store = VariableStore::from_start_values(Fmu::Contact);
        store.set_by_name("parameters.file", &ParameterValue::String(path.display().to_string()))?;
        store.apply_parameter_file(&file.values);
        Ok(ParameterSet(store))
    }

    /// Sets a Real parameter by its FMU name (e.g. `floor.height`), with the FMU's checks.
    pub fn set_real(&mut self, name: &str, value: f64) -> Result<(), EngineError> {
        self.set(name, &ParameterValue::Real(value))
    }

    /// Sets an Integer or enumeration parameter by its FMU name (e.g. `foot.side`).
    pub fn set_integer(&mut self, name: &str, value: i32) -> Result<(), EngineError> {
        self.set(name, &ParameterValue::Integer(value))
    }

    /// Sets a String parameter by its FMU name (e.g. `spheres.preset`).
    pub fn set_string(&mut self, name: &str, value: &str) -> Result<(), EngineError> {
        self.set(name, &ParameterValue::String(value.to_string()))
    }

    /// Sets a parameter by its FMU name with a value of its type, with the FMU's checks.
    pub fn set(&mut self, name: &str, value: &ParameterValue) -> Result<(), EngineError> {
        self.0.set_by_name(name, value)
    }

    /// The current value of a parameter by its FMU name (None: not a parameter).
    pub fn value(&self, name: &str) -> Option<ParameterValue> {
        self.0.value_by_name(name)
    }

    pub fn contact_model(&self) -> Result<ContactModel, EngineError> {
        model_builder::contact_model(&self.0)
    }
}
