//! The Windows binary against the Linux one, through the same host: the bundled trial gives the
//! same outputs (to 1e-12 relative: the same code from another compiler and C runtime), and an
//! FMU state serialized by either binary is restored by the other and continues the same.
//!
//! On Linux, the test runs the Linux binary and then this file built for Windows
//! (`$FOOTCONTACT_WINDOWS_PARITY_TEST`, built by `tests/run_all.sh`) under Wine, which runs the
//! DLL (its `#[ignore]`d half below) and writes what it got into a directory the Linux half
//! gave it; the Linux half compares and restores the Windows state. Without that variable the
//! Linux half is skipped with a note, unless `FOOTCONTACT_REQUIRE_WINE=1` (set by
//! `tests/run_all.sh`), when it fails.

mod common;

use std::path::Path;

use common::*;
use fmi2_host::Instance;

/// The outputs compared (the step means too: they are the integrals over each step).
const OUTPUTS: [&str; 16] = [
    "grf.force.x", "grf.force.y", "grf.force.z", "grf.moment.x", "grf.moment.y", "grf.moment.z", "grf.cop.x",
    "grf.cop.z", "grf.free_moment", "grf.mean_force.y", "grf.mean_moment.y", "hindfoot.force.y", "toes.force.y",
    "toes.mean_force.y", "sphere[1].normal_force", "sphere[1].friction.x",
];
/// The sample whose FMU state is serialized: in the first stance, sliding anchors loaded.
const SAVE_AT: usize = 700;
#[cfg(unix)]
const RELATIVE_TOLERANCE: f64 = 1e-12;

fn started(lib: &std::sync::Arc<fmi2_host::FmuLibrary>, name: &str) -> Instance {
    let inst = instantiate(lib, name);
    // Elastic-anchor friction: the anchors are state the FMU state must carry.
    assert_eq!(inst.set_integer(&[vr("contact.friction_law")], &[4]), OK);
    assert_eq!(inst.set_real(&[vr("floor.height")], &[-0.0076]), OK);
    assert_eq!(inst.setup_experiment(None, trial()[0].0, None), OK);
    assert_eq!(inst.enter_initialization_mode(), OK);
    assert_eq!(inst.exit_initialization_mode(), OK, "{}", inst.log_text());
    inst
}

/// Steps samples `from..` to the end of the trial: the outputs and the contact count at each
/// point, as f64 (the count exactly), and the serialized state when the step at `save`
/// is reached.
fn run(inst: &Instance, from: usize, save: Option<usize>) -> (Vec<f64>, Vec<u8>) {
    let (inputs, outputs) = (vrs(&input_names().iter().map(String::as_str).collect::<Vec<_>>()), vrs(&OUTPUTS));
    let (mut values, mut state) = (Vec::new(), Vec::new());
    for k in from..trial().len() {
        let (t, x) = &trial()[k];
        if Some(k) == save {
            let (status, s) = inst.get_fmu_state();
            assert_eq!(status, OK, "{}", inst.log_text());
            let (status, bytes) = inst.serialize_fmu_state(s);
            assert_eq!(status, OK, "{}", inst.log_text());
            state = bytes;
        }
        assert_eq!(inst.set_real(&inputs, x), OK);
        let (status, y) = inst.get_real(&outputs);
        assert_eq!(status, OK, "at sample {k}: {}", inst.log_text());
        values.extend(y);
        values.push(f64::from(inst.get_integer(&[vr("contacts")]).1[0]));
        if let Some((next, _)) = trial().get(k + 1) {
            assert_eq!(inst.do_step(*t, next - t, true), OK, "at sample {k}: {}", inst.log_text());
        }
    }
    (values, state)
}

