//! `fmu_build`: compiles the FootContact cdylib and writes `target/fmu/FootContact.fmu` and
//! `target/fmu/FootDynamics.fmu` (or under `$CARGO_TARGET_DIR/fmu/`); prints their paths.
//!
//! `fmu_build reference [PATH]` writes the Markdown variable reference instead (default
//! `docs/reference.md` of the workspace; the same renderer as the FMU's
//! `documentation/index.html`); prints its path.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use fmu_build::reference;

fn main() -> ExitCode {
    let workspace_root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let workspace_root = workspace_root.canonicalize().unwrap_or(workspace_root);
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.iter().map(String::as_str).collect::<Vec<_>>().as_slice() {
        [] => fmu_build::build_fmu(&workspace_root),
        ["reference"] => write_reference(&workspace_root.join(reference::REFERENCE_PATH)).map(|p| vec![p]),
        ["reference", path] => write_reference(Path::new(path)).map(|p| vec![p]),
        _ => Err(format!(
            "unknown arguments {args:?}; usage: fmu_build (builds the FMU) | fmu_build reference [PATH] \
             (writes the variable reference, default {})",
            reference::REFERENCE_PATH
        )),
    };
    match result {
        Ok(paths) => {
            for path in paths {
                println!("{}", path.display());
            }
            ExitCode::SUCCESS
        }
        Err(message) => {
            eprintln!("fmu_build: {message}");
            ExitCode::from(1)
        }
    }
}

fn write_reference(path: &Path) -> Result<PathBuf, String> {
    std::fs::write(path, reference::markdown()).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(path.to_path_buf())
}
