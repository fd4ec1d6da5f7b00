//! The FMI 2.0 Co-Simulation state machine (standard, §4.2.4): the states, and the sets of
//! states in which each function may be called.

/// The states of the FMI 2.0 Co-Simulation state machine (standard, §4.2.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    Instantiated,
    InitializationMode,
    StepComplete,
    StepFailed,
    StepCanceled,
    Terminated,
    Error,
    /// Never entered: no failure of this FMU is fatal to the process.
    #[allow(dead_code)]
    Fatal,
}

impl State {
    const fn bit(self) -> u8 {
        1 << self as u8
    }
}

/// A set of states in which a function may be called.
#[derive(Debug, Clone, Copy)]
pub struct States(u8);

impl States {
    pub const fn of(states: &[State]) -> States {
        let mut bits = 0;
        let mut i = 0;
        while i < states.len() {
            bits |= states[i].bit();
            i += 1;
        }
        States(bits)
    }
    pub fn contains(self, s: State) -> bool {
        self.0 & s.bit() != 0
    }
}

use State::*;
pub const ANY_BUT_FATAL: States =
    States::of(&[Instantiated, InitializationMode, StepComplete, StepFailed, StepCanceled, Terminated, Error]);
pub const INSTANTIATED: States = States::of(&[Instantiated]);
pub const INITIALIZATION: States = States::of(&[InitializationMode]);
pub const STEP_COMPLETE: States = States::of(&[StepComplete]);
pub const STEPPED: States = States::of(&[StepComplete, StepFailed]);
pub const GETTABLE: States = States::of(&[InitializationMode, StepComplete, StepFailed, StepCanceled, Terminated, Error]);
pub const SETTABLE: States = States::of(&[Instantiated, InitializationMode, StepComplete]);
pub const STATUS_QUERY: States = States::of(&[StepComplete, StepFailed, StepCanceled, Terminated]);
pub const INPUT_DERIVATIVES: States = States::of(&[Instantiated, InitializationMode, StepComplete]);
pub const OUTPUT_DERIVATIVES: States = States::of(&[StepComplete, StepFailed, StepCanceled, Terminated, Error]);
/// Not in Error: after an internal error the instance's data are not trusted to be saved.
pub const SAVABLE: States = States::of(&[Instantiated, InitializationMode, StepComplete, Terminated]);
