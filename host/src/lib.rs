//! A minimal, honest FMI 2.0 Co-Simulation host (in the spirit of FMPy's `FMU2Slave`), for the
//! C-ABI integration tests and the CLI; it knows nothing of FootContact. It builds for Linux and for Windows: the same host, cross
//! compiled, runs the tests on `binaries/win64/FootContact.dll` under Wine.
//!
//! - [`unpack_fmu`] extracts an `.fmu` archive, [`resource_uri`] gives the `fmuResourceLocation`.
//! - [`FmuLibrary`] loads the binary of the platform it runs on ([`library_path`]:
//!   `binaries/linux64/<id>.so` with `dlopen`, `binaries/win64/<id>.dll` with `LoadLibrary`, both
//!   through `libloading`) and resolves **all 34** FMI 2.0 common and Co-Simulation functions into
//!   typed function pointers with the exact `fmi2Functions.h` signatures (a missing symbol is an
//!   error naming it). Tests may call them raw.
//! - [`Instance`] is one `fmi2Component` with safe wrappers that return the raw `fmi2Status`
//!   ([`Fmi2Status`]), and the log records the FMU sent to its logger.
//! - [`exported_symbols`] and [`imported_libraries`] read a binary's export and import tables
//!   (ELF or PE, with the `object` crate), on either platform.
//!
//! Nothing here hides an FMU error: every wrapper returns the status as the FMU gave it.

use std::collections::HashSet;
use std::ffi::{c_char, c_void, CStr, CString};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

// The FMI 2.0 C types (fmi2TypesPlatform.h, fmi2FunctionTypes.h), the same the FMU is written with.
pub use fmi2_types::*;

// ------------------------------------------------------------------------------------------
// Unpacking
// ------------------------------------------------------------------------------------------

/// Extracts `fmu` (a zip archive) into `dest` and returns the extracted directory (absolute).
///
/// If `dest` already exists it must be empty or a previous extraction (it holds a
/// `modelDescription.xml`); it is then removed first, so that a shared library still mapped by
/// this process is unlinked, never overwritten in place.
pub fn unpack_fmu(fmu: &Path, dest: &Path) -> Result<PathBuf, String> {
    let file = std::fs::File::open(fmu).map_err(|e| format!("cannot open {}: {e}", fmu.display()))?;
    let mut archive =
        zip::ZipArchive::new(file).map_err(|e| format!("{} is not a zip archive: {e}", fmu.display()))?;
    if dest.exists() {
        let empty = std::fs::read_dir(dest)
            .map_err(|e| format!("cannot read {}: {e}", dest.display()))?
            .next()
            .is_none();
        if !empty {
            if !dest.join("modelDescription.xml").is_file() {
                return Err(format!(
                    "{} exists, is not empty and is not an extracted FMU; refusing to overwrite it",
                    dest.display()
                ));
            }
            std::fs::remove_dir_all(dest).map_err(|e| format!("cannot remove {}: {e}", dest.display()))?;
        }
    }
    std::fs::create_dir_all(dest).map_err(|e| format!("cannot create {}: {e}", dest.display()))?;
    archive
        .extract(dest)
        .map_err(|e| format!("cannot extract {} into {}: {e}", fmu.display(), dest.display()))?;
    std::fs::canonicalize(dest).map_err(|e| format!("cannot resolve {}: {e}", dest.display()))
}

/// `file:///…/resources` for an extracted FMU directory (absolute, percent-encoded as an RFC 8089
/// file URI, like Python's `Path.as_uri()`; see [`file_uri`]).
pub fn resource_uri(dir: &Path) -> String {
    let abs = if dir.is_absolute() {
        dir.to_path_buf()
    } else {
        std::env::current_dir().map(|c| c.join(dir)).unwrap_or_else(|_| dir.to_path_buf())
    };
    let abs = std::fs::canonicalize(&abs).unwrap_or(abs);
    file_uri(&abs.join("resources"))
}

