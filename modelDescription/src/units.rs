//! The unit definitions: every unit the variable table may use, as SI base-unit exponents
//! (FMI 2.0 `<BaseUnit>`), with its display units.
//!
//! FMI conventions: `value_BaseUnit = factor * value_Unit + offset` (all our units are coherent
//! SI, factor 1) and `value_DisplayUnit = factor * value_Unit + offset` (so `mm` has factor 1000).

/// SI base-unit exponents (kg, m, s, A, K, mol, cd, rad), all zero for the dimensionless "1".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BaseUnit {
    pub kg: i32,
    pub m: i32,
    pub s: i32,
    pub a: i32,
    pub k: i32,
    pub mol: i32,
    pub cd: i32,
    pub rad: i32,
}

/// A display unit: `value_DisplayUnit = factor * value_Unit + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisplayUnit {
    pub name: &'static str,
    pub factor: f64,
    pub offset: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unit {
    pub name: &'static str,
    pub base: BaseUnit,
    pub display_units: &'static [DisplayUnit],
}

const fn base(kg: i32, m: i32, s: i32, rad: i32) -> BaseUnit {
    BaseUnit { kg, m, s, a: 0, k: 0, mol: 0, cd: 0, rad }
}

const fn display(name: &'static str, factor: f64) -> DisplayUnit {
    DisplayUnit { name, factor, offset: 0.0 }
}

/// Every unit known to the FMU, in the order they are written to `<UnitDefinitions>`.
/// Only the units that the table uses are written.
pub const UNITS: &[Unit] = &[
    Unit { name: "1", base: base(0, 0, 0, 0), display_units: &[] },
    Unit { name: "m", base: base(0, 1, 0, 0), display_units: &[display("mm", 1000.0)] },
    Unit { name: "m/s", base: base(0, 1, -1, 0), display_units: &[display("mm/s", 1000.0)] },
    Unit { name: "m/s2", base: base(0, 1, -2, 0), display_units: &[] }, // gravity
    Unit { name: "rad", base: base(0, 0, 0, 1), display_units: &[display("deg", 57.295_779_513_082_32)] },
    Unit { name: "rad/s", base: base(0, 0, -1, 1), display_units: &[display("deg/s", 57.295_779_513_082_32)] },
    Unit { name: "s/m", base: base(0, -1, 1, 0), display_units: &[] },
    Unit { name: "1/m", base: base(0, -1, 0, 0), display_units: &[] },
    Unit { name: "N", base: base(1, 1, -2, 0), display_units: &[display("kN", 0.001)] },
    Unit { name: "N/m", base: base(1, 0, -2, 0), display_units: &[display("N/mm", 0.001)] },
    Unit { name: "N.s/m", base: base(1, 0, -1, 0), display_units: &[] },
    Unit { name: "N.m", base: base(1, 2, -2, 0), display_units: &[] },
    Unit { name: "N.m/rad", base: base(1, 2, -2, -1), display_units: &[] },
    Unit { name: "N.m.s/rad", base: base(1, 2, -1, -1), display_units: &[] },
    Unit { name: "Pa", base: base(1, -1, -2, 0), display_units: &[display("MPa", 1e-6)] },
    Unit { name: "kg", base: base(1, 0, 0, 0), display_units: &[] },
    Unit { name: "kg.m2", base: base(1, 2, 0, 0), display_units: &[] },
    Unit { name: "s", base: base(0, 0, 1, 0), display_units: &[display("ms", 1000.0)] },
    Unit { name: "J", base: base(1, 2, -2, 0), display_units: &[] },
    Unit { name: "W", base: base(1, 2, -3, 0), display_units: &[] },
    // Interface mobility: acceleration per force, angular acceleration per moment, and mixed.
    Unit { name: "1/kg", base: base(-1, 0, 0, 0), display_units: &[] },
    Unit { name: "1/(kg.m)", base: base(-1, -1, 0, 0), display_units: &[] },
    Unit { name: "1/(kg.m2)", base: base(-1, -2, 0, 0), display_units: &[] },
];

/// The definition of a unit by name.
pub fn unit(name: &str) -> Option<&'static Unit> {
    UNITS.iter().find(|u| u.name == name)
}

/// The units FMU `fmu`'s variables use (as `unit` or as the unit of a `displayUnit`), in
/// [`UNITS`] order. Panics if the table uses an undeclared unit or display unit: that is a
/// programming error caught by the tests.
pub fn used_units(fmu: crate::Fmu) -> Vec<&'static Unit> {
    let vars = crate::variables_of(fmu);
    for v in vars {
        if let Some(u) = v.unit {
            let def = unit(u).unwrap_or_else(|| panic!("variable {}: unit {u:?} is not in units::UNITS", v.name));
            if let Some(d) = v.display_unit {
                assert!(
                    def.display_units.iter().any(|x| x.name == d),
                    "variable {}: display unit {d:?} is not declared for unit {u:?}",
                    v.name
                );
            }
        } else {
            assert!(v.display_unit.is_none(), "variable {}: display unit without a unit", v.name);
        }
    }
    UNITS.iter().filter(|u| vars.iter().any(|v| v.unit == Some(u.name))).collect()
}
