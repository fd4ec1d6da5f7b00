//! `footcontact`: runs the bundled walking trial through the FootContact FMU.
//!
//! ```text
//! footcontact walk   [--out DIR] [--fmu PATH]        the main job (default DIR: <workspace>/target/walk)
//! footcontact direct --out FILE [--floor-height H]   the library without the FMU, same trial
//! footcontact identify [--config FILE] [--stances 1,2] [--out DIR] [--fmu PATH] [--starts N] [--generations N] [--seed S]
//! footcontact validate [--config FILE] [--out DIR] [--fmu PATH] [--starts N] [--generations N] [--seed S]
//! footcontact bench-identify [--config FILE] [--repeats N] [--out FILE]
//! footcontact dynamics [--out DIR] [--knee-filter none|causal|zero-lag] [--formulation minimal|natural]
//! ```
//! Arguments are parsed by hand (std::env::args): two subcommands with three options do not
//! need a parser dependency.

mod butterworth;
mod direct;
mod dynamics;
mod identify;
mod outputs;
mod plot;
mod stats;
mod trial;
mod validate;
mod walk;

use std::path::PathBuf;
use std::process::ExitCode;

use footcontact::dynamics::Formulation;

/// The workspace (the parent of this crate).
pub fn workspace_root() -> PathBuf {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    manifest.parent().map(PathBuf::from).unwrap_or(manifest)
}

/// `<target dir>/walk`: `<workspace>/target/walk` unless CARGO_TARGET_DIR says otherwise (the
/// FMU is built into the same target directory).
pub fn default_walk_dir() -> PathBuf {
    fmu_build::target_dir(&workspace_root()).join("walk")
}

const USAGE: &str = "\
usage:
  footcontact walk [--out DIR] [--fmu PATH]
      Builds target/fmu/FootContact.fmu (unless --fmu is given), unpacks it to DIR/fmu, and runs
      the bundled walking trial (0.2-2.25 s, 2000 Hz) through it twice: at the plate height
      (default parameters) and with floor.height fitted on stance 1 only (stance 2 held out).
      Writes DIR/walk_plate_height.csv, DIR/walk_fitted_floor.csv, DIR/grf.svg, DIR/summary.json
      and prints the error summary. Default DIR: <workspace>/target/walk
      (<CARGO_TARGET_DIR>/walk when that is set).
  footcontact direct --out FILE [--floor-height H]
      Evaluates the Rust library directly (no FFI) on the same trial with the FMU's default
      parameters (floor.height = H if given) and writes FILE: time and the FMU outputs, FMU
      variable names as column headers.
  footcontact identify [--config FILE] [--stances LIST] [--out DIR] [--fmu PATH]
                       [--starts N] [--generations N] [--seed S]
      Fits contact parameters to the measured ground reaction of the bundled trial (library, no
      FFI; multi-start CMA-ES on all cores) as the config says (default: cli/config/identify.json;
      --stances 1,2 and the optimiser options override it), writes DIR/identified_parameters.json
      (an FMU parameters.file), DIR/identified_start_values.json (name -> value for
      fmpy.simulate_fmu start_values) and DIR/identify_summary.json, and checks the parameter
      file through the FMU. Default DIR: <workspace>/target/identify.
  footcontact validate [--config FILE] [--out DIR] [--fmu PATH] [--starts N] [--generations N] [--seed S]
      The validation protocol: identify on stance 1 only, then run the trial through the FMU with
      the parameter file and report stance 1 and stance 2 (held out) beside the un-identified
      default (plate height; floor height fitted on stance 1) and OpenSim's figures; writes the
      parameter files, DIR/validate_grf.svg and DIR/validate_summary.json.
      Default DIR: <workspace>/target/validate.
  footcontact bench-identify [--config FILE] [--repeats N] [--out FILE]
      The identification benchmark: times N (default 3) identifications of the bench config
      (default cli/config/identify-bench-10.json: ten parameters on stance 1) and one objective
      evaluation; writes FILE (default <workspace>/target/bench/identify.json).
  footcontact dynamics [--out DIR] [--knee-filter none|causal|zero-lag] [--formulation minimal|natural]
      The foot-model paper's forward dynamics (library, no FMU): the trial's shank kinematics
      (shank_right.csv; knee trajectory optionally pre-filtered by the paper's 2nd-order 2.5 Hz
      Butterworth, causal or zero-lag) drive shank and hindfoot, the toes move on the MTP
      spring-damper under the paper's nine spheres; floor height fitted on stance 1. Writes
      DIR/dynamics.csv, dynamics_grf.svg (vertical/AP GRF, COP x, MTP angle vs measured),
      dynamics_foot_types.svg, dynamics_hysteresis.svg, dynamics_summary.json (with the
      per-sphere table at 10/27/49/68 % of the gait cycle). Default DIR: <target>/dynamics.
      --formulation: the MTP angle alone (minimal, default, fast) or the natural coordinates
      (the reference multibody formulation); both integrate the same dynamics.
  footcontact help";

