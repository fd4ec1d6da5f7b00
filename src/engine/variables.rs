//! The values of every variable of the table, by value reference, with the checks that the
//! table implies (type, causality, variability, finiteness, bounds). Outputs are not stored
//! here: the engine computes them from the contact result.

use std::borrow::Borrow;

use model_description::{value_reference_of, variables, Causality, Choice, Fmu, Key, Start, Variability, Variable, VariableType};

use super::EngineError;

/// A typed parameter value (a parameter file's entry, or a value set by name).
#[derive(Debug, Clone, PartialEq)]
pub enum ParameterValue {
    Real(f64),
    Integer(i32),
    Boolean(bool),
    String(String),
}

impl ParameterValue {
    /// As JSON (enumerations as their number, which FMPy's `start_values` also takes).
    pub fn to_json(&self) -> serde_json::Value {
        match self {
            ParameterValue::Real(x) => serde_json::json!(x),
            ParameterValue::Integer(i) => serde_json::json!(i),
            ParameterValue::Boolean(b) => serde_json::json!(b),
            ParameterValue::String(s) => serde_json::json!(s),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct VariableStore {
    /// The FMU of the instance: what it computes and which variables it declares.
    fmu: Fmu,
    reals: Vec<f64>,
    integers: Vec<i32>,
    booleans: Vec<bool>,
    strings: Vec<String>,
    /// Set individually (fmi2Set*, by name): a parameter file does not override these.
    explicit: Vec<bool>,
}

/// Parameter and input values by type, in table order (see [`VariableStore::stored_values`]).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct StoredValues {
    pub reals: Vec<f64>,
    pub integers: Vec<i32>,
    pub booleans: Vec<bool>,
    pub strings: Vec<String>,
    /// Whether each value was set individually (a parameter file does not override those).
    pub explicit: Vec<bool>,
}

/// Whether fixed parameters may still be set (before `exit_initialization`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetPhase {
    Configuring,
    Stepping,
}

pub(crate) fn variable(vr: u32) -> Result<&'static Variable, EngineError> {
    variables()
        .get(vr as usize)
        .ok_or_else(|| EngineError::new(format!("unknown value reference {vr} (valid: 0..{})", variables().len())))
}

fn expect_type(v: &Variable, access: VariableType) -> Result<(), EngineError> {
    if v.var_type.access() == access {
        Ok(())
    } else {
        Err(EngineError::new(format!(
            "{} (value reference {}) is {:?}, not {:?}",
            v.name, v.value_reference, v.var_type, access
        )))
    }
}

fn check_settable(v: &Variable, phase: SetPhase) -> Result<(), EngineError> {
    match (v.causality, v.variability, phase) {
        (Causality::Output, _, _) => Err(EngineError::new(format!("{} is an output and cannot be set", v.name))),
        (Causality::Parameter, Variability::Fixed, SetPhase::Stepping) => Err(EngineError::new(format!(
            "{} is a fixed parameter: it can only be set before fmi2ExitInitializationMode",
            v.name
        ))),
        _ => Ok(()),
    }
}

fn check_bounds(v: &Variable, value: f64) -> Result<(), EngineError> {
    let below = v.min.is_some_and(|min| value < min);
    let above = v.max.is_some_and(|max| value > max);
    if below || above {
        let fmt = |b: Option<f64>| b.map_or("unbounded".to_string(), |x| x.to_string());
        return Err(EngineError::new(format!(
            "{} = {} is outside its range [{}, {}]",
            v.name,
            value,
            fmt(v.min),
            fmt(v.max)
        )));
    }
    Ok(())
}

impl VariableStore {
    /// The store of an instance of FMU `fmu` (every variable of the table at its start value).
    pub fn from_start_values(fmu: Fmu) -> Self {
        let n = variables().len();
        let mut store = VariableStore {
            fmu,
            reals: vec![0.0; n],
            integers: vec![0; n],
            booleans: vec![false; n],
            strings: vec![String::new(); n],
            explicit: vec![false; n],
        };
        for v in variables() {
            let i = v.value_reference as usize;
            match &v.start {
                Some(Start::Real(x)) => store.reals[i] = *x,
                Some(Start::Integer(x)) => store.integers[i] = *x,
                Some(Start::Boolean(x)) => store.booleans[i] = *x,
                Some(Start::String(x)) => store.strings[i] = (*x).to_string(),
                None => {}
            }
        }
        store
    }

