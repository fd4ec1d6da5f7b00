//! `parameters.file`: FMU parameter values from a JSON file.
//!
//! ```json
//! { "description": "free text (optional)",
//!   "provenance": { "anything": "optional, not read" },
//!   "parameters": { "floor.height": -0.0075, "contact.normal_law": 3, "foot.side": "left",
//!                   "spheres.preset": "custom", "sphere[1].radius": 0.03 } }
//! ```
//! Names are the FMU's parameter names; Real values are JSON numbers, Integer values integral
//! numbers, enumerations their number or item name, Strings JSON strings. Every value gets the
//! check an `fmi2Set*` of it would get. A relative path is resolved against the FMU's
//! `resources/` directory (from `fmuResourceLocation`); an absolute path is used as it is.
//!
//! Precedence: values set individually (`fmi2Set*`, FMPy `start_values`) win over the file's,
//! whatever the order of the calls; the file's win over the start values. Setting
//! `parameters.file` again replaces the previous file's values; "" removes them.

use std::path::{Path, PathBuf};

use model_description::{variables, Causality, Key, Variable, VariableType};

use super::variables::ParameterValue;
use super::{EngineError, SetPhase, VariableStore};

/// The top-level keys a parameter file may have.
const TOP_LEVEL_KEYS: [&str; 3] = ["parameters", "description", "provenance"];

/// A parameter file, read and checked: (value reference, value) in the file's order.
#[derive(Debug, Clone, PartialEq)]
pub struct ParameterFile {
    pub path: PathBuf,
    pub values: Vec<(u32, ParameterValue)>,
}

/// Where `parameters.file = name` points: absolute as given, relative against `resources/`.
pub fn resolve(name: &str, resource_dir: Option<&Path>) -> Result<PathBuf, EngineError> {
    let path = Path::new(name);
    if path.is_absolute() {
        return Ok(path.to_path_buf());
    }
    match resource_dir {
        Some(dir) => Ok(dir.join(path)),
        None => Err(EngineError::new(format!(
            "parameters.file = \"{name}\" is a relative path, but the FMU has no resources directory (no usable fmuResourceLocation): give an absolute path"
        ))),
    }
}

fn json_text(v: &serde_json::Value) -> String {
    let s = v.to_string();
    if s.len() > 60 {
        format!("{}...", &s[..57])
    } else {
        s
    }
}

/// The value of `json` for variable `v`, typed, or why it cannot be.
fn typed_value(v: &Variable, json: &serde_json::Value) -> Result<ParameterValue, String> {
    let wrong = |what: &str| Err(format!("is not {what}"));
    match v.var_type {
        VariableType::Real => json.as_f64().map(ParameterValue::Real).map_or_else(|| wrong("a number (Real)"), Ok),
        VariableType::Integer => match json.as_i64().and_then(|i| i32::try_from(i).ok()) {
            Some(i) => Ok(ParameterValue::Integer(i)),
            None => wrong("an integer (Integer)"),
        },
        VariableType::Enumeration(name) => {
            if let Some(i) = json.as_i64().and_then(|i| i32::try_from(i).ok()) {
                return Ok(ParameterValue::Integer(i));
            }
            let e = model_description::enumerations().into_iter().find(|e| e.name == name).expect("declared enumeration");
            let items: Vec<String> = e.items.iter().map(|i| format!("{} = {}", i.0, i.1)).collect();
            match json.as_str().and_then(|s| e.items.iter().find(|i| i.1 == s)) {
                Some(item) => Ok(ParameterValue::Integer(item.0)),
                None => Err(format!("is not one of {} (a number or an item name)", items.join(", "))),
            }
        }
        VariableType::Boolean => json.as_bool().map(ParameterValue::Boolean).map_or_else(|| wrong("true or false (Boolean)"), Ok),
        VariableType::String => match json.as_str() {
            Some(s) => Ok(ParameterValue::String(s.to_string())),
            None => wrong("a string (String)"),
        },
    }
}

