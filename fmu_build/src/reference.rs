//! The variable reference, rendered from the variable table in two formats: HTML for the tables
//! of each FMU's `documentation/index.html` ([`crate::documentation`]: that FMU's variables) and
//! Markdown for `docs/reference.md` ([`markdown`], written by `cargo run --release -p fmu_build --
//! reference`: every variable, with the FMU(s) that declare it).
//! One set of functions computes every cell (type, start, unit, range, description); only the
//! markup differs between the formats.

use std::fmt::Write as _;

use model_description::{
    enumerations, enumerations_of, guid, variables, variables_of, Causality, Enumeration, Fmu, Fmus, Start, Variable, VariableType,
    CO_SIMULATION, DEFAULT_START_TIME, DEFAULT_STEP_SIZE, DEFAULT_STOP_TIME, FMI_VERSION, LOG_CATEGORIES, MAX_SPHERES,
};

/// The command that writes `docs/reference.md` (named by the check that it is current).
pub const REFERENCE_COMMAND: &str = "cargo run --release -p fmu_build -- reference docs/reference.md";
/// Path of the Markdown reference, relative to the workspace root.
pub const REFERENCE_PATH: &str = "docs/reference.md";

/// The markup of one rendering.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Html,
    Markdown,
}

/// Text escaped for the format: HTML entities, or for a Markdown table cell the characters that
/// would end the cell or start emphasis or HTML (outside `code spans`, which are kept).
pub fn esc(s: &str, format: Format) -> String {
    let mut out = String::with_capacity(s.len());
    match format {
        Format::Html => {
            for ch in s.chars() {
                match ch {
                    '&' => out.push_str("&amp;"),
                    '<' => out.push_str("&lt;"),
                    '>' => out.push_str("&gt;"),
                    '"' => out.push_str("&quot;"),
                    c => out.push(c),
                }
            }
        }
        Format::Markdown => {
            let mut in_code = false;
            for ch in s.chars() {
                match ch {
                    '`' => {
                        in_code = !in_code;
                        out.push(ch);
                    }
                    '|' => out.push_str("\\|"),
                    '*' | '\\' if !in_code => {
                        out.push('\\');
                        out.push(ch);
                    }
                    '<' if !in_code => out.push_str("&lt;"),
                    c => out.push(c),
                }
            }
        }
    }
    out
}

/// A variable or item name set as code.
fn name(s: &str, format: Format) -> String {
    match format {
        Format::Html => format!("<code>{}</code>", esc(s, format)),
        Format::Markdown => format!("`{}`", s.replace('|', "\\|")),
    }
}

/// A table: header cells, one CSS class per column (HTML only) and rows of rendered cells.
fn table(headers: &[&str], classes: &[Option<&str>], rows: &[Vec<String>], format: Format) -> String {
    let mut s = String::new();
    match format {
        Format::Html => {
            s.push_str("<table>\n<tr>");
            for h in headers {
                let _ = write!(s, "<th>{h}</th>");
            }
            s.push_str("</tr>\n");
            for row in rows {
                s.push_str("<tr>");
                for (cell, class) in row.iter().zip(classes) {
                    match class {
                        Some(class) => {
                            let _ = write!(s, "<td class=\"{class}\">{cell}</td>");
                        }
                        None => {
                            let _ = write!(s, "<td>{cell}</td>");
                        }
                    }
                }
                s.push_str("</tr>\n");
            }
            s.push_str("</table>\n");
        }
        Format::Markdown => {
            let _ = writeln!(s, "| {} |", headers.join(" | "));
            let _ = writeln!(s, "|{}", " --- |".repeat(headers.len()));
            for row in rows {
                let _ = writeln!(s, "| {} |", row.join(" | "));
            }
        }
    }
    s
}

/// `n` for a name `sphere[n]....`.
pub fn sphere_index(name: &str) -> Option<usize> {
    let rest = name.strip_prefix("sphere[")?;
    let end = rest.find(']')?;
    rest[..end].parse().ok()
}

fn type_name(v: &Variable, format: Format) -> String {
    match (v.var_type, format) {
        (VariableType::Real, _) => "Real".into(),
        (VariableType::Integer, _) => "Integer".into(),
        (VariableType::Boolean, _) => "Boolean".into(),
        (VariableType::String, _) => "String".into(),
        (VariableType::Enumeration(name), Format::Html) => {
            format!("Enumeration <a href=\"#type-{name}\">{name}</a>")
        }
        (VariableType::Enumeration(name), Format::Markdown) => {
            format!("Enumeration [{name}](#{})", name.to_lowercase())
        }
    }
}

