//! The `identify` configuration: a JSON file (the vendored default is
//! `cli/config/identify.json`; the README documents every field).
//!
//! - `stances`: the stances fitted, by name (`"stance 1"`, `"stance 2"`).
//! - `weights`: of the objective's terms (see [`super::objective`]).
//! - `spheres`: a preset whose spheres become the `custom` set (so that their centres and radii
//!   can be free); optional.
//! - `fixed`: FMU parameter name → value, set before the free ones (as in a parameter file).
//! - `free`: the identified parameters: `name` (an FMU parameter; `sphere[*].…` stands for every
//!   sphere), bounds `min`/`max` (absolute) or `offset_min`/`offset_max` (relative to the start
//!   value), optional `start` (else the value after `spheres` and `fixed`), `log` (search the
//!   logarithm: for stiffnesses), `enabled` (default true).
//! - `optimiser`: CMA-ES multi-start settings.

use std::path::Path;

use footcontact::contact::sphere_preset;
use footcontact::engine::{parameter_value, ParameterSet, ParameterValue};
use serde::Deserialize;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Free text for the reader of the file.
    #[serde(default, rename = "description")]
    pub _description: String,
    pub stances: Vec<String>,
    pub weights: Weights,
    #[serde(default)]
    pub spheres: Option<String>,
    #[serde(default)]
    pub fixed: serde_json::Map<String, serde_json::Value>,
    pub free: Vec<FreeSpec>,
    /// Robustness to kinematic offsets (mm): when given, J is the mean of J over the model with
    /// the floor moved by each offset (e.g. [-2.5, 0, 2.5]); empty: the model as it is.
    #[serde(default)]
    pub floor_offsets_mm: Vec<f64>,
    pub optimiser: OptimiserConfig,
}

/// Weights of the objective's terms: vertical, AP and ML force RMS (each over its scale) and
/// COP RMS (in cm).
#[derive(Debug, Clone, Copy, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    pub vertical: f64,
    pub ap: f64,
    pub ml: f64,
    pub cop: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FreeSpec {
    pub name: String,
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub offset_min: Option<f64>,
    pub offset_max: Option<f64>,
    pub start: Option<f64>,
    #[serde(default)]
    pub log: bool,
    #[serde(default = "enabled")]
    pub enabled: bool,
}

fn enabled() -> bool {
    true
}

#[derive(Debug, Clone, Copy, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct OptimiserConfig {
    /// Independent CMA-ES runs: the first from the start values, the others from points drawn
    /// uniformly in the bounds.
    pub starts: usize,
    /// Generations per run at most.
    pub max_generations: usize,
    /// Population per generation (None: CMA-ES's default 4 + 3 ln n).
    pub population: Option<usize>,
    /// Initial step size in the normalised bounds [0, 1] of every parameter.
    pub initial_step: f64,
    pub seed: u64,
}

/// One free parameter, resolved: bounds, start, search scale.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FreeParameter {
    pub name: String,
    pub lower: f64,
    pub upper: f64,
    pub start: f64,
    pub log: bool,
}

impl FreeParameter {
    /// The value at normalised coordinate u ∈ [0, 1], never outside the bounds (exp∘ln may
    /// miss a bound by an ulp, and a bound may be the FMU's own limit).
    pub fn value(&self, u: f64) -> f64 {
        let x = if self.log {
            (self.lower.ln() + u * (self.upper.ln() - self.lower.ln())).exp()
        } else {
            self.lower + u * (self.upper - self.lower)
        };
        x.clamp(self.lower, self.upper)
    }

    /// The normalised coordinate of `x`.
    pub fn normalised(&self, x: f64) -> f64 {
        if self.log {
            (x.ln() - self.lower.ln()) / (self.upper.ln() - self.lower.ln())
        } else {
            (x - self.lower) / (self.upper - self.lower)
        }
    }
}

/// The problem a configuration describes: the fixed parameter assignments (in order) and the
/// free parameters.
#[derive(Debug, Clone)]
pub struct Problem {
    pub assignments: Vec<(String, ParameterValue)>,
    pub base: ParameterSet,
    pub free: Vec<FreeParameter>,
    /// Floor offsets (m) the objective averages over (empty: none).
    pub floor_offsets: Vec<f64>,
}