#[derive(Debug, PartialEq)]
enum Command {
    Walk { out: PathBuf, fmu: Option<PathBuf> },
    Direct { out: PathBuf, floor_height: Option<f64> },
    Identify { config: PathBuf, overrides: identify::Overrides, out: PathBuf, fmu: Option<PathBuf> },
    Validate { config: PathBuf, overrides: identify::Overrides, out: PathBuf, fmu: Option<PathBuf> },
    BenchIdentify { config: PathBuf, repeats: usize, out: PathBuf },
    Dynamics { out: PathBuf, filter: dynamics::KneeFilter, formulation: Formulation },
    Help,
}

fn parse(args: &[String]) -> Result<Command, String> {
    let Some((cmd, rest)) = args.split_first() else {
        return Err("missing subcommand".into());
    };
    let mut options: Vec<(String, String)> = Vec::new();
    let mut it = rest.iter();
    while let Some(a) = it.next() {
        if a == "-h" || a == "--help" {
            return Ok(Command::Help);
        }
        let (key, value) = match a.split_once('=') {
            Some((k, v)) if k.starts_with("--") => (k.to_string(), v.to_string()),
            _ if a.starts_with("--") => {
                let v = it.next().ok_or_else(|| format!("{a} needs a value"))?;
                (a.clone(), v.clone())
            }
            _ => return Err(format!("unexpected argument \"{a}\"")),
        };
        if options.iter().any(|(k, _)| *k == key) {
            return Err(format!("{key} given twice"));
        }
        options.push((key, value));
    }
    let allowed: &[&str] = match cmd.as_str() {
        "walk" => &["--out", "--fmu"],
        "direct" => &["--out", "--floor-height"],
        "identify" => &["--config", "--stances", "--out", "--fmu", "--starts", "--generations", "--seed"],
        "validate" => &["--config", "--out", "--fmu", "--starts", "--generations", "--seed"],
        "bench-identify" => &["--config", "--repeats", "--out"],
        "dynamics" => &["--out", "--knee-filter", "--formulation"],
        "help" | "-h" | "--help" => return Ok(Command::Help),
        other => return Err(format!("unknown subcommand \"{other}\"")),
    };
    for (k, _) in &options {
        if !allowed.contains(&k.as_str()) {
            return Err(format!("{cmd} does not take {k}"));
        }
    }
    let get = |k: &str| options.iter().find(|(key, _)| key == k).map(|(_, v)| v.clone());
    match cmd.as_str() {
        "walk" => Ok(Command::Walk {
            out: get("--out").map(PathBuf::from).unwrap_or_else(default_walk_dir),
            fmu: get("--fmu").map(PathBuf::from),
        }),
        "identify" => Ok(Command::Identify {
            config: get("--config").map(PathBuf::from).unwrap_or_else(identify::default_config_path),
            overrides: overrides(&get)?,
            out: get("--out").map(PathBuf::from).unwrap_or_else(|| target_subdir("identify")),
            fmu: get("--fmu").map(PathBuf::from),
        }),
        "validate" => Ok(Command::Validate {
            config: get("--config").map(PathBuf::from).unwrap_or_else(identify::default_config_path),
            overrides: overrides(&get)?,
            out: get("--out").map(PathBuf::from).unwrap_or_else(|| target_subdir("validate")),
            fmu: get("--fmu").map(PathBuf::from),
        }),
        "dynamics" => Ok(Command::Dynamics {
            out: get("--out").map(PathBuf::from).unwrap_or_else(|| target_subdir("dynamics")),
            filter: dynamics::KneeFilter::from_name(get("--knee-filter").as_deref().unwrap_or("none"))?,
            formulation: match get("--formulation").as_deref().unwrap_or("minimal") {
                "minimal" => Formulation::Minimal,
                "natural" => Formulation::Natural,
                other => return Err(format!("--formulation {other}: expected minimal or natural")),
            },
        }),
        "bench-identify" => Ok(Command::BenchIdentify {
            config: get("--config").map(PathBuf::from).unwrap_or_else(identify::bench::default_bench_config),
            repeats: get("--repeats").map(|v| count("--repeats", &v)).transpose()?.unwrap_or(3),
            out: get("--out").map(PathBuf::from).unwrap_or_else(|| target_subdir("bench").join("identify.json")),
        }),
        _ => {
            let out = get("--out").map(PathBuf::from).ok_or("direct needs --out FILE")?;
            let floor_height = get("--floor-height")
                .map(|v| {
                    let h: f64 = v.trim().parse().map_err(|_| format!("--floor-height {v} is not a number"))?;
                    if h.is_finite() {
                        Ok(h)
                    } else {
                        Err(format!("--floor-height {v} is not a finite number"))
                    }
                })
                .transpose()?;
            Ok(Command::Direct { out, floor_height })
        }
    }
}

/// `<target dir>/NAME`, as [`default_walk_dir`].
pub fn target_subdir(name: &str) -> PathBuf {
    fmu_build::target_dir(&workspace_root()).join(name)
}

fn count(option: &str, v: &str) -> Result<usize, String> {
    match v.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!("{option} {v} is not a whole number >= 1")),
    }
}