    /// The FMU this store is an instance of.
    pub fn fmu(&self) -> Fmu {
        self.fmu
    }

    /// Which value references this instance's FMU declares (indexed by value reference).
    pub fn declared_mask(&self) -> &'static [bool] {
        model_description::declared_mask(self.fmu)
    }

    /// The variable with value reference `vr` if this instance's FMU declares it; otherwise an
    /// error naming it and the FMU (the other FMU's variables are in the table, not here).
    pub fn declared(&self, vr: u32) -> Result<&'static Variable, EngineError> {
        let v = variable(vr)?;
        if self.declared_mask().get(vr as usize) == Some(&true) {
            Ok(v)
        } else {
            Err(EngineError::new(format!("value reference {vr} ({}) is not a variable of {}", v.name, self.fmu.model_identifier())))
        }
    }

    /// Checks a Real value without storing it; returns the variable.
    pub fn check_real(&self, vr: u32, value: f64, phase: SetPhase) -> Result<&'static Variable, EngineError> {
        let v = variable(vr)?;
        expect_type(v, VariableType::Real)?;
        check_settable(v, phase)?;
        if !value.is_finite() {
            return Err(EngineError::new(format!("{} = {} is not a finite number", v.name, value)));
        }
        check_bounds(v, value)?;
        Ok(v)
    }

    pub fn set_real(&mut self, vr: u32, value: f64, phase: SetPhase) -> Result<&'static Variable, EngineError> {
        let v = self.check_real(vr, value, phase)?;
        self.put_real(vr, value);
        Ok(v)
    }

    pub fn check_integer(&self, vr: u32, value: i32, phase: SetPhase) -> Result<&'static Variable, EngineError> {
        let v = variable(vr)?;
        expect_type(v, VariableType::Integer)?;
        check_settable(v, phase)?;
        check_bounds(v, f64::from(value))?;
        if let VariableType::Enumeration(name) = v.var_type {
            let e = model_description::enumerations().into_iter().find(|e| e.name == name);
            if let Some(e) = e {
                if !e.items.iter().any(|item| item.0 == value) {
                    let allowed: Vec<String> = e.items.iter().map(|i| format!("{} = {}", i.0, i.1)).collect();
                    return Err(EngineError::new(format!("{} = {} is not one of {}", v.name, value, allowed.join(", "))));
                }
            }
        }
        Ok(v)
    }

    pub fn check_boolean(&self, vr: u32, _value: bool, phase: SetPhase) -> Result<&'static Variable, EngineError> {
        let v = variable(vr)?;
        expect_type(v, VariableType::Boolean)?;
        check_settable(v, phase)?;
        Ok(v)
    }

    pub fn check_string(&self, vr: u32, _value: &str, phase: SetPhase) -> Result<&'static Variable, EngineError> {
        let v = variable(vr)?;
        expect_type(v, VariableType::String)?;
        check_settable(v, phase)?;
        Ok(v)
    }

    pub(crate) fn put_real(&mut self, vr: u32, value: f64) {
        self.reals[vr as usize] = value;
        self.explicit[vr as usize] = true;
    }

    pub(crate) fn put_integer(&mut self, vr: u32, value: i32) {
        self.integers[vr as usize] = value;
        self.explicit[vr as usize] = true;
    }

    pub(crate) fn put_boolean(&mut self, vr: u32, value: bool) {
        self.booleans[vr as usize] = value;
        self.explicit[vr as usize] = true;
    }

    pub(crate) fn put_string(&mut self, vr: u32, value: &str) {
        value.clone_into(&mut self.strings[vr as usize]);
        self.explicit[vr as usize] = true;
    }

    /// Applies a parameter file's values (none: no file): every parameter not set individually
    /// gets its start value, then the file's value. Individually set parameters keep theirs.
    pub(crate) fn apply_parameter_file(&mut self, file_values: &[(u32, ParameterValue)]) {
        let start = VariableStore::from_start_values(self.fmu);
        for v in variables().iter().filter(|v| v.is_parameter()) {
            let i = v.value_reference as usize;
            if !self.explicit[i] {
                self.reals[i] = start.reals[i];
                self.integers[i] = start.integers[i];
                self.booleans[i] = start.booleans[i];
                self.strings[i].clone_from(&start.strings[i]);
            }
        }
        for (vr, value) in file_values {
            let i = *vr as usize;
            if self.explicit[i] {
                continue;
            }
            match value {
                ParameterValue::Real(x) => self.reals[i] = *x,
                ParameterValue::Integer(x) => self.integers[i] = *x,
                ParameterValue::Boolean(x) => self.booleans[i] = *x,
                ParameterValue::String(x) => self.strings[i].clone_from(x),
            }
        }
    }

    /// Stored value of a non-output Real.
    pub fn real(&self, key: Key) -> f64 {
        self.reals[model_description::value_reference_of(key) as usize]
    }

    pub fn integer(&self, key: Key) -> i32 {
        self.integers[model_description::value_reference_of(key) as usize]
    }

    /// The enumeration parameter `key` as its table type; a code outside it (a stored value is
    /// checked when set, so only a corrupt state has one) is an error that names the variable.
    pub fn choice<T: Choice>(&self, key: Key) -> Result<T, EngineError> {
        let vr = value_reference_of(key);
        T::decode(&variables()[vr as usize].name, self.integers[vr as usize]).map_err(EngineError::new)
    }

    pub fn string(&self, key: Key) -> &str {
        &self.strings[model_description::value_reference_of(key) as usize]
    }

    pub(crate) fn real_at(&self, vr: u32) -> f64 {
        self.reals[vr as usize]
    }

    /// `count` consecutive Real values from `vr` on.
    pub(crate) fn reals_from(&self, vr: u32, count: usize) -> &[f64] {
        &self.reals[vr as usize..vr as usize + count]
    }

    pub(crate) fn integer_at(&self, vr: u32) -> i32 {
        self.integers[vr as usize]
    }

    pub(crate) fn boolean_at(&self, vr: u32) -> bool {
        self.booleans[vr as usize]
    }

    pub(crate) fn string_at(&self, vr: u32) -> &str {
        &self.strings[vr as usize]
    }

    /// The values of every parameter and input, per type in table order (outputs are computed,
    /// not stored): what an FMU state must carry.
    pub(crate) fn stored_values(&self) -> StoredValues {
        let mut values = StoredValues::default();
        for v in variables().iter().filter(|v| v.causality != Causality::Output) {
            let i = v.value_reference as usize;
            values.explicit.push(self.explicit[i]);
            match v.var_type.access() {
                VariableType::Real => values.reals.push(self.reals[i]),
                VariableType::Integer => values.integers.push(self.integers[i]),
                VariableType::Boolean => values.booleans.push(self.booleans[i]),
                VariableType::String => values.strings.push(self.strings[i].clone()),
                VariableType::Enumeration(_) => unreachable!("accessed as Integer"),
            }
        }
        values
    }

    /// The store holding `values` (see [`VariableStore::stored_values`]), each value checked as
    /// if it were set before initialization: counts, finiteness, bounds, enumeration items.
    pub(crate) fn from_stored_values(fmu: Fmu, values: &StoredValues) -> Result<Self, EngineError> {
        let mut store = VariableStore::from_start_values(fmu);
        let (mut r, mut n, mut b, mut s) = (values.reals.iter(), values.integers.iter(), values.booleans.iter(), values.strings.iter());
        let short = |kind: &str| EngineError::new(format!("the state holds fewer {kind} values than this FMU's parameters and inputs"));
        for v in variables().iter().filter(|v| v.causality != Causality::Output) {
            let vr = v.value_reference;
            match v.var_type.access() {
                VariableType::Real => {
                    let x = *r.next().ok_or_else(|| short("Real"))?;
                    store.check_real(vr, x, SetPhase::Configuring)?;
                    store.put_real(vr, x);
                }
                VariableType::Integer => {
                    let x = *n.next().ok_or_else(|| short("Integer"))?;
                    store.check_integer(vr, x, SetPhase::Configuring)?;
                    store.put_integer(vr, x);
                }
                VariableType::Boolean => store.put_boolean(vr, *b.next().ok_or_else(|| short("Boolean"))?),
                VariableType::String => store.put_string(vr, s.next().ok_or_else(|| short("String"))?),
                VariableType::Enumeration(_) => unreachable!("accessed as Integer"),
            }
        }
        if r.next().is_some() || n.next().is_some() || b.next().is_some() || s.next().is_some() {
            return Err(EngineError::new("the state holds more values than this FMU's parameters and inputs"));
        }
        let settable: Vec<usize> =
            variables().iter().filter(|v| v.causality != Causality::Output).map(|v| v.value_reference as usize).collect();
        if values.explicit.len() != settable.len() {
            return Err(EngineError::new(format!(
                "the state marks {} values as set individually, this FMU has {} parameters and inputs",
                values.explicit.len(),
                settable.len()
            )));
        }
        for (&i, &explicit) in settable.iter().zip(&values.explicit) {
            store.explicit[i] = explicit;
        }
        Ok(store)
    }

    /// Sets a Real by its public name (for tools and tests; no phase restriction).
    pub fn set_real_by_name(&mut self, name: &str, value: f64) -> Result<(), EngineError> {
        self.set_by_name(name, &ParameterValue::Real(value))
    }

    /// The value of a parameter by its public name, typed (None: no such parameter).
    pub fn value_by_name(&self, name: &str) -> Option<ParameterValue> {
        let v = variables().iter().find(|v| v.name == name && v.is_parameter())?;
        let i = v.value_reference as usize;
        Some(match v.var_type.access() {
            VariableType::Real => ParameterValue::Real(self.reals[i]),
            VariableType::Integer => ParameterValue::Integer(self.integers[i]),
            VariableType::Boolean => ParameterValue::Boolean(self.booleans[i]),
            _ => ParameterValue::String(self.strings[i].clone()),
        })
    }

    /// Sets a value of the variable's type by its public name (for tools and tests; no phase
    /// restriction), with the checks of `fmi2Set*`.
    pub fn set_by_name(&mut self, name: &str, value: &ParameterValue) -> Result<(), EngineError> {
        let vr = model_description::value_reference(name)
            .ok_or_else(|| EngineError::new(format!("no variable named {name}")))?;
        let phase = SetPhase::Configuring;
        match value {
            ParameterValue::Real(x) => self.check_real(vr, *x, phase).map(|_| self.put_real(vr, *x)),
            ParameterValue::Integer(x) => self.check_integer(vr, *x, phase).map(|_| self.put_integer(vr, *x)),
            ParameterValue::Boolean(x) => self.check_boolean(vr, *x, phase).map(|_| self.put_boolean(vr, *x)),
            ParameterValue::String(x) => self.check_string(vr, x, phase).map(|_| self.put_string(vr, x)),
        }
    }
}