/// The `file:` URI of an absolute path: `file:///a/b` on Unix; on Windows `file:///C:/a/b` for a
/// drive and `file://server/share/a` for a UNC share (the `\\?\` prefix of canonical paths
/// removed), as Python's `Path.as_uri()` writes them.
pub fn file_uri(path: &Path) -> String {
    #[cfg(unix)]
    let (prefix, bytes) = {
        use std::os::unix::ffi::OsStrExt;
        ("file://", path.as_os_str().as_bytes().to_vec())
    };
    #[cfg(windows)]
    let (prefix, bytes) = {
        let text = path.to_string_lossy();
        let text = match (text.strip_prefix(r"\\?\UNC\"), text.strip_prefix(r"\\?\")) {
            (Some(unc), _) => format!(r"\\{unc}"),
            (None, Some(local)) => local.to_string(),
            (None, None) => text.into_owned(),
        };
        let text = text.replace('\\', "/");
        match text.strip_prefix("//") {
            Some(unc) => ("file://", unc.as_bytes().to_vec()),
            None => ("file:///", text.into_bytes()),
        }
    };
    let mut uri = String::from(prefix);
    for b in bytes {
        let keep = b.is_ascii_alphanumeric() || b"/-._~!$&'()*+,;=:@".contains(&b);
        if keep {
            uri.push(b as char);
        } else {
            uri.push_str(&format!("%{b:02X}"));
        }
    }
    uri
}

/// The FMI platform directory of the binary this host loads (`linux64` or `win64`).
pub const PLATFORM: &str = if cfg!(windows) { "win64" } else { "linux64" };
/// The file extension of that binary.
pub const LIBRARY_EXTENSION: &str = if cfg!(windows) { "dll" } else { "so" };

/// `<dir>/binaries/linux64/<model_identifier>.so` on Linux, `<dir>/binaries/win64/<model_identifier>.dll`
/// on Windows.
pub fn library_path(dir: &Path, model_identifier: &str) -> PathBuf {
    dir.join("binaries").join(PLATFORM).join(format!("{model_identifier}.{LIBRARY_EXTENSION}"))
}

// ------------------------------------------------------------------------------------------
// The library
// ------------------------------------------------------------------------------------------

/// A loaded FMU shared library with all 34 FMI 2.0 CS functions resolved.
///
/// The fields are the raw function pointers (call them inside `unsafe`); [`Instance`] wraps
/// them safely. `Drop` (or [`FmuLibrary::close`]) unloads the library (`dlclose`,
/// `FreeLibrary`): share it as `Arc<FmuLibrary>` so that it outlives its instances.
#[allow(non_snake_case)]
pub struct FmuLibrary {
    /// Unloaded when dropped, after which the function pointers below dangle: they are only
    /// reachable through `&self`.
    library: libloading::Library,
    path: PathBuf,
    pub fmi2GetTypesPlatform: Fmi2GetTypesPlatformFn,
    pub fmi2GetVersion: Fmi2GetVersionFn,
    pub fmi2SetDebugLogging: Fmi2SetDebugLoggingFn,
    pub fmi2Instantiate: Fmi2InstantiateFn,
    pub fmi2FreeInstance: Fmi2FreeInstanceFn,
    pub fmi2SetupExperiment: Fmi2SetupExperimentFn,
    pub fmi2EnterInitializationMode: Fmi2ComponentFn,
    pub fmi2ExitInitializationMode: Fmi2ComponentFn,
    pub fmi2Terminate: Fmi2ComponentFn,
    pub fmi2Reset: Fmi2ComponentFn,
    pub fmi2GetReal: Fmi2GetRealFn,
    pub fmi2GetInteger: Fmi2GetIntegerFn,
    pub fmi2GetBoolean: Fmi2GetBooleanFn,
    pub fmi2GetString: Fmi2GetStringFn,
    pub fmi2SetReal: Fmi2SetRealFn,
    pub fmi2SetInteger: Fmi2SetIntegerFn,
    pub fmi2SetBoolean: Fmi2SetBooleanFn,
    pub fmi2SetString: Fmi2SetStringFn,
    pub fmi2GetFMUstate: Fmi2GetFmuStateFn,
    pub fmi2SetFMUstate: Fmi2SetFmuStateFn,
    pub fmi2FreeFMUstate: Fmi2FreeFmuStateFn,
    pub fmi2SerializedFMUstateSize: Fmi2SerializedFmuStateSizeFn,
    pub fmi2SerializeFMUstate: Fmi2SerializeFmuStateFn,
    pub fmi2DeSerializeFMUstate: Fmi2DeSerializeFmuStateFn,
    pub fmi2GetDirectionalDerivative: Fmi2GetDirectionalDerivativeFn,
    pub fmi2SetRealInputDerivatives: Fmi2SetRealInputDerivativesFn,
    pub fmi2GetRealOutputDerivatives: Fmi2GetRealOutputDerivativesFn,
    pub fmi2DoStep: Fmi2DoStepFn,
    pub fmi2CancelStep: Fmi2ComponentFn,
    pub fmi2GetStatus: Fmi2GetStatusFn,
    pub fmi2GetRealStatus: Fmi2GetRealStatusFn,
    pub fmi2GetIntegerStatus: Fmi2GetIntegerStatusFn,
    pub fmi2GetBooleanStatus: Fmi2GetBooleanStatusFn,
    pub fmi2GetStringStatus: Fmi2GetStringStatusFn,
}

// SAFETY: the library handle is only used to resolve symbols (in `load`) and to unload it (in
// Drop, with exclusive ownership); the function pointers are plain code addresses. Whether the
// FMU's functions may be called concurrently is the FMU's contract (FMI: distinct instances may
// be driven from distinct threads), not a property of this struct.
unsafe impl Send for FmuLibrary {}
unsafe impl Sync for FmuLibrary {}

/// Loads the shared library: `dlopen(path, RTLD_NOW | RTLD_LOCAL)` on Unix (every symbol bound
/// at load, nothing leaked into the global namespace), `LoadLibraryExW(path, 0)` on Windows.
///
/// # Safety
/// Runs the library's initialisers.
unsafe fn open(path: &Path) -> Result<libloading::Library, libloading::Error> {
    #[cfg(unix)]
    {
        use libloading::os::unix::{Library, RTLD_LOCAL, RTLD_NOW};
        Library::open(Some(path), RTLD_NOW | RTLD_LOCAL).map(Into::into)
    }
    #[cfg(windows)]
    {
        libloading::Library::new(path)
    }
}

impl FmuLibrary {
    /// Loads the library at `path` and resolves all 34 functions.
    #[allow(non_snake_case)] // the locals are named after the FMI functions
    pub fn load(path: &Path) -> Result<FmuLibrary, String> {
        const LOADER: &str = if cfg!(windows) { "LoadLibrary" } else { "dlopen" };
        // SAFETY: loading runs the FMU's initialisers, which is what loading an FMU means.
        let library = unsafe { open(path) }.map_err(|e| format!("{LOADER}({}) failed: {e}", path.display()))?;

        macro_rules! resolve {
            ($($field:ident: $ty:ty),* $(,)?) => {{
                // An error names the first missing symbol; `library` is then dropped (unloaded).
                let result: Result<FmuLibrary, String> = (|| {
                    $(
                        // SAFETY: the symbol is the FMI function of that name, whose C signature
                        // is the declared type (fmi2FunctionTypes.h); the pointer is kept only
                        // in the struct that owns the library.
                        let $field: $ty = unsafe {
                            *library.get::<$ty>(stringify!($field)).map_err(|e| {
                                format!("{}: missing symbol {} ({e})", path.display(), stringify!($field))
                            })?
                        };
                    )*
                    Ok(FmuLibrary { library, path: path.to_path_buf(), $($field,)* })
                })();
                result
            }};
        }

        resolve!(
            fmi2GetTypesPlatform: Fmi2GetTypesPlatformFn,
            fmi2GetVersion: Fmi2GetVersionFn,
            fmi2SetDebugLogging: Fmi2SetDebugLoggingFn,
            fmi2Instantiate: Fmi2InstantiateFn,
            fmi2FreeInstance: Fmi2FreeInstanceFn,
            fmi2SetupExperiment: Fmi2SetupExperimentFn,
            fmi2EnterInitializationMode: Fmi2ComponentFn,
            fmi2ExitInitializationMode: Fmi2ComponentFn,
            fmi2Terminate: Fmi2ComponentFn,
            fmi2Reset: Fmi2ComponentFn,
            fmi2GetReal: Fmi2GetRealFn,
            fmi2GetInteger: Fmi2GetIntegerFn,
            fmi2GetBoolean: Fmi2GetBooleanFn,
            fmi2GetString: Fmi2GetStringFn,
            fmi2SetReal: Fmi2SetRealFn,
            fmi2SetInteger: Fmi2SetIntegerFn,
            fmi2SetBoolean: Fmi2SetBooleanFn,
            fmi2SetString: Fmi2SetStringFn,
            fmi2GetFMUstate: Fmi2GetFmuStateFn,
            fmi2SetFMUstate: Fmi2SetFmuStateFn,
            fmi2FreeFMUstate: Fmi2FreeFmuStateFn,
            fmi2SerializedFMUstateSize: Fmi2SerializedFmuStateSizeFn,
            fmi2SerializeFMUstate: Fmi2SerializeFmuStateFn,
            fmi2DeSerializeFMUstate: Fmi2DeSerializeFmuStateFn,
            fmi2GetDirectionalDerivative: Fmi2GetDirectionalDerivativeFn,
            fmi2SetRealInputDerivatives: Fmi2SetRealInputDerivativesFn,
            fmi2GetRealOutputDerivatives: Fmi2GetRealOutputDerivativesFn,
            fmi2DoStep: Fmi2DoStepFn,
            fmi2CancelStep: Fmi2ComponentFn,
            fmi2GetStatus: Fmi2GetStatusFn,
            fmi2GetRealStatus: Fmi2GetRealStatusFn,
            fmi2GetIntegerStatus: Fmi2GetIntegerStatusFn,
            fmi2GetBooleanStatus: Fmi2GetBooleanStatusFn,
            fmi2GetStringStatus: Fmi2GetStringStatusFn,
        )
    }

    /// Loads [`library_path`] of an extracted FMU.
    pub fn load_unpacked(dir: &Path, model_identifier: &str) -> Result<FmuLibrary, String> {
        FmuLibrary::load(&library_path(dir, model_identifier))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// `fmi2GetVersion()` as a string.
    pub fn version(&self) -> String {
        // SAFETY: FMI function with no arguments returning a static C string (or, if broken, null).
        unsafe { c_str_to_string((self.fmi2GetVersion)()) }
    }

    /// `fmi2GetTypesPlatform()` as a string.
    pub fn types_platform(&self) -> String {
        // SAFETY: as for `version`.
        unsafe { c_str_to_string((self.fmi2GetTypesPlatform)()) }
    }

    /// Unloads the library now (`dlclose`, `FreeLibrary`), reporting the loader's error. On
    /// Linux the code stays mapped (`-z nodelete`); on Windows it is unmapped.
    pub fn close(self) -> Result<(), String> {
        let path = self.path;
        self.library.close().map_err(|e| format!("unloading {} failed: {e}", path.display()))
    }
}

/// Whether the library at `path` is mapped into this process now (`dlopen` with
/// `RTLD_NOLOAD`, `GetModuleHandleExW`; neither loads it).
pub fn library_is_loaded(path: &Path) -> bool {
    #[cfg(unix)]
    // SAFETY: RTLD_NOLOAD never loads, so no initialiser runs; the handle only drops a reference.
    let probe = unsafe { libloading::os::unix::Library::open(Some(path), libc::RTLD_NOW | libc::RTLD_NOLOAD) };
    #[cfg(windows)]
    let probe = libloading::os::windows::Library::open_already_loaded(path);
    probe.is_ok()
}

impl std::fmt::Debug for FmuLibrary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FmuLibrary").field("path", &self.path).finish_non_exhaustive()
    }
}

