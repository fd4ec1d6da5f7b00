//! A randomized call-sequence fuzzer over the C ABI: two instances of the FMU loaded with dlopen,
//! driven by a seeded random master that mixes legal simulation runs with illegal calls, bad
//! values, NULL arrays, FMU states (damaged, foreign, freed) and re-instantiation. Every call's
//! status (and value) is checked against the model in `common/oracle.rs`, and every fmi2Error
//! must come with a logged error naming the function.
//!
//! `cargo test --release --test fuzz_calls` makes 100 000 calls (seed 1). The long run:
//!
//! ```sh
//! FOOTCONTACT_FUZZ_CALLS=1000000 FOOTCONTACT_FUZZ_SEED=2 cargo test --release --test fuzz_calls -- --nocapture
//! ```
//!
//! A failure prints the seed, the call number and the instance's last calls.

mod common;

use std::collections::VecDeque;
use std::sync::Arc;

use common::oracle::{check, Call, Damage, Function, Model, Slots, DO_STEP_STATUS, LAST_SUCCESSFUL_TIME, PENDING_STATUS, SLOTS, TERMINATED};
use common::*;
use fmi2_host::{FmuLibrary, Instance};
use model_description::{variables, variables_of, Causality, VariableType, LOG_CATEGORIES};
use proptest::prelude::RngExt;
use proptest::test_runner::{RngAlgorithm, TestRng};

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().map_or(default, |v| v.parse().unwrap_or_else(|_| panic!("{name} = {v} is not a number")))
}

fn pick<T: Clone>(rng: &mut TestRng, items: &[T]) -> T {
    items[rng.random_range(0..items.len())].clone()
}

/// The value references the fuzzer draws from, by kind.
struct Pool {
    inputs: Vec<u32>,
    outputs_real: Vec<u32>,
    outputs_other: Vec<u32>,
    real_parameters: Vec<u32>,
    integer_parameters: Vec<u32>,
    preset: u32,
    /// `coupling.mobility[i,j]`, i <= j, row by row.
    mobility: Vec<u32>,
    /// Value references that no variable has.
    unknown: Vec<u32>,
}

impl Pool {
    fn new() -> Pool {
        let of = |f: &dyn Fn(&model_description::Variable) -> bool| -> Vec<u32> {
            variables_of(Fmu::Contact).iter().filter(|v| f(v)).map(|v| v.value_reference).collect()
        };
        let n = variables().len() as u32;
        Pool {
            // FootContact's 26 (the fuzzed instance is a FootContact one).
            inputs: of(&|v| v.causality == Causality::Input),
            outputs_real: of(&|v| v.causality == Causality::Output && v.var_type == VariableType::Real),
            outputs_other: of(&|v| v.causality == Causality::Output && v.var_type != VariableType::Real),
            // Tunable parameters whose only constraint is their range.
            real_parameters: vrs(&["floor.height", "grf.cop_force_threshold", "floor.belt_velocity.x"]),
            integer_parameters: vrs(&["spheres.count", "contact.normal_law", "contact.friction_law", "floor.up_axis"]),
            preset: vr("spheres.preset"),
            mobility: variables().iter().filter(|v| matches!(v.key, model_description::Key::CouplingMobility(..))).map(|v| v.value_reference).collect(),
            unknown: vec![n, n + 7, u32::MAX],
        }
    }

    /// Any value reference, mostly of the type `access`. Parameters with rules beyond their
    /// range (a Hertz stiffness must be > 0, ...) are only read: their rules are the contact
    /// model's, tested in tests/bad_inputs.rs and the library, not the calling sequence's.
    fn any_vr(&self, rng: &mut TestRng, access: VariableType) -> u32 {
        let roll = rng.random_range(0..100);
        match (access, roll) {
            (_, 0..=2) => pick(rng, &self.unknown),
            (_, 3..=6) => {
                // Any variable of the table: FootDynamics' are refused as not FootContact's.
                let vr = rng.random_range(0..variables().len() as u32);
                let v = &variables()[vr as usize];
                let free = v.causality != Causality::Parameter
                    || self.real_parameters.contains(&vr)
                    || self.integer_parameters.contains(&vr)
                    || vr == self.preset;
                if free { vr } else { pick(rng, &self.real_parameters) }
            }
            (VariableType::Real, 7..=40) => pick(rng, &self.inputs),
            (VariableType::Real, 41..=85) => pick(rng, &self.outputs_real),
            (VariableType::Real, _) => pick(rng, &self.real_parameters),
            (VariableType::Integer, 7..=60) => pick(rng, &self.integer_parameters),
            (VariableType::Integer, _) => vr("contacts"),
            (VariableType::Boolean, _) => pick(rng, &self.outputs_other),
            (_, _) => self.preset,
        }
    }

