//! The two FMUs made from the one variable table: `FootContact` (the contact mode: segment
//! poses in, contact wrenches out) and `FootDynamics` (the foot-model paper's forward dynamics:
//! knee, shank and ankle in, the toes integrated inside `fmi2DoStep`). Each declares only the
//! variables it uses ([`crate::Variable::fmus`]); one binary serves both and tells them apart
//! by the GUID the host passes to `fmi2Instantiate`.

/// One of the FMUs built from the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Fmu {
    Contact,
    Dynamics,
}

impl Fmu {
    pub const ALL: [Fmu; 2] = [Fmu::Contact, Fmu::Dynamics];

    /// The FMI model identifier: the name of the shared library in `binaries/<platform>/`.
    pub fn model_identifier(self) -> &'static str {
        match self {
            Fmu::Contact => "FootContact",
            Fmu::Dynamics => "FootDynamics",
        }
    }

    /// The `modelName` attribute (the identifier, as before there were two).
    pub fn model_name(self) -> &'static str {
        self.model_identifier()
    }

    /// The `description` attribute of `fmiModelDescription`.
    pub fn description(self) -> &'static str {
        match self {
            Fmu::Contact => "Biomechanical foot-ground contact model: segment poses in, ground reaction forces out",
            Fmu::Dynamics => {
                "Forward dynamics of the toes on a foot-ground contact model: knee, shank and ankle motion in, \
                 MTP motion, ground reaction forces and knee load out"
            }
        }
    }

    /// The file name of the packaged FMU.
    pub fn file_name(self) -> String {
        format!("{}.fmu", self.model_identifier())
    }
}

/// Which FMU(s) declare a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Fmus {
    Contact,
    Dynamics,
    Both,
}

impl Fmus {
    pub fn contains(self, fmu: Fmu) -> bool {
        matches!((self, fmu), (Fmus::Both, _) | (Fmus::Contact, Fmu::Contact) | (Fmus::Dynamics, Fmu::Dynamics))
    }
}