/// The value reference and typed value of parameter `name` given as JSON, checked as
/// `fmi2Set*` would check it before initialisation; the error names the parameter and the value.
pub fn parameter_value(name: &str, json: &serde_json::Value) -> Result<(u32, ParameterValue), String> {
    let v = variables()
        .iter()
        .find(|v| v.name == name)
        .ok_or_else(|| format!("{name} = {} : no FMU variable has this name", json_text(json)))?;
    if v.causality != Causality::Parameter {
        return Err(format!("{name} = {} : {name} is an {}, not a parameter", json_text(json), v.causality.as_str()));
    }
    if v.key == Key::ParametersFile {
        return Err(format!("{name} = {} : a parameter file cannot name another one", json_text(json)));
    }
    let value = typed_value(v, json).map_err(|why| format!("{name} = {} {why}", json_text(json)))?;
    let vr = v.value_reference;
    // A file may name the parameters of either FMU (a foot type sets the contact and the MTP
    // joint); the type and range checks are the same in both.
    let checker = VariableStore::from_start_values(model_description::Fmu::Dynamics);
    let phase = SetPhase::Configuring;
    let checked = match &value {
        ParameterValue::Real(x) => checker.check_real(vr, *x, phase),
        ParameterValue::Integer(i) => checker.check_integer(vr, *i, phase),
        ParameterValue::Boolean(b) => checker.check_boolean(vr, *b, phase),
        ParameterValue::String(s) => checker.check_string(vr, s, phase),
    };
    checked.map_err(|e| e.message)?;
    Ok((vr, value))
}


/// Largest parameter file read (4 MiB): an identified set is a few KiB; the limit keeps a wrong
/// path (a large data file, a device such as /dev/zero) from being read whole into memory.
pub const MAX_PARAMETER_FILE_BYTES: u64 = 4 * 1024 * 1024;

impl ParameterFile {
    /// Reads `path` and checks every entry (name, type, range) as `fmi2Set*` would before
    /// initialisation. Errors name the file, the parameter and the value.
    pub fn load(path: &Path) -> Result<ParameterFile, EngineError> {
        let at = |message: String| EngineError::new(format!("parameters.file \"{}\": {message}", path.display()));
        let metadata = std::fs::metadata(path).map_err(|e| at(format!("cannot be read: {e}")))?;
        if !metadata.is_file() {
            return Err(at("is not a regular file (a directory, device or pipe): not read".into()));
        }
        let limit = MAX_PARAMETER_FILE_BYTES;
        let too_large = |size: u64| at(format!("is {size} bytes, larger than the limit of {limit} bytes (4 MiB) for a parameter file: not read"));
        if metadata.len() > limit {
            return Err(too_large(metadata.len()));
        }
        // Read at most one byte past the limit: the file may have grown since it was measured.
        let mut text = String::new();
        std::fs::File::open(path)
            .and_then(|file| std::io::Read::read_to_string(&mut std::io::Read::take(file, limit + 1), &mut text))
            .map_err(|e| at(format!("cannot be read: {e}")))?;
        if text.len() as u64 > limit {
            return Err(too_large(text.len() as u64));
        }
        let json: serde_json::Value = serde_json::from_str(&text).map_err(|e| at(format!("is not valid JSON: {e}")))?;
        let top = json.as_object().ok_or_else(|| at("must be a JSON object with a \"parameters\" object".into()))?;
        if let Some(key) = top.keys().find(|k| !TOP_LEVEL_KEYS.contains(&k.as_str())) {
            return Err(at(format!("unknown top-level key \"{key}\" (allowed: {})", TOP_LEVEL_KEYS.join(", "))));
        }
        let entries = top
            .get("parameters")
            .ok_or_else(|| at("has no \"parameters\" object".into()))?
            .as_object()
            .ok_or_else(|| at("\"parameters\" must be an object of FMU parameter name -> value".into()))?;
        let values = entries
            .iter()
            .map(|(name, json)| parameter_value(name, json).map_err(&at))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ParameterFile { path: path.to_path_buf(), values })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("footcontact_parameter_file_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    fn error(text: &str) -> String {
        let p = write("bad.json", text);
        ParameterFile::load(&p).unwrap_err().message
    }

    #[test]
    fn what_is_not_a_small_regular_file_is_refused_before_it_is_read() {
        let dir = std::env::temp_dir();
        let message = ParameterFile::load(&dir).unwrap_err().message;
        assert!(message.contains(&dir.display().to_string()) && message.contains("not a regular file"), "{message}");
        #[cfg(unix)]
        {
            let message = ParameterFile::load(Path::new("/dev/zero")).unwrap_err().message;
            assert!(message.contains("/dev/zero") && message.contains("not a regular file"), "{message}");
        }
        let large = write("large.json", &format!("{{\"parameters\": {{}}}}{}", " ".repeat(MAX_PARAMETER_FILE_BYTES as usize)));
        let message = ParameterFile::load(&large).unwrap_err().message;
        assert!(message.contains("large.json") && message.contains(&format!("is {} bytes", MAX_PARAMETER_FILE_BYTES + 18)) && message.contains("4 MiB"), "{message}");
        // At the limit exactly, the file is read (and valid JSON, whitespace after the object).
        let at_limit = write("at_limit.json", &format!("{{\"parameters\": {{}}}}{}", " ".repeat(MAX_PARAMETER_FILE_BYTES as usize - 18)));
        assert!(ParameterFile::load(&at_limit).is_ok());
    }