    fn some_vrs(&self, rng: &mut TestRng, access: VariableType) -> Vec<u32> {
        let n = pick(rng, &[0, 1, 1, 2, 3, 5, 8]);
        (0..n).map(|_| self.any_vr(rng, access)).collect()
    }
}

/// Input values: the trial, and what a faulty master might send (most are refused; the large
/// finite ones stay within the range where the forces are finite).
fn input_value(rng: &mut TestRng, sample: &[f64; 26], i: usize) -> f64 {
    match rng.random_range(0..40) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => 0.0,
        4 => 1e-12,
        5 => sample[i] - 1.0,
        6 => 1e6,
        7 => -1e6,
        8 => sample[i] * 3.0,
        _ => sample[i],
    }
}

/// The host's interface mobility as a master might set it (upper triangle, row by row): none, a
/// foot's (the segments translating with 70 kg, the hindfoot turning with 0.05 kg m2, the toes on
/// their hinge with 0.0015 kg m2), ten times that, one that is not positive semi-definite, one with
/// a negative or a NaN diagonal entry.
fn mobility_values(rng: &mut TestRng) -> Vec<f64> {
    let n = model_description::MOBILITY_SIZE;
    let mut foot = nalgebra::DMatrix::<f64>::zeros(n, n);
    let mut add = |entries: &[(usize, f64)], inertia: f64| {
        let b = nalgebra::DVector::from_fn(n, |i, _| entries.iter().find(|e| e.0 == i).map_or(0.0, |e| e.1));
        foot += &b * b.transpose() / inertia;
    };
    add(&[(0, 1.0), (6, 1.0)], 70.0);
    add(&[(1, 1.0), (7, 1.0)], 70.0);
    add(&[(5, 1.0), (11, 1.0), (7, 0.18)], 0.05);
    add(&[(11, 1.0)], 0.0015);
    let upper = |w: &nalgebra::DMatrix<f64>| (0..n).flat_map(|i| (i..n).map(move |j| (i, j))).map(|(i, j)| w[(i, j)]).collect::<Vec<_>>();
    let mut values = upper(&foot);
    match rng.random_range(0..6) {
        0 => values.iter_mut().for_each(|x| *x = 0.0),
        1 => {}
        2 => values.iter_mut().for_each(|x| *x *= 10.0),
        3 => values[1] = 2.0 * values[0].max(values[n]).max(1.0), // hindfoot x-y coupling too strong
        4 => values[0] = -1.0,
        _ => values[n] = f64::NAN,
    }
    values
}

/// A call that moves a simulation on from the model's state (so that the fuzzer spends its
/// calls in every state, not mostly in the first).
fn progress(rng: &mut TestRng, pool: &Pool, model: &Model, sample: &[f64; 26]) -> Option<Call> {
    use common::oracle::State;
    let inputs = || Call::SetReal(pool.inputs.clone(), sample.to_vec());
    Some(match (model.state, rng.random_range(0..10)) {
        (State::Instantiated, 0..=4) => Call::SetupExperiment { start: 0.2, stop: pick(rng, &[None, Some(2.25)]) },
        (State::Instantiated, _) => Call::EnterInitializationMode,
        (State::InitializationMode, 0..=3) => inputs(),
        (State::InitializationMode, _) => Call::ExitInitializationMode,
        (State::StepComplete, 0..=3) => inputs(),
        (State::StepComplete, 4..=7) => Call::DoStep { current: model.time, step: pick(rng, &[0.0005, 0.001]) },
        (State::StepComplete, _) => Call::GetReal(pool.some_vrs(rng, VariableType::Real)),
        (State::Terminated, 0..=6) => Call::GetReal(pool.some_vrs(rng, VariableType::Real)),
        (State::Terminated, _) => Call::Reset,
        _ => return None,
    })
}