impl Config {
    pub fn load(path: &Path) -> Result<Config, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read the identify config {}: {e}", path.display()))?;
        let config: Config =
            serde_json::from_str(&text).map_err(|e| format!("identify config {}: {e}", path.display()))?;
        config.check().map_err(|e| format!("identify config {}: {e}", path.display()))?;
        Ok(config)
    }

    fn check(&self) -> Result<(), String> {
        if self.stances.is_empty() {
            return Err("stances is empty".into());
        }
        let w = self.weights;
        for (name, v) in [("vertical", w.vertical), ("ap", w.ap), ("ml", w.ml), ("cop", w.cop)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("weights.{name} = {v} must be finite and >= 0"));
            }
        }
        let o = self.optimiser;
        if o.starts == 0 || o.max_generations == 0 {
            return Err("optimiser.starts and optimiser.max_generations must be >= 1".into());
        }
        if !(o.initial_step > 0.0 && o.initial_step <= 1.0) {
            return Err(format!("optimiser.initial_step = {} must be in (0, 1]", o.initial_step));
        }
        if o.population.is_some_and(|p| p < 2) {
            return Err("optimiser.population must be >= 2".into());
        }
        Ok(())
    }

    /// Resolves the sphere set, the fixed values and the free parameters into a [`Problem`].
    pub fn problem(&self) -> Result<Problem, String> {
        let mut assignments: Vec<(String, ParameterValue)> = Vec::new();
        let mut sphere_count = None;
        if let Some(preset) = &self.spheres {
            let spheres = sphere_preset(preset).ok_or_else(|| format!("spheres = \"{preset}\" is not a preset"))?;
            sphere_count = Some(spheres.len());
            assignments.push(("spheres.preset".into(), ParameterValue::String("custom".into())));
            assignments.push(("spheres.count".into(), ParameterValue::Integer(spheres.len() as i32)));
            for (i, s) in spheres.iter().enumerate() {
                let n = i + 1;
                assignments.push((format!("sphere[{n}].segment"), ParameterValue::Integer(model_description::segment_code(s.segment))));
                for (a, v) in ["x", "y", "z"].iter().zip(s.center.iter()) {
                    assignments.push((format!("sphere[{n}].center.{a}"), ParameterValue::Real(*v)));
                }
                assignments.push((format!("sphere[{n}].radius"), ParameterValue::Real(s.radius)));
            }
        }
        for (name, json) in &self.fixed {
            if self.spheres.is_some() && (name.starts_with("spheres.") || name.starts_with("sphere[")) {
                return Err(format!("fixed.{name}: the sphere set comes from spheres = \"{}\"", self.spheres.as_deref().unwrap_or("")));
            }
            let (_, value) = parameter_value(name, json).map_err(|e| format!("fixed: {e}"))?;
            assignments.push((name.clone(), value));
        }
        let mut base = ParameterSet::from_start_values();
        for (name, value) in &assignments {
            base.set(name, value).map_err(|e| e.to_string())?;
        }
        let mut free = Vec::new();
        for spec in self.free.iter().filter(|s| s.enabled) {
            let names: Vec<String> = if spec.name.contains("[*]") {
                let count = sphere_count.ok_or_else(|| format!("free {}: sphere[*] needs spheres = a preset", spec.name))?;
                (1..=count).map(|n| spec.name.replace("[*]", &format!("[{n}]"))).collect()
            } else {
                vec![spec.name.clone()]
            };
            for name in names {
                free.push(resolve(spec, &name, &base)?);
            }
        }
        if free.is_empty() {
            return Err("no free parameter is enabled".into());
        }
        let mut names: Vec<&str> = free.iter().map(|f| f.name.as_str()).collect();
        names.sort();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(format!("free parameter {} is listed twice", w[0]));
        }
        if let Some(x) = self.floor_offsets_mm.iter().find(|x| !(x.is_finite() && x.abs() <= 50.0)) {
            return Err(format!("floor_offsets_mm: {x} must be finite and within +-50 mm"));
        }
        Ok(Problem { assignments, base, free, floor_offsets: self.floor_offsets_mm.iter().map(|x| 1e-3 * x).collect() })
    }
}

fn resolve(spec: &FreeSpec, name: &str, base: &ParameterSet) -> Result<FreeParameter, String> {
    let current = match base.value(name) {
        Some(ParameterValue::Real(x)) => x,
        Some(_) => return Err(format!("free {name}: only Real parameters can be identified")),
        None => return Err(format!("free {name}: not an FMU parameter")),
    };
    let start = spec.start.unwrap_or(current);
    let (lower, upper) = match (spec.min, spec.max, spec.offset_min, spec.offset_max) {
        (Some(lo), Some(hi), None, None) => (lo, hi),
        (None, None, Some(lo), Some(hi)) => (start + lo, start + hi),
        _ => return Err(format!("free {name}: give either min and max or offset_min and offset_max")),
    };
    if !(lower.is_finite() && upper.is_finite() && lower < upper) {
        return Err(format!("free {name}: bounds [{lower}, {upper}] must be finite with min < max"));
    }
    if spec.log && lower <= 0.0 {
        return Err(format!("free {name}: log search needs min > 0 (min = {lower})"));
    }
    if !(lower..=upper).contains(&start) {
        return Err(format!("free {name}: start {start} is outside the bounds [{lower}, {upper}]"));
    }
    // Both bounds must be values the FMU accepts.
    let mut probe = base.clone();
    for x in [lower, upper] {
        probe.set_real(name, x).map_err(|e| format!("free {name}: bound {x}: {e}"))?;
    }
    Ok(FreeParameter { name: name.to_string(), lower, upper, start, log: spec.log })
}
