//! The engine's mode: the contact mode (segment poses in, `contact_mode`) or the dynamics mode
//! (knee, shank and ankle in, the toes integrated, `dynamics_mode`), each with the same
//! operations: built from the parameters at `exit_initialization`, outputs for the current
//! inputs, a step, output derivatives, and a snapshot an FMU state keeps (serde). The engine
//! calls them without knowing which mode it runs; the directional derivatives of both are in
//! `directional`.
//!
//! An enum rather than a trait object: two modes known here, each stage a plain value the FMU
//! state clones and serialises as it is (`#[derive(Clone, Serialize)]` on the snapshot enum
//! gives the tagged encoding the state format documents), and no dynamic dispatch in the step.

use model_description::{DynamicsKey, Fmu};
use serde::{Deserialize, Serialize};

use crate::contact::{ContactModel, ContactResult, ContactState};

use super::contact_mode::{ContactEvent, ContactSnapshot, ContactStage};
use super::dynamics_mode::{output_real as dynamics_output, DynamicsModeSnapshot, DynamicsStage};
use super::inputs::InputPoint;
use super::outputs::StepDone;
use super::{EngineError, VariableStore};

/// The contact variant is large (its result, ~4 KB) and unboxed: it is what every step of a
/// contact instance works on, and one per instance.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Mode {
    /// Also the mode of an instance not yet initialised, whatever its FMU: its outputs are the
    /// contact's of the inputs.
    Contact(ContactStage),
    /// Boxed: the chain and its outputs are several times the contact mode's size, which every
    /// FMU state of a contact instance would copy.
    Dynamics(Box<DynamicsStage>),
}

/// What an FMU state keeps of the mode. New modes append variants (see `saved_state`).
/// Built and taken apart once per encoding, never kept: the contact variant stays unboxed.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ModeSnapshot {
    Contact(ContactSnapshot),
    // --- forward dynamics
    Dynamics(DynamicsModeSnapshot),
}

impl Default for Mode {
    fn default() -> Self {
        Mode::Contact(ContactStage::default())
    }
}

impl Mode {
    /// The mode `kind` on the checked contact `model`, at `exit_initialization` (the dynamics
    /// mode's chain starts from the inputs at `time`).
    pub fn build(kind: Fmu, store: &VariableStore, model: ContactModel, time: f64, point: InputPoint) -> Result<Mode, EngineError> {
        Ok(match kind {
            Fmu::Contact => Mode::Contact(ContactStage::build(store, model)?),
            Fmu::Dynamics => Mode::Dynamics(Box::new(DynamicsStage::build(store, model, time, point)?)),
        })
    }

    /// The mode `kind` as `snapshot` saved it; `model` is the contact model of the parameters
    /// (None: not initialised, built when needed).
    pub fn restored(kind: Fmu, store: &VariableStore, model: Option<ContactModel>, snapshot: &ModeSnapshot) -> Result<Mode, EngineError> {
        match (model, snapshot) {
            (None, ModeSnapshot::Contact(s)) => Ok(Mode::Contact(ContactStage::restored(None, s.clone()))),
            (None, ModeSnapshot::Dynamics(_)) => Err(EngineError::new("a dynamics state in an instance not initialised")),
            (Some(model), ModeSnapshot::Contact(s)) if kind == Fmu::Contact => Ok(Mode::Contact(ContactStage::restored(Some(model), s.clone()))),
            (Some(model), ModeSnapshot::Dynamics(s)) if kind == Fmu::Dynamics => Ok(Mode::Dynamics(Box::new(DynamicsStage::restored(store, model, s)?))),
            (Some(_), saved) => Err(EngineError::new(format!(
                "this is {} but the state holds {}'s state",
                kind.model_identifier(),
                match saved {
                    ModeSnapshot::Contact(_) => Fmu::Contact,
                    ModeSnapshot::Dynamics(_) => Fmu::Dynamics,
                }
                .model_identifier()
            ))),
        }
    }

    pub fn snapshot(&self) -> ModeSnapshot {
        match self {
            Mode::Contact(c) => ModeSnapshot::Contact(c.snapshot()),
            Mode::Dynamics(d) => ModeSnapshot::Dynamics(d.snapshot()),
        }
    }