/// Copies a C string; null gives "".
///
/// # Safety
/// `p` is null or points to a NUL-terminated string.
unsafe fn c_str_to_string(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        CStr::from_ptr(p).to_string_lossy().into_owned()
    }
}

// ------------------------------------------------------------------------------------------
// Logging
// ------------------------------------------------------------------------------------------

/// One call of the logger.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogRecord {
    pub instance_name: String,
    pub status: Fmi2Status,
    pub category: String,
    pub message: String,
    /// The `componentEnvironment` the FMU passed (compare with [`Instance::environment`]).
    pub environment: usize,
}

pub type LogSink = Arc<Mutex<Vec<LogRecord>>>;

/// Addresses of the live log sinks. The logger only dereferences a `componentEnvironment`
/// found here, so an FMU that passes a wrong environment cannot make the host crash; its
/// records go to [`stray_logs`] instead.
fn live_sinks() -> &'static Mutex<HashSet<usize>> {
    static LIVE: OnceLock<Mutex<HashSet<usize>>> = OnceLock::new();
    LIVE.get_or_init(|| Mutex::new(HashSet::new()))
}

fn stray_sink() -> &'static Mutex<Vec<LogRecord>> {
    static STRAY: OnceLock<Mutex<Vec<LogRecord>>> = OnceLock::new();
    STRAY.get_or_init(|| Mutex::new(Vec::new()))
}