/// A value type the FMU can set: its check, and its slot in the store.
pub trait Settable {
    type Owned: Borrow<Self>;
    fn check(store: &VariableStore, vr: u32, value: &Self, phase: SetPhase) -> Result<&'static Variable, EngineError>;
    fn read(store: &VariableStore, vr: u32) -> Self::Owned;
    fn write(store: &mut VariableStore, vr: u32, value: &Self);
}

impl Settable for f64 {
    type Owned = f64;
    fn check(store: &VariableStore, vr: u32, value: &f64, phase: SetPhase) -> Result<&'static Variable, EngineError> {
        store.check_real(vr, *value, phase)
    }
    fn read(store: &VariableStore, vr: u32) -> f64 {
        store.real_at(vr)
    }
    fn write(store: &mut VariableStore, vr: u32, value: &f64) {
        store.put_real(vr, *value)
    }
}

impl Settable for i32 {
    type Owned = i32;
    fn check(store: &VariableStore, vr: u32, value: &i32, phase: SetPhase) -> Result<&'static Variable, EngineError> {
        store.check_integer(vr, *value, phase)
    }
    fn read(store: &VariableStore, vr: u32) -> i32 {
        store.integer_at(vr)
    }
    fn write(store: &mut VariableStore, vr: u32, value: &i32) {
        store.put_integer(vr, *value)
    }
}

impl Settable for bool {
    type Owned = bool;
    fn check(store: &VariableStore, vr: u32, value: &bool, phase: SetPhase) -> Result<&'static Variable, EngineError> {
        store.check_boolean(vr, *value, phase)
    }
    fn read(store: &VariableStore, vr: u32) -> bool {
        store.boolean_at(vr)
    }
    fn write(store: &mut VariableStore, vr: u32, value: &bool) {
        store.put_boolean(vr, *value)
    }
}

impl Settable for str {
    type Owned = String;
    fn check(store: &VariableStore, vr: u32, value: &str, phase: SetPhase) -> Result<&'static Variable, EngineError> {
        store.check_string(vr, value, phase)
    }
    fn read(store: &VariableStore, vr: u32) -> String {
        store.string_at(vr).to_string()
    }
    fn write(store: &mut VariableStore, vr: u32, value: &str) {
        store.put_string(vr, value)
    }
}
