use std::fmt;

/// A parameter outside its allowed range. `parameter` is the public (FMU) name.
#[derive(Debug, Clone, PartialEq)]
pub struct ParameterError {
    pub parameter: String,
    pub value: String,
    pub allowed: String,
}

impl ParameterError {
    pub fn new(parameter: impl Into<String>, value: impl fmt::Display, allowed: impl Into<String>) -> Self {
        ParameterError { parameter: parameter.into(), value: value.to_string(), allowed: allowed.into() }
    }
}

impl fmt::Display for ParameterError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {} is not allowed: {}", self.parameter, self.value, self.allowed)
    }
}

impl std::error::Error for ParameterError {}
