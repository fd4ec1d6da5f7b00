//! 8 threads × 8 instances through the C ABI, each stepping the whole bundled trial (4100
//! steps) with its own floor height, instantiated on the main thread and driven from a worker
//! (as libcosim does): every output of every step bit-identical to the same instances run one
//! after the other.

mod common;

use std::sync::{Arc, Barrier};

use common::*;
use fmi2_host::{FmuLibrary, Instance};

const THREADS: usize = 8;
const PER_THREAD: usize = 8;

/// The outputs recorded at every step.
const OUTPUTS: [&str; 14] = [
    "grf.force.x", "grf.force.y", "grf.force.z", "grf.moment.x", "grf.moment.y", "grf.moment.z", "grf.cop.x",
    "grf.cop.z", "grf.free_moment", "hindfoot.force.y", "hindfoot.moment.z", "toes.force.y", "toes.moment.z",
    "sphere[1].normal_force",
];

fn floor_height(k: usize) -> f64 {
    -0.0005 * k as f64
}

fn started(lib: &Arc<FmuLibrary>, k: usize) -> Instance {
    let inst = instantiate(lib, &format!("foot {k}"));
    assert_eq!(inst.setup_experiment(None, 0.2, Some(2.25)), OK);
    assert_eq!(inst.enter_initialization_mode(), OK);
    assert_eq!(inst.set_real(&[vr("floor.height")], &[floor_height(k)]), OK);
    assert_eq!(inst.exit_initialization_mode(), OK);
    inst
}

/// The whole trial through one instance: the output bits after setting each sample's inputs.
fn run_trial(inst: &Instance) -> Vec<u64> {
    let inputs = vrs(&input_names().iter().map(String::as_str).collect::<Vec<_>>());
    let outputs = vrs(&OUTPUTS);
    let trial = trial();
    let mut bits = Vec::with_capacity(trial.len() * (OUTPUTS.len() + 1));
    for (k, (time, values)) in trial.iter().enumerate() {
        assert_eq!(inst.set_real(&inputs, values), OK);
        let (status, got) = inst.get_real(&outputs);
        assert_eq!(status, OK, "{}", inst.log_text());
        bits.extend(got.iter().map(|x| x.to_bits()));
        let (status, contacts) = inst.get_integer(&[vr("contacts")]);
        assert_eq!(status, OK);
        bits.push(contacts[0] as u64);
        if let Some((next, _)) = trial.get(k + 1) {
            assert_eq!(inst.do_step(*time, next - time, true), OK, "{}", inst.log_text());
        }
    }
    bits
}

#[test]
fn eight_threads_of_eight_instances_match_a_sequential_run_bit_for_bit() {
    let lib = library();
    let sequential: Vec<Vec<u64>> = (0..THREADS * PER_THREAD)
        .map(|k| {
            let inst = started(&lib, k);
            let bits = run_trial(&inst);
            inst.free();
            bits
        })
        .collect();
    // The parameters differ, so do the results: the comparison below can fail.
    assert_ne!(sequential[0], sequential[1]);

    // Instantiated here, stepped on the workers, all at once.
    let barrier = Arc::new(Barrier::new(THREADS));
    let workers: Vec<_> = (0..THREADS)
        .map(|t| {
            let instances: Vec<(usize, Instance)> =
                (0..PER_THREAD).map(|i| t * PER_THREAD + i).map(|k| (k, started(&lib, k))).collect();
            let barrier = Arc::clone(&barrier);
            std::thread::spawn(move || {
                barrier.wait();
                // Interleave the instances of a thread step by step, as a master does.
                let inputs = vrs(&input_names().iter().map(String::as_str).collect::<Vec<_>>());
                let outputs = vrs(&OUTPUTS);
                let trial = trial();
                let mut bits: Vec<(usize, Vec<u64>)> = instances.iter().map(|(k, _)| (*k, Vec::new())).collect();
                for (s, (time, values)) in trial.iter().enumerate() {
                    for ((_, inst), (_, b)) in instances.iter().zip(bits.iter_mut()) {
                        assert_eq!(inst.set_real(&inputs, values), OK);
                        let (status, got) = inst.get_real(&outputs);
                        assert_eq!(status, OK);
                        b.extend(got.iter().map(|x| x.to_bits()));
                        b.push(inst.get_integer(&[vr("contacts")]).1[0] as u64);
                        if let Some((next, _)) = trial.get(s + 1) {
                            assert_eq!(inst.do_step(*time, next - time, true), OK);
                        }
                    }
                }
                for (_, inst) in instances {
                    inst.free();
                }
                bits
            })
        })
        .collect();
    for w in workers {
        for (k, bits) in w.join().expect("worker thread") {
            assert!(bits == sequential[k], "instance {k}: the threaded run differs from the sequential one");
        }
    }
}
