//! Creep under a steady sideways push (DESIGN §1.4): a foot pressed into the floor with 800 N
//! and pushed sideways with half its static friction limit. The regularised laws must slip to
//! make friction, so the foot creeps at a steady speed; the elastic-anchor law holds it at a
//! fixed elastic deflection. Above the static limit the anchor law slides with the kinetic force.
//!
//! The foot: four Hertz spheres (OpenSim law, R = 2 cm) at the corners of the hindfoot, held at
//! the penetration that carries 800 N (so the normal load is exactly 800 N throughout); its
//! horizontal motion x(t) (mass 1.2 kg) is integrated by backward Euler, the friction of the
//! new position and velocity found by bisection (every law here opposes the slip monotonically),
//! so the stiff Stribeck law (v_th = 1e-6 m/s) is integrated as stably as the others.

use footcontact::contact::{
    friction_study_table_1, ContactModel, ContactResult, ContactState, ElasticAnchor, Floor, FootKinematics, FrictionLaw,
    NormalLaw, Segment, SegmentKinematics, Sphere, UpAxis, Vec3,
};

const LOAD: f64 = 800.0;
const RADIUS: f64 = 0.02;
const MASS: f64 = 1.2;
const DT: f64 = 1e-3;

fn hertz() -> NormalLaw {
    NormalLaw::OpenSimHertz { modulus: 1e6, dissipation: 0.0 }
}

fn anchor_law() -> ElasticAnchor {
    ElasticAnchor { static_coefficient: 0.8, kinetic_coefficient: 0.6, stiffness: 2e5, damping: 500.0 }
}

fn model(friction: FrictionLaw) -> ContactModel {
    let spheres = [(-0.05, -0.03), (-0.05, 0.03), (0.05, -0.03), (0.05, 0.03)]
        .iter()
        .enumerate()
        .map(|(i, &(x, z))| Sphere::new(format!("corner {i}"), Segment::Hindfoot, Vec3::new(x, RADIUS, z), RADIUS))
        .collect();
    let floor = Floor { height: 0.0, up: UpAxis::Y, belt_velocity: Vec3::zeros() };
    ContactModel::new(spheres, hertz(), friction, floor, 1.0).unwrap()
}

/// Penetration at which each sphere carries LOAD / 4: f = (√2/3) E √R δ^1.5.
fn penetration() -> f64 {
    (LOAD / 4.0 / ((2f64.sqrt() / 3.0) * 1e6 * RADIUS.sqrt())).powf(2.0 / 3.0)
}

fn foot(x: f64, v: f64) -> FootKinematics {
    let mut hindfoot = SegmentKinematics::at_rest(Vec3::new(x, -penetration(), 0.0));
    hindfoot.velocity = Vec3::new(v, 0.0, 0.0);
    // The toes carry no spheres here; they hover.
    FootKinematics { hindfoot, toes: SegmentKinematics::at_rest(Vec3::new(x + 0.2, 0.5, 0.0)) }
}

struct Run {
    /// x at 1 s, 5 s and 10 s.
    at_1: f64,
    at_5: f64,
    at_10: f64,
    last: ContactResult,
}

