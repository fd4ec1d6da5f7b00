//! 10^5 instantiate / step / free cycles through the C ABI: the resident set does not grow.
//! `tests/run_all.sh` also runs cycles under valgrind memcheck (0 bytes definitely lost); the
//! full count by hand (≈ 3 min of CPU; 0 bytes definitely lost, 0 errors):
//!
//! ```sh
//! FOOTCONTACT_CYCLES=100000 valgrind --leak-check=full --errors-for-leak-kinds=definite --error-exitcode=1 \
//!     target/release/deps/memory_cycles-<hash> --exact cycles_under_valgrind
//! ```

mod common;

use std::sync::{Arc, Mutex};

use common::*;
use fmi2_host::{FmuLibrary, Instance};

/// The tests of this file measure the process: one at a time.
static ALONE: Mutex<()> = Mutex::new(());

const OUTPUTS: [&str; 4] = ["grf.force.y", "grf.cop.x", "hindfoot.force.y", "toes.moment.z"];

/// Resident set size in bytes (Linux).
fn rss() -> usize {
    let statm = std::fs::read_to_string("/proc/self/statm").expect("/proc/self/statm");
    let pages: usize = statm.split_whitespace().nth(1).and_then(|p| p.parse().ok()).expect("resident pages");
    pages * 4096
}

/// One instance's life: instantiate, initialise, a few steps with outputs, an FMU state and
/// its serialization (where offered), a rejected call, free.
fn cycle(lib: &Arc<FmuLibrary>, guid: &str, sample: &[f64; 26], inputs: &[u32], outputs: &[u32]) {
    let inst = Instance::instantiate(lib, "cycle", guid, None, false, false).expect("fmi2Instantiate");
    assert_eq!(inst.setup_experiment(None, 0.2, None), OK);
    assert_eq!(inst.enter_initialization_mode(), OK);
    assert_eq!(inst.set_string(&[vr("spheres.preset")], &["foot-model-paper-9"]), OK);
    assert_eq!(inst.exit_initialization_mode(), OK);
    let mut t = 0.2;
    for _ in 0..3 {
        assert_eq!(inst.set_real(inputs, sample), OK);
        assert_eq!(inst.get_real(outputs).0, OK);
        assert_eq!(inst.do_step(t, 0.0005, true), OK);
        t += 0.0005;
    }
    assert_eq!(inst.get_string(&[vr("spheres.preset")]).0, OK);
    if model_description::CO_SIMULATION.can_get_and_set_fmu_state {
        // This state is left for fmi2FreeInstance to free.
        let (status, state) = inst.get_fmu_state();
        assert_eq!(status, OK);
        if model_description::CO_SIMULATION.can_serialize_fmu_state {
            let (status, bytes) = inst.serialize_fmu_state(state);
            assert_eq!(status, OK);
            let (status, mut copy) = inst.deserialize_fmu_state(&bytes);
            assert_eq!(status, OK);
            assert_eq!(inst.free_fmu_state(&mut copy), OK);
        }
    }
    // A refused call logs an error (the message is built and delivered).
    assert_eq!(inst.set_real(&[vr("hindfoot.position.x")], &[f64::NAN]), ERROR);
    inst.free();
}

fn cycles(n: usize) {
    let lib = library();
    let inputs = vrs(&input_names().iter().map(String::as_str).collect::<Vec<_>>());
    let outputs = vrs(&OUTPUTS);
    let sample = trial()[700].1;
    let guid = guid();
    for _ in 0..n {
        cycle(&lib, &guid, &sample, &inputs, &outputs);
    }
}

#[test]
fn instantiate_step_free_cycles_do_not_grow_the_resident_set() {
    let _alone = ALONE.lock().unwrap_or_else(|e| e.into_inner());
    let n: usize = std::env::var("FOOTCONTACT_CYCLES").ok().and_then(|v| v.parse().ok()).unwrap_or(100_000);
    // Warm up: the allocator's pools, the lazily built tables, the trial.
    cycles(2_000);
    let before = rss();
    cycles(n);
    let after = rss();
    let grown = after.saturating_sub(before);
    eprintln!("{n} cycles: resident set {} KiB -> {} KiB", before >> 10, after >> 10);
    // One instance is ~15 KiB: a leak of one per cycle would be > 1 GiB here.
    assert!(grown < 2 << 20, "{n} cycles grew the resident set by {} KiB", grown >> 10);
}

/// Run by tests/run_all.sh under valgrind memcheck (FOOTCONTACT_CYCLES cycles, default 100).
#[test]
fn cycles_under_valgrind() {
    let _alone = ALONE.lock().unwrap_or_else(|e| e.into_inner());
    let n: usize = std::env::var("FOOTCONTACT_CYCLES").ok().and_then(|v| v.parse().ok()).unwrap_or(100);
    cycles(n);
}
