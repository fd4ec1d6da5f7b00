//! The `modelDescription.xml` writer (serde + quick-xml), generated from the variable table.
//!
//! The document follows `fmi2ModelDescription.xsd` (FMI 2.0.x) element by element; the serde
//! structs below mirror the schema, in the schema's element order. Rules of the standard that the
//! schema cannot express and that are kept here (FMI 2.0.4, section 2.2.8, and FMPy's
//! `validate_fmu`):
//! - `ModelStructure/Outputs` lists every `causality="output"` variable exactly once, by 1-based
//!   `ScalarVariable` index, ascending. Its `dependencies` may name only inputs, continuous
//!   states and the independent variable (we have no states and no independent variable in
//!   Co-Simulation), so they are input indices: those the table's structure says the output
//!   follows ([`crate::output_depends_on_input`]), written on every entry, empty where none
//!   (some masters refuse an FMU whose entries leave the attribute out, as the standard allows).
//! - `ModelStructure/InitialUnknowns` lists exactly the outputs with `initial` = `approx` or
//!   `calculated`, the `calculatedParameter`s and (with `<Derivatives>`) states and derivatives,
//!   ascending. Its Knowns are the inputs, every variable with `initial="exact"` (our parameters)
//!   and the independent variable. The initial outputs depend on their inputs *and* on the
//!   parameters (floor height, sphere set, law coefficients, ...; all but the step controls,
//!   [`crate::parameter_affects_initial_outputs`]): listed explicitly on every entry.
//! - Inputs carry no `initial` attribute (its only legal value would be the default) but must
//!   have a `start`; `initial="exact"` variables must have a `start`; `initial="calculated"`
//!   ones must not.
//! - Every `unit` must be declared in `UnitDefinitions`, every `displayUnit` under its unit.
//! - Integer and Enumeration `min`/`max`/`start` are `xs:int`, written as integers.
//! - No `generationDateAndTime`: the XML (and so the `.fmu`) is reproducible.

use serde::Serialize;

use crate::capabilities::{
    CoSimulationCapabilities, CO_SIMULATION, DEFAULT_START_TIME, DEFAULT_STEP_SIZE, DEFAULT_STOP_TIME,
    GENERATION_TOOL, LOG_CATEGORIES,
};
use crate::enumerations::enumerations_of;
use crate::fmu::Fmu;
use crate::table::{Causality, Start, Variable, VariableType};
use crate::units::{used_units, Unit};
use crate::{guid, variables_of, FMI_VERSION};

/// The `guid` attribute of a modelDescription.xml, parsed (a host checks it against the
/// binary's before instantiating).
pub fn guid_of(xml: &str) -> Result<String, String> {
    #[derive(serde::Deserialize)]
    struct Root {
        #[serde(rename = "@guid")]
        guid: String,
    }
    quick_xml::de::from_str::<Root>(xml).map(|root| root.guid).map_err(|e| format!("not an FMI 2.0 modelDescription with a guid: {e}"))
}

/// The complete `modelDescription.xml` text of FMU `fmu`: its variables only, in table order,
/// with their table value references; `ScalarVariable` indices (and so `ModelStructure`) count
/// in this list.
pub fn model_description_xml(fmu: Fmu) -> String {
    let doc = document(fmu);
    let mut body = String::new();
    let mut ser = quick_xml::se::Serializer::new(&mut body);
    ser.indent(' ', 2);
    doc.serialize(ser).expect("modelDescription serialises (all fields are plain strings)");
    let mut out = String::with_capacity(body.len() + 64);
    out.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    out.push_str(&body);
    out.push('\n');
    out
}

/// 1-based `ScalarVariable` indices of the inputs (the Knowns of `ModelStructure/Outputs`).
pub fn input_indices(fmu: Fmu) -> Vec<u32> {
    indices_where(fmu, |v| v.causality == Causality::Input)
}

/// 1-based `ScalarVariable` indices of the outputs (`ModelStructure/Outputs`).
pub fn output_indices(fmu: Fmu) -> Vec<u32> {
    indices_where(fmu, |v| v.causality == Causality::Output)
}

/// 1-based indices of `ModelStructure/InitialUnknowns`: outputs with initial calculated (or
/// approx); we have no calculated parameters and no exposed states.
pub fn initial_unknown_indices(fmu: Fmu) -> Vec<u32> {
    use crate::table::Initial;
    indices_where(fmu, |v| v.causality == Causality::Output && v.initial != Some(Initial::Exact))
}

