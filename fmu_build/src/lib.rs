//! Packaging of FootContact.fmu and FootDynamics.fmu.
//!
//! [`build_fmu`] compiles the model's cdylib with cargo for each of [`PLATFORMS`] and calls
//! [`package_fmu`] for each FMU of [`Fmu::ALL`], which writes the `.fmu` (a zip) with (`<id>`: the
//! FMU's model identifier, `FootContact` or `FootDynamics`):
//!
//! | entry | content |
//! |---|---|
//! | `binaries/linux64/<id>.so` | the cdylib for x86-64 Linux (`libfootcontact.so`), mode 0755 |
//! | `binaries/win64/<id>.dll` | the cdylib for x86-64 Windows (`footcontact.dll`, MinGW-w64), mode 0755 |
//! | `documentation/index.html` | [`documentation::documentation_html`], mode 0644 |
//! | `modelDescription.xml` | [`model_description::xml::model_description_xml`], mode 0644 |
//! | `resources/foot-types/{normal,flat,cavus}.json` | [`FOOT_TYPE_FILES`]: the foot-model paper's foot types as `parameters.file` sets, mode 0644 |
//!
//! Both FMUs carry the same binary: it tells them apart by the GUID the host passes to
//! `fmi2Instantiate`. The archive is reproducible: entries in sorted order, the zip epoch (1980-01-01 00:00) as
//! every timestamp, fixed permissions and `System::Unix`, deflate at a fixed level, no extra
//! fields. The same binaries always give the same bytes (and the binaries are reproducible too:
//! the DLL is linked without a time stamp, see build.rs).

pub mod documentation;
pub mod reference;

use std::io::{Cursor, Write};
use std::path::{Path, PathBuf};
use std::process::Command;

use model_description::Fmu;
use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, DateTime, System, ZipWriter};

/// A platform the FMU carries a binary for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Platform {
    /// The Rust target triple; `None` builds for the machine's own target (x86-64 Linux), in the
    /// target directory that `cargo test --release` shares.
    pub rust_target: Option<&'static str>,
    /// The file cargo makes of the cdylib.
    pub cdylib_file_name: &'static str,
    /// The FMU's directory of this platform's binary.
    pub fmu_dir: &'static str,
    /// The file extension of a shared library on this platform.
    pub extension: &'static str,
    /// What the build needs beyond the Rust toolchain (said when it fails).
    pub needs: &'static str,
}

/// The platforms of the FMU. macOS (`darwin64`) is not among them: linking for it needs Apple's
/// SDK, which cannot be installed on the Linux machines that build and test this FMU.
pub const PLATFORMS: [Platform; 2] = [
    Platform {
        rust_target: None,
        cdylib_file_name: "libfootcontact.so",
        fmu_dir: "binaries/linux64",
        extension: "so",
        needs: "an x86-64 Linux machine",
    },
    Platform {
        rust_target: Some(WINDOWS_TARGET),
        cdylib_file_name: "footcontact.dll",
        fmu_dir: "binaries/win64",
        extension: "dll",
        needs: "the Rust target (`rustup target add x86_64-pc-windows-gnu`) and MinGW-w64's linker \
                x86_64-w64-mingw32-gcc (`apt-get install gcc-mingw-w64-x86-64`); .ci/run installs both",
    },
];
impl Platform {
    /// The path of the binary inside FMU `fmu`: named after its model identifier.
    pub fn fmu_entry(&self, fmu: Fmu) -> String {
        format!("{}/{}.{}", self.fmu_dir, fmu.model_identifier(), self.extension)
    }
}

/// The Rust target of the Windows binary.
pub const WINDOWS_TARGET: &str = "x86_64-pc-windows-gnu";
/// Path of the documentation inside the FMU.
pub const FMU_DOCUMENTATION_ENTRY: &str = "documentation/index.html";
/// Path of the model description inside the FMU.
pub const FMU_MODEL_DESCRIPTION_ENTRY: &str = "modelDescription.xml";
/// The foot-model paper's foot types as parameter files (`data/foot-types/`, checked against
/// the library's presets by `tests/foot_type_files.rs`), packed under `resources/` so that
/// `parameters.file = "foot-types/flat.json"` selects one.
pub const FOOT_TYPE_FILES: [(&str, &str); 3] = [
    ("resources/foot-types/cavus.json", include_str!("../../data/foot-types/cavus.json")),
    ("resources/foot-types/flat.json", include_str!("../../data/foot-types/flat.json")),
    ("resources/foot-types/normal.json", include_str!("../../data/foot-types/normal.json")),
];
/// The cargo package whose cdylib is the FMU binary.
pub const MODEL_PACKAGE: &str = "footcontact";