fn random_call(rng: &mut TestRng, pool: &Pool, model: &Model) -> Call {
    let trial = trial();
    let sample = &trial[rng.random_range(0..trial.len())].1;
    if rng.random_bool(0.5) {
        if let Some(call) = progress(rng, pool, model, sample) {
            return call;
        }
    }
    let roll = rng.random_range(0..1000);
    match roll {
        // The bulk of a simulation: inputs, steps, outputs.
        0..=179 => Call::SetReal(pool.inputs.clone(), sample.to_vec()),
        180..=259 => {
            let n = rng.random_range(1..5);
            let idx: Vec<usize> = (0..n).map(|_| rng.random_range(0..26)).collect();
            Call::SetReal(idx.iter().map(|&i| pool.inputs[i]).collect(), idx.iter().map(|&i| input_value(rng, sample, i)).collect())
        }
        260..=289 => Call::SetReal(pool.some_vrs(rng, VariableType::Real), vec![]).with_real_values(rng),
        290..=299 => Call::SetReal(pool.mobility.clone(), mobility_values(rng)),
        300..=449 => {
            let current = match rng.random_range(0..40) {
                0 => f64::NAN,
                1 => model.time + 0.01,
                2 => model.time - 1e-3,
                3 => model.time + 1e-12,
                _ => model.time,
            };
            let step = match rng.random_range(0..40) {
                0 => 0.0,
                1 => -0.001,
                2 => f64::NAN,
                3 => f64::INFINITY,
                4 => 0.05,
                _ => pick(rng, &[0.0005, 0.0005, 0.001, 0.0002, 0.003]),
            };
            Call::DoStep { current, step }
        }
        450..=559 => Call::GetReal(pool.some_vrs(rng, VariableType::Real)),
        560..=589 => Call::GetInteger(pool.some_vrs(rng, VariableType::Integer)),
        590..=609 => Call::GetBoolean(pool.some_vrs(rng, VariableType::Boolean)),
        610..=624 => Call::GetString(pool.some_vrs(rng, VariableType::String)),
        // The life cycle.
        625..=664 => {
            let start = pick(rng, &[0.0, 0.2, 0.2, 1e3, f64::NAN]);
            let stop = match rng.random_range(0..6) {
                0 => None,
                1 => Some(start + 0.01),
                2 => Some(start - 1.0),
                _ => Some(start + 2.05),
            };
            Call::SetupExperiment { start, stop }
        }
        665..=704 => Call::EnterInitializationMode,
        705..=744 => Call::ExitInitializationMode,
        745..=759 => Call::Terminate,
        760..=774 => Call::Reset,
        // Parameters.
        775..=799 => {
            let vr = pick(rng, &pool.integer_parameters);
            Call::SetInteger(vec![vr], vec![pick(rng, &[0, 1, 2, 3, 4, 6, 16, 17, -1])])
        }
        800..=814 => Call::SetString(
            vec![pool.preset],
            vec![pick(rng, &["opensim-moco-6", "foot-model-paper-9", "friction-study-5", "custom", "flat-foot", ""]).to_string()],
        ),
        815..=824 => Call::SetBoolean(pool.some_vrs(rng, VariableType::Boolean), vec![]).with_boolean_values(rng),
        825..=839 => {
            let mut categories: Vec<String> = (0..rng.random_range(0..3)).map(|_| pick(rng, LOG_CATEGORIES).0.to_string()).collect();
            if rng.random_bool(0.1) {
                categories.push("logNothing".into());
            }
            Call::SetDebugLogging { on: rng.random_bool(0.5), categories }
        }
        840..=849 => {
            let f = pick(rng, &[Function::GetReal, Function::GetInteger, Function::GetBoolean, Function::GetString, Function::SetReal, Function::SetInteger, Function::SetBoolean, Function::SetString]);
            Call::NullValues(f, vec![pick(rng, &pool.inputs)])
        }
        // FMU states.
        850..=869 => Call::GetFMUstate(rng.random_range(0..SLOTS)),
        870..=884 => Call::SetFMUstate(rng.random_range(0..SLOTS)),
        885..=894 => Call::FreeFMUstate(rng.random_range(0..SLOTS)),
        895..=899 => Call::SerializedFMUstateSize(rng.random_range(0..SLOTS)),
        900..=909 => Call::SerializeFMUstate(rng.random_range(0..SLOTS)),
        910..=919 => Call::DeSerializeFMUstate {
            from: rng.random_range(0..SLOTS),
            into: rng.random_range(0..SLOTS),
            damage: pick(rng, &[Damage::None, Damage::None, Damage::None, Damage::Truncated, Damage::Flipped, Damage::Foreign]),
        },
        // Derivatives.
        920..=929 => {
            let vrs = pool.some_vrs(rng, VariableType::Real);
            let orders = vrs.iter().map(|_| pick(rng, &[1, 1, 1, 0, 2])).collect();
            let values = vrs.iter().map(|_| pick(rng, &[0.1, -2.0, f64::NAN])).collect();
            Call::SetRealInputDerivatives { vrs, orders, values }
        }
        930..=939 => {
            let vrs = pool.some_vrs(rng, VariableType::Real);
            let orders = vrs.iter().map(|_| pick(rng, &[1, 1, 1, 0, 2])).collect();
            Call::GetRealOutputDerivatives { vrs, orders }
        }
        940..=944 => Call::GetDirectionalDerivative { unknowns: vec![pick(rng, &pool.outputs_real)], knowns: vec![pick(rng, &pool.inputs)], seed: vec![1.0] },
        // Status queries, and a step that is never pending.
        945..=954 => Call::GetStatus(pick(rng, &[DO_STEP_STATUS, PENDING_STATUS, LAST_SUCCESSFUL_TIME, TERMINATED, 42, -1])),
        955..=969 => Call::GetRealStatus(pick(rng, &[LAST_SUCCESSFUL_TIME, LAST_SUCCESSFUL_TIME, DO_STEP_STATUS, TERMINATED, 42])),
        970..=974 => Call::GetIntegerStatus(pick(rng, &[DO_STEP_STATUS, LAST_SUCCESSFUL_TIME])),
        975..=984 => Call::GetBooleanStatus(pick(rng, &[TERMINATED, TERMINATED, DO_STEP_STATUS])),
        985..=989 => Call::GetStringStatus(pick(rng, &[PENDING_STATUS, DO_STEP_STATUS])),
        _ => Call::CancelStep,
    }
}