fn indices_where(fmu: Fmu, f: impl Fn(&Variable) -> bool) -> Vec<u32> {
    variables_of(fmu)
        .iter()
        .enumerate()
        .filter(|(_, v)| f(v))
        .map(|(i, _)| i as u32 + 1)
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Number formatting

/// `xs:double` text: Rust's `{}` is the shortest representation that round-trips, never with
/// an exponent, never NaN/inf for table values.
fn real(x: f64) -> String {
    assert!(x.is_finite(), "non-finite value in the variable table: {x}");
    format!("{x}")
}

/// `xs:int` text for a bound that the table stores as f64.
fn int(x: f64) -> String {
    assert!(
        x.fract() == 0.0 && x >= f64::from(i32::MIN) && x <= f64::from(i32::MAX),
        "integer bound {x} is not an xs:int"
    );
    format!("{}", x as i32)
}

fn boolean(b: bool) -> &'static str {
    if b {
        "true"
    } else {
        "false"
    }
}

// ---------------------------------------------------------------------------------------------
// The schema, as serde structs (attribute fields are `@name`, child elements are plain fields).

#[derive(Serialize)]
#[serde(rename = "fmiModelDescription")]
struct FmiModelDescription {
    #[serde(rename = "@fmiVersion")]
    fmi_version: &'static str,
    #[serde(rename = "@modelName")]
    model_name: &'static str,
    #[serde(rename = "@guid")]
    guid: String,
    #[serde(rename = "@description")]
    description: &'static str,
    #[serde(rename = "@generationTool")]
    generation_tool: &'static str,
    #[serde(rename = "@version")]
    version: &'static str,
    #[serde(rename = "@license")]
    license: &'static str,
    #[serde(rename = "@variableNamingConvention")]
    variable_naming_convention: &'static str,
    #[serde(rename = "@numberOfEventIndicators")]
    number_of_event_indicators: &'static str,
    #[serde(rename = "CoSimulation")]
    co_simulation: CoSimulation,
    #[serde(rename = "UnitDefinitions", skip_serializing_if = "Option::is_none")]
    unit_definitions: Option<UnitDefinitions>,
    #[serde(rename = "TypeDefinitions", skip_serializing_if = "Option::is_none")]
    type_definitions: Option<TypeDefinitions>,
    #[serde(rename = "LogCategories")]
    log_categories: LogCategories,
    #[serde(rename = "DefaultExperiment")]
    default_experiment: DefaultExperiment,
    #[serde(rename = "ModelVariables")]
    model_variables: ModelVariables,
    #[serde(rename = "ModelStructure")]
    model_structure: ModelStructure,
}

#[derive(Serialize)]
struct CoSimulation {
    #[serde(rename = "@modelIdentifier")]
    model_identifier: &'static str,
    #[serde(rename = "@needsExecutionTool")]
    needs_execution_tool: &'static str,
    #[serde(rename = "@canHandleVariableCommunicationStepSize")]
    can_handle_variable_communication_step_size: &'static str,
    #[serde(rename = "@canInterpolateInputs")]
    can_interpolate_inputs: &'static str,
    #[serde(rename = "@maxOutputDerivativeOrder")]
    max_output_derivative_order: String,
    #[serde(rename = "@canRunAsynchronuously")]
    can_run_asynchronuously: &'static str,
    #[serde(rename = "@canBeInstantiatedOnlyOncePerProcess")]
    can_be_instantiated_only_once_per_process: &'static str,
    #[serde(rename = "@canNotUseMemoryManagementFunctions")]
    can_not_use_memory_management_functions: &'static str,
    #[serde(rename = "@canGetAndSetFMUstate")]
    can_get_and_set_fmu_state: &'static str,
    #[serde(rename = "@canSerializeFMUstate")]
    can_serialize_fmu_state: &'static str,
    #[serde(rename = "@providesDirectionalDerivative")]
    provides_directional_derivative: &'static str,
}

#[derive(Serialize)]
struct UnitDefinitions {
    #[serde(rename = "Unit")]
    units: Vec<UnitXml>,
}

#[derive(Serialize)]
struct UnitXml {
    #[serde(rename = "@name")]
    name: &'static str,
    #[serde(rename = "BaseUnit")]
    base_unit: BaseUnitXml,
    #[serde(rename = "DisplayUnit")]
    display_units: Vec<DisplayUnitXml>,
}

/// Exponents are written only when non-zero (the schema's default is 0).
#[derive(Serialize)]
struct BaseUnitXml {
    #[serde(rename = "@kg", skip_serializing_if = "Option::is_none")]
    kg: Option<i32>,
    #[serde(rename = "@m", skip_serializing_if = "Option::is_none")]
    m: Option<i32>,
    #[serde(rename = "@s", skip_serializing_if = "Option::is_none")]
    s: Option<i32>,
    #[serde(rename = "@A", skip_serializing_if = "Option::is_none")]
    a: Option<i32>,
    #[serde(rename = "@K", skip_serializing_if = "Option::is_none")]
    k: Option<i32>,
    #[serde(rename = "@mol", skip_serializing_if = "Option::is_none")]
    mol: Option<i32>,
    #[serde(rename = "@cd", skip_serializing_if = "Option::is_none")]
    cd: Option<i32>,
    #[serde(rename = "@rad", skip_serializing_if = "Option::is_none")]
    rad: Option<i32>,
}

