//! The FMU states an instance handed out (`fmi2GetFMUstate`, `fmi2DeSerializeFMUstate`).
//!
//! The instance owns them: a host's `fmi2FMUstate` is only compared with the addresses of the
//! states it owns, never dereferenced, so a foreign, stale or freed pointer is an error, not
//! undefined behaviour. States still held at `fmi2FreeInstance` are freed with the instance.

use crate::engine::{saved_state, Engine};

use super::state_machine::State;
use super::types::Fmi2FmuState;

/// A saved instance: its place in the state machine and its engine.
#[derive(Debug, Clone)]
pub struct SavedState {
    pub machine: State,
    pub engine: Engine,
}

impl SavedState {
    pub fn to_bytes(&self) -> Vec<u8> {
        saved_state::encode(&self.engine, lifecycle_tag(self.machine))
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<SavedState, String> {
        let (engine, tag) = saved_state::decode(bytes).map_err(|e| e.message)?;
        let machine = machine_state(tag).ok_or_else(|| format!("not a usable FootContact FMU state: lifecycle tag {tag} is not a state of this FMU"))?;
        let initialized = matches!(machine, State::StepComplete | State::Terminated);
        if initialized != engine.is_initialized() {
            return Err(format!("not a usable FootContact FMU state: lifecycle {machine:?} contradicts its initialisation flag"));
        }
        Ok(SavedState { machine, engine })
    }
}

/// The states a saved state can be in (the others are never saved: see `fmi2GetFMUstate`).
fn lifecycle_tag(state: State) -> u8 {
    match state {
        State::Instantiated => 0,
        State::InitializationMode => 1,
        State::StepComplete => 2,
        State::Terminated => 3,
        other => unreachable!("{other:?} is never saved"),
    }
}

fn machine_state(tag: u8) -> Option<State> {
    Some(match tag {
        0 => State::Instantiated,
        1 => State::InitializationMode,
        2 => State::StepComplete,
        3 => State::Terminated,
        _ => return None,
    })
}

#[derive(Debug, Default)]
pub struct SavedStates {
    /// Boxed: a handle is the address of its state, which must not move when the list grows.
    #[allow(clippy::vec_box)]
    live: Vec<Box<SavedState>>,
}

impl SavedStates {
    fn position(&self, handle: Fmi2FmuState) -> Result<usize, String> {
        if handle.is_null() {
            return Err("FMUstate is NULL".into());
        }
        self.live
            .iter()
            .position(|s| std::ptr::eq(&**s, handle as *const SavedState))
            .ok_or_else(|| format!("FMUstate {handle:p} is not a live state of this instance (foreign, or already freed)"))
    }

    /// Stores `state` and returns its handle.
    pub fn insert(&mut self, state: SavedState) -> Fmi2FmuState {
        let boxed = Box::new(state);
        let handle = &*boxed as *const SavedState as Fmi2FmuState;
        self.live.push(boxed);
        handle
    }

    pub fn get(&self, handle: Fmi2FmuState) -> Result<&SavedState, String> {
        Ok(&self.live[self.position(handle)?])
    }

    /// Overwrites the state behind `handle` (its address stays the same).
    pub fn replace(&mut self, handle: Fmi2FmuState, state: SavedState) -> Result<(), String> {
        let i = self.position(handle)?;
        *self.live[i] = state;
        Ok(())
    }

    pub fn free(&mut self, handle: Fmi2FmuState) -> Result<(), String> {
        let i = self.position(handle)?;
        self.live.swap_remove(i);
        Ok(())
    }
}