fn start_text(v: &Variable, format: Format) -> String {
    match &v.start {
        None => "—".into(),
        Some(Start::Real(x)) => number(*x, format),
        Some(Start::Boolean(b)) => b.to_string(),
        Some(Start::String(s)) => match format {
            Format::Html => format!("\"{}\"", esc(s, format)),
            Format::Markdown => format!("`\"{}\"`", s.replace('|', "\\|")),
        },
        Some(Start::Integer(i)) => {
            let item = match v.var_type {
                VariableType::Enumeration(type_name) => enumerations()
                    .iter()
                    .find(|e| e.name == type_name)
                    .and_then(|e| e.items.iter().find(|it| it.0 == *i))
                    .map(|it| it.1),
                _ => None,
            };
            match item {
                Some(item) => format!("{i} ({})", name(item, format)),
                None => i.to_string(),
            }
        }
    }
}

fn bound(v: &Variable, x: f64, format: Format) -> String {
    match v.var_type.access() {
        VariableType::Integer => format!("{}", x as i64),
        _ => number(x, format),
    }
}

/// A number for the tables: as in the XML (shortest round trip), but with a power of ten for
/// very large or small magnitudes (1e14 rather than 100000000000000), so columns stay narrow.
pub fn number(x: f64, format: Format) -> String {
    let a = x.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        let s = format!("{x:e}");
        match (s.split_once('e'), format) {
            (Some((mantissa, exponent)), Format::Html) => {
                let mantissa = if mantissa == "1" { String::new() } else { format!("{mantissa}·") };
                format!("{mantissa}10<sup>{}</sup>", exponent.replace('-', "−"))
            }
            _ => s,
        }
    } else {
        format!("{x}")
    }
}

fn range_text(v: &Variable, format: Format) -> String {
    match (v.min, v.max) {
        (None, None) => "—".into(),
        (Some(a), Some(b)) => format!("[{}, {}]", bound(v, a, format), bound(v, b, format)),
        (Some(a), None) => format!("≥ {}", bound(v, a, format)),
        (None, Some(b)) => format!("≤ {}", bound(v, b, format)),
    }
}

fn unit_text(v: &Variable, format: Format) -> String {
    match (v.unit, v.display_unit) {
        (Some(u), Some(d)) => format!("{} (display {})", esc(u, format), esc(d, format)),
        (Some(u), None) => esc(u, format),
        _ => "—".into(),
    }
}

/// The FMU(s) that declare a variable, for the reference's FMU column.
fn fmus_text(v: &Variable) -> String {
    match v.fmus {
        Fmus::Both => "both".into(),
        Fmus::Contact => Fmu::Contact.model_identifier().into(),
        Fmus::Dynamics => Fmu::Dynamics.model_identifier().into(),
    }
}

/// The variables of FMU `fmu` (None: of the whole table, i.e. both FMUs).
fn scope(fmu: Option<Fmu>) -> Vec<&'static Variable> {
    match fmu {
        Some(fmu) => variables_of(fmu).to_vec(),
        None => variables().iter().collect(),
    }
}

/// The cells of one variable's row (with the FMU column when `with_fmus`).
fn variable_row(v: &Variable, with_variability: bool, with_fmus: bool, format: Format) -> Vec<String> {
    let kind = if with_variability {
        format!("{} {}", v.variability.as_str(), type_name(v, format))
    } else {
        type_name(v, format)
    };
    let var = match format {
        Format::Html => esc(&v.name, format),
        Format::Markdown => name(&v.name, format),
    };
    let mut row = vec![var, v.value_reference.to_string()];
    if with_fmus {
        row.push(fmus_text(v));
    }
    row.extend([kind, start_text(v, format), unit_text(v, format), range_text(v, format), esc(&v.description, format)]);
    row
}