/// Deflate level (flate2 backend); fixed so that the output never depends on a default.
const DEFLATE_LEVEL: i64 = 6;

/// The cargo target directory used for a workspace: `CARGO_TARGET_DIR` when set (relative
/// paths are taken from the workspace root, as cargo does), otherwise `<workspace_root>/target`.
pub fn target_dir(workspace_root: &Path) -> PathBuf {
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(dir) if !dir.is_empty() => workspace_root.join(dir),
        _ => workspace_root.join("target"),
    }
}

/// Where [`build_fmu`] writes FMU `fmu`: `<target dir>/fmu/FootContact.fmu` or `FootDynamics.fmu`.
pub fn fmu_path(workspace_root: &Path, fmu: Fmu) -> PathBuf {
    target_dir(workspace_root).join("fmu").join(fmu.file_name())
}

/// Where cargo writes the release cdylib of `platform`.
pub fn cdylib_path(workspace_root: &Path, platform: &Platform) -> PathBuf {
    let dir = target_dir(workspace_root);
    let dir = match platform.rust_target {
        Some(target) => dir.join(target),
        None => dir,
    };
    dir.join("release").join(platform.cdylib_file_name)
}

/// Builds the release cdylib for every platform (`cargo build --release --lib -p footcontact
/// [--target T]`, with `$CARGO` if set, else `cargo`; output inherited) in `workspace_root` and
/// packages them into `<target dir>/fmu/FootContact.fmu` and `FootDynamics.fmu`. Returns the
/// paths of the FMUs, in [`Fmu::ALL`] order.
pub fn build_fmu(workspace_root: &Path) -> Result<Vec<PathBuf>, String> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut binaries = Vec::new();
    for platform in &PLATFORMS {
        let mut args = vec!["build", "--release", "--lib", "-p", MODEL_PACKAGE];
        args.extend(platform.rust_target.iter().flat_map(|t| ["--target", t]));
        let status = Command::new(&cargo)
            .args(&args)
            .current_dir(workspace_root)
            .status()
            .map_err(|e| format!("cannot run {}: {e}", Path::new(&cargo).display()))?;
        if !status.success() {
            return Err(format!("cargo {} failed ({status}); {} needs {}", args.join(" "), platform.fmu_dir, platform.needs));
        }
        let path = cdylib_path(workspace_root, platform);
        if !path.is_file() {
            return Err(format!("cargo build succeeded but {} does not exist", path.display()));
        }
        binaries.push((*platform, path));
    }
    Fmu::ALL
        .into_iter()
        .map(|fmu| {
            let out = fmu_path(workspace_root, fmu);
            package_fmu(fmu, &binaries, &out).map(|()| out)
        })
        .collect()
}

/// Writes FMU `fmu` with `binaries` (platform, file to read) to `out_path` (parent
/// directories are created; the file is written to a temporary name and renamed, so readers
/// never see half an archive). Byte-identical output for identical input.
pub fn package_fmu(fmu: Fmu, binaries: &[(Platform, PathBuf)], out_path: &Path) -> Result<(), String> {
    let binaries = binaries
        .iter()
        .map(|(platform, path)| Ok((*platform, std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?)))
        .collect::<Result<Vec<_>, String>>()?;
    let bytes = fmu_bytes(fmu, &binaries)?;
    if let Some(dir) = out_path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    // Unique per process and call, so concurrent packagers never share a temporary file.
    static CALLS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = out_path.with_extension(format!("fmu.tmp-{}-{call}", std::process::id()));
    std::fs::write(&tmp, &bytes).map_err(|e| format!("cannot write {}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, out_path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        format!("cannot move {} to {}: {e}", tmp.display(), out_path.display())
    })
}