#[derive(Serialize)]
struct DisplayUnitXml {
    #[serde(rename = "@name")]
    name: &'static str,
    #[serde(rename = "@factor")]
    factor: String,
    #[serde(rename = "@offset", skip_serializing_if = "Option::is_none")]
    offset: Option<String>,
}

#[derive(Serialize)]
struct TypeDefinitions {
    #[serde(rename = "SimpleType")]
    simple_types: Vec<SimpleType>,
}

#[derive(Serialize)]
struct SimpleType {
    #[serde(rename = "@name")]
    name: &'static str,
    #[serde(rename = "@description")]
    description: &'static str,
    #[serde(rename = "Enumeration")]
    enumeration: EnumerationType,
}

#[derive(Serialize)]
struct EnumerationType {
    #[serde(rename = "Item")]
    items: Vec<Item>,
}

#[derive(Serialize)]
struct Item {
    #[serde(rename = "@name")]
    name: &'static str,
    #[serde(rename = "@value")]
    value: i32,
    #[serde(rename = "@description")]
    description: &'static str,
}

#[derive(Serialize)]
struct LogCategories {
    #[serde(rename = "Category")]
    categories: Vec<Category>,
}

#[derive(Serialize)]
struct Category {
    #[serde(rename = "@name")]
    name: &'static str,
    #[serde(rename = "@description")]
    description: &'static str,
}

#[derive(Serialize)]
struct DefaultExperiment {
    #[serde(rename = "@startTime")]
    start_time: String,
    #[serde(rename = "@stopTime")]
    stop_time: String,
    #[serde(rename = "@stepSize")]
    step_size: String,
}

#[derive(Serialize)]
struct ModelVariables {
    #[serde(rename = "ScalarVariable")]
    variables: Vec<ScalarVariable>,
}

#[derive(Serialize)]
struct ScalarVariable {
    #[serde(rename = "@name")]
    name: String,
    #[serde(rename = "@valueReference")]
    value_reference: u32,
    #[serde(rename = "@description")]
    description: String,
    #[serde(rename = "@causality")]
    causality: &'static str,
    #[serde(rename = "@variability")]
    variability: &'static str,
    #[serde(rename = "@initial", skip_serializing_if = "Option::is_none")]
    initial: Option<&'static str>,
    #[serde(rename = "$value")]
    type_element: TypeElement,
}

/// The type child of a `ScalarVariable` (the schema's `xs:choice`); the variant name is the tag.
#[derive(Serialize)]
enum TypeElement {
    Real(RealXml),
    Integer(IntegerXml),
    Boolean(BooleanXml),
    String(StringXml),
    Enumeration(EnumerationXml),
}

#[derive(Serialize)]
struct RealXml {
    #[serde(rename = "@unit", skip_serializing_if = "Option::is_none")]
    unit: Option<&'static str>,
    #[serde(rename = "@displayUnit", skip_serializing_if = "Option::is_none")]
    display_unit: Option<&'static str>,
    #[serde(rename = "@min", skip_serializing_if = "Option::is_none")]
    min: Option<String>,
    #[serde(rename = "@max", skip_serializing_if = "Option::is_none")]
    max: Option<String>,
    #[serde(rename = "@start", skip_serializing_if = "Option::is_none")]
    start: Option<String>,
}

#[derive(Serialize)]
struct IntegerXml {
    #[serde(rename = "@min", skip_serializing_if = "Option::is_none")]
    min: Option<String>,
    #[serde(rename = "@max", skip_serializing_if = "Option::is_none")]
    max: Option<String>,
    #[serde(rename = "@start", skip_serializing_if = "Option::is_none")]
    start: Option<String>,
}

#[derive(Serialize)]
struct BooleanXml {
    #[serde(rename = "@start", skip_serializing_if = "Option::is_none")]
    start: Option<&'static str>,
}

#[derive(Serialize)]
struct StringXml {
    #[serde(rename = "@start", skip_serializing_if = "Option::is_none")]
    start: Option<&'static str>,
}

#[derive(Serialize)]
struct EnumerationXml {
    #[serde(rename = "@declaredType")]
    declared_type: &'static str,
    #[serde(rename = "@min", skip_serializing_if = "Option::is_none")]
    min: Option<String>,
    #[serde(rename = "@max", skip_serializing_if = "Option::is_none")]
    max: Option<String>,
    #[serde(rename = "@start", skip_serializing_if = "Option::is_none")]
    start: Option<String>,
}