/// A fresh instance with `bytes` restored, stepped from [`SAVE_AT`] to the end.
fn restored(lib: &std::sync::Arc<fmi2_host::FmuLibrary>, bytes: &[u8]) -> Vec<f64> {
    let inst = started(lib, "restored");
    let (status, state) = inst.deserialize_fmu_state(bytes);
    assert_eq!(status, OK, "{}", inst.log_text());
    assert_eq!(inst.set_fmu_state(state), OK, "{}", inst.log_text());
    run(&inst, SAVE_AT, None).0
}

#[cfg(windows)]
fn write_values(path: &Path, values: &[f64]) {
    std::fs::write(path, values.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>())
        .unwrap_or_else(|e| panic!("writing {}: {e}", path.display()));
}

#[cfg(unix)]
fn read_values(path: &Path) -> Vec<f64> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    bytes.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect()
}

/// The Windows half: run by the Linux half under Wine, in the directory it names.
#[test]
#[cfg(windows)]
#[ignore = "run under Wine by the Linux half of this test, with FOOTCONTACT_PARITY_DIR"]
fn windows_half() {
    let dir = std::path::PathBuf::from(std::env::var("FOOTCONTACT_PARITY_DIR").expect("FOOTCONTACT_PARITY_DIR"));
    let lib = library();
    let inst = started(&lib, "windows");
    let (values, state) = run(&inst, 0, Some(SAVE_AT));
    write_values(&dir.join("windows-trial.bin"), &values);
    std::fs::write(dir.join("windows-state.bin"), state).unwrap();
    let linux_state = std::fs::read(dir.join("linux-state.bin")).unwrap();
    write_values(&dir.join("windows-from-linux-state.bin"), &restored(&lib, &linux_state));
}

/// The largest relative difference, and how many values are bit-identical; fails naming the
/// first value (sample, output) beyond the tolerance.
#[cfg(unix)]
fn compare(what: &str, first_sample: usize, linux: &[f64], windows: &[f64]) -> (f64, usize) {
    assert_eq!(linux.len(), windows.len(), "{what}: lengths differ");
    let per_sample = OUTPUTS.len() + 1;
    let (mut worst, mut identical) = (0.0f64, 0);
    for (i, (a, b)) in linux.iter().zip(windows).enumerate() {
        identical += usize::from(a.to_bits() == b.to_bits());
        let scale = a.abs().max(b.abs());
        let relative = if scale == 0.0 { 0.0 } else { (a - b).abs() / scale };
        let name = OUTPUTS.get(i % per_sample).copied().unwrap_or("contacts");
        assert!(
            relative <= RELATIVE_TOLERANCE,
            "{what}: {name} at sample {}: Linux {a:e}, Windows {b:e} (relative difference {relative:e})",
            first_sample + i / per_sample
        );
        worst = worst.max(relative);
    }
    (worst, identical)
}

