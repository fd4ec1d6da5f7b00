//! Shared by the integration tests: the built FMUs (FootContact and FootDynamics), loaded
//! through the test host, and the bundled walking trial.
#![allow(dead_code)]

pub mod oracle;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use fmi2_host::{unpack_fmu, Fmi2Status, FmuLibrary, Instance};
pub use model_description::Fmu;

pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The unpacked `target/fmu/FootContact.fmu`, built by `fmu_build` if it is not there yet
/// (the README's test command builds it first).
pub fn unpacked_fmu() -> &'static Path {
    unpacked(Fmu::Contact)
}

/// The unpacked `target/fmu/<FMU>.fmu` (FootContact or FootDynamics), built if missing.
pub fn unpacked(fmu: Fmu) -> &'static Path {
    static DIRS: [OnceLock<PathBuf>; 2] = [OnceLock::new(), OnceLock::new()];
    DIRS[fmu as usize].get_or_init(|| {
        static BUILD: Mutex<()> = Mutex::new(());
        let _guard = BUILD.lock().unwrap();
        let root = workspace_root();
        let path = fmu_build::fmu_path(&root, fmu);
        if !path.exists() {
            fmu_build::build_fmu(&root).expect("building the FMUs");
        }
        let dest = std::env::temp_dir().join(format!("{}-tests-{}-{}", fmu.model_identifier(), std::process::id(), rand_suffix()));
        unpack_fmu(&path, &dest).expect("unpacking the FMU")
    })
}

fn rand_suffix() -> u64 {
    use std::time::{SystemTime, UNIX_EPOCH};
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

/// The binary of this platform in FootContact.fmu (`FootContact.so`, or `FootContact.dll` on Windows).
pub fn so_path() -> PathBuf {
    so_path_of(Fmu::Contact)
}

/// The binary of this platform in FMU `fmu` (`<id>.so`, or `<id>.dll` on Windows).
pub fn so_path_of(fmu: Fmu) -> PathBuf {
    fmi2_host::library_path(unpacked(fmu), fmu.model_identifier())
}

pub fn library() -> Arc<FmuLibrary> {
    library_of(Fmu::Contact)
}

pub fn library_of(fmu: Fmu) -> Arc<FmuLibrary> {
    Arc::new(FmuLibrary::load(&so_path_of(fmu)).expect("loading the FMU's binary"))
}

/// FootContact's GUID.
pub fn guid() -> String {
    model_description::guid(Fmu::Contact)
}

/// A FootContact instance.
pub fn instantiate(lib: &Arc<FmuLibrary>, name: &str) -> Instance {
    instantiate_fmu(lib, Fmu::Contact, name)
}

/// An instance of FMU `fmu` (by its GUID) from `lib`.
pub fn instantiate_fmu(lib: &Arc<FmuLibrary>, fmu: Fmu, name: &str) -> Instance {
    Instance::instantiate(lib, name, &model_description::guid(fmu), None, false, false).expect("fmi2Instantiate")
}

pub fn vr(name: &str) -> u32 {
    model_description::value_reference(name).unwrap_or_else(|| panic!("no variable {name}"))
}

pub fn vrs(names: &[&str]) -> Vec<u32> {
    names.iter().map(|n| vr(n)).collect()
}

/// The 26 kinematic inputs in the order of the trial's columns.
pub fn input_names() -> Vec<String> {
    let mut names = Vec::new();
    for segment in ["hindfoot", "toes"] {
        for part in ["position.x", "position.y", "position.z", "orientation.w", "orientation.x", "orientation.y", "orientation.z", "velocity.x", "velocity.y", "velocity.z", "angular_velocity.x", "angular_velocity.y", "angular_velocity.z"] {
            names.push(format!("{segment}.{part}"));
        }
    }
    names
}

/// `data/walking-overground/foot_kinematics_right.csv`: (time, the 26 inputs) per sample.
pub fn trial() -> &'static [(f64, [f64; 26])] {
    static TRIAL: OnceLock<Vec<(f64, [f64; 26])>> = OnceLock::new();
    TRIAL.get_or_init(|| {
        let path = workspace_root().join("data/walking-overground/foot_kinematics_right.csv");
        let text = std::fs::read_to_string(&path).expect("reading the trial");
        text.lines()
            .skip(1)
            .map(|line| {
                let cols: Vec<f64> = line.split(',').map(|c| c.parse().expect("number")).collect();
                let mut inputs = [0.0; 26];
                inputs.copy_from_slice(&cols[1..27]);
                (cols[0], inputs)
            })
            .collect()
    })
}

/// The DLLs the Windows binary may import: Windows' own, and the C runtime msvcrt.dll that
/// MinGW-w64 links against (every Windows has it). No MinGW runtime DLL (libgcc_s_seh-1.dll,
/// libwinpthread-1.dll): the Rust target links those parts statically.
pub const WINDOWS_SYSTEM_DLLS: [&str; 7] = [
    "api-ms-win-core-synch-l1-2-0.dll",
    "bcryptprimitives.dll",
    "kernel32.dll",
    "msvcrt.dll",
    "ntdll.dll",
    "userenv.dll",
    "ws2_32.dll",
];

pub const OK: Fmi2Status = Fmi2Status::OK;
pub const WARNING: Fmi2Status = Fmi2Status::WARNING;
pub const DISCARD: Fmi2Status = Fmi2Status::DISCARD;
pub const ERROR: Fmi2Status = Fmi2Status::ERROR;