#[derive(Serialize)]
struct ModelStructure {
    #[serde(rename = "Outputs", skip_serializing_if = "Option::is_none")]
    outputs: Option<Unknowns>,
    #[serde(rename = "InitialUnknowns", skip_serializing_if = "Option::is_none")]
    initial_unknowns: Option<Unknowns>,
}

#[derive(Serialize)]
struct Unknowns {
    #[serde(rename = "Unknown")]
    unknowns: Vec<Unknown>,
}

#[derive(Serialize)]
struct Unknown {
    #[serde(rename = "@index")]
    index: u32,
    /// Absent: depends on all Knowns; empty: on none.
    #[serde(rename = "@dependencies", skip_serializing_if = "Option::is_none")]
    dependencies: Option<String>,
}

// ---------------------------------------------------------------------------------------------
// From the table to the document

fn document(fmu: Fmu) -> FmiModelDescription {
    let units = used_units(fmu);
    let enums = enumerations_of(fmu);
    FmiModelDescription {
        fmi_version: FMI_VERSION,
        model_name: fmu.model_name(),
        guid: guid(fmu),
        description: fmu.description(),
        generation_tool: GENERATION_TOOL,
        version: env!("CARGO_PKG_VERSION"),
        license: "Apache-2.0",
        variable_naming_convention: "structured",
        number_of_event_indicators: "0",
        co_simulation: co_simulation(fmu, &CO_SIMULATION),
        unit_definitions: (!units.is_empty()).then(|| UnitDefinitions { units: units.into_iter().map(unit_xml).collect() }),
        type_definitions: (!enums.is_empty()).then(|| TypeDefinitions {
            simple_types: enums
                .iter()
                .map(|e| SimpleType {
                    name: e.name,
                    description: e.description,
                    enumeration: EnumerationType {
                        items: e.items.iter().map(|&(value, name, description)| Item { name, value, description }).collect(),
                    },
                })
                .collect(),
        }),
        log_categories: LogCategories {
            categories: LOG_CATEGORIES.iter().map(|&(name, description)| Category { name, description }).collect(),
        },
        default_experiment: DefaultExperiment {
            start_time: real(DEFAULT_START_TIME),
            stop_time: real(DEFAULT_STOP_TIME),
            step_size: real(DEFAULT_STEP_SIZE),
        },
        model_variables: ModelVariables { variables: variables_of(fmu).iter().map(|v| scalar_variable(v)).collect() },
        model_structure: model_structure(fmu),
    }
}

fn co_simulation(fmu: Fmu, c: &CoSimulationCapabilities) -> CoSimulation {
    CoSimulation {
        model_identifier: fmu.model_identifier(),
        needs_execution_tool: boolean(c.needs_execution_tool),
        can_handle_variable_communication_step_size: boolean(c.can_handle_variable_communication_step_size),
        can_interpolate_inputs: boolean(c.can_interpolate_inputs),
        max_output_derivative_order: c.max_output_derivative_order.to_string(),
        can_run_asynchronuously: boolean(c.can_run_asynchronuously),
        can_be_instantiated_only_once_per_process: boolean(c.can_be_instantiated_only_once_per_process),
        can_not_use_memory_management_functions: boolean(c.can_not_use_memory_management_functions),
        can_get_and_set_fmu_state: boolean(c.can_get_and_set_fmu_state),
        can_serialize_fmu_state: boolean(c.can_serialize_fmu_state),
        provides_directional_derivative: boolean(c.provides_directional_derivative),
    }
}

fn unit_xml(u: &Unit) -> UnitXml {
    let nz = |x: i32| (x != 0).then_some(x);
    let b = u.base;
    UnitXml {
        name: u.name,
        base_unit: BaseUnitXml {
            kg: nz(b.kg),
            m: nz(b.m),
            s: nz(b.s),
            a: nz(b.a),
            k: nz(b.k),
            mol: nz(b.mol),
            cd: nz(b.cd),
            rad: nz(b.rad),
        },
        display_units: u
            .display_units
            .iter()
            .map(|d| DisplayUnitXml {
                name: d.name,
                factor: real(d.factor),
                offset: (d.offset != 0.0).then(|| real(d.offset)),
            })
            .collect(),
    }
}

