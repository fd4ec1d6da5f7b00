//! Compiles the GUIDs of the two FMUs made from the variable table (FootContact, FootDynamics)
//! into the binary that serves both, so that a `modelDescription.xml` written from the same
//! table and the binary can never disagree; and links the cdylib:
//! - Linux: so that hosts may `dlclose` it while their threads live on (a Rust thread-local
//!   destructor left behind in an unmapped library crashes the host when such a thread exits);
//! - Windows (MinGW-w64): without the link time stamp in the PE header, so that the same source
//!   gives the same DLL and the FMU stays reproducible. (The Rust target links MinGW's own runtime
//!   statically: the DLL needs only Windows' system DLLs and msvcrt.dll, as the tests check.)
fn main() {
    use model_description::Fmu;
    println!("cargo:rustc-env=FOOTCONTACT_GUID={}", model_description::guid(Fmu::Contact));
    println!("cargo:rustc-env=FOOTDYNAMICS_GUID={}", model_description::guid(Fmu::Dynamics));
    match std::env::var("CARGO_CFG_TARGET_OS").as_deref() {
        Ok("linux") => println!("cargo:rustc-cdylib-link-arg=-Wl,-z,nodelete"),
        Ok("windows") => println!("cargo:rustc-cdylib-link-arg=-Wl,--no-insert-timestamp"),
        _ => {}
    }
    println!("cargo:rerun-if-changed=modelDescription/src");
    println!("cargo:rerun-if-changed=build.rs");
}