#[test]
#[cfg(unix)]
fn the_windows_binary_matches_the_linux_one_and_their_states_cross_over() {
    let Some(windows_test) = std::env::var_os("FOOTCONTACT_WINDOWS_PARITY_TEST").filter(|v| !v.is_empty()) else {
        assert!(
            std::env::var("FOOTCONTACT_REQUIRE_WINE").as_deref() != Ok("1"),
            "FOOTCONTACT_REQUIRE_WINE=1 but FOOTCONTACT_WINDOWS_PARITY_TEST (this test built for Windows) is not set"
        );
        eprintln!("note: FOOTCONTACT_WINDOWS_PARITY_TEST not set; the Windows comparison is skipped (tests/run_all.sh runs it)");
        return;
    };
    let lib = library();
    let inst = started(&lib, "linux");
    let (linux, linux_state) = run(&inst, 0, Some(SAVE_AT));
    let continuation = &linux[SAVE_AT * (OUTPUTS.len() + 1)..];
    assert_eq!(restored(&lib, &linux_state), continuation, "the Linux binary restores its own state bit-identically");

    let dir = std::env::temp_dir().join(format!("footcontact-parity-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("linux-state.bin"), &linux_state).unwrap();
    let wine = std::env::var_os("FOOTCONTACT_WINE").unwrap_or_else(|| "wine".into());
    let out = std::process::Command::new(&wine)
        .arg(&windows_test)
        .args(["--ignored", "--exact", "windows_half", "--nocapture"])
        .env("FOOTCONTACT_PARITY_DIR", &dir)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {} {}: {e}", Path::new(&wine).display(), Path::new(&windows_test).display()));
    assert!(
        out.status.success(),
        "the Windows half failed under Wine ({}):\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );

    let (worst, identical) = compare("the trial", 0, &linux, &read_values(&dir.join("windows-trial.bin")));
    eprintln!("the trial, {} values: largest relative difference {worst:e}, {identical} bit-identical", linux.len());
    let windows_state = std::fs::read(dir.join("windows-state.bin")).unwrap();
    assert_eq!(windows_state.len(), linux_state.len(), "the two binaries' FMU states have one format");
    eprintln!("FMU state at sample {SAVE_AT}: {} bytes, identical on both: {}", linux_state.len(), windows_state == linux_state);
    let (worst, _) = compare("the Linux state on Windows", SAVE_AT, continuation, &read_values(&dir.join("windows-from-linux-state.bin")));
    eprintln!("the Linux state continued on Windows: largest relative difference {worst:e}");
    let (worst, _) = compare("the Windows state on Linux", SAVE_AT, continuation, &restored(&lib, &windows_state));
    eprintln!("the Windows state continued on Linux: largest relative difference {worst:e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Each FMU carries both binaries (the same ones, under its model identifier); the DLL exports
/// exactly the 34 FMI 2.0 functions and needs only Windows' own DLLs and msvcrt.dll (read from
/// its PE tables here, on Linux; the same checks run on Windows in tests/c_abi.rs).
#[test]
#[cfg(unix)]
fn the_fmu_carries_a_windows_dll_that_exports_the_34_functions_and_needs_only_system_dlls() {
    let windows = fmu_build::PLATFORMS.iter().find(|p| p.rust_target == Some(fmu_build::WINDOWS_TARGET)).unwrap();
    let dll = unpacked_fmu().join(windows.fmu_entry(Fmu::Contact));
    let dynamics_dll = unpacked(Fmu::Dynamics).join(windows.fmu_entry(Fmu::Dynamics));
    assert_eq!(std::fs::read(&dll).unwrap(), std::fs::read(&dynamics_dll).unwrap(), "one DLL serves both FMUs");
    let linux = |fmu: Fmu| std::fs::read(so_path_of(fmu)).unwrap();
    assert!(linux(Fmu::Contact) == linux(Fmu::Dynamics), "one .so serves both FMUs");
    let mut exported = fmi2_host::exported_symbols(&dll).unwrap();
    let mut expected: Vec<String> = fmi2_host::FMI2_CS_FUNCTIONS.iter().map(|s| s.to_string()).collect();
    exported.sort();
    expected.sort();
    assert_eq!(exported, expected, "{}", dll.display());
    let needed = fmi2_host::imported_libraries(&dll).unwrap();
    assert!(needed.iter().any(|l| l.eq_ignore_ascii_case("kernel32.dll")), "{needed:?}");
    for lib in needed {
        assert!(WINDOWS_SYSTEM_DLLS.contains(&lib.to_ascii_lowercase().as_str()), "unexpected DLL dependency {lib}");
    }
    // x86-64 code, and no link time stamp (build.rs: --no-insert-timestamp), the one thing that
    // would make two links of the same code differ.
    let data = std::fs::read(&dll).unwrap();
    let pe = object::read::pe::PeFile64::parse(&*data).unwrap();
    let header = &pe.nt_headers().file_header;
    assert_eq!(header.machine.get(object::LittleEndian), object::pe::IMAGE_FILE_MACHINE_AMD64);
    assert_eq!(header.time_date_stamp.get(object::LittleEndian), 0, "the DLL carries a link time stamp");
}