/// Pushes the foot with `push` N along +x for 10 s from rest.
fn push(model: &ContactModel, push: f64) -> Run {
    let (mut x, mut v) = (0.0, 0.0);
    let mut state = ContactState::default();
    let mut result = ContactResult::default();
    model.evaluate_stateful(&foot(x, v), &mut state, &mut result);
    let mut trial = |x_new: f64, v_new: f64, state: &ContactState, result: &mut ContactResult| {
        let mut s = *state;
        model.evaluate_stateful(&foot(x_new, v_new), &mut s, result);
        s
    };
    let (mut at_1, mut at_5) = (0.0, 0.0);
    let steps = (10.0 / DT).round() as usize;
    for n in 1..=steps {
        // Residual of backward Euler, increasing in v_new: m (v_new − v)/dt − push − F_x(x + dt v_new, v_new).
        let residual = |v_new: f64, result: &mut ContactResult, trial: &mut dyn FnMut(f64, f64, &ContactState, &mut ContactResult) -> ContactState| {
            trial(x + DT * v_new, v_new, &state, result);
            MASS * (v_new - v) / DT - push - result.ground.force.x
        };
        let (mut lo, mut hi) = (v - 2e3 * DT, v + 2e3 * DT);
        assert!(residual(lo, &mut result, &mut trial) < 0.0 && residual(hi, &mut result, &mut trial) > 0.0);
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if residual(mid, &mut result, &mut trial) > 0.0 {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        v = 0.5 * (lo + hi);
        x += DT * v;
        state = trial(x, v, &state, &mut result);
        if n == steps / 10 {
            at_1 = x;
        }
        if n == steps / 2 {
            at_5 = x;
        }
    }
    Run { at_1, at_5, at_10: x, last: result }
}

/// Whitespace collapsed to single spaces (the docs wrap their sentences anywhere).
fn flat(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// docs/validation.md's "## Creep" section, flattened.
fn creep_section() -> String {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/validation.md")).expect("docs/validation.md");
    let start = doc.find("## Creep").expect("docs/validation.md: no \"## Creep\" section");
    let rest = &doc[start..];
    flat(&rest[..rest[2..].find("\n## ").map_or(rest.len(), |e| e + 2)])
}

#[test]
fn the_anchor_law_holds_a_pushed_foot_still_where_the_regularised_laws_creep() {
    let opensim = FrictionLaw::OpenSim { static_coefficient: 0.8, dynamic_coefficient: 0.8, viscous_coefficient: 0.5, transition_velocity: 0.2 };
    let coulomb_viscous = FrictionLaw::CoulombViscous { coulomb: 0.8, viscous: 0.0, transition_velocity: 0.05 };
    // (law, its static coefficient: the largest friction it gives per unit normal force)
    let regularised = [("opensim", opensim, 0.8), ("coulomb_viscous", coulomb_viscous, 0.8), ("stribeck", friction_study_table_1(), 0.25 * 1.2)];
    let mut crept = Vec::new();
    for (name, law, mu_s) in regularised {
        let run = push(&model(law), 0.5 * mu_s * LOAD);
        eprintln!("{name}: x(1 s) = {:.3e} m, x(5 s) = {:.3e} m, x(10 s) = {:.3e} m", run.at_1, run.at_5, run.at_10);
        // Creep: a steady slip speed, the displacement growing in proportion to time.
        assert!(run.at_10 > 1e-6, "{name} creeps: {}", run.at_10);
        let speed_late = (run.at_10 - run.at_5) / 5.0;
        let speed_mid = (run.at_5 - run.at_1) / 4.0;
        assert!((speed_late - speed_mid).abs() < 0.01 * speed_late, "{name}: steady creep {speed_mid} vs {speed_late} m/s");
        crept.push(run.at_10);
    }

    let run = push(&model(FrictionLaw::ElasticAnchor(anchor_law())), 0.5 * 0.8 * LOAD);
    eprintln!("elastic_anchor: x(1 s) = {:.3e} m, x(5 s) = {:.3e} m, x(10 s) = {:.3e} m", run.at_1, run.at_5, run.at_10);
    // Held by four springs at the deflection push / 4k, and not moving on.
    let deflection = 0.5 * 0.8 * LOAD / (4.0 * anchor_law().stiffness);
    assert!(run.at_10.abs() < 1e-3, "{}", run.at_10);
    assert!((run.at_10 - deflection).abs() < 1e-9, "{} vs {deflection}", run.at_10);
    assert!((run.at_10 - run.at_1).abs() < 1e-12, "no creep from 1 s on: {} → {}", run.at_1, run.at_10);
    assert!((run.last.ground.force.x + 0.5 * 0.8 * LOAD).abs() < 1e-6, "friction balances the push: {}", run.last.ground.force.x);

    // docs/validation.md quotes these displacements at x(10 s), at the precision it gives them.
    let quoted = format!(
        "the OpenSim law creeps {:.2} m, Coulomb + viscous {:.2} m, Stribeck (Table 1) {:.0} µm, each growing in proportion to time; the elastic anchor {:.2} mm,",
        crept[0],
        crept[1],
        1e6 * crept[2],
        1e3 * run.at_10
    );
    let doc = creep_section();
    assert!(doc.contains(&quoted), "docs/validation.md \"## Creep\" should say:\n  {quoted}\nit says:\n  {doc}");
}

#[test]
fn above_the_static_limit_the_anchor_law_slides_with_the_kinetic_force() {
    let law = anchor_law();
    let pushed = 1.1 * law.static_coefficient * LOAD;
    let run = push(&model(FrictionLaw::ElasticAnchor(law)), pushed);
    let kinetic = law.kinetic_coefficient * LOAD;
    let friction = run.last.ground.force.x;
    eprintln!("elastic_anchor above the limit: x(10 s) = {:.1} m, friction {friction:.6} N (kinetic {kinetic} N)", run.at_10);
    assert!((friction + kinetic).abs() < 1e-9 * kinetic, "{friction} vs -{kinetic}");
    assert!(run.last.sphere_results().iter().all(|s| (s.friction.magnitude() - kinetic / 4.0).abs() < 1e-9));
    // It accelerates under push − μ_k F_n: x ≈ ½ a t² once sliding.
    let a = (pushed - kinetic) / MASS;
    assert!((run.at_10 - 0.5 * a * 100.0).abs() < 0.01 * 0.5 * a * 100.0, "{} vs {}", run.at_10, 0.5 * a * 100.0);
}
