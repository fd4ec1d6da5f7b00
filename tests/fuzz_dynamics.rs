//! A randomized master for the forward-dynamics mode, at the engine (no FFI): instances of
//! both formulations and several friction laws, driven by the bundled trial's shank with
//! random communication steps, input slopes, output reads and derivatives, parameter changes,
//! bad values (NaN, ±inf, 1e300, a zero quaternion, wrong times and steps), zero steps,
//! directional derivatives and FMU-state round trips. Properties checked on every call:
//! - nothing panics; every value returned is finite;
//! - a refused call changes nothing (the outputs read the same, bit for bit, as before it), and
//!   neither does a zero step or a directional derivative that goes through;
//! - a state restored from bytes continues bit-identically to the instance it was saved from.
//!
//! `cargo test --release --test fuzz_dynamics` runs 40 instances of 400 calls (seed 1);
//! `FOOTCONTACT_FUZZ_INSTANCES=400 FOOTCONTACT_FUZZ_SEED=2 cargo test --release --test fuzz_dynamics`
//! a longer one. A failure names the seed, the instance and the call.
use footcontact::engine::{saved_state, Engine};
use model_description::{value_reference, variables, Causality, Fmu, Key, VariableType};
use proptest::prelude::RngExt;
use proptest::test_runner::{RngAlgorithm, TestRng};

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().map_or(default, |v| v.parse().unwrap_or_else(|_| panic!("{name} = {v} is not a number")))
}

fn vr(name: &str) -> u32 {
    value_reference(name).unwrap_or_else(|| panic!("no variable {name}"))
}

/// The trial's columns of the dynamics mode's 15 inputs, in the table's order (knee position
/// and velocity, shank orientation w..z and angular velocity, ankle angle and speed).
const COLUMNS: [&str; 15] = [
    "knee_px", "knee_py", "knee_pz", "knee_vx", "knee_vy", "knee_vz", "tibia_qw", "tibia_qx", "tibia_qy", "tibia_qz", "tibia_wx", "tibia_wy", "tibia_wz", "ankle_angle", "ankle_speed",
];

/// The trial's driving inputs per sample (0.5 ms apart from t = 0.2 s).
fn trial() -> Vec<[f64; 15]> {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/walking-overground/shank_right.csv")).expect("bundled trial");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let index = COLUMNS.map(|c| header.iter().position(|h| *h == c).unwrap_or_else(|| panic!("column {c}")));
    lines.map(|l| {
        let row: Vec<f64> = l.split(',').map(|v| v.parse().expect("number")).collect();
        index.map(|i| row[i])
    })
    .collect()
}

/// The outputs compared bit for bit (each read may also be refused, which must repeat too).
fn snapshot(e: &mut Engine, outputs: &[u32]) -> Vec<Result<u64, String>> {
    outputs.iter().map(|&o| e.get_real(o).map(f64::to_bits).map_err(|err| err.message)).collect()
}

/// One random call on `e` (and, identically, on `twin` if there is one).
#[derive(Debug)]
enum Call {
    Inputs(Vec<f64>),
    Slopes(Vec<u32>, Vec<f64>),
    Step(f64, f64),
    Parameter(u32, f64),
    Derivatives(Vec<u32>, Vec<i32>),
    /// A zero communication step at `t` (evaluates in place).
    ZeroStep(f64),
    Directional(Vec<u32>, Vec<u32>, Vec<f64>),
}

fn apply(e: &mut Engine, call: &Call, inputs: &[u32]) -> Result<(), String> {
    let r = match call {
        Call::Inputs(values) => e.set_reals(inputs, values),
        Call::Slopes(vrs, values) => e.set_input_derivatives(vrs, &vec![1; vrs.len()], values),
        Call::Step(t, h) => e.do_step(*t, *h),
        Call::Parameter(vr, value) => e.set_reals(&[*vr], &[*value]),
        Call::Derivatives(vrs, orders) => {
            let mut d = vec![0.0; vrs.len()];
            let r = e.output_derivatives(vrs, orders, &mut d);
            if r.is_ok() {
                assert!(d.iter().all(|x| x.is_finite()), "output derivatives {d:?}");
            }
            r
        }
        Call::ZeroStep(t) => e.zero_step(*t),
        Call::Directional(unknowns, knowns, seed) => {
            let mut d = vec![0.0; unknowns.len()];
            let r = e.directional_derivative(unknowns, knowns, seed, &mut d);
            if r.is_ok() {
                assert!(d.iter().all(|x| x.is_finite()), "directional derivatives {d:?}");
            }
            r
        }
    };
    r.map_err(|err| err.message)
}