/// Log records whose `componentEnvironment` was not the one of a live [`Instance`].
pub fn stray_logs() -> Vec<LogRecord> {
    stray_sink().lock().unwrap_or_else(|e| e.into_inner()).clone()
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The logger handed to every instance, as [`host_logger_callback`] gives it to the FMU.
///
/// FMI's `fmi2CallbackLogger` is C-variadic, and stable Rust cannot *define* a variadic
/// function. On x86-64 System V the caller of a variadic function passes the first six
/// integer/pointer arguments in rdi, rsi, rdx, rcx, r8, r9 exactly as for a non-variadic call
/// (it additionally sets al = number of vector registers used, which a non-variadic callee
/// ignores). So a non-variadic callee with a sixth pointer parameter receives the first
/// variadic argument (r9). The FootContact FMU always logs with format `"%s"` and the message
/// as that argument; for any other format this host records the format string itself as the
/// message (it does not try to interpret `printf` directives whose arguments it cannot see).
/// The same holds on Windows x64 (win64): there a variadic call passes its arguments exactly as
/// a non-variadic one (rcx, rdx, r8, r9, then the stack; a float would also be copied to the
/// integer register), so the sixth pointer parameter is the first variadic argument too. These
/// are the two platforms the FMU ships for.
///
/// # Safety
/// The string arguments are null or NUL-terminated; `arg0` is a C string when `format` is "%s".
pub unsafe extern "C" fn host_logger(
    env: Fmi2ComponentEnvironment,
    instance_name: Fmi2String,
    status: Fmi2Status,
    category: Fmi2String,
    format: Fmi2String,
    arg0: *const c_char,
) {
    // A panic must not unwind into the FMU.
    let _ = std::panic::catch_unwind(|| {
        // SAFETY: the FMU passes NUL-terminated strings (or null, mapped to "").
        let (instance_name, category, format_s) =
            unsafe { (c_str_to_string(instance_name), c_str_to_string(category), c_str_to_string(format)) };
        let message = if format_s == "%s" {
            // SAFETY: with format "%s" the first variadic argument is a C string (see above).
            unsafe { c_str_to_string(arg0) }
        } else {
            format_s
        };
        let record = LogRecord { instance_name, status, category, message, environment: env as usize };
        let live = lock(live_sinks());
        if live.contains(&(env as usize)) {
            // SAFETY: env is the address of the Mutex inside a LogSink that is registered, and a
            // sink is deregistered (under this lock) before it can be dropped.
            let sink = unsafe { &*(env as *const Mutex<Vec<LogRecord>>) };
            lock(sink).push(record);
        } else {
            drop(live);
            lock(stray_sink()).push(record);
        }
    });
}

/// [`host_logger`] as the `fmi2CallbackLogger` of [`Fmi2CallbackFunctions`].
pub fn host_logger_callback() -> Fmi2CallbackLogger {
    type Fixed = unsafe extern "C" fn(
        Fmi2ComponentEnvironment,
        Fmi2String,
        Fmi2Status,
        Fmi2String,
        Fmi2String,
        *const c_char,
    );
    // SAFETY: a variadic call of this non-variadic function passes the six arguments where it
    // reads them on both platforms the FMU ships for (see `host_logger`).
    unsafe { std::mem::transmute::<Fixed, Fmi2CallbackLogger>(host_logger) }
}

extern "C" fn host_calloc(nobj: usize, size: usize) -> *mut c_void {
    // SAFETY: calloc with any arguments is defined (may return null).
    unsafe { libc::calloc(nobj, size) }
}

extern "C" fn host_free(obj: *mut c_void) {
    // SAFETY: the FMU frees only what it got from host_calloc (or null).
    unsafe { libc::free(obj) }
}

// ------------------------------------------------------------------------------------------
// An instance
// ------------------------------------------------------------------------------------------

/// An opaque FMU state pointer (`fmi2FMUstate`) obtained from [`Instance::get_fmu_state`] or
/// [`Instance::deserialize_fmu_state`]; free it with [`Instance::free_fmu_state`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FmuState(pub Fmi2FmuState);

/// One `fmi2Component` of a loaded library. `Drop` calls `fmi2FreeInstance`.
pub struct Instance {
    lib: Arc<FmuLibrary>,
    component: Fmi2Component,
    /// Kept alive (and at a fixed address) for the life of the component.
    callbacks: Box<Fmi2CallbackFunctions>,
    sink: LogSink,
    name: String,
}

// SAFETY: an FMI 2.0 instance may be used from any thread as long as it is used from one thread
// at a time; `&mut self`/`&self` methods here never share the component across threads at once
// because Instance is not Sync. The log sink is behind a Mutex.
unsafe impl Send for Instance {}

impl Instance {
    /// `fmi2Instantiate(instance_name, fmi2CoSimulation, guid, resource_uri, callbacks, visible,
    /// logging_on)`. A null component is an error carrying whatever the FMU logged.
    pub fn instantiate(
        lib: &Arc<FmuLibrary>,
        instance_name: &str,
        guid: &str,
        resource_uri: Option<&str>,
        visible: bool,
        logging_on: bool,
    ) -> Result<Instance, String> {
        let c_name = CString::new(instance_name).map_err(|_| "instance name contains NUL".to_string())?;
        let c_guid = CString::new(guid).map_err(|_| "GUID contains NUL".to_string())?;
        let c_uri = resource_uri
            .map(CString::new)
            .transpose()
            .map_err(|_| "resource URI contains NUL".to_string())?;
        let sink: LogSink = Arc::new(Mutex::new(Vec::new()));
        let env = Arc::as_ptr(&sink) as *mut c_void;
        lock(live_sinks()).insert(env as usize);
        let callbacks = Box::new(Fmi2CallbackFunctions {
            logger: Some(host_logger_callback()),
            allocate_memory: Some(host_calloc),
            free_memory: Some(host_free),
            step_finished: None,
            component_environment: env,
        });
        // SAFETY: all pointers are valid for the call; the strings may be freed afterwards (the
        // FMU must copy them); `callbacks` lives as long as the instance.
        let component = unsafe {
            (lib.fmi2Instantiate)(
                c_name.as_ptr(),
                FMI2_CO_SIMULATION,
                c_guid.as_ptr(),
                c_uri.as_ref().map_or(std::ptr::null(), |u| u.as_ptr()),
                &*callbacks,
                visible as Fmi2Boolean,
                logging_on as Fmi2Boolean,
            )
        };
        if component.is_null() {
            lock(live_sinks()).remove(&(env as usize));
            let logs = lock(&sink).clone();
            let mut msg = format!("fmi2Instantiate(\"{instance_name}\") returned NULL");
            for r in logs {
                msg.push_str(&format!("\n  [{:?} {}] {}", r.status, r.category, r.message));
            }
            return Err(msg);
        }
        Ok(Instance { lib: Arc::clone(lib), component, callbacks, sink, name: instance_name.to_string() })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The library, for deliberately raw calls in tests.
    pub fn library(&self) -> &Arc<FmuLibrary> {
        &self.lib
    }

    /// The `fmi2Component` pointer, for raw calls.
    pub fn raw_component(&self) -> *mut c_void {
        self.component
    }

    /// The `componentEnvironment` given to the FMU (what every log record should carry).
    pub fn environment(&self) -> usize {
        self.callbacks.component_environment as usize
    }

    /// The callback struct given to `fmi2Instantiate`.
    pub fn callbacks(&self) -> &Fmi2CallbackFunctions {
        &self.callbacks
    }

    /// Everything the FMU logged for this instance so far.
    pub fn logs(&self) -> Vec<LogRecord> {
        lock(&self.sink).clone()
    }

    pub fn clear_logs(&self) {
        lock(&self.sink).clear();
    }

    /// The log messages joined, one per line (for error messages).
    pub fn log_text(&self) -> String {
        self.logs()
            .iter()
            .map(|r| format!("[{:?} {}] {}", r.status, r.category, r.message))
            .collect::<Vec<_>>()
            .join("\n")
    }

    pub fn set_debug_logging(&self, logging_on: bool, categories: &[&str]) -> Fmi2Status {
        let owned: Vec<CString> =
            categories.iter().map(|c| CString::new(*c).expect("category without NUL")).collect();
        let ptrs: Vec<Fmi2String> = owned.iter().map(|c| c.as_ptr()).collect();
        // SAFETY: ptrs holds `len` valid C strings for the duration of the call.
        unsafe {
            (self.lib.fmi2SetDebugLogging)(
                self.component,
                logging_on as Fmi2Boolean,
                ptrs.len(),
                if ptrs.is_empty() { std::ptr::null() } else { ptrs.as_ptr() },
            )
        }
    }

    pub fn setup_experiment(&self, tolerance: Option<f64>, start: f64, stop: Option<f64>) -> Fmi2Status {
        // SAFETY: plain values.
        unsafe {
            (self.lib.fmi2SetupExperiment)(
                self.component,
                tolerance.is_some() as Fmi2Boolean,
                tolerance.unwrap_or(0.0),
                start,
                stop.is_some() as Fmi2Boolean,
                stop.unwrap_or(0.0),
            )
        }
    }

    pub fn enter_initialization_mode(&self) -> Fmi2Status {
        // SAFETY: valid component.
        unsafe { (self.lib.fmi2EnterInitializationMode)(self.component) }
    }

    pub fn exit_initialization_mode(&self) -> Fmi2Status {
        // SAFETY: valid component.
        unsafe { (self.lib.fmi2ExitInitializationMode)(self.component) }
    }

    pub fn terminate(&self) -> Fmi2Status {
        // SAFETY: valid component.
        unsafe { (self.lib.fmi2Terminate)(self.component) }
    }

    pub fn reset(&self) -> Fmi2Status {
        // SAFETY: valid component.
        unsafe { (self.lib.fmi2Reset)(self.component) }
    }

    pub fn do_step(&self, current_communication_point: f64, step_size: f64, no_set_fmu_state_prior: bool) -> Fmi2Status {
        // SAFETY: plain values.
        unsafe {
            (self.lib.fmi2DoStep)(
                self.component,
                current_communication_point,
                step_size,
                no_set_fmu_state_prior as Fmi2Boolean,
            )
        }
    }

    pub fn cancel_step(&self) -> Fmi2Status {
        // SAFETY: valid component.
        unsafe { (self.lib.fmi2CancelStep)(self.component) }
    }

    pub fn set_real(&self, vr: &[u32], values: &[f64]) -> Fmi2Status {
        assert_eq!(vr.len(), values.len(), "set_real: value references and values differ in length");
        // SAFETY: both arrays hold vr.len() elements.
        unsafe { (self.lib.fmi2SetReal)(self.component, vr.as_ptr(), vr.len(), values.as_ptr()) }
    }

    pub fn get_real(&self, vr: &[u32]) -> (Fmi2Status, Vec<f64>) {
        let mut out = vec![0.0; vr.len()];
        // SAFETY: both arrays hold vr.len() elements.
        let s = unsafe { (self.lib.fmi2GetReal)(self.component, vr.as_ptr(), vr.len(), out.as_mut_ptr()) };
        (s, out)
    }

    pub fn set_integer(&self, vr: &[u32], values: &[i32]) -> Fmi2Status {
        assert_eq!(vr.len(), values.len(), "set_integer: value references and values differ in length");
        // SAFETY: both arrays hold vr.len() elements.
        unsafe { (self.lib.fmi2SetInteger)(self.component, vr.as_ptr(), vr.len(), values.as_ptr()) }
    }

    pub fn get_integer(&self, vr: &[u32]) -> (Fmi2Status, Vec<i32>) {
        let mut out = vec![0; vr.len()];
        // SAFETY: both arrays hold vr.len() elements.
        let s = unsafe { (self.lib.fmi2GetInteger)(self.component, vr.as_ptr(), vr.len(), out.as_mut_ptr()) };
        (s, out)
    }

    pub fn set_boolean(&self, vr: &[u32], values: &[bool]) -> Fmi2Status {
        assert_eq!(vr.len(), values.len(), "set_boolean: value references and values differ in length");
        let v: Vec<Fmi2Boolean> = values.iter().map(|&b| b as Fmi2Boolean).collect();
        // SAFETY: both arrays hold vr.len() elements.
        unsafe { (self.lib.fmi2SetBoolean)(self.component, vr.as_ptr(), vr.len(), v.as_ptr()) }
    }

    /// fmi2Boolean values as the FMU returned them (0 = false, anything else = true).
    pub fn get_boolean(&self, vr: &[u32]) -> (Fmi2Status, Vec<bool>) {
        let (s, raw) = self.get_boolean_raw(vr);
        (s, raw.into_iter().map(|b| b != FMI2_FALSE).collect())
    }

    pub fn get_boolean_raw(&self, vr: &[u32]) -> (Fmi2Status, Vec<Fmi2Boolean>) {
        let mut out = vec![0; vr.len()];
        // SAFETY: both arrays hold vr.len() elements.
        let s = unsafe { (self.lib.fmi2GetBoolean)(self.component, vr.as_ptr(), vr.len(), out.as_mut_ptr()) };
        (s, out)
    }

    pub fn set_string(&self, vr: &[u32], values: &[&str]) -> Fmi2Status {
        assert_eq!(vr.len(), values.len(), "set_string: value references and values differ in length");
        let owned: Vec<CString> = values.iter().map(|v| CString::new(*v).expect("string without NUL")).collect();
        let ptrs: Vec<Fmi2String> = owned.iter().map(|c| c.as_ptr()).collect();
        // SAFETY: both arrays hold vr.len() elements; the strings live through the call.
        unsafe { (self.lib.fmi2SetString)(self.component, vr.as_ptr(), vr.len(), ptrs.as_ptr()) }
    }

    /// Strings are copied right after the call (the FMU owns the returned memory). A null
    /// pointer from the FMU becomes "".
    pub fn get_string(&self, vr: &[u32]) -> (Fmi2Status, Vec<String>) {
        let mut out: Vec<Fmi2String> = vec![std::ptr::null(); vr.len()];
        // SAFETY: both arrays hold vr.len() elements.
        let s = unsafe { (self.lib.fmi2GetString)(self.component, vr.as_ptr(), vr.len(), out.as_mut_ptr()) };
        // SAFETY: the FMU returns valid C strings (or leaves the null we put there).
        let strings = out.into_iter().map(|p| unsafe { c_str_to_string(p) }).collect();
        (s, strings)
    }

    pub fn get_status(&self, kind: Fmi2StatusKind) -> (Fmi2Status, Fmi2Status) {
        let mut v = Fmi2Status(-1);
        // SAFETY: v is a valid out pointer.
        let s = unsafe { (self.lib.fmi2GetStatus)(self.component, kind, &mut v) };
        (s, v)
    }

    pub fn get_real_status(&self, kind: Fmi2StatusKind) -> (Fmi2Status, f64) {
        let mut v = f64::NAN;
        // SAFETY: v is a valid out pointer.
        let s = unsafe { (self.lib.fmi2GetRealStatus)(self.component, kind, &mut v) };
        (s, v)
    }

    pub fn get_integer_status(&self, kind: Fmi2StatusKind) -> (Fmi2Status, i32) {
        let mut v = 0;
        // SAFETY: v is a valid out pointer.
        let s = unsafe { (self.lib.fmi2GetIntegerStatus)(self.component, kind, &mut v) };
        (s, v)
    }

    pub fn get_boolean_status(&self, kind: Fmi2StatusKind) -> (Fmi2Status, bool) {
        let mut v = 0;
        // SAFETY: v is a valid out pointer.
        let s = unsafe { (self.lib.fmi2GetBooleanStatus)(self.component, kind, &mut v) };
        (s, v != FMI2_FALSE)
    }

    pub fn get_string_status(&self, kind: Fmi2StatusKind) -> (Fmi2Status, String) {
        let mut v: Fmi2String = std::ptr::null();
        // SAFETY: v is a valid out pointer; the result is copied at once.
        let s = unsafe { (self.lib.fmi2GetStringStatus)(self.component, kind, &mut v) };
        (s, unsafe { c_str_to_string(v) })
    }

    pub fn get_fmu_state(&self) -> (Fmi2Status, FmuState) {
        let mut st: Fmi2FmuState = std::ptr::null_mut();
        // SAFETY: st is a valid out pointer (null: "allocate a new state").
        let s = unsafe { (self.lib.fmi2GetFMUstate)(self.component, &mut st) };
        (s, FmuState(st))
    }

    /// Overwrites `state` in place (FMI allows reusing an allocated state).
    pub fn get_fmu_state_into(&self, state: &mut FmuState) -> Fmi2Status {
        // SAFETY: state.0 is null or a state of this instance.
        unsafe { (self.lib.fmi2GetFMUstate)(self.component, &mut state.0) }
    }

    pub fn set_fmu_state(&self, state: FmuState) -> Fmi2Status {
        // SAFETY: the FMU validates its own state pointers as far as it can.
        unsafe { (self.lib.fmi2SetFMUstate)(self.component, state.0) }
    }

    /// Frees the state and sets it to null (as the FMU does through the pointer).
    pub fn free_fmu_state(&self, state: &mut FmuState) -> Fmi2Status {
        // SAFETY: state.0 is null or a state of this instance.
        unsafe { (self.lib.fmi2FreeFMUstate)(self.component, &mut state.0) }
    }

    pub fn serialized_fmu_state_size(&self, state: FmuState) -> (Fmi2Status, usize) {
        let mut size = 0usize;
        // SAFETY: size is a valid out pointer.
        let s = unsafe { (self.lib.fmi2SerializedFMUstateSize)(self.component, state.0, &mut size) };
        (s, size)
    }

    /// `fmi2SerializedFMUstateSize` then `fmi2SerializeFMUstate`; the first non-OK status ends it.
    pub fn serialize_fmu_state(&self, state: FmuState) -> (Fmi2Status, Vec<u8>) {
        let (s, size) = self.serialized_fmu_state_size(state);
        if s != Fmi2Status::OK {
            return (s, Vec::new());
        }
        let mut bytes = vec![0u8; size];
        // SAFETY: bytes holds `size` bytes.
        let s = unsafe {
            (self.lib.fmi2SerializeFMUstate)(self.component, state.0, bytes.as_mut_ptr() as *mut Fmi2Byte, size)
        };
        (s, bytes)
    }

    pub fn deserialize_fmu_state(&self, bytes: &[u8]) -> (Fmi2Status, FmuState) {
        let mut st: Fmi2FmuState = std::ptr::null_mut();
        // SAFETY: bytes holds bytes.len() bytes; st is a valid out pointer.
        let s = unsafe {
            (self.lib.fmi2DeSerializeFMUstate)(
                self.component,
                bytes.as_ptr() as *const Fmi2Byte,
                bytes.len(),
                &mut st,
            )
        };
        (s, FmuState(st))
    }

    /// d(unknowns)/d(knowns) · seed.
    pub fn get_directional_derivative(&self, unknowns: &[u32], knowns: &[u32], seed: &[f64]) -> (Fmi2Status, Vec<f64>) {
        assert_eq!(knowns.len(), seed.len(), "get_directional_derivative: knowns and seed differ in length");
        let mut out = vec![0.0; unknowns.len()];
        // SAFETY: array lengths as passed.
        let s = unsafe {
            (self.lib.fmi2GetDirectionalDerivative)(
                self.component,
                unknowns.as_ptr(),
                unknowns.len(),
                knowns.as_ptr(),
                knowns.len(),
                seed.as_ptr(),
                out.as_mut_ptr(),
            )
        };
        (s, out)
    }

    pub fn set_real_input_derivatives(&self, vr: &[u32], orders: &[i32], values: &[f64]) -> Fmi2Status {
        assert!(vr.len() == orders.len() && vr.len() == values.len(), "set_real_input_derivatives: lengths differ");
        // SAFETY: all arrays hold vr.len() elements.
        unsafe {
            (self.lib.fmi2SetRealInputDerivatives)(self.component, vr.as_ptr(), vr.len(), orders.as_ptr(), values.as_ptr())
        }
    }

    pub fn get_real_output_derivatives(&self, vr: &[u32], orders: &[i32]) -> (Fmi2Status, Vec<f64>) {
        assert_eq!(vr.len(), orders.len(), "get_real_output_derivatives: lengths differ");
        let mut out = vec![0.0; vr.len()];
        // SAFETY: all arrays hold vr.len() elements.
        let s = unsafe {
            (self.lib.fmi2GetRealOutputDerivatives)(
                self.component,
                vr.as_ptr(),
                vr.len(),
                orders.as_ptr(),
                out.as_mut_ptr(),
            )
        };
        (s, out)
    }

    /// `fmi2FreeInstance` now (same as dropping).
    pub fn free(self) {
        drop(self)
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if !self.component.is_null() {
            // SAFETY: the component came from fmi2Instantiate and is freed exactly once.
            unsafe { (self.lib.fmi2FreeInstance)(self.component) };
            self.component = std::ptr::null_mut();
        }
        // Deregister after the FMU can no longer log for this instance.
        lock(live_sinks()).remove(&self.environment());
    }
}

impl std::fmt::Debug for Instance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Instance")
            .field("name", &self.name)
            .field("component", &self.component)
            .field("library", &self.lib.path)
            .finish_non_exhaustive()
    }
}