/// `--stances 1,2` (or `"stance 1,stance 2"`), `--starts`, `--generations`, `--seed`.
fn overrides(get: &dyn Fn(&str) -> Option<String>) -> Result<identify::Overrides, String> {
    let stances = get("--stances").map(|v| {
        v.split(',')
            .map(|s| {
                let s = s.trim();
                if s.chars().all(|c| c.is_ascii_digit()) {
                    format!("stance {s}")
                } else {
                    s.to_string()
                }
            })
            .collect::<Vec<_>>()
    });
    if let Some(names) = &stances {
        identify::stances_by_name(names)?;
    }
    Ok(identify::Overrides {
        stances,
        starts: get("--starts").map(|v| count("--starts", &v)).transpose()?,
        generations: get("--generations").map(|v| count("--generations", &v)).transpose()?,
        seed: get("--seed")
            .map(|v| v.trim().parse::<u64>().map_err(|_| format!("--seed {v} is not a whole number")))
            .transpose()?,
    })
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let command = match parse(&args) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("footcontact: {e}\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    let result = match command {
        Command::Help => {
            println!("{USAGE}");
            Ok(())
        }
        Command::Walk { out, fmu } => walk::run(&walk::WalkOptions { out, fmu }).map(|_| ()),
        Command::Direct { out, floor_height } => direct::run(&out, floor_height),
        Command::Identify { config, overrides, out, fmu } => {
            identify::run(&identify::IdentifyOptions { config, overrides, out, fmu }).map(|_| ())
        }
        Command::Validate { config, overrides, out, fmu } => {
            validate::run(&validate::ValidateOptions { config, overrides, out, fmu }).map(|_| ())
        }
        Command::BenchIdentify { config, repeats, out } => identify::bench::run(&config, repeats, &out).map(|_| ()),
        Command::Dynamics { out, filter, formulation } => dynamics::run(&out, filter, formulation),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("footcontact: error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn parses_the_subcommands() {
        assert_eq!(
            parse(&args("walk")).unwrap(),
            Command::Walk { out: default_walk_dir(), fmu: None }
        );
        assert_eq!(
            parse(&args("walk --out o --fmu=f.fmu")).unwrap(),
            Command::Walk { out: "o".into(), fmu: Some("f.fmu".into()) }
        );
        assert_eq!(
            parse(&args("direct --out x.csv --floor-height -0.009")).unwrap(),
            Command::Direct { out: "x.csv".into(), floor_height: Some(-0.009) }
        );
        assert_eq!(parse(&args("direct --out x.csv")).unwrap(), Command::Direct { out: "x.csv".into(), floor_height: None });
        assert_eq!(
            parse(&args("identify --stances 1,2 --starts 3 --generations 40 --seed 9 --out o")).unwrap(),
            Command::Identify {
                config: identify::default_config_path(),
                overrides: identify::Overrides {
                    stances: Some(vec!["stance 1".into(), "stance 2".into()]),
                    starts: Some(3),
                    generations: Some(40),
                    seed: Some(9)
                },
                out: "o".into(),
                fmu: None
            }
        );
        assert!(matches!(parse(&args("validate --config c.json")).unwrap(), Command::Validate { config, .. } if config.as_path() == std::path::Path::new("c.json")));
        assert_eq!(
            parse(&args("bench-identify --repeats 2 --out b.json")).unwrap(),
            Command::BenchIdentify { config: identify::bench::default_bench_config(), repeats: 2, out: "b.json".into() }
        );
        assert_eq!(
            parse(&args("dynamics --knee-filter zero-lag --out d")).unwrap(),
            Command::Dynamics { out: "d".into(), filter: dynamics::KneeFilter::ZeroLag, formulation: Formulation::Minimal }
        );
        assert!(parse(&args("dynamics --knee-filter fast")).unwrap_err().contains("zero-lag"));
        assert_eq!(parse(&args("walk --help")).unwrap(), Command::Help);
        assert_eq!(parse(&args("help")).unwrap(), Command::Help);
    }

    #[test]
    fn rejects_bad_arguments() {
        assert!(parse(&[]).is_err());
        assert!(parse(&args("run")).unwrap_err().contains("unknown subcommand"));
        assert!(parse(&args("direct")).unwrap_err().contains("--out"));
        assert!(parse(&args("direct --out x --floor-height abc")).unwrap_err().contains("not a number"));
        assert!(parse(&args("direct --out x --floor-height nan")).unwrap_err().contains("finite"));
        assert!(parse(&args("walk --floor-height 1")).unwrap_err().contains("does not take"));
        assert!(parse(&args("walk --out")).unwrap_err().contains("needs a value"));
        assert!(parse(&args("walk --out a --out b")).unwrap_err().contains("twice"));
        assert!(parse(&args("walk stray")).unwrap_err().contains("unexpected"));
        assert!(parse(&args("identify --stances 3")).unwrap_err().contains("unknown stance"));
        assert!(parse(&args("identify --starts 0")).unwrap_err().contains(">= 1"));
        assert!(parse(&args("validate --stances 1")).unwrap_err().contains("does not take"));
    }

    #[test]
    fn workspace_root_holds_the_data() {
        assert!(workspace_root().join("data/walking-overground/grf_right.csv").is_file());
    }
}