/// The table of one causality's variables of FMU `fmu` (None: of both, with a column naming the
/// FMU(s) of each). `spheres`: which `sphere[i].*` rows it holds (`Folded`: `sphere[1]` only,
/// with a note on how they repeat; `Without`; `Only`).
pub fn variable_table(fmu: Option<Fmu>, causality: Causality, spheres: Spheres, format: Format) -> String {
    let vars: Vec<&Variable> = scope(fmu).into_iter().filter(|v| v.causality == causality).collect();
    // Inputs are all continuous Reals: the HTML says so above the table; Markdown says it in a column.
    let with_variability = causality != Causality::Input || format == Format::Markdown;
    let with_fmus = fmu.is_none();
    let kind = if with_variability { "variability, type" } else { "type" };
    let mut headers = vec!["name", "VR"];
    let mut classes = vec![Some("var"), Some("num")];
    if with_fmus {
        headers.push("FMU");
        classes.push(None);
    }
    headers.extend([kind, "start", "unit", "range", "description"]);
    classes.extend([None, Some("start"), None, Some("range"), Some("desc")]);
    let mut rows = Vec::new();
    let mut sphere_rows = 0;
    for v in &vars {
        let index = sphere_index(&v.name);
        let shown = match (spheres, index) {
            (Spheres::Folded, Some(1)) => {
                sphere_rows += 1;
                true
            }
            (Spheres::Folded, Some(_)) | (Spheres::Without, Some(_)) | (Spheres::Only, None) => false,
            _ => true,
        };
        if shown {
            rows.push(variable_row(v, with_variability, with_fmus, format));
        }
    }
    let mut s = table(&headers, &classes, &rows, format);
    if sphere_rows > 0 {
        let var = |n: &str| match format {
            Format::Html => format!("<span class=\"var\">{n}</span>"),
            Format::Markdown => format!("`{n}`"),
        };
        let (open, close) = if format == Format::Html { ("<p>", ".</p>\n") } else { ("\n", ".\n") };
        let _ = write!(
            s,
            "{open}The {} rows repeat for {} … {}",
            var("sphere[1].*"),
            var("sphere[1]"),
            var(&format!("sphere[{MAX_SPHERES}]"))
        );
        if let Some(stride) = sphere_stride(&vars) {
            let _ = write!(
                s,
                " ({sphere_rows} variables per sphere): the value reference of {} is that of {} + {stride}·(i − 1)",
                var("sphere[i].x"),
                var("sphere[1].x")
            );
        }
        s.push_str(close);
    }
    s
}

/// Which per-sphere rows a variable table shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Spheres {
    /// `sphere[1].*` only, with a note on how the rows repeat (the FMU's documentation).
    Folded,
    /// No `sphere[i].*` rows.
    Without,
    /// Only the `sphere[i].*` rows, every sphere.
    Only,
}

/// The value-reference stride between `sphere[1].x` and `sphere[2].x`.
fn sphere_stride(vars: &[&Variable]) -> Option<u32> {
    let first = vars.iter().find(|v| sphere_index(&v.name) == Some(1))?;
    let second_name = first.name.replacen("sphere[1]", "sphere[2]", 1);
    let second = vars.iter().find(|v| v.name == second_name)?;
    Some(second.value_reference - first.value_reference)
}