/// FMU `fmu`'s entries: (path, content, unix permissions), sorted by path, for the binaries
/// (platform, content).
pub fn fmu_entries(fmu: Fmu, binaries: &[(Platform, Vec<u8>)]) -> Vec<(String, Vec<u8>, u32)> {
    let mut entries: Vec<_> = binaries.iter().map(|(platform, content)| (platform.fmu_entry(fmu), content.clone(), 0o755)).collect();
    entries.extend([
        (FMU_DOCUMENTATION_ENTRY.to_string(), documentation::documentation_html(fmu).into_bytes(), 0o644),
        (FMU_MODEL_DESCRIPTION_ENTRY.to_string(), model_description::xml::model_description_xml(fmu).into_bytes(), 0o644),
    ]);
    entries.extend(FOOT_TYPE_FILES.map(|(name, text)| (name.to_string(), text.as_bytes().to_vec(), 0o644)));
    entries.sort_by(|a, b| a.0.cmp(&b.0));
    entries
}

/// FMU `fmu` (zip archive) as bytes, for the binaries (platform, content).
pub fn fmu_bytes(fmu: Fmu, binaries: &[(Platform, Vec<u8>)]) -> Result<Vec<u8>, String> {
    let mut zip = ZipWriter::new(Cursor::new(Vec::new()));
    for (name, content, mode) in fmu_entries(fmu, binaries) {
        let options = SimpleFileOptions::default()
            .compression_method(CompressionMethod::Deflated)
            .compression_level(Some(DEFLATE_LEVEL))
            .last_modified_time(DateTime::default())
            .system(System::Unix)
            .unix_permissions(mode)
            .large_file(content.len() as u64 >= u64::from(u32::MAX));
        zip.start_file(name.as_str(), options).map_err(|e| format!("zip: cannot add {name}: {e}"))?;
        zip.write_all(&content).map_err(|e| format!("zip: cannot write {name}: {e}"))?;
    }
    let cursor = zip.finish().map_err(|e| format!("zip: cannot finish the archive: {e}"))?;
    Ok(cursor.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;
    use std::sync::atomic::{AtomicUsize, Ordering};

    fn scratch_dir() -> PathBuf {
        static N: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "fmu_build-test-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// One file per platform, each with its own content. Not loadable libraries: the packaging
    /// does not look inside the binaries.
    fn dummy_binaries(dir: &Path) -> Vec<(Platform, PathBuf)> {
        PLATFORMS
            .iter()
            .enumerate()
            .map(|(k, platform)| {
                let path = dir.join(platform.cdylib_file_name);
                let seed = 2_654_435_761u32.wrapping_add(k as u32);
                let content: Vec<u8> = (0..200_000u32).map(|i| (i.wrapping_mul(seed) >> 24) as u8).collect();
                std::fs::write(&path, content).unwrap();
                (*platform, path)
            })
            .collect()
    }

    #[test]
    fn packaging_twice_gives_identical_bytes() {
        let dir = scratch_dir();
        let binaries = dummy_binaries(&dir);
        let a = dir.join("a").join("FootContact.fmu");
        let b = dir.join("b").join("FootContact.fmu");
        package_fmu(Fmu::Contact, &binaries, &a).unwrap();
        // A different mtime on the inputs must not matter.
        std::thread::sleep(std::time::Duration::from_millis(1100));
        for (_, path) in &binaries {
            std::fs::write(path, std::fs::read(path).unwrap()).unwrap();
        }
        package_fmu(Fmu::Contact, &binaries, &b).unwrap();
        let (a, b) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
        assert!(!a.is_empty());
        assert_eq!(a, b);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn fmu_contains_the_required_entries_with_fixed_metadata() {
        for fmu in Fmu::ALL {
            required_entries(fmu);
        }
    }

    fn required_entries(fmu: Fmu) {
        let dir = scratch_dir();
        let binaries = dummy_binaries(&dir);
        let out = dir.join(fmu.file_name());
        package_fmu(fmu, &binaries, &out).unwrap();
        let mut archive = zip::ZipArchive::new(std::fs::File::open(&out).unwrap()).unwrap();
        let names: Vec<String> = (0..archive.len()).map(|i| archive.by_index(i).unwrap().name().unwrap().into_owned()).collect();
        let mut sorted = names.clone();
        sorted.sort();
        assert_eq!(names.len(), PLATFORMS.len() + 2 + FOOT_TYPE_FILES.len());
        assert_eq!(names, sorted, "entries in sorted order");
        let mut expected = vec![(FMU_DOCUMENTATION_ENTRY.to_string(), 0o644), (FMU_MODEL_DESCRIPTION_ENTRY.to_string(), 0o644)];
        expected.extend(PLATFORMS.map(|p| (p.fmu_entry(fmu), 0o755)));
        expected.extend(FOOT_TYPE_FILES.map(|(name, _)| (name.to_string(), 0o644)));
        for (name, mode) in expected {
            let name = name.as_str();
            let mut f = archive.by_name(name).unwrap_or_else(|_| panic!("{name} missing"));
            assert_eq!(f.unix_mode().map(|m| m & 0o777), Some(mode), "{name}");
            assert_eq!(f.compression(), CompressionMethod::Deflated);
            let t = f.last_modified().expect("timestamp");
            assert_eq!((t.year(), t.month(), t.day(), t.hour(), t.minute()), (1980, 1, 1, 0, 0));
            let mut content = Vec::new();
            f.read_to_end(&mut content).unwrap();
            let binary = binaries.iter().find(|(platform, _)| platform.fmu_entry(fmu) == name);
            match name {
                _ if binary.is_some() => assert_eq!(content, std::fs::read(&binary.unwrap().1).unwrap(), "{name}"),
                FMU_MODEL_DESCRIPTION_ENTRY => {
                    assert_eq!(content, model_description::xml::model_description_xml(fmu).into_bytes())
                }
                FMU_DOCUMENTATION_ENTRY => assert!(String::from_utf8(content).unwrap().contains(&model_description::guid(fmu))),
                foot_type => assert_eq!(content, FOOT_TYPE_FILES.iter().find(|f| f.0 == foot_type).expect("a foot type file").1.as_bytes()),
            }
        }
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_missing_binary_is_an_error_naming_the_file() {
        let dir = scratch_dir();
        let mut binaries = dummy_binaries(&dir);
        binaries[1].1 = dir.join("nope.dll");
        let err = package_fmu(Fmu::Contact, &binaries, &dir.join("x.fmu")).unwrap_err();
        assert!(err.contains("nope.dll"), "{err}");
        assert!(!dir.join("x.fmu").exists());
        std::fs::remove_dir_all(dir).unwrap();
    }

    /// The real FMI check: FMPy's `validate_fmu` (XSD + model-structure + naming + units) on an
    /// FMU packaged with a dummy binary. Runs when a Python with fmpy is available: the one in
    /// `$FMPY_PYTHON`, else `python3` if it imports fmpy; skipped (with a note) otherwise,
    /// unless `FMU_BUILD_REQUIRE_FMPY=1`.
    #[test]
    fn fmpy_validate_fmu_reports_no_problems() {
        let python = std::env::var("FMPY_PYTHON").unwrap_or_else(|_| "python3".into());
        let has_fmpy = Command::new(&python)
            .args(["-c", "import fmpy.validation"])
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false);
        if !has_fmpy {
            assert!(
                std::env::var("FMU_BUILD_REQUIRE_FMPY").as_deref() != Ok("1"),
                "FMU_BUILD_REQUIRE_FMPY=1 but {python} cannot import fmpy"
            );
            eprintln!("note: {python} has no fmpy; FMPy validation skipped (set FMPY_PYTHON)");
            return;
        }
        let dir = scratch_dir();
        let binaries = dummy_binaries(&dir);
        let script = "import sys\nfrom fmpy.validation import validate_fmu\n\
                      p = validate_fmu(sys.argv[1])\nprint('\\n'.join(p))\nsys.exit(1 if p else 0)\n";
        for fmu in Fmu::ALL {
            let out = dir.join(fmu.file_name());
            package_fmu(fmu, &binaries, &out).unwrap();
            let o = Command::new(&python).args(["-c", script]).arg(&out).output().unwrap();
            assert!(
                o.status.success(),
                "validate_fmu problems in {}:\n{}{}",
                fmu.file_name(),
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::fs::remove_dir_all(dir).unwrap();
    }
}