// ------------------------------------------------------------------------------------------
// Exported symbols
// ------------------------------------------------------------------------------------------

/// The names a shared library exports, sorted and deduplicated: for ELF the defined global/weak
/// symbols of the dynamic symbol table (what `nm -D --defined-only` lists, without version
/// suffixes), for PE the export directory's names (what `objdump -p` lists).
pub fn exported_symbols(library: &Path) -> Result<Vec<String>, String> {
    read_table(library, |file| {
        use object::Object;
        let exports = file.exports().map_err(|e| e.to_string())?;
        exports
            .map(|e| match e.map_err(|e| e.to_string())?.name() {
                object::NameOrOrdinal::Name(name) => Ok(String::from_utf8_lossy(name).into_owned()),
                // An export by ordinal only (none in an FMU, which is looked up by name).
                object::NameOrOrdinal::Ordinal(ordinal) => Ok(format!("#{ordinal}")),
            })
            .collect()
    })
}

/// The libraries a shared library needs, sorted and deduplicated: ELF's `DT_NEEDED` entries
/// (what `readelf -d` lists as NEEDED), PE's import and delay-import DLL names (`objdump -p`'s
/// "DLL Name").
pub fn imported_libraries(library: &Path) -> Result<Vec<String>, String> {
    read_table(library, |file| {
        use object::Object;
        let libraries = file.import_libraries().map_err(|e| e.to_string())?;
        libraries
            .map(|l| l.map(|l| String::from_utf8_lossy(l.name()).into_owned()).map_err(|e| e.to_string()))
            .collect()
    })
}