trait WithValues {
    fn with_real_values(self, rng: &mut TestRng) -> Call;
    fn with_boolean_values(self, rng: &mut TestRng) -> Call;
}

impl WithValues for Call {
    fn with_real_values(self, rng: &mut TestRng) -> Call {
        match self {
            Call::SetReal(vrs, _) => {
                let values = vrs.iter().map(|_| pick(rng, &[0.0, -0.005, 0.01, 1.0, 11.0, -3e6, f64::NAN])).collect();
                Call::SetReal(vrs, values)
            }
            other => other,
        }
    }

    fn with_boolean_values(self, rng: &mut TestRng) -> Call {
        match self {
            Call::SetBoolean(vrs, _) => {
                let values = vrs.iter().map(|_| rng.random_bool(0.5)).collect();
                Call::SetBoolean(vrs, values)
            }
            other => other,
        }
    }
}

fn record(history: &mut VecDeque<String>, what: String) {
    if history.len() == 25 {
        history.pop_front();
    }
    history.push_back(what);
}

/// One instance under test with its model and its recent history.
struct Subject {
    inst: Option<Instance>,
    model: Model,
    slots: Slots,
    history: VecDeque<String>,
}

impl Subject {
    fn new() -> Subject {
        Subject { inst: None, model: Model::new(), slots: Slots::new(), history: VecDeque::new() }
    }

