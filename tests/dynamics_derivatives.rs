//! The dynamics mode's analytic directional derivatives against central differences of the
//! engine's own outputs, on every sample of the bundled trial's first stance (0.267–1.0235 s, the
//! shank driving the chain as `tests/python/test_dynamics.py` does), for every Real output and
//! every input: both formulations with the foot-model paper's laws (Hunt–Crossley, Coulomb +
//! viscous with its transition), the OpenSim laws (Hertz, Hollars friction), the smooth laws
//! (natural coordinates) and the stateful elastic anchor (minimal).
//!
//! Rule, per output and input, as the contact mode's (`test_directional_derivatives.py`): the
//! analytic value equals the central difference (step 1e-6, then down to 1e-10 where it does
//! not, see [`STEPS`]) to [`RELATIVE`] × (1 + |central|) plus the outputs' rounding over the step; where the
//! forward and backward differences disagree (a kink within the step: contact onset, the clamp,
//! the friction transition, the anchor's stick limit) it must equal one of them, the derivative
//! of the branch the point lies on. The contact-mode inputs give exactly 0 here, and so does
//! every pair the model description does not declare a dependency.
//!
//! `cargo test --release --test dynamics_derivatives -- --nocapture` prints the agreement.
use footcontact::engine::Engine;
use model_description::{output_depends_on_input, value_reference, variables, Causality, Fmu, Key, VariableType};

fn vr(name: &str) -> u32 {
    value_reference(name).unwrap_or_else(|| panic!("no variable {name}"))
}

/// The trial's columns of the dynamics mode's 15 inputs, in the table's order.
const COLUMNS: [&str; 15] = [
    "knee_px", "knee_py", "knee_pz", "knee_vx", "knee_vy", "knee_vz", "tibia_qw", "tibia_qx", "tibia_qy", "tibia_qz", "tibia_wx", "tibia_wy", "tibia_wz", "ankle_angle", "ankle_speed",
];
/// The central differences' steps, the shorter ones where the longer fail (where an output
/// curves sharply: right after contact onset, the elastic anchor's trial force near 0).
const STEPS: [f64; 5] = [1e-6, 1e-7, 1e-8, 1e-9, 1e-10];
const FIRST: usize = 134;
const LAST: usize = 1647;

/// Agreement where the laws are smooth, relative (stateless laws): about 2x the largest
/// measured where the output is clearly smooth, 7.6e-7 (paper laws, natural coordinates;
/// minimal 7.4e-7, OpenSim laws 4.0e-7, smooth laws 6.9e-7).
const RELATIVE: f64 = 1.5e-6;
/// The elastic anchor's. Its friction curves sharply: where a sphere's trial force is small its
/// direction turns within ~1e-8 m, and the central differences' own error is what shows: 1.8e-3
/// at the first step where the one-sided differences agree (grf.force.z / knee.position.z at
/// t = 0.5195 s: analytic −7.670732e5, central −7.65669e5 at 1e-6, −7.670733e5 at 1e-7, the
/// one-sided differences converging on the analytic down to 1e-11). 1.5e-6 fails at 1e-10
/// on such a point (free moment at t = 0.3605 s, 1.8e-5): the asked agreement, 1e-4, is the
/// central differences' reach there, not the partials'.
const RELATIVE_ANCHOR: f64 = 1e-4;
/// Share of partials at a kink or needing a shorter step, about 2x the measured: stateless
/// 4.2e-5 (217 of 5.13 million, paper laws), the elastic anchor 3.5 % (64 000 + 115 627).
const IRREGULAR: f64 = 1e-4;
const IRREGULAR_ANCHOR: f64 = 0.07;
/// What the measured agreement takes for smooth: the one-sided differences at the first step
/// within this share of each other.
const CLEARLY_SMOOTH: f64 = 1e-5;
/// The outputs' rounding relative to their size (the natural coordinates' mass-matrix solve),
/// over the step.
const ROUNDING: f64 = 1e-13;

struct Trial {
    time: Vec<f64>,
    inputs: Vec<[f64; 15]>,
    mtp: Vec<(f64, f64)>,
}

fn trial() -> Trial {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/walking-overground/shank_right.csv")).expect("bundled trial");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let column = |c: &str| header.iter().position(|h| *h == c).unwrap_or_else(|| panic!("column {c}"));
    let index = COLUMNS.map(column);
    let (time, angle, speed) = (column("time"), column("mtp_angle"), column("mtp_speed"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().expect("number")).collect()).collect();
    Trial { time: rows.iter().map(|r| r[time]).collect(), inputs: rows.iter().map(|r| index.map(|i| r[i])).collect(), mtp: rows.iter().map(|r| (r[angle], r[speed])).collect() }
}