#[test]
fn random_masters_of_the_dynamics_mode() {
    let seed = env_u64("FOOTCONTACT_FUZZ_SEED", 1);
    let instances = env_u64("FOOTCONTACT_FUZZ_INSTANCES", 40);
    let calls = env_u64("FOOTCONTACT_FUZZ_CALLS", 400);
    let mut rng = TestRng::from_seed(RngAlgorithm::ChaCha, &{
        let mut s = [0u8; 32];
        s[..8].copy_from_slice(&seed.to_le_bytes());
        s
    });
    let trial = trial();
    let inputs: Vec<u32> = variables().iter().filter(|v| v.causality == Causality::Input && matches!(v.key, Key::Dynamics(_))).map(|v| v.value_reference).collect();
    assert_eq!(inputs.len(), COLUMNS.len());
    let real_outputs: Vec<u32> = variables().iter().filter(|v| v.causality == Causality::Output && v.var_type == VariableType::Real).map(|v| v.value_reference).collect();
    let watched: Vec<u32> = ["grf.force.y", "grf.mean_force.x", "mtp.angle", "mtp.speed", "knee.force.y", "knee.moment.z", "energy.kinetic", "energy.dissipated_friction", "toes.force.x"].iter().map(|n| vr(n)).collect();
    let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e300];
    let (mut refused, mut steps, mut twins) = (0u64, 0u64, 0u64);
    for instance in 0..instances {
        let context = |call: u64, setup: &str| format!("seed {seed}, instance {instance} ({setup}), call {call}");
        let formulation = if rng.random_range(0..5) == 0 { 2 } else { 1 };
        let friction = *[1, 3, 4].get(rng.random_range(0..3)).unwrap();
        let friction = if formulation == 2 && friction == 4 { 1 } else { friction };
        let preset = ["foot-model-paper-9", "opensim-moco-6"][rng.random_range(0..2)];
        let mut k = rng.random_range(100..3000usize);
        let setup = format!("formulation {formulation}, friction law {friction}, {preset}, from sample {k}");
        let mut e = Engine::new(Fmu::Dynamics);
        e.set_integers(&[vr("dynamics.formulation"), vr("contact.friction_law")], &[formulation, friction]).unwrap();
        e.set_strings(&[vr("spheres.preset")], &[preset]).unwrap();
        let floor = if preset == "foot-model-paper-9" { 0.035 } else { -0.0075 };
        e.set_reals(&[vr("floor.height")], &[floor]).unwrap();
        if preset == "foot-model-paper-9" {
            e.set_integers(&[vr("contact.normal_law")], &[1]).unwrap();
            e.set_reals(&[vr("normal.hunt_crossley.stiffness"), vr("normal.hunt_crossley.damping")], &[4e4, 1e3]).unwrap();
        }
        let t0 = 0.2 + 0.0005 * k as f64;
        e.setup_experiment(t0, None).unwrap();
        e.set_reals(&inputs, &trial[k]).unwrap();
        e.exit_initialization().unwrap_or_else(|err| panic!("{}: {}", context(0, &setup), err.message));
        let mut twin: Option<(Engine, u64)> = None;
        for n in 1..=calls {
            let t = e.time();
            let call = match rng.random_range(0..100) {
                0..=34 => {
                    let mut values = trial[k.min(trial.len() - 1)].to_vec();
                    if rng.random_range(0..20) == 0 {
                        let i = rng.random_range(0..15);
                        values[i] = bad[rng.random_range(0..bad.len())];
                    } else if rng.random_range(0..40) == 0 {
                        values[6..10].fill(0.0); // a zero quaternion: refused when used
                    }
                    Call::Inputs(values)
                }
                35..=44 => {
                    let speeds = [vr("knee.velocity.x"), vr("knee.velocity.y"), vr("shank.angular_velocity.z"), vr("ankle.speed")];
                    let values = speeds.iter().map(|_| if rng.random_range(0..10) == 0 { bad[rng.random_range(0..bad.len())] } else { rng.random_range(-20.0..20.0) }).collect();
                    Call::Slopes(speeds.to_vec(), values)
                }
                45..=79 => {
                    let h = [0.0005, 0.0005, 0.001, 0.002, 1e-5, 0.01][rng.random_range(0..6)];
                    let (t, h) = match rng.random_range(0..30) {
                        0 => (t + 0.1, h),
                        1 => (t, -h),
                        2 => (t, f64::NAN),
                        _ => (t, h),
                    };
                    Call::Step(t, h)
                }
                80..=89 => {
                    let (name, range) = [("floor.height", (-0.05, 0.08)), ("friction.coulomb_viscous.coulomb", (0.0, 1.5)), ("friction.opensim.dynamic", (0.0, 1.0))][rng.random_range(0..3)];
                    let value = if rng.random_range(0..5) == 0 { bad[rng.random_range(0..bad.len())] } else { rng.random_range(range.0..range.1) };
                    Call::Parameter(vr(name), value)
                }
                90..=92 => Call::ZeroStep(if rng.random_range(0..5) == 0 { t + 0.01 } else { t }),
                93..=95 => {
                    let unknowns: Vec<u32> = (0..4).map(|_| real_outputs[rng.random_range(0..real_outputs.len())]).collect();
                    let knowns: Vec<u32> = (0..3).map(|_| inputs[rng.random_range(0..inputs.len())]).collect();
                    let seed = knowns.iter().map(|_| if rng.random_range(0..20) == 0 { f64::NAN } else { rng.random_range(-1.0..1.0) }).collect();
                    Call::Directional(unknowns, knowns, seed)
                }
                _ => {
                    let vrs: Vec<u32> = (0..4).map(|_| real_outputs[rng.random_range(0..real_outputs.len())]).collect();
                    let orders = vrs.iter().map(|_| if rng.random_range(0..15) == 0 { 2 } else { 1 }).collect();
                    Call::Derivatives(vrs, orders)
                }
            };
            let before = snapshot(&mut e, &watched);
            let result = apply(&mut e, &call, &inputs);
            match &result {
                Ok(()) => {
                    if let Call::Step(_, h) = call {
                        steps += 1;
                        k += (h / 0.0005).round() as usize;
                    }
                    if matches!(call, Call::ZeroStep(_) | Call::Directional(..)) {
                        assert_eq!(snapshot(&mut e, &watched), before, "{}: {call:?} changed the outputs", context(n, &setup));
                        assert_eq!(e.time(), t, "{}: {call:?} moved the time", context(n, &setup));
                    }
                }
                Err(message) => {
                    refused += 1;
                    assert!(!message.is_empty());
                    assert_eq!(snapshot(&mut e, &watched), before, "{}: a refused call changed the outputs ({message})", context(n, &setup));
                }
            }
            // Every value read is finite (or refused with a message).
            for &o in &watched {
                if let Ok(x) = e.get_real(o) {
                    assert!(x.is_finite(), "{}: output {o} = {x}", context(n, &setup));
                }
            }
            if let Some((copy, since)) = twin.as_mut() {
                let twin_result = apply(copy, &call, &inputs);
                assert_eq!(twin_result.is_ok(), result.is_ok(), "{}: the restored copy (from call {since}) answered differently", context(n, &setup));
                assert_eq!(snapshot(copy, &watched), snapshot(&mut e, &watched), "{}: the restored copy (from call {since}) diverged after {call:?}", context(n, &setup));
            }
            if rng.random_range(0..60) == 0 {
                let (copy, _) = saved_state::decode(&saved_state::encode(&e, 0)).unwrap_or_else(|err| panic!("{}: {}", context(n, &setup), err.message));
                twin = Some((copy, n));
                twins += 1;
            }
        }
    }
    println!("{instances} instances x {calls} calls: {steps} steps, {refused} calls refused, {twins} restored copies followed");
    assert!(steps > instances * calls / 5 && refused > instances && twins > instances / 2, "the mix is too thin: {steps} steps, {refused} refused, {twins} copies");
}
