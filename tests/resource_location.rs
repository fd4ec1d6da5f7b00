//! `fmuResourceLocation` in the forms hosts pass, through the C ABI: the FMU reports the
//! directory it decoded (category logEvents, with loggingOn), warns about a location it cannot
//! use, and takes NULL and "" (it needs resources only for a relative `parameters.file`). The
//! Linux forms run on the Linux binary, the Windows forms on the Windows one (under Wine).

mod common;

use common::*;
use fmi2_host::Instance;

fn events(inst: &Instance) -> Vec<String> {
    inst.logs().into_iter().filter(|r| r.category == "logEvents").map(|r| r.message).collect()
}

#[test]
#[cfg(unix)]
fn the_file_uri_forms_decode_to_the_same_directory() {
    let lib = library();
    let dir = std::env::temp_dir().join("footcontact resources").join("FMU 1");
    let plain = dir.display().to_string();
    let encoded = plain.replace(' ', "%20");
    for uri in [
        format!("file:{encoded}"),
        format!("file://{encoded}"),
        format!("file://localhost{encoded}"),
        format!("file://LOCALHOST{encoded}/"),
        format!("file:{plain}"),
    ] {
        let inst = Instance::instantiate(&lib, "uri", &guid(), Some(&uri), false, true).unwrap();
        let expected = if uri.ends_with('/') { format!("fmi2Instantiate: resources in {plain}/") } else { format!("fmi2Instantiate: resources in {plain}") };
        assert_eq!(events(&inst), vec![expected], "{uri}");
        assert!(inst.logs().iter().all(|r| r.status == OK), "{uri}: {}", inst.log_text());
        assert_eq!(inst.setup_experiment(None, 0.0, None), OK);
    }
}

#[test]
fn null_and_empty_are_taken_silently() {
    let lib = library();
    for uri in [None, Some("")] {
        let inst = Instance::instantiate(&lib, "no uri", &guid(), uri, false, true).unwrap();
        assert!(events(&inst).is_empty(), "{uri:?}: {}", inst.log_text());
        assert!(inst.logs().iter().all(|r| r.status == OK), "{uri:?}: {}", inst.log_text());
        assert_eq!(inst.setup_experiment(None, 0.0, None), OK);
    }
}

/// What a host should not pass still gives an instance (the FMU needs no resources), with a
/// warning that names the location.
#[test]
#[cfg(unix)]
fn unusable_locations_are_warned_about() {
    let lib = library();
    for (uri, why) in [
        ("http://example.org/fmu/resources", "is not a file: URI"),
        ("file://server/share/resources", "names the remote host \"server\""),
        ("file:relative/resources", "is not an absolute path"),
        ("file:///tmp/bad%2", "malformed percent escape"),
        ("file:///tmp/%FF%FE", "not UTF-8"),
        ("/tmp/plain/path", "is not a file: URI"),
    ] {
        let inst = Instance::instantiate(&lib, "bad uri", &guid(), Some(uri), false, false)
            .unwrap_or_else(|e| panic!("{uri}: {e}"));
        let logs = inst.logs();
        assert_eq!(logs.len(), 1, "{uri}: {logs:?}");
        assert_eq!(logs[0].status, fmi2_host::Fmi2Status::WARNING, "{uri}");
        assert!(logs[0].message.contains(uri) && logs[0].message.contains(why), "{uri}: {}", logs[0].message);
        assert_eq!(inst.setup_experiment(None, 0.0, None), OK);
    }
}

/// `resources/` of the FMU copied to a directory whose name needs percent escapes (a space, `#`,
/// a non-ASCII letter), as the native path without the `\\?\` prefix (`C:\...\resources`).
#[cfg(windows)]
fn resources_copy() -> String {
    let dir = std::env::temp_dir().join(format!("footcontact resources #{} é", std::process::id())).join("FMU 1");
    let resources = dir.join("resources");
    std::fs::create_dir_all(resources.join("foot-types")).unwrap();
    for entry in std::fs::read_dir(unpacked_fmu().join("resources").join("foot-types")).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), resources.join("foot-types").join(entry.file_name())).unwrap();
    }
    let native = std::fs::canonicalize(&resources).unwrap().display().to_string();
    native.strip_prefix(r"\\?\").unwrap_or(&native).to_string()
}