struct Configuration {
    name: &'static str,
    /// The relative agreement asked for (see [`RELATIVE`], [`RELATIVE_ANCHOR`]).
    relative: f64,
    /// At most this share of the partials at a kink or needing a shorter step.
    irregular: f64,
    integers: Vec<(&'static str, i32)>,
    reals: Vec<(&'static str, f64)>,
    preset: &'static str,
}

fn configurations() -> Vec<Configuration> {
    let paper = |name, formulation| Configuration {
        name,
        relative: RELATIVE,
        irregular: IRREGULAR,
        integers: vec![("dynamics.formulation", formulation), ("contact.normal_law", 1), ("contact.friction_law", 1)],
        reals: vec![("normal.hunt_crossley.stiffness", 4.0e4), ("normal.hunt_crossley.damping", 1.0e3), ("floor.height", 0.0352)],
        preset: "foot-model-paper-9",
    };
    vec![
        paper("paper laws, minimal", 1),
        paper("paper laws, natural", 2),
        Configuration { name: "OpenSim laws, minimal", relative: RELATIVE, irregular: IRREGULAR, integers: vec![("dynamics.formulation", 1), ("contact.normal_law", 3), ("contact.friction_law", 3)], reals: vec![("floor.height", 0.0352)], preset: "foot-model-paper-9" },
        Configuration {
            name: "smooth laws, natural",
            relative: RELATIVE,
            irregular: IRREGULAR,
            integers: vec![("dynamics.formulation", 2), ("contact.normal_law", 4), ("contact.friction_law", 5)],
            reals: vec![("normal.smooth.stiffness", 1e6), ("normal.smooth.dissipation", 2.0), ("floor.height", 0.0352)],
            preset: "foot-model-paper-9",
        },
        Configuration { name: "elastic anchor, minimal", relative: RELATIVE_ANCHOR, irregular: IRREGULAR_ANCHOR, integers: vec![("dynamics.formulation", 1), ("contact.normal_law", 1), ("contact.friction_law", 4)], reals: vec![("normal.hunt_crossley.stiffness", 4.0e4), ("normal.hunt_crossley.damping", 1.0e3), ("floor.height", 0.0352)], preset: "foot-model-paper-9" },
    ]
}

/// What one configuration's check found.
#[derive(Debug, Default)]
struct Agreement {
    checked: usize,
    /// Largest |analytic − central| / (1 + |central|) at the first step where the output is
    /// clearly smooth there (|forward − backward| ≤ [`CLEARLY_SMOOTH`] (1 + |central|)).
    relative: f64,
    /// Partials at a kink (one-sided agreement), and those that needed a shorter step.
    kinks: usize,
    refined: usize,
}

fn engine(c: &Configuration, trial: &Trial, drive: &[u32]) -> Engine {
    let mut e = Engine::new(Fmu::Dynamics);
    for (name, value) in &c.integers {
        e.set_integers(&[vr(name)], &[*value]).unwrap();
    }
    e.set_strings(&[vr("spheres.preset")], &[c.preset]).unwrap();
    for (name, value) in &c.reals {
        e.set_reals(&[vr(name)], &[*value]).unwrap();
    }
    e.set_reals(&[vr("mtp.start_angle"), vr("mtp.start_speed")], &[trial.mtp[FIRST].0, trial.mtp[FIRST].1]).unwrap();
    e.setup_experiment(trial.time[FIRST], None).unwrap();
    e.set_reals(drive, &trial.inputs[FIRST]).unwrap();
    e.exit_initialization().unwrap();
    e
}

fn outputs_at(e: &mut Engine, outputs: &[u32]) -> Vec<f64> {
    outputs.iter().map(|&o| e.get_real(o).unwrap()).collect()
}

fn check(c: &Configuration, trial: &Trial) -> Agreement {
    let drive: Vec<u32> = variables().iter().filter(|v| v.causality == Causality::Input && matches!(v.key, Key::Dynamics(_))).map(|v| v.value_reference).collect();
    assert_eq!(drive.len(), 15);
    let contact_inputs: Vec<u32> = variables().iter().filter(|v| v.causality == Causality::Input && !matches!(v.key, Key::Dynamics(_))).map(|v| v.value_reference).collect();
    let outputs: Vec<u32> = variables().iter().filter(|v| v.causality == Causality::Output && v.var_type == VariableType::Real).map(|v| v.value_reference).collect();
    let name = |vr: u32| &variables()[vr as usize].name;
    let mut e = engine(c, trial, &drive);
    let mut found = Agreement::default();
    let mut column = vec![0.0; outputs.len()];
    for k in FIRST..LAST {
        let x = trial.inputs[k];
        e.set_reals(&drive, &x).unwrap();
        let base = outputs_at(&mut e, &outputs);
        for &input in &contact_inputs {
            let refused = e.directional_derivative(&outputs, &[input], &[1.0], &mut column).unwrap_err();
            assert!(refused.message.contains("not a variable of FootDynamics"), "{}: d / d {}: {}", c.name, name(input), refused.message);
        }
        for (j, &input) in drive.iter().enumerate() {
            e.directional_derivative(&outputs, &[input], &[1.0], &mut column).unwrap();
            for (&o, &d) in outputs.iter().zip(&column) {
                let (ko, ki) = (variables()[o as usize].key, variables()[input as usize].key);
                assert!(d == 0.0 || output_depends_on_input(ko, ki), "{}: d {} / d {} = {d} but not declared", c.name, name(o), name(input));
            }
            let mut pending: Vec<usize> = (0..outputs.len()).collect();
            // The last step's one-sided differences: with this step's, extrapolated to h → 0
            // (their error is first order in h where the output curves sharply on one side).
            let mut previous = vec![(f64::NAN, f64::NAN); outputs.len()];
            for (attempt, h) in STEPS.into_iter().enumerate() {
                let moved = |e: &mut Engine, to: f64| {
                    e.set_reals(&[input], &[to]).unwrap();
                    outputs_at(e, &outputs)
                };
                let (up, down) = (x[j] + h, x[j] - h);
                let (plus, minus) = (moved(&mut e, up), moved(&mut e, down));
                e.set_reals(&[input], &[x[j]]).unwrap();
                pending.retain(|&o| {
                    let (forward, backward) = ((plus[o] - base[o]) / (up - x[j]), (base[o] - minus[o]) / (x[j] - down));
                    let central = 0.5 * (forward + backward);
                    let a = column[o];
                    let (scale, rounding) = (1.0 + central.abs(), ROUNDING * base[o].abs() / h);
                    let tol = c.relative * scale + rounding;
                    let smooth = (forward - backward).abs() <= tol;
                    let central_ok = (a - central).abs() <= tol;
                    let (last_forward, last_backward) = std::mem::replace(&mut previous[o], (forward, backward));
                    let limits = [forward, backward, (10.0 * forward - last_forward) / 9.0, (10.0 * backward - last_backward) / 9.0];
                    let ok = central_ok || (!smooth && limits.iter().any(|l| (a - l).abs() <= tol));
                    if attempt == 0 && (forward - backward).abs() <= CLEARLY_SMOOTH * scale {
                        found.relative = found.relative.max((a - central).abs() / scale);
                    }
                    if ok && !central_ok && attempt == 0 {
                        found.kinks += 1;
                    }
                    if !ok && attempt == 0 {
                        found.refined += 1;
                    }
                    if !ok && attempt == STEPS.len() - 1 {
                        panic!(
                            "{}, t = {}: d {} / d {}: analytic {a:e}, central {central:e} (forward {forward:e}, backward {backward:e}, step {h:e})",
                            c.name,
                            trial.time[k],
                            name(outputs[o]),
                            name(input)
                        );
                    }
                    !ok
                });
                if pending.is_empty() {
                    break;
                }
            }
            found.checked += outputs.len();
        }
        e.do_step(trial.time[k], trial.time[k + 1] - trial.time[k]).unwrap();
    }
    found
}

#[test]
fn the_analytic_derivatives_match_central_differences_on_every_sample() {
    let trial = trial();
    for c in configurations() {
        let found = check(&c, &trial);
        println!("{}: {found:?}", c.name);
        // A kink within the step is rare: the one-sided rule is not what passes the test.
        // A kink within the step is rare (the elastic anchor's stick limit less so): the
        // one-sided rule and the shorter steps are not what passes the test.
        assert!(((found.kinks + found.refined) as f64) < c.irregular * found.checked as f64, "{}: {found:?}", c.name);
    }
}

/// At contact onset (δ = 0 to rounding, the linear spring: its slope jumps from 0 to k there)
/// the derivative is that of the branch the point is on: 0 out of contact, the contact's slope
/// in it; the one-sided differences show the kink.
#[test]
fn at_contact_onset_the_derivative_is_the_branch_taken() {
    let trial = trial();
    let c = Configuration {
        name: "linear spring",
        relative: RELATIVE,
        irregular: IRREGULAR,
        integers: vec![("dynamics.formulation", 1), ("contact.normal_law", 2), ("contact.friction_law", 1)],
        reals: vec![("floor.height", 0.0352)],
        preset: "foot-model-paper-9",
    };
    let drive: Vec<u32> = variables().iter().filter(|v| v.causality == Causality::Input && matches!(v.key, Key::Dynamics(_))).map(|v| v.value_reference).collect();
    let mut e = engine(&c, &trial, &drive);
    let k = 600;
    let mut x = trial.inputs[k];
    e.set_reals(&drive, &x).unwrap();
    let (penetrations, forces): (Vec<u32>, Vec<u32>) = (1..=9).map(|n| (vr(&format!("sphere[{n}].penetration")), vr(&format!("sphere[{n}].normal_force")))).unzip();
    let deepest = (0..9).max_by(|&a, &b| e.get_real(penetrations[a]).unwrap().total_cmp(&e.get_real(penetrations[b]).unwrap())).unwrap();
    let depth = e.get_real(penetrations[deepest]).unwrap();
    assert!(depth > 1e-3, "the test needs a sphere in contact: {depth}");
    // Lift the knee until that sphere just touches (δ = 0 to rounding, either sign).
    let knee_y = drive[1];
    x[1] += depth;
    e.set_reals(&drive, &x).unwrap();
    let at = e.get_real(penetrations[deepest]).unwrap();
    assert!(at.abs() < 1e-15, "{at}");
    let mut d = [0.0];
    e.directional_derivative(&[forces[deepest]], &[knee_y], &[1.0], &mut d).unwrap();
    let h = 1e-7;
    let mut at_y = |y: f64| {
        e.set_reals(&[knee_y], &[y]).unwrap();
        e.get_real(forces[deepest]).unwrap()
    };
    let (base, up, down) = (at_y(x[1]), at_y(x[1] + h), at_y(x[1] - h));
    let (forward, backward) = ((up - base) / h, (base - down) / h);
    // Lifting the knee takes the sphere out of contact; lowering it presses it in at k δ.
    assert!(forward.abs() < 1e-3 && backward < -1e3, "forward {forward}, backward {backward}");
    let expected = if at > 0.0 { backward } else { 0.0 };
    assert!((d[0] - expected).abs() <= 1e-6 * (1.0 + expected.abs()), "δ = {at:e}: analytic {}, the branch's {expected}", d[0]);
}


/// At the friction transition (slip speed = v_t0 to rounding; Coulomb + viscous: the Coulomb
/// term's slope in the slip speed drops from μ f_n / v_t0 to 0 there) the derivative is one
/// branch's: the ramp's below v_t0, the saturated term's from v_t0 on.
#[test]
fn at_the_friction_transition_the_derivative_is_a_branch() {
    let trial = trial();
    let c = configurations().into_iter().next().expect("paper laws, minimal");
    let drive: Vec<u32> = variables().iter().filter(|v| v.causality == Causality::Input && matches!(v.key, Key::Dynamics(_))).map(|v| v.value_reference).collect();
    let mut e = engine(&c, &trial, &drive);
    let k = 600;
    for s in FIRST..k {
        e.set_reals(&drive, &trial.inputs[s]).unwrap();
        e.do_step(trial.time[s], trial.time[s + 1] - trial.time[s]).unwrap();
    }
    e.set_reals(&drive, &trial.inputs[k]).unwrap();
    // Every sphere below a transition of 10 m/s: the Coulomb term is μ f_n v / v_t0.
    let (transition, mu) = (vr("friction.coulomb_viscous.transition_velocity"), 0.8);
    e.set_reals(&[transition, vr("friction.coulomb_viscous.coulomb")], &[10.0, mu]).unwrap();
    let term = |n: usize| vr(&format!("sphere[{n}].friction_term.coulomb"));
    let loaded = (1..=9).max_by(|&a, &b| e.get_real(vr(&format!("sphere[{a}].normal_force"))).unwrap().total_cmp(&e.get_real(vr(&format!("sphere[{b}].normal_force"))).unwrap())).unwrap();
    let f_n = e.get_real(vr(&format!("sphere[{loaded}].normal_force"))).unwrap();
    let speed = e.get_real(term(loaded)).unwrap() * 10.0 / (mu * f_n);
    assert!(f_n > 10.0 && speed > 1e-3, "the test needs a loaded, slipping sphere: f_n {f_n}, slip {speed}");
    e.set_reals(&[transition], &[speed]).unwrap();
    let knee_vx = drive[3];
    let mut d = [0.0];
    e.directional_derivative(&[term(loaded)], &[knee_vx], &[1.0], &mut d).unwrap();
    let (x, h) = (trial.inputs[k][3], 1e-7);
    let mut at = |v: f64| {
        e.set_reals(&[knee_vx], &[v]).unwrap();
        e.get_real(term(loaded)).unwrap()
    };
    let (base, up, down) = (at(x), at(x + h), at(x - h));
    let (forward, backward) = ((up - base) / h, (base - down) / h);
    assert!((forward - backward).abs() > 0.1 * forward.abs().max(backward.abs()), "no kink: forward {forward}, backward {backward}");
    let branch = |one_sided: f64| (d[0] - one_sided).abs() <= 1e-5 * (1.0 + one_sided.abs());
    assert!(branch(forward) || branch(backward), "analytic {}, forward {forward}, backward {backward}", d[0]);
    println!("slip {speed} m/s = v_t0: analytic {:e} (forward {forward:e}, backward {backward:e})", d[0]);
}