fn scalar_variable(v: &Variable) -> ScalarVariable {
    let type_element = match v.var_type {
        VariableType::Real => RealXml {
            unit: v.unit,
            display_unit: v.display_unit,
            min: v.min.map(real),
            max: v.max.map(real),
            start: v.start.as_ref().map(|s| match s {
                Start::Real(x) => real(*x),
                other => panic!("variable {}: Real with start {other:?}", v.name),
            }),
        }
        .into(),
        VariableType::Integer => TypeElement::Integer(IntegerXml {
            min: v.min.map(int),
            max: v.max.map(int),
            start: v.start.as_ref().map(|s| int_start(v, s)),
        }),
        VariableType::Boolean => TypeElement::Boolean(BooleanXml {
            start: v.start.as_ref().map(|s| match s {
                Start::Boolean(b) => boolean(*b),
                other => panic!("variable {}: Boolean with start {other:?}", v.name),
            }),
        }),
        VariableType::String => TypeElement::String(StringXml {
            start: v.start.as_ref().map(|s| match s {
                Start::String(s) => *s,
                other => panic!("variable {}: String with start {other:?}", v.name),
            }),
        }),
        VariableType::Enumeration(declared_type) => TypeElement::Enumeration(EnumerationXml {
            declared_type,
            min: v.min.map(int),
            max: v.max.map(int),
            start: v.start.as_ref().map(|s| int_start(v, s)),
        }),
    };
    ScalarVariable {
        name: v.name.clone(),
        value_reference: v.value_reference,
        description: v.description.clone(),
        causality: v.causality.as_str(),
        variability: v.variability.as_str(),
        // Inputs: `initial` is not to be given (FMI 2.0, table in section 2.2.7).
        initial: if v.causality == Causality::Input { None } else { v.initial.map(|i| i.as_str()) },
        type_element,
    }
}

impl From<RealXml> for TypeElement {
    fn from(r: RealXml) -> Self {
        TypeElement::Real(r)
    }
}

fn int_start(v: &Variable, s: &Start) -> String {
    match s {
        Start::Integer(i) => i.to_string(),
        other => panic!("variable {}: integer-valued with start {other:?}", v.name),
    }
}

/// The 1-based indices, as the `dependencies` attribute's text.
fn index_list(indices: impl Iterator<Item = u32>) -> String {
    indices.map(|i| i.to_string()).collect::<Vec<_>>().join(" ")
}

/// 1-based indices (in FMU `fmu`) of the inputs output `v` depends on (see
/// [`crate::output_depends_on_input`]).
pub fn output_dependencies(fmu: Fmu, v: &Variable) -> Vec<u32> {
    indices_where(fmu, |k| k.causality == Causality::Input && crate::output_depends_on_input(v.key, k.key))
}

/// 1-based indices (in FMU `fmu`) of the Knowns initial unknown `v` depends on: its inputs and
/// every parameter that shapes the outputs at initialization.
pub fn initial_dependencies(fmu: Fmu, v: &Variable) -> Vec<u32> {
    use crate::table::Initial;
    indices_where(fmu, |k| {
        (k.causality == Causality::Input && crate::output_depends_on_input(v.key, k.key))
            || (k.initial == Some(Initial::Exact) && crate::parameter_affects_initial_outputs(k.key))
    })
}