/// The variables (of FMU `fmu`, None: of both) that use an enumeration type.
fn users(fmu: Option<Fmu>, e: &Enumeration, format: Format) -> String {
    scope(fmu)
        .into_iter()
        .filter(|v| v.var_type == VariableType::Enumeration(e.name))
        .map(|v| match format {
            Format::Html => format!("<span class=\"var\">{}</span>", esc(&v.name, format)),
            Format::Markdown => name(&v.name, format),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Every enumeration type (of FMU `fmu`, None: of both) with its codes, items and descriptions.
pub fn enumeration_tables(fmu: Option<Fmu>, format: Format) -> String {
    let mut s = String::new();
    let types = match fmu {
        Some(fmu) => enumerations_of(fmu),
        None => enumerations().to_vec(),
    };
    for e in types {
        let rows: Vec<Vec<String>> = e
            .items
            .iter()
            .map(|(value, item, description)| {
                let item = match format {
                    Format::Html => esc(item, format),
                    Format::Markdown => name(item, format),
                };
                vec![value.to_string(), item, esc(description, format)]
            })
            .collect();
        match format {
            Format::Html => {
                let _ = writeln!(
                    s,
                    "<h3 id=\"type-{0}\">{0}</h3>\n<p>{1}. Used by {2}.</p>",
                    esc(e.name, format),
                    esc(e.description, format),
                    users(fmu, e, format)
                );
            }
            Format::Markdown => {
                let _ = write!(
                    s,
                    "### {}\n\n{}. Used by {}.\n\n",
                    e.name,
                    esc(e.description, format),
                    users(fmu, e, format)
                );
            }
        }
        s.push_str(&table(
            &["value", "item", "description"],
            &[Some("num"), Some("var"), None],
            &rows,
            format,
        ));
        if format == Format::Markdown {
            s.push('\n');
        }
    }
    s
}

/// The `CoSimulation` attributes of `modelDescription.xml`.
pub fn capabilities_table(format: Format) -> String {
    let c = CO_SIMULATION;
    let capabilities = [
        ("canHandleVariableCommunicationStepSize", c.can_handle_variable_communication_step_size.to_string()),
        ("canInterpolateInputs", c.can_interpolate_inputs.to_string()),
        ("maxOutputDerivativeOrder", c.max_output_derivative_order.to_string()),
        ("canGetAndSetFMUstate", c.can_get_and_set_fmu_state.to_string()),
        ("canSerializeFMUstate", c.can_serialize_fmu_state.to_string()),
        ("providesDirectionalDerivative", c.provides_directional_derivative.to_string()),
        ("canBeInstantiatedOnlyOncePerProcess", c.can_be_instantiated_only_once_per_process.to_string()),
        ("canNotUseMemoryManagementFunctions", c.can_not_use_memory_management_functions.to_string()),
        ("canRunAsynchronuously", c.can_run_asynchronuously.to_string()),
        ("needsExecutionTool", c.needs_execution_tool.to_string()),
    ];
    let rows: Vec<Vec<String>> = capabilities
        .into_iter()
        .map(|(attribute, value)| {
            let attribute = match format {
                Format::Html => attribute.to_string(),
                Format::Markdown => name(attribute, format),
            };
            vec![attribute, value]
        })
        .collect();
    table(&["CoSimulation attribute", "value"], &[Some("var"), None], &rows, format)
}

/// The log categories of `fmi2SetDebugLogging`.
pub fn log_categories_table(format: Format) -> String {
    let rows: Vec<Vec<String>> = LOG_CATEGORIES
        .iter()
        .map(|(category, description)| {
            let category = match format {
                Format::Html => esc(category, format),
                Format::Markdown => name(category, format),
            };
            vec![category, esc(description, format)]
        })
        .collect();
    table(&["category", "description"], &[Some("var"), None], &rows, format)
}

/// The default experiment of `modelDescription.xml`.
pub fn default_experiment() -> String {
    format!("start {DEFAULT_START_TIME} s, stop {DEFAULT_STOP_TIME} s, communication step {DEFAULT_STEP_SIZE} s")
}

/// The complete `docs/reference.md`.
pub fn markdown() -> String {
    let f = Format::Markdown;
    let count = |fmu: Fmu, c: Causality| variables_of(fmu).iter().filter(|v| v.causality == c).count();
    let mut s = String::new();
    let _ = write!(
        s,
        "# FootContact variable reference\n\n\
         <!-- Generated from the variable table (modelDescription/src/table.rs) by\n     \
         `{REFERENCE_COMMAND}`; do not edit by hand. -->\n\n\
         Every variable of the two FMUs made from one variable table (FMI {FMI_VERSION} Co-Simulation, \
         version {version}), each declaring only what it uses; the FMU column says which declares a \
         variable (*both*: each, with the same value reference):\n\n",
        version = env!("CARGO_PKG_VERSION"),
    );
    for fmu in Fmu::ALL {
        let _ = writeln!(
            s,
            "- `{file}` (model identifier `{id}`, GUID `{guid}`): {what}; {inputs} inputs, {outputs} outputs, {parameters} parameters.",
            file = fmu.file_name(),
            id = fmu.model_identifier(),
            guid = guid(fmu),
            what = fmu.description(),
            inputs = count(fmu, Causality::Input),
            outputs = count(fmu, Causality::Output),
            parameters = count(fmu, Causality::Parameter),
        );
    }
    let _ = write!(
        s,
        "\nThe same table writes each FMU's `modelDescription.xml` and \
         `documentation/index.html`. VR is the value reference; names are the public \
         interface (value references follow the table and may change between versions). Ranges are \
         inclusive and enforced: a value outside them is `fmi2Error`. *fixed* parameters can be set \
         before `fmi2ExitInitializationMode` only, *tunable* ones also between communication steps. \
         Enumerations are read and written with `fmi2GetInteger`/`fmi2SetInteger` (codes in \
         [Enumerations](#enumerations)); in a parameter file they may also be given by item name. \
         What the variables mean together: [guide.md](guide.md).\n\n",
    );
    let sections = [
        (Causality::Input, "Inputs", "FootContact: the pose and twist of each segment (ground frame); FootDynamics: the driving chain (knee, shank, ankle)."),
        (Causality::Output, "Outputs", "Computed at every communication point; they depend directly on the inputs (direct feedthrough)."),
        (Causality::Parameter, "Parameters", ""),
    ];
    for (causality, title, intro) in sections {
        let _ = write!(s, "## {title}\n\n");
        if !intro.is_empty() {
            let _ = write!(s, "{intro}\n\n");
        }
        s.push_str(&variable_table(None, causality, Spheres::Without, f));
        s.push('\n');
        let spheres = variable_table(None, causality, Spheres::Only, f);
        if spheres.lines().count() > 2 {
            let _ = write!(
                s,
                "### Per-sphere {lower} (`sphere[1]` … `sphere[{MAX_SPHERES}]`)\n\n",
                lower = title.to_lowercase()
            );
            s.push_str(&spheres);
            s.push('\n');
        }
    }
    s.push_str("## Enumerations\n\n");
    s.push_str(&enumeration_tables(None, f));
    s.push_str("## Capabilities\n\n");
    s.push_str(&capabilities_table(f));
    s.push_str("\n## Log categories\n\nFor `fmi2SetDebugLogging`; errors and warnings are always delivered.\n\n");
    s.push_str(&log_categories_table(f));
    let _ = write!(
        s,
        "\n## Default experiment\n\n{} (the span of the bundled walking trial).\n",
        default_experiment()
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_compact() {
        let h = Format::Html;
        assert_eq!(number(0.0, h), "0");
        assert_eq!(number(0.035, h), "0.035");
        assert_eq!(number(15000.0, h), "15000");
        assert_eq!(number(1e14, h), "10<sup>14</sup>");
        assert_eq!(number(1e-6, h), "10<sup>−6</sup>");
        assert_eq!(number(88_191.710_368_819_7, h), "88191.7103688197");
        assert_eq!(number(264_575.131_106_459_1, h), "2.645751311064591·10<sup>5</sup>");
        assert_eq!(number(1e14, Format::Markdown), "1e14");
        assert_eq!(number(1e-6, Format::Markdown), "1e-6");
    }

    #[test]
    fn sphere_index_parses_structured_names() {
        assert_eq!(sphere_index("sphere[12].center.x"), Some(12));
        assert_eq!(sphere_index("spheres.count"), None);
        assert_eq!(sphere_index("grf.cop.x"), None);
    }

    #[test]
    fn markdown_cells_cannot_break_the_table() {
        let m = Format::Markdown;
        assert_eq!(esc("a | b", m), "a \\| b");
        assert_eq!(esc("sphere[i].* (<= mu_s)", m), "sphere[i].\\* (&lt;= mu_s)");
        assert_eq!(esc("`a*b` *", m), "`a*b` \\*");
    }

    #[test]
    fn the_markdown_lists_every_variable_once_with_its_value_reference() {
        let md = markdown();
        for v in variables() {
            let row = format!("| `{}` | {} | {} |", v.name, v.value_reference, fmus_text(v));
            assert_eq!(md.matches(&row).count(), 1, "{} missing or repeated", v.name);
        }
        for e in enumerations() {
            assert!(md.contains(&format!("### {}\n", e.name)));
            for (value, item, _) in e.items {
                assert!(md.contains(&format!("| {value} | `{item}` |")), "{}.{item}", e.name);
            }
        }
        for (category, _) in LOG_CATEGORIES {
            assert!(md.contains(&format!("| `{category}` |")));
        }
        for fmu in Fmu::ALL {
            assert!(md.contains(&guid(fmu)));
        }
        // every table row has the header's number of cells
        for line in md.lines().filter(|l| l.starts_with('|')) {
            let cells = line.replace("\\|", "").matches('|').count();
            assert!(cells == 9 || cells == 4 || cells == 3, "{line}");
        }
    }
}