    #[test]
    fn reads_typed_values_by_fmu_name() {
        let p = write(
            "good.json",
            r#"{"description": "x", "provenance": {"a": 1}, "parameters": {"floor.height": -0.0075, "normal.opensim.stiffness": 2000000,
                "foot.side": "left", "contact.normal_law": 1, "spheres.preset": "custom", "spheres.count": 3}}"#,
        );
        let mut f = ParameterFile::load(&p).unwrap();
        f.values.sort_by_key(|v| v.0);
        let vr = |n: &str| model_description::value_reference(n).unwrap();
        let mut expected = vec![
                (vr("floor.height"), ParameterValue::Real(-0.0075)),
                (vr("normal.opensim.stiffness"), ParameterValue::Real(2e6)),
                (vr("foot.side"), ParameterValue::Integer(2)),
                (vr("contact.normal_law"), ParameterValue::Integer(1)),
                (vr("spheres.preset"), ParameterValue::String("custom".into())),
                (vr("spheres.count"), ParameterValue::Integer(3)),
            ];
        expected.sort_by_key(|v| v.0);
        assert_eq!(f.values, expected);
    }

    #[test]
    fn errors_name_the_file_the_parameter_and_the_value() {
        let missing = Path::new("/nonexistent/footcontact.json");
        let e = ParameterFile::load(missing).unwrap_err().message;
        assert!(e.contains("/nonexistent/footcontact.json") && e.contains("cannot be read"), "{e}");
        let e = error("{\"parameters\": {\"floor.height\": -0.01,}}");
        assert!(e.contains("bad.json") && e.contains("not valid JSON") && e.contains("line 1"), "{e}");
        let e = error(r#"{"parameters": {"floor.hieght": -0.01}}"#);
        assert!(e.contains("floor.hieght = -0.01") && e.contains("no FMU variable"), "{e}");
        let e = error(r#"{"parameters": {"floor.height": 11.5}}"#);
        assert!(e.contains("bad.json") && e.contains("floor.height = 11.5 is outside its range [-10, 10]"), "{e}");
        let e = error(r#"{"parameters": {"floor.height": "low"}}"#);
        assert!(e.contains("floor.height = \"low\" is not a number"), "{e}");
        let e = error(r#"{"parameters": {"foot.side": 3}}"#);
        assert!(e.contains("foot.side = 3 is outside its range [1, 2]"), "{e}");
        let e = error(r#"{"parameters": {"foot.side": "middle"}}"#);
        assert!(e.contains("foot.side = \"middle\" is not one of"), "{e}");
        let e = error(r#"{"parameters": {"spheres.count": 2.5}}"#);
        assert!(e.contains("spheres.count = 2.5 is not an integer"), "{e}");
        let e = error(r#"{"parameters": {"grf.force.y": 1}}"#);
        assert!(e.contains("grf.force.y is an output"), "{e}");
        let e = error(r#"{"parameters": {"hindfoot.position.x": 1}}"#);
        assert!(e.contains("is an input"), "{e}");
        let e = error(r#"{"parameters": {"parameters.file": "other.json"}}"#);
        assert!(e.contains("cannot name another"), "{e}");
        assert!(error(r#"{"parameter": {}}"#).contains("unknown top-level key \"parameter\""));
        assert!(error(r#"{"description": "no values"}"#).contains("no \"parameters\""));
        assert!(error("[1, 2]").contains("JSON object"));
    }

    #[test]
    fn relative_paths_resolve_against_the_resources() {
        let r = Path::new("/fmu/resources");
        assert_eq!(resolve("a/b.json", Some(r)).unwrap(), PathBuf::from("/fmu/resources/a/b.json"));
        assert_eq!(resolve("/abs/b.json", Some(r)).unwrap(), PathBuf::from("/abs/b.json"));
        assert_eq!(resolve("/abs/b.json", None).unwrap(), PathBuf::from("/abs/b.json"));
        assert!(resolve("b.json", None).unwrap_err().message.contains("relative"));
    }
}