fn model_structure(fmu: Fmu) -> ModelStructure {
    let outputs = output_indices(fmu);
    let initial = initial_unknown_indices(fmu);
    let variable = |index: u32| variables_of(fmu)[index as usize - 1];
    ModelStructure {
        outputs: (!outputs.is_empty()).then(|| Unknowns {
            unknowns: outputs
                .iter()
                .map(|&index| Unknown { index, dependencies: Some(index_list(output_dependencies(fmu, variable(index)).into_iter())) })
                .collect(),
        }),
        initial_unknowns: (!initial.is_empty()).then(|| Unknowns {
            unknowns: initial
                .iter()
                .map(|&index| Unknown { index, dependencies: Some(index_list(initial_dependencies(fmu, variable(index)).into_iter())) })
                .collect(),
        }),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_guid_read_back_from_the_xml_is_the_fmus() {
        for fmu in crate::Fmu::ALL {
            assert_eq!(super::guid_of(&super::model_description_xml(fmu)).unwrap(), crate::guid(fmu));
        }
        assert_ne!(crate::guid(crate::Fmu::Contact), crate::guid(crate::Fmu::Dynamics));
        assert!(super::guid_of("<fmiModelDescription fmiVersion=\"2.0\"/>").is_err());
    }

    use super::*;
    use quick_xml::events::Event;
    use quick_xml::Reader;
    use std::collections::BTreeMap;

    type Element = (String, String, BTreeMap<String, String>);

    /// (parent tag, tag, attributes) of every element, in document order.
    fn elements(xml: &str) -> Vec<Element> {
        fn element(e: &quick_xml::events::BytesStart, parent: &str) -> Element {
            let tag = e.name().as_ref().to_string();
            let mut attrs = BTreeMap::new();
            for a in e.attributes() {
                let a = a.expect("attribute");
                let key = a.key.as_ref().to_string();
                let value = a.normalized_value(quick_xml::XmlVersion::Explicit1_0).expect("unescape").into_owned();
                assert!(attrs.insert(key.clone(), value).is_none(), "duplicate attribute {key}");
            }
            (parent.to_string(), tag, attrs)
        }
        let mut reader = Reader::from_str(xml);
        let mut stack: Vec<String> = Vec::new();
        let mut out = Vec::new();
        loop {
            match reader.read_event().expect("well-formed XML") {
                Event::Start(e) => {
                    let el = element(&e, stack.last().map_or("", String::as_str));
                    stack.push(el.1.clone());
                    out.push(el);
                }
                Event::Empty(e) => out.push(element(&e, stack.last().map_or("", String::as_str))),
                Event::End(_) => {
                    stack.pop();
                }
                Event::Eof => break,
                _ => {}
            }
        }
        assert!(stack.is_empty(), "unbalanced elements: {stack:?}");
        out
    }

    #[test]
    fn xml_parses_back_with_one_scalar_variable_per_table_row() {
        for fmu in Fmu::ALL {
            one_scalar_variable_per_table_row(fmu);
        }
    }

    fn one_scalar_variable_per_table_row(fmu: Fmu) {
        let xml = model_description_xml(fmu);
        assert!(xml.starts_with("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<fmiModelDescription"));
        let els = elements(&xml);
        let root = &els.iter().find(|e| e.1 == "fmiModelDescription").unwrap().2;
        assert_eq!(root["fmiVersion"], "2.0");
        assert_eq!(root["guid"], guid(fmu));
        assert_eq!(root["modelName"], fmu.model_name());
        assert_eq!(root["variableNamingConvention"], "structured");

        let cs = &els.iter().find(|e| e.1 == "CoSimulation").unwrap().2;
        assert_eq!(cs["modelIdentifier"], fmu.model_identifier());
        assert_eq!(cs["canHandleVariableCommunicationStepSize"], "true");
        assert_eq!(cs["canBeInstantiatedOnlyOncePerProcess"], "false");

        let svs: Vec<_> = els.iter().filter(|e| e.1 == "ScalarVariable").collect();
        let table = variables_of(fmu);
        assert_eq!(svs.len(), table.len());
        for (sv, v) in svs.iter().zip(table) {
            assert_eq!(sv.0, "ModelVariables");
            assert_eq!(sv.2["name"], v.name);
            assert_eq!(sv.2["valueReference"], v.value_reference.to_string());
            assert_eq!(sv.2["causality"], v.causality.as_str());
            assert_eq!(sv.2["variability"], v.variability.as_str());
            assert_eq!(sv.2["description"], v.description);
            assert_eq!(sv.2.contains_key("initial"), v.causality != Causality::Input);
        }
        // Each ScalarVariable has exactly one type child, right after it.
        let mut type_children = 0;
        for w in els.windows(2) {
            if w[0].1 == "ScalarVariable" {
                assert_eq!(w[1].0, "ScalarVariable");
                assert!(["Real", "Integer", "Boolean", "String", "Enumeration"].contains(&w[1].1.as_str()));
                type_children += 1;
            }
        }
        assert_eq!(type_children, table.len());
    }

    #[test]
    fn starts_round_trip_and_integers_are_integers() {
        for fmu in Fmu::ALL {
            starts_round_trip(fmu);
        }
    }

    fn starts_round_trip(fmu: Fmu) {
        let xml = model_description_xml(fmu);
        let els = elements(&xml);
        let mut i = 0;
        for w in els.windows(2) {
            if w[0].1 != "ScalarVariable" {
                continue;
            }
            let v = variables_of(fmu)[i];
            i += 1;
            let attrs = &w[1].2;
            match (&v.start, attrs.get("start")) {
                (None, None) => {}
                (Some(Start::Real(x)), Some(s)) => assert_eq!(s.parse::<f64>().unwrap(), *x, "{}", v.name),
                (Some(Start::Integer(x)), Some(s)) => assert_eq!(s.parse::<i32>().unwrap(), *x, "{}", v.name),
                (Some(Start::Boolean(x)), Some(s)) => assert_eq!(s, if *x { "true" } else { "false" }),
                (Some(Start::String(x)), Some(s)) => assert_eq!(s, x),
                other => panic!("{}: start mismatch {other:?}", v.name),
            }
            if matches!(w[1].1.as_str(), "Integer" | "Enumeration") {
                for key in ["min", "max", "start"] {
                    if let Some(s) = attrs.get(key) {
                        s.parse::<i32>().unwrap_or_else(|_| panic!("{}: {key}={s} is not an int", v.name));
                    }
                }
            }
            if let VariableType::Enumeration(name) = v.var_type {
                assert_eq!(attrs["declaredType"], name);
            }
        }
    }

    #[test]
    fn model_structure_follows_the_standard() {
        for fmu in Fmu::ALL {
            model_structure_of(fmu);
        }
    }

    fn model_structure_of(fmu: Fmu) {
        let xml = model_description_xml(fmu);
        let els = elements(&xml);
        let inputs = input_indices(fmu);
        let outputs: Vec<_> = els.iter().filter(|e| e.0 == "Outputs").collect();
        // Indices count in the FMU's own list.
        let expected: Vec<u32> = (1..)
            .zip(variables_of(fmu))
            .filter(|(_, v)| v.causality == Causality::Output)
            .map(|(i, _)| i)
            .collect();
        assert_eq!(outputs.len(), expected.len());
        let parse = |s: &str| s.split_whitespace().map(|x| x.parse::<u32>().unwrap()).collect::<Vec<u32>>();
        for (u, idx) in outputs.iter().zip(&expected) {
            assert_eq!(u.2["index"], idx.to_string());
            // Always written (empty where none); only inputs, ascending.
            let deps = parse(&u.2["dependencies"]);
            assert!(deps.iter().all(|d| inputs.contains(d)) && deps.windows(2).all(|w| w[0] < w[1]), "{idx}");
        }
        let initial: Vec<_> = els.iter().filter(|e| e.0 == "InitialUnknowns").collect();
        assert_eq!(initial.len(), expected.len());
        for (u, idx) in initial.iter().zip(&expected) {
            assert_eq!(u.2["index"], idx.to_string());
            let deps = parse(&u.2["dependencies"]);
            let knowns_ok = deps.iter().all(|&d| {
                let k = variables_of(fmu)[d as usize - 1];
                k.causality == Causality::Input || k.initial == Some(crate::table::Initial::Exact)
            });
            assert!(knowns_ok && deps.windows(2).all(|w| w[0] < w[1]), "{idx}");
        }
    }

    #[test]
    fn dependencies_are_the_tables_structure() {
        use crate::{Key, Segment};
        let (contact, dynamics) = (Fmu::Contact, Fmu::Dynamics);
        let index = |fmu: Fmu, n: &str| variables_of(fmu).iter().position(|v| v.name == n).unwrap_or_else(|| panic!("{n} not in {fmu:?}")) as u32 + 1;
        let variable = |fmu: Fmu, i: u32| variables_of(fmu)[i as usize - 1];
        let deps = |fmu: Fmu, n: &str| output_dependencies(fmu, variable(fmu, index(fmu, n)));
        // FootContact: a segment's wrench follows its own segment's 13 inputs.
        let hindfoot = deps(contact, "hindfoot.force.x");
        assert_eq!(hindfoot.len(), 13);
        assert!(hindfoot.iter().all(|&d| crate::input_segment(variable(contact, d).key) == Some(Segment::Hindfoot)));
        assert_eq!(deps(contact, "grf.force.y").len(), 26);
        assert_eq!(deps(contact, "sphere[16].normal_force").len(), 26);
        // FootDynamics: the 15 driving inputs.
        assert_eq!(deps(dynamics, "hindfoot.force.x").len(), 15);
        assert_eq!(deps(dynamics, "grf.force.y").len(), 15);
        assert!(deps(dynamics, "mtp.angle").is_empty() && deps(dynamics, "energy.dissipated_friction").is_empty());
        assert_eq!(deps(dynamics, "knee.force.y").len(), 15);
        assert!(matches!(variable(dynamics, deps(dynamics, "knee.force.y")[0]).key, Key::Dynamics(_)));
        assert_eq!(deps(contact, "toes.mean_moment.z"), deps(contact, "toes.moment.z"));
        // Initial unknowns: the same inputs and the parameters but the step controls.
        let initial = initial_dependencies(contact, variable(contact, index(contact, "grf.force.y")));
        assert!(initial.contains(&index(contact, "floor.height")) && initial.contains(&index(contact, "sphere[3].radius")));
        assert!(!initial.contains(&index(contact, "cosimulation.max_substep")));
        let initial = initial_dependencies(dynamics, variable(dynamics, index(dynamics, "grf.force.y")));
        assert!(initial.contains(&index(dynamics, "floor.height")) && initial.contains(&index(dynamics, "chain.mtp_axis.z")));
        assert!(!initial.contains(&index(dynamics, "dynamics.max_step")));
    }

    #[test]
    fn each_fmu_declares_only_what_it_uses() {
        let names = |fmu: Fmu| variables_of(fmu).iter().map(|v| v.name.as_str()).collect::<Vec<_>>();
        let (contact, dynamics) = (names(Fmu::Contact), names(Fmu::Dynamics));
        for (list, absent) in [
            (&contact, ["knee.position.x", "ankle.speed", "chain.mtp_axis.x", "mtp.angle", "dynamics.formulation"]),
            (&dynamics, ["hindfoot.position.x", "toes.angular_velocity.z", "coupling.mobility[1,1]", "cosimulation.max_substep", "hindfoot.position.y"]),
        ] {
            for name in absent {
                assert!(!list.contains(&name), "{name}");
            }
        }
        for shared in ["grf.force.y", "floor.height", "contact.normal_law", "sphere[1].radius", "parameters.file", "foot.side"] {
            assert!(contact.contains(&shared) && dynamics.contains(&shared), "{shared}");
        }
        assert!(!contact.contains(&"mode") && !dynamics.contains(&"mode"));
        let inputs = |fmu: Fmu| input_indices(fmu).len();
        assert_eq!((inputs(Fmu::Contact), inputs(Fmu::Dynamics)), (26, 15));
        // Every variable is in at least one FMU, with the same value reference in each.
        assert!(crate::variables().iter().all(|v| Fmu::ALL.iter().any(|&f| v.is_in(f))));
        let types = |fmu: Fmu| enumerations_of(fmu).iter().map(|e| e.name).collect::<Vec<_>>();
        assert!(!types(Fmu::Contact).contains(&"Formulation") && types(Fmu::Dynamics).contains(&"Formulation"));
    }

    #[test]
    fn units_and_display_units_are_declared() {
        for fmu in Fmu::ALL {
            units_declared(fmu);
        }
    }

    fn units_declared(fmu: Fmu) {
        let xml = model_description_xml(fmu);
        let els = elements(&xml);
        let mut declared: BTreeMap<String, Vec<String>> = BTreeMap::new();
        let mut current = String::new();
        for e in &els {
            match e.1.as_str() {
                "Unit" => {
                    current = e.2["name"].clone();
                    declared.insert(current.clone(), Vec::new());
                }
                "DisplayUnit" => declared.get_mut(&current).unwrap().push(e.2["name"].clone()),
                _ => {}
            }
        }
        for e in els.iter().filter(|e| e.1 == "Real" && e.0 == "ScalarVariable") {
            if let Some(u) = e.2.get("unit") {
                let d = declared.get(u).unwrap_or_else(|| panic!("unit {u} undeclared"));
                if let Some(du) = e.2.get("displayUnit") {
                    assert!(d.contains(du), "display unit {du} of {u} undeclared");
                }
            }
        }
        let mm = els.iter().find(|e| e.1 == "DisplayUnit" && e.2["name"] == "mm").unwrap();
        assert_eq!(mm.2["factor"], "1000");
    }

    #[test]
    fn log_categories_and_enumerations_are_declared() {
        for fmu in Fmu::ALL {
            categories_and_enumerations(fmu);
        }
    }

    fn categories_and_enumerations(fmu: Fmu) {
        let xml = model_description_xml(fmu);
        let els = elements(&xml);
        let cats: Vec<_> = els.iter().filter(|e| e.1 == "Category").map(|e| e.2["name"].clone()).collect();
        assert_eq!(cats, LOG_CATEGORIES.iter().map(|c| c.0.to_string()).collect::<Vec<_>>());
        let types: Vec<_> = els.iter().filter(|e| e.1 == "SimpleType").map(|e| e.2["name"].clone()).collect();
        assert_eq!(types, enumerations_of(fmu).iter().map(|e| e.name.to_string()).collect::<Vec<_>>());
        let de = &els.iter().find(|e| e.1 == "DefaultExperiment").unwrap().2;
        assert_eq!(de["startTime"], "0.2");
        assert_eq!(de["stopTime"], "2.25");
        assert_eq!(de["stepSize"], "0.0005");
    }

    #[test]
    fn enumeration_starts_and_bounds_are_items() {
        for v in crate::variables() {
            if let VariableType::Enumeration(name) = v.var_type {
                let e = crate::enumerations().into_iter().find(|e| e.name == name).expect("declared type");
                let values: Vec<i32> = e.items.iter().map(|i| i.0).collect();
                match v.start {
                    Some(Start::Integer(s)) => assert!(values.contains(&s), "{}: start {s}", v.name),
                    ref other => panic!("{}: enumeration start {other:?}", v.name),
                }
                for b in [v.min, v.max].into_iter().flatten() {
                    assert!(values.contains(&(b as i32)), "{}: bound {b}", v.name);
                }
            }
        }
    }

    #[test]
    fn xml_is_deterministic() {
        for fmu in Fmu::ALL {
            assert_eq!(model_description_xml(fmu), model_description_xml(fmu));
        }
    }
}