    fn drop_instance(&mut self) {
        if let Some(inst) = self.inst.take() {
            // fmi2FreeInstance frees the states the instance still holds.
            inst.free();
        }
        self.slots = Slots::new();
    }
}

fn fuzz(seed: u64, calls: u64) {
    let lib: Arc<FmuLibrary> = library();
    let pool = Pool::new();
    let mut seed_bytes = [0u8; 32];
    seed_bytes[..8].copy_from_slice(&seed.to_le_bytes());
    let mut rng = TestRng::from_seed(RngAlgorithm::ChaCha, &seed_bytes);
    let mut subjects = [Subject::new(), Subject::new()];
    let mut counts = std::collections::BTreeMap::<String, [u64; 3]>::new();
    for n in 0..calls {
        let who = rng.random_range(0..subjects.len());
        let (first, second) = subjects.split_at_mut(1);
        let (subject, other) = if who == 0 { (&mut first[0], &second[0]) } else { (&mut second[0], &first[0]) };
        let Some(inst) = subject.inst.as_ref() else {
            let logging = rng.random_bool(0.2);
            let inst = Instance::instantiate(&lib, &format!("fuzz {who}"), &guid(), None, false, logging).expect("fmi2Instantiate");
            subject.inst = Some(inst);
            subject.model = Model::new();
            record(&mut subject.history, format!("fmi2Instantiate(loggingOn = {logging})"));
            continue;
        };
        if rng.random_range(0..500) == 0 {
            record(&mut subject.history, "fmi2FreeInstance".into());
            subject.drop_instance();
            continue;
        }
        if rng.random_range(0..200) == 0 {
            // The other instance's FMU state (live, or NULL), as a master might mix them up.
            let mut foreign = pick(&mut rng, &other.slots.states);
            let what = format!("foreign FMU state {:p} in {:?}", foreign.0, subject.model.state);
            record(&mut subject.history, what.clone());
            inst.clear_logs();
            let statuses = [inst.set_fmu_state(foreign), inst.serialized_fmu_state_size(foreign).0, inst.free_fmu_state(&mut foreign)];
            let expected = if foreign.0.is_null() { [ERROR, ERROR, OK] } else { [ERROR; 3] };
            assert_eq!(statuses, expected, "seed {seed}, call {n}: {what}: {}", inst.log_text());
            continue;
        }
        let call = random_call(&mut rng, &pool, &subject.model);
        record(&mut subject.history, format!("{call:?} in {:?}", subject.model.state));
        match check(inst, &mut subject.slots, &mut subject.model, &call) {
            Ok(out) => {
                let c = counts.entry(format!("{:?}", call.function())).or_default();
                c[match out.status {
                    OK => 0,
                    ERROR => 2,
                    _ => 1,
                }] += 1;
            }
            Err(e) => panic!(
                "seed {seed}, call {n}, instance {who}: {e}\nlast calls of this instance:\n  {}",
                subject.history.iter().cloned().collect::<Vec<_>>().join("\n  ")
            ),
        }
    }
    for s in &mut subjects {
        s.drop_instance();
    }
    if std::env::var_os("FOOTCONTACT_FUZZ_REPORT").is_some() || calls > 100_000 {
        eprintln!("seed {seed}: {calls} calls; per function [ok, discard/warning, error]:");
        for (f, c) in &counts {
            eprintln!("  {f:<26} {c:?}");
        }
    }
    // The fuzzer must reach the deep states, not only bounce off the first call.
    let ok = |f: &str| counts.get(f).map_or(0, |c| c[0]);
    assert!(ok("DoStep") > calls / 50, "only {} good steps: {counts:?}", ok("DoStep"));
    assert!(ok("GetReal") > calls / 100 && ok("Terminate") > 0 && ok("ExitInitializationMode") > 0, "{counts:?}");
}

#[test]
fn random_call_sequences_match_the_model() {
    let calls = env_u64("FOOTCONTACT_FUZZ_CALLS", 100_000);
    let seed = env_u64("FOOTCONTACT_FUZZ_SEED", 1);
    fuzz(seed, calls);
}