/// Instantiates with `uri`, loggingOn; the directory the FMU logged.
#[cfg(windows)]
fn decoded(lib: &std::sync::Arc<fmi2_host::FmuLibrary>, uri: &str) -> (Instance, String) {
    let inst = Instance::instantiate(lib, "uri", &guid(), Some(uri), false, true).unwrap_or_else(|e| panic!("{uri}: {e}"));
    assert!(inst.logs().iter().all(|r| r.status == OK), "{uri}: {}", inst.log_text());
    let events = events(&inst);
    assert_eq!(events.len(), 1, "{uri}: {events:?}");
    let dir = events[0].strip_prefix("fmi2Instantiate: resources in ").unwrap_or_else(|| panic!("{uri}: {events:?}")).to_string();
    (inst, dir)
}

/// The forms Windows hosts pass, to a real directory: the FMU logs it as Windows writes it and
/// reads `parameters.file = "foot-types/flat.json"` from it (nine spheres instead of the
/// default set).
#[test]
#[cfg(windows)]
fn the_windows_forms_decode_to_the_resources_directory() {
    let lib = library();
    let native = resources_copy();
    let slashed = native.replace('\\', "/");
    let escaped = fmi2_host::file_uri(std::path::Path::new(&native));
    assert!(escaped.starts_with("file:///C:/") && escaped.contains("%20%23") && escaped.contains("%C3%A9"), "{escaped}");
    let escaped_path = escaped.strip_prefix("file:///").unwrap();
    for uri in [
        escaped.clone(),                                 // Python's Path.as_uri() (FMPy)
        format!("file:/{escaped_path}"),                 // java.io.File.toURI()
        format!("file://localhost/{escaped_path}"),
        format!("file://{escaped_path}"),                // the drive taken for a host
        format!("file:///{}", escaped_path.replacen("C:", "c:", 1)), // a lower-case drive letter
        format!("file:///{slashed}"),                    // not escaped at all
        format!("file:///{native}"),                     // backslashes, as pasted from a native path
        format!("file:{native}"),
        format!("file:/{}", escaped_path.replace('/', "\\")),
    ] {
        let (inst, dir) = decoded(&lib, &uri);
        // Windows paths are case-insensitive: the drive letter comes as the host wrote it.
        assert!(dir.eq_ignore_ascii_case(&native), "{uri}: decoded to {dir}, expected {native}");
        assert_eq!(inst.set_string(&[vr("parameters.file")], &["foot-types/flat.json"]), OK, "{uri}");
        assert_eq!(inst.setup_experiment(None, 0.0, None), OK);
        assert_eq!(inst.enter_initialization_mode(), OK);
        assert_eq!(inst.exit_initialization_mode(), OK, "{uri}: {}", inst.log_text());
        assert_eq!(inst.get_integer(&[vr("spheres.count")]), (OK, vec![9]), "{uri}: the flat foot's spheres");
    }
    // A file that is not there is refused, naming the full Windows path.
    let (inst, _) = decoded(&lib, &escaped);
    inst.clear_logs();
    assert_eq!(inst.set_string(&[vr("parameters.file")], &["foot-types/none.json"]), ERROR);
    assert!(inst.log_text().contains(&format!(r"{native}\foot-types/none.json")), "{}", inst.log_text());
}

/// A UNC share (`file://server/share/...`, also written with backslashes or after an empty
/// host) decodes to `\\server\share\...`.
#[test]
#[cfg(windows)]
fn unc_locations_decode_to_the_share() {
    let lib = library();
    for uri in ["file://server/share/FMU%201/resources", r"file:\\server\share\FMU 1\resources", "file:////server/share/FMU%201/resources"] {
        assert_eq!(decoded(&lib, uri).1, r"\\server\share\FMU 1\resources", "{uri}");
    }
}

/// What Windows cannot open is warned about, naming the location; the instance still works.
#[test]
#[cfg(windows)]
fn unusable_windows_locations_are_warned_about() {
    let lib = library();
    for (uri, why) in [
        ("http://example.org/fmu/resources", "is not a file: URI"),
        ("file:///tmp/resources", "no drive letter or UNC share"),
        ("file:relative/resources", "is not an absolute path"),
        ("file://server", "no share"),
        ("file:///C:/bad%2", "malformed percent escape"),
        ("file:///C:/%FF%FE", "not UTF-8"),
        (r"C:\plain\path", "is not a file: URI"),
    ] {
        let inst = Instance::instantiate(&lib, "bad uri", &guid(), Some(uri), false, false)
            .unwrap_or_else(|e| panic!("{uri}: {e}"));
        let logs = inst.logs();
        assert_eq!(logs.len(), 1, "{uri}: {logs:?}");
        assert_eq!(logs[0].status, fmi2_host::Fmi2Status::WARNING, "{uri}");
        assert!(logs[0].message.contains(uri) && logs[0].message.contains(why), "{uri}: {}", logs[0].message);
        assert_eq!(inst.setup_experiment(None, 0.0, None), OK);
    }
}