fn read_table(library: &Path, table: impl Fn(&object::File) -> Result<Vec<String>, String>) -> Result<Vec<String>, String> {
    let data = std::fs::read(library).map_err(|e| format!("cannot read {}: {e}", library.display()))?;
    let file = object::File::parse(&*data).map_err(|e| format!("{}: not an ELF or PE binary: {e}", library.display()))?;
    let mut names = table(&file).map_err(|e| format!("{}: {e}", library.display()))?;
    names.retain(|n| !n.is_empty());
    names.sort();
    names.dedup();
    Ok(names)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn temp_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("fmu_build_host_{tag}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn make_zip(path: &Path, entries: &[(&str, &[u8])]) {
        let f = std::fs::File::create(path).unwrap();
        let mut w = zip::ZipWriter::new(f);
        let opts = zip::write::SimpleFileOptions::default();
        for (name, data) in entries {
            if name.ends_with('/') {
                w.add_directory(*name, opts).unwrap();
            } else {
                w.start_file(*name, opts).unwrap();
                w.write_all(data).unwrap();
            }
        }
        w.finish().unwrap();
    }

    #[test]
    fn unpack_extracts_the_tree_and_replaces_a_previous_extraction() {
        let d = temp_dir("unpack");
        let fmu = d.join("x.fmu");
        make_zip(
            &fmu,
            &[
                ("modelDescription.xml", b"<fmiModelDescription/>"),
                ("binaries/linux64/X.so", b"not really"),
                ("resources/", b""),
                ("documentation/index.html", b"<html/>"),
            ],
        );
        let out = unpack_fmu(&fmu, &d.join("out")).unwrap();
        assert!(out.is_absolute());
        assert_eq!(std::fs::read(out.join("modelDescription.xml")).unwrap(), b"<fmiModelDescription/>");
        assert_eq!(std::fs::read(library_path(&out, "X")).unwrap(), b"not really");
        assert!(out.join("resources").is_dir());

        // A stale file from a previous extraction disappears.
        std::fs::write(out.join("stale.txt"), "old").unwrap();
        let again = unpack_fmu(&fmu, &d.join("out")).unwrap();
        assert!(!again.join("stale.txt").exists());
        assert!(again.join("documentation/index.html").is_file());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn unpack_refuses_a_foreign_directory_and_reports_bad_archives() {
        let d = temp_dir("refuse");
        let fmu = d.join("x.fmu");
        make_zip(&fmu, &[("modelDescription.xml", b"x")]);
        let foreign = d.join("foreign");
        std::fs::create_dir_all(&foreign).unwrap();
        std::fs::write(foreign.join("precious.txt"), "keep").unwrap();
        let err = unpack_fmu(&fmu, &foreign).unwrap_err();
        assert!(err.contains("refusing"), "{err}");
        assert!(foreign.join("precious.txt").is_file());

        let bogus = d.join("bogus.fmu");
        std::fs::write(&bogus, "this is not a zip").unwrap();
        assert!(unpack_fmu(&bogus, &d.join("o")).unwrap_err().contains("not a zip"));
        assert!(unpack_fmu(&d.join("missing.fmu"), &d.join("o")).unwrap_err().contains("cannot open"));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn unpack_rejects_path_traversal() {
        let d = temp_dir("traversal");
        let fmu = d.join("evil.fmu");
        make_zip(&fmu, &[("../escaped.txt", b"x")]);
        let r = unpack_fmu(&fmu, &d.join("out"));
        assert!(!d.join("escaped.txt").exists(), "{r:?}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn resource_uri_is_an_absolute_percent_encoded_file_uri() {
        assert_eq!(resource_uri(Path::new("/tmp/fmu dir/x#1")), "file:///tmp/fmu%20dir/x%231/resources");
        assert_eq!(resource_uri(Path::new("/a/b-c_d.e~f")), "file:///a/b-c_d.e~f/resources");
        let d = temp_dir("uri");
        let uri = resource_uri(&d);
        assert!(uri.starts_with("file:///"), "{uri}");
        assert!(uri.ends_with("/resources"));
        // A relative path is made absolute.
        let rel = resource_uri(Path::new("some/rel"));
        assert!(rel.starts_with("file:///") && rel.ends_with("some/rel/resources"), "{rel}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn loading_a_missing_library_is_an_error() {
        let e = FmuLibrary::load(Path::new("/nonexistent/FootContact.so")).unwrap_err();
        assert!(e.contains("dlopen"), "{e}");
    }

    #[test]
    fn loading_a_library_without_fmi_functions_names_the_missing_symbol() {
        // libm is always present and exports no fmi2 functions.
        for candidate in ["/lib/x86_64-linux-gnu/libm.so.6", "/usr/lib/x86_64-linux-gnu/libm.so.6", "/lib64/libm.so.6"] {
            if Path::new(candidate).exists() {
                let e = FmuLibrary::load(Path::new(candidate)).unwrap_err();
                assert!(e.contains("missing symbol fmi2GetTypesPlatform"), "{e}");
                return;
            }
        }
    }

    #[test]
    fn exported_symbols_agree_with_nm() {
        let lib = ["/lib/x86_64-linux-gnu/libm.so.6", "/usr/lib/x86_64-linux-gnu/libm.so.6", "/lib64/libm.so.6"]
            .into_iter()
            .map(Path::new)
            .find(|p| p.exists());
        let Some(lib) = lib else { return };
        let ours = exported_symbols(lib).unwrap();
        assert!(ours.iter().any(|s| s == "cos"), "{ours:?}");
        let Ok(out) = std::process::Command::new("nm").args(["-D", "--defined-only"]).arg(lib).output() else {
            return;
        };
        if !out.status.success() {
            return;
        }
        let mut theirs: Vec<String> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| l.split_whitespace().nth(2))
            .map(|s| s.split('@').next().unwrap().to_string())
            .collect();
        theirs.sort();
        theirs.dedup();
        // Version-definition pseudo-symbols (absolute, `A GLIBC_2.2.5`) are listed by older nm.
        theirs.retain(|s| !s.starts_with("GLIBC_"));
        let ours_filtered: Vec<String> = ours.into_iter().filter(|s| !s.starts_with("GLIBC_")).collect();
        assert_eq!(ours_filtered, theirs);
    }

    #[test]
    fn imported_libraries_agree_with_readelf() {
        let lib = Path::new("/lib/x86_64-linux-gnu/libm.so.6");
        let Ok(out) = std::process::Command::new("readelf").arg("-d").arg(lib).output() else { return };
        let mut theirs: Vec<String> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter(|l| l.contains("(NEEDED)"))
            .filter_map(|l| l.split('[').nth(1).and_then(|s| s.split(']').next()).map(str::to_string))
            .collect();
        theirs.sort();
        assert!(!theirs.is_empty());
        assert_eq!(imported_libraries(lib).unwrap(), theirs);
    }

    #[test]
    fn exported_symbols_rejects_non_elf() {
        let d = temp_dir("nonelf");
        let p = d.join("x.so");
        std::fs::write(&p, "hello").unwrap();
        assert!(exported_symbols(&p).unwrap_err().contains("not an ELF or PE"));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_function_list_has_34_distinct_names() {
        let set: HashSet<_> = FMI2_CS_FUNCTIONS.iter().collect();
        assert_eq!(set.len(), 34);
    }

    #[test]
    fn handles_are_send_and_sync_as_documented() {
        fn send<T: Send>() {}
        fn sync<T: Sync>() {}
        send::<Instance>();
        send::<FmuLibrary>();
        sync::<FmuLibrary>();
        send::<Arc<FmuLibrary>>();
    }

    #[test]
    fn logger_routes_records_by_environment() {
        // Call the logger as a C caller would (non-variadic ABI coincides for these 6 args).
        let sink: LogSink = Arc::new(Mutex::new(Vec::new()));
        let env = Arc::as_ptr(&sink) as *mut c_void;
        lock(live_sinks()).insert(env as usize);
        let name = CString::new("inst").unwrap();
        let cat = CString::new("logStatusError").unwrap();
        let fmt = CString::new("%s").unwrap();
        let msg = CString::new("hello 100%").unwrap();
        unsafe { host_logger(env, name.as_ptr(), Fmi2Status::ERROR, cat.as_ptr(), fmt.as_ptr(), msg.as_ptr()) };
        let other = CString::new("plain text").unwrap();
        unsafe { host_logger(env, name.as_ptr(), Fmi2Status::OK, cat.as_ptr(), other.as_ptr(), std::ptr::null()) };
        lock(live_sinks()).remove(&(env as usize));
        // After deregistration the record is stray, not written through a dangling pointer.
        unsafe { host_logger(env, std::ptr::null(), Fmi2Status::WARNING, cat.as_ptr(), fmt.as_ptr(), msg.as_ptr()) };
        let recs = lock(&sink).clone();
        assert_eq!(recs.len(), 2);
        assert_eq!(
            recs[0],
            LogRecord {
                instance_name: "inst".into(),
                status: Fmi2Status::ERROR,
                category: "logStatusError".into(),
                message: "hello 100%".into(),
                environment: env as usize
            }
        );
        assert_eq!(recs[1].message, "plain text");
        assert!(stray_logs().iter().any(|r| r.environment == env as usize && r.status == Fmi2Status::WARNING));
    }

    #[test]
    fn logger_reads_the_first_variadic_argument_when_called_variadically() {
        // What an FMU does: call the logger through the variadic fmi2CallbackLogger type.
        let sink: LogSink = Arc::new(Mutex::new(Vec::new()));
        let env = Arc::as_ptr(&sink) as *mut c_void;
        lock(live_sinks()).insert(env as usize);
        let f = host_logger_callback();
        let name = CString::new("v").unwrap();
        let cat = CString::new("logAll").unwrap();
        let fmt = CString::new("%s").unwrap();
        let msg = CString::new("via varargs").unwrap();
        unsafe { f(env, name.as_ptr(), Fmi2Status::OK, cat.as_ptr(), fmt.as_ptr(), msg.as_ptr()) };
        lock(live_sinks()).remove(&(env as usize));
        let recs = lock(&sink).clone();
        assert_eq!(recs.len(), 1);
        assert_eq!(recs[0].message, "via varargs");
        assert_eq!(recs[0].instance_name, "v");
    }
}