    fn fresh_mut(&mut self) -> &mut bool {
        match self {
            Mode::Contact(c) => &mut c.fresh,
            Mode::Dynamics(d) => &mut d.fresh,
        }
    }

    /// The outputs are those of the current inputs and parameters.
    pub fn is_fresh(&mut self) -> bool {
        *self.fresh_mut()
    }

    /// An input or parameter changed: the outputs are computed again when read (`fresh`
    /// false), or, undoing a refused change, stay those computed before (`fresh` as it was).
    pub fn set_fresh(&mut self, fresh: bool) {
        *self.fresh_mut() = fresh;
    }

    /// A parameter of the contact model changed: `model` is the new one (None: not initialised,
    /// built when needed).
    pub fn set_contact_model(&mut self, model: Option<ContactModel>) -> Result<(), EngineError> {
        match self {
            Mode::Contact(c) => c.set_model(model),
            Mode::Dynamics(d) => {
                if let Some(model) = model {
                    d.set_contact(model)?;
                }
            }
        }
        Ok(())
    }

    /// The contact model of the parameters (built when needed before `exit_initialization`).
    pub fn contact_model(&mut self, store: &VariableStore) -> Result<&ContactModel, EngineError> {
        match self {
            Mode::Contact(c) => c.model(store),
            Mode::Dynamics(d) => Ok(&d.foot.model.contact),
        }
    }

    /// The outputs for the current inputs: the contact result (the dynamics mode's with the rest
    /// of its outputs, [`Mode::dynamics_output`]). Always inlined (as the contact stage's): every
    /// output read passes here, and only the first after a change computes them; a call per
    /// read cost a quarter of `fmi2GetReal`.
    #[inline(always)]
    pub fn outputs(&mut self, point: InputPoint) -> Result<&ContactResult, EngineError> {
        match self {
            Mode::Contact(c) => c.outputs(point),
            Mode::Dynamics(d) => Ok(&d.outputs(point)?.contact),
        }
    }

    /// A dynamics-mode output of the last computed outputs (0 in the contact mode).
    pub fn dynamics_output(&self, key: DynamicsKey) -> f64 {
        match self {
            Mode::Contact(_) => 0.0,
            Mode::Dynamics(d) => dynamics_output(key, d.current_outputs()),
        }
    }

    /// The integrator's accepted steps (0 in the contact mode).
    pub fn integrator_steps(&self) -> i32 {
        match self {
            Mode::Contact(_) => 0,
            Mode::Dynamics(d) => d.steps(),
        }
    }

    /// The step from `current` by `step` along `point`'s inputs: the mode's state at its end is
    /// committed, or, when it fails, nothing changes but the outputs to compute again.
    pub fn step(&mut self, point: InputPoint, current: f64, step: f64) -> Result<StepDone, EngineError> {
        match self {
            Mode::Contact(c) => c.step(point, current, step),
            Mode::Dynamics(d) => d.step(point, current, step),
        }
    }

    /// First time derivatives of the checked Real outputs `vrs`; the outputs are current.
    pub fn output_derivatives(&self, point: InputPoint, vrs: &[u32], values: &mut [f64]) -> Result<(), EngineError> {
        match self {
            Mode::Contact(c) => c.output_derivatives(point, vrs, values),
            Mode::Dynamics(d) => d.output_derivatives(point, vrs, values),
        }
    }

    /// The contact state at the current point (the dynamics mode's chain carries its own: none).
    pub fn contact_state(&self) -> &ContactState {
        static NONE: std::sync::OnceLock<ContactState> = std::sync::OnceLock::new();
        match self {
            Mode::Contact(c) => &c.state,
            Mode::Dynamics(_) => NONE.get_or_init(ContactState::default),
        }
    }

    /// The spheres that touched down or lifted off during the last step (the contact mode's).
    pub fn contact_events(&self) -> &[ContactEvent] {
        match self {
            Mode::Contact(c) => c.events(),
            Mode::Dynamics(_) => &[],
        }
    }

    #[cfg(test)]
    pub fn contact(&self) -> Option<&ContactStage> {
        match self {
            Mode::Contact(c) => Some(c),
            Mode::Dynamics(_) => None,
        }
    }
}
