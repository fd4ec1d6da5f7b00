//! Checks against independent references: the rigid-body kinetic energy, a 1-DOF integration
//! of the toes pendulum, energy conservation of a dropped foot, the OpenSim chain of the
//! bundled trial, and convergence with the step size.
use std::collections::HashMap;

use nalgebra::{DVector, Matrix3, Unit};

use super::body::Body;
use super::drive::{DriveSample, Extrapolated, Hermite};
use super::chain::{ChainGeometry, FootParameters, Formulation, MtpJoint, SegmentInertia};
use super::foot::FootDynamics;
use super::model::{add_contact_forces, Coordinates, FootModel};
use super::snapshot::DynamicsSnapshot;
use super::integrator::{Integrator, IntegratorSettings, State};
use super::natural_coordinates::{Element, EntityKind};
use super::system::{Forcing, SystemBuilder};
use super::torsional_spring::TorsionalSpringDamper;
use crate::contact::{ContactModel, ContactResult, Floor, FrictionLaw, NormalLaw, Quaternion, Segment, Sphere, UpAxis, Vec3};

fn bundled_inertias() -> (SegmentInertia, SegmentInertia, SegmentInertia) {
    let diag = |a: f64, b: f64, c: f64| Matrix3::from_diagonal(&Vec3::new(a, b, c));
    let shank = SegmentInertia { mass: 4.1990359901, com: Vec3::new(0.0, -0.1867, 0.0), inertia: diag(0.0570819727, 0.005776152, 0.0578747779) };
    let calcn = SegmentInertia { mass: 1.41572353, com: Vec3::new(0.1, 0.03, 0.0), inertia: diag(0.0015856104, 0.0044170574, 0.0046435732) };
    let talus = SegmentInertia { mass: 0.1132578824, com: ChainGeometry::bundled_subject().ankle_in_hindfoot, inertia: diag(0.0011325788, 0.0011325788, 0.0011325788) };
    let toes = SegmentInertia { mass: 0.2453165733, com: Vec3::new(0.0346, 0.006, -0.0175), inertia: diag(0.0007140909, 0.0008273488, 0.0011325788) };
    (shank, calcn.combined(&talus), toes)
}

fn parameters(mtp: MtpJoint, integrator: IntegratorSettings, formulation: Formulation) -> FootParameters {
    let (shank, hindfoot, toes) = bundled_inertias();
    FootParameters { geometry: ChainGeometry::bundled_subject(), shank, hindfoot, toes, mtp, gravity: 9.81, integrator, formulation }
}

/// Both formulations: every check of the dynamics runs on each.
const FORMULATIONS: [Formulation; 2] = [Formulation::Minimal, Formulation::Natural];

fn floor(height: f64) -> Floor {
    Floor { height, up: UpAxis::Y, belt_velocity: Vec3::zeros() }
}

fn no_friction() -> FrictionLaw {
    FrictionLaw::CoulombViscous { coulomb: 0.0, viscous: 0.0, transition_velocity: 0.05 }
}

#[test]
fn kinetic_energy_of_a_body_is_the_rigid_body_value() {
    // Independent reference: ½ m v_G² + ½ ωᵀ I_G ω for a body with a general inertia.
    let mut b = SystemBuilder::new(Vec3::zeros());
    let (p0, p1, u, v) = (b.point("p0"), b.point("p1"), b.unit_vector("u"), b.unit_vector("v"));
    let inertia = Matrix3::new(0.02, 0.003, -0.001, 0.003, 0.015, 0.002, -0.001, 0.002, 0.01);
    let com = Vec3::new(0.05, -0.02, 0.01);
    let u_local = Vec3::new(0.0, 0.6, 0.8);
    let v_local = Vec3::new(1.0, 0.0, 0.0);
    let (x0, x1) = (Vec3::new(-0.1, 0.02, 0.0), Vec3::new(0.2, -0.01, 0.03));
    let body = Body::new(
        "b",
        1.7,
        com,
        inertia,
        vec![(p0, EntityKind::Point, x0), (p1, EntityKind::Point, x1), (u, EntityKind::UnitVector, u_local), (v, EntityKind::UnitVector, v_local)],
        p0,
        [Element::Segment { from: p0, to: p1 }, Element::Vector(u), Element::Vector(v)],
    )
    .unwrap();
    b.body(body);
    let system = b.build().unwrap();
    let rotation = Quaternion::from_axis_angle(&Unit::new_normalize(Vec3::new(0.3, -1.0, 0.4)), 0.9).to_rotation_matrix().into_inner();
    let origin = Vec3::new(0.3, 0.5, -0.2);
    let (velocity, omega) = (Vec3::new(0.4, -1.2, 0.7), Vec3::new(2.0, -3.0, 5.0));
    let n = system.coordinate_count();
    let (mut q, mut qd) = (DVector::zeros(n), DVector::zeros(n));
    for (e, x) in [(p0, x0), (p1, x1)] {
        let r = rotation * x;
        e.set(&mut q, &(origin + r));
        e.set(&mut qd, &(velocity + omega.cross(&r)));
    }
    for (e, x) in [(u, u_local), (v, v_local)] {
        let r = rotation * x;
        e.set(&mut q, &r);
        e.set(&mut qd, &omega.cross(&r));
    }
    let g = rotation * com;
    let v_g = velocity + omega.cross(&g);
    let i_ground = rotation * inertia * rotation.transpose();
    let expected = 0.5 * 1.7 * v_g.norm_squared() + 0.5 * omega.dot(&(i_ground * omega));
    let ke = system.kinetic_energy(&qd);
    assert!((ke - expected).abs() < 1e-12 * expected, "{ke} vs {expected}");
    assert!(system.residual_norm(&q) < 1e-15);
    // Frame recovered from the coordinates.
    let k = system.bodies[0].kinematics(&q, &qd);
    assert!((k.orientation.to_rotation_matrix().into_inner() - rotation).abs().max() < 1e-14);
    assert!((k.position - origin).norm() < 1e-15 && (k.velocity - velocity).norm() < 1e-14);
    assert!((k.angular_velocity - omega).norm() < 1e-13);
}

/// A drive holding the shank still: knee at `knee`, shank upright, ankle angle fixed.
fn still(knee: Vec3, ankle_angle: f64) -> Extrapolated {
    Extrapolated { start: 0.0, sample: DriveSample::new(knee, Vec3::zeros(), Quaternion::identity(), Vec3::zeros(), ankle_angle, 0.0) }
}

fn far_floor_model(mtp: MtpJoint, settings: IntegratorSettings, formulation: Formulation) -> FootModel {
    let contact = ContactModel::new(crate::contact::sphere_preset("foot-model-paper-9").unwrap(), NormalLaw::HuntCrossley { stiffness: 1e6, exponent: 1.5, damping: 0.0 }, no_friction(), floor(-10.0), 1.0).unwrap();
    FootModel::new(parameters(mtp, settings, formulation), contact).unwrap()
}

/// The toes as a 1-DOF pendulum about the fixed MTP axis (ground z here), RK4 with a small
/// step: I θ̈ = τ_gravity(θ) − k (θ − θ₀) − c θ̇, with I the toes' moment of inertia about the
/// axis and the COM rotating with θ.
fn pendulum_reference(mtp: MtpJoint, theta0: f64, omega0: f64, duration: f64, dt: f64, gravity: f64) -> Vec<(f64, f64)> {
    let (_, _, toes) = bundled_inertias();
    let d = toes.com;
    let axis = Vec3::z();
    let i_axis = axis.dot(&((toes.inertia + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * toes.mass) * axis));
    let accel = |theta: f64, omega: f64| {
        let r = Quaternion::from_axis_angle(&Vec3::z_axis(), theta) * d;
        let tau = r.cross(&Vec3::new(0.0, -gravity * toes.mass, 0.0)).z;
        (tau - mtp.stiffness * (theta - mtp.neutral_angle) - mtp.damping * omega) / i_axis
    };
    let (mut th, mut om, mut t) = (theta0, omega0, 0.0);
    let mut out = vec![(0.0, th)];
    let steps = (duration / dt).round() as usize;
    for _ in 0..steps {
        let (k1t, k1o) = (om, accel(th, om));
        let (k2t, k2o) = (om + 0.5 * dt * k1o, accel(th + 0.5 * dt * k1t, om + 0.5 * dt * k1o));
        let (k3t, k3o) = (om + 0.5 * dt * k2o, accel(th + 0.5 * dt * k2t, om + 0.5 * dt * k2o));
        let (k4t, k4o) = (om + dt * k3o, accel(th + dt * k3t, om + dt * k3o));
        th += dt / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t);
        om += dt / 6.0 * (k1o + 2.0 * k2o + 2.0 * k3o + k4o);
        t += dt;
        out.push((t, th));
    }
    out
}

#[test]
fn free_toes_pendulum_matches_a_minimal_coordinate_integration() {
    // Hindfoot held still with the ankle at 0 (MTP axis = ground z, horizontal), no contact,
    // a weak spring and no damping: the toes swing ±0.6 rad about the MTP under gravity.
    let mtp = MtpJoint { stiffness: 0.2, damping: 0.0, neutral_angle: 0.1 };
    let settings = IntegratorSettings { max_step: 5e-5, tolerance: f64::INFINITY, ..Default::default() };
    for formulation in FORMULATIONS {
    let model = far_floor_model(mtp, settings, formulation);
    let drive = still(Vec3::new(0.0, 0.5, 0.0), 0.0);
    let (theta0, omega0) = (0.6, -1.0);
    let mut foot = FootDynamics::new(model, 0.0, &drive, theta0, omega0).unwrap();
    let reference = pendulum_reference(mtp, theta0, omega0, 1.0, 1e-5, 9.81);
    let energy = |f: &FootDynamics| {
        let o = f.outputs();
        o.kinetic_energy + o.spring_energy + f.model.system.gravity_energy(&f.state().q)
    };
    let e0 = energy(&foot);
    let (mut max_error, mut max_energy_change, mut max_kinetic, mut max_residual) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
    for k in 1..=100 {
        let t = k as f64 * 0.01;
        foot.advance(&drive, t).unwrap();
        let o = foot.outputs();
        let expected = reference[k * 1000].1;
        max_error = max_error.max((o.mtp_angle - expected).abs());
        max_energy_change = max_energy_change.max((energy(&foot) - e0).abs());
        max_kinetic = max_kinetic.max(o.kinetic_energy);
        max_residual = max_residual.max(o.constraint_residual);
    }
    // The swing is real: amplitude well above the tolerance.
    let amplitude = reference.iter().map(|x| x.1).fold(f64::NEG_INFINITY, f64::max) - reference.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
    assert!(amplitude > 0.5, "amplitude {amplitude}");
    assert!(max_error < 1e-6, "{formulation:?}: MTP angle error {max_error:e} rad");
    // Energy relative to the energy exchanged (the peak kinetic energy).
    assert!(max_energy_change < 1e-6 * max_kinetic, "{formulation:?}: energy change {max_energy_change:e} J of {max_kinetic:e} J");
    assert!(max_residual < 1e-9, "{formulation:?}: constraint residual {max_residual:e} m");
    // The knee carries the weight of the chain at rest... plus the toes' swing: check the
    // vertical force against the total weight to the accuracy of the toes' inertial force.
    let (shank, hindfoot, toes) = bundled_inertias();
    let weight = 9.81 * (shank.mass + hindfoot.mass + toes.mass);
    let fy = foot.outputs().knee_force.y;
    assert!((fy + weight).abs() < 0.1 * 9.81 * toes.mass * 10.0, "knee force {fy} vs weight {weight}");
    }
}

#[test]
fn damped_toes_settle_at_the_static_equilibrium() {
    // With damping the toes come to rest where the spring balances gravity; the knee then
    // carries exactly the weight of the chain (no contact) and the moment of it about the knee.
    let mtp = MtpJoint { stiffness: 25.0, damping: 2.0, neutral_angle: 0.0 };
    for formulation in FORMULATIONS {
    let model = far_floor_model(mtp, IntegratorSettings::default(), formulation);
    let drive = still(Vec3::new(0.0, 0.5, 0.0), 0.2);
    let mut foot = FootDynamics::new(model, 0.0, &drive, 0.3, 0.0).unwrap();
    foot.advance(&drive, 4.0).unwrap();
    let o = foot.outputs();
    // At rest to the Newton tolerance (1e-11 m per 1 ms step).
    assert!(o.mtp_speed.abs() < 1e-6, "still moving: {}", o.mtp_speed);
    let (shank, hindfoot, toes) = bundled_inertias();
    // Equilibrium: spring moment = gravity moment of the toes about the MTP axis.
    let state = foot.state();
    let q = &state.q;
    let e = &foot.model.entities;
    let (m_point, m_axis) = (e.mtp.get(q), e.mtp_axis.get(q));
    let com_toes = o.toes.position + o.toes.orientation * toes.com;
    let tau_gravity = (com_toes - m_point).cross(&Vec3::new(0.0, -9.81 * toes.mass, 0.0)).dot(&m_axis);
    assert!((o.mtp_moment + tau_gravity).abs() < 1e-6 * tau_gravity.abs(), "{} vs {}", o.mtp_moment, tau_gravity);
    // Knee load: the chain's weight pulls the host's knee down, and its moment about the knee.
    let weight = |s: &SegmentInertia, k: &crate::contact::SegmentKinematics| (k.position + k.orientation * s.com, Vec3::new(0.0, -9.81 * s.mass, 0.0));
    let parts = [weight(&shank, &o.shank), weight(&hindfoot, &o.hindfoot), weight(&toes, &o.toes)];
    let total: Vec3 = parts.iter().map(|p| p.1).sum();
    let knee = e.knee.get(q);
    let moment: Vec3 = parts.iter().map(|(x, f)| (x - knee).cross(f)).sum();
    // To the accelerations' noise at the Newton tolerance (~1e-5 m/s² on the toes).
    assert!((o.knee_force - total).norm() < 1e-4, "{} vs {}", o.knee_force, total);
    assert!((o.knee_moment - moment).norm() < 1e-5, "{formulation:?}: {} vs {}", o.knee_moment, moment);
    }
}

/// A free hindfoot and toes (no shank, nothing prescribed) on the MTP spring, with contact.
struct DroppedFoot {
    bodies: [Body; 2],
    contact: ContactModel,
    spring: TorsionalSpringDamper,
}

impl Forcing for DroppedFoot {
    fn prescribe(&mut self, _: f64, _: &mut DVector<f64>, _: &mut DVector<f64>, _: &mut DVector<f64>) {}
    fn forces(&mut self, _: f64, q: &DVector<f64>, qd: &DVector<f64>, out: &mut DVector<f64>) {
        let [h, t] = &self.bodies;
        let kinematics = crate::contact::FootKinematics { hindfoot: h.kinematics(q, qd), toes: t.kinematics(q, qd) };
        add_contact_forces(&self.contact, [h, t], &kinematics, out, &mut ContactResult::default());
        self.spring.add_forces(q, qd, out);
    }
}

#[test]
fn dropped_foot_with_conservative_contact_conserves_energy() {
    let (_, hindfoot, toes) = bundled_inertias();
    let g = ChainGeometry::bundled_subject();
    let mut b = SystemBuilder::new(Vec3::new(0.0, -9.81, 0.0));
    let (ankle, mtp, axis, hvec, toe, tvec) = (b.point("ankle"), b.point("mtp"), b.unit_vector("mtp_axis"), b.unit_vector("h"), b.point("toe"), b.unit_vector("t"));
    use EntityKind::{Point, UnitVector};
    b.body(
        Body::new(
            "hindfoot",
            hindfoot.mass,
            hindfoot.com,
            hindfoot.inertia,
            vec![(ankle, Point, g.ankle_in_hindfoot), (mtp, Point, g.mtp_in_hindfoot), (axis, UnitVector, Vec3::z()), (hvec, UnitVector, Vec3::y())],
            ankle,
            [Element::Segment { from: ankle, to: mtp }, Element::Vector(axis), Element::Vector(hvec)],
        )
        .unwrap(),
    );
    b.body(
        Body::new(
            "toes",
            toes.mass,
            toes.com,
            toes.inertia,
            vec![(mtp, Point, Vec3::zeros()), (axis, UnitVector, Vec3::z()), (toe, Point, Vec3::new(0.05, 0.0, 0.0)), (tvec, UnitVector, Vec3::y())],
            mtp,
            [Element::Segment { from: mtp, to: toe }, Element::Vector(axis), Element::Vector(tvec)],
        )
        .unwrap(),
    );
    let system = b.build().unwrap();
    assert_eq!(system.constraints.len(), 11, "6 + 5 independent rigid-body constraints");
    let spheres = vec![
        Sphere::new("heel", Segment::Hindfoot, Vec3::new(0.02, 0.0, 0.0), 0.03),
        Sphere::new("ball", Segment::Hindfoot, Vec3::new(0.17, -0.01, 0.02), 0.02),
        Sphere::new("toe", Segment::Toes, Vec3::new(0.04, -0.01, 0.0), 0.012),
    ];
    let contact = ContactModel::new(spheres, NormalLaw::HuntCrossley { stiffness: 2e6, exponent: 1.5, damping: 0.0 }, no_friction(), floor(0.0), 1.0).unwrap();
    let spring = TorsionalSpringDamper { axis, parent: hvec, child: tvec, joint: MtpJoint { stiffness: 25.0, damping: 0.0, neutral_angle: 0.0 } };
    let mut forcing = DroppedFoot { bodies: [system.bodies[0].clone(), system.bodies[1].clone()], contact, spring };
    // Released 4 cm above the floor, heel down by 0.3 rad, tumbling, toes bent.
    let n = system.coordinate_count();
    let (mut q, mut qd) = (DVector::zeros(n), DVector::zeros(n));
    let rotation = Quaternion::from_axis_angle(&Unit::new_normalize(Vec3::new(0.1, 0.2, 1.0)), 0.3).to_rotation_matrix().into_inner();
    let toes_rotation = rotation * Quaternion::from_axis_angle(&Vec3::z_axis(), 0.2).to_rotation_matrix().into_inner();
    let origin = Vec3::new(0.0, 0.075, 0.0);
    let (v, w) = (Vec3::new(0.3, -0.5, 0.0), Vec3::new(0.5, -1.0, 2.0));
    let mtp_ground = origin + rotation * g.mtp_in_hindfoot;
    let body_point = |x: Vec3| (origin + rotation * x, v + w.cross(&(rotation * x)));
    let (pa, va) = body_point(g.ankle_in_hindfoot);
    let (pm, vm) = body_point(g.mtp_in_hindfoot);
    for (e, p, vel) in [(ankle, pa, va), (mtp, pm, vm)] {
        e.set(&mut q, &p);
        e.set(&mut qd, &vel);
    }
    for (e, u) in [(axis, rotation * Vec3::z()), (hvec, rotation * Vec3::y())] {
        e.set(&mut q, &u);
        e.set(&mut qd, &w.cross(&u));
    }
    let pt = mtp_ground + toes_rotation * Vec3::new(0.05, 0.0, 0.0);
    toe.set(&mut q, &pt);
    toe.set(&mut qd, &(vm + w.cross(&(pt - mtp_ground))));
    let tv = toes_rotation * Vec3::y();
    tvec.set(&mut q, &tv);
    tvec.set(&mut qd, &w.cross(&tv));
    let mut state = State { time: 0.0, q, qd, qdd: DVector::zeros(n), multipliers: DVector::zeros(0) };
    let settings = IntegratorSettings { max_step: 1e-4, tolerance: 1e-9, ..Default::default() };
    let mut integrator = Integrator::new(settings).unwrap();
    integrator.initialize(&system, &mut forcing, &mut state).unwrap();
    let energy = |f: &DroppedFoot, s: &State| {
        let [h, t] = &f.bodies;
        let kin = crate::contact::FootKinematics { hindfoot: h.kinematics(&s.q, &s.qd), toes: t.kinematics(&s.q, &s.qd) };
        let r = f.contact.evaluate(&kin);
        (system.kinetic_energy(&s.qd) + system.gravity_energy(&s.q) + f.spring.energy(&s.q) + r.potential_energy(&f.contact), r.contacts)
    };
    let (e0, _) = energy(&forcing, &state);
    let ke0 = system.kinetic_energy(&state.qd);
    let (mut worst, mut worst_residual, mut touchdowns, mut was_in_contact) = (0.0_f64, 0.0_f64, 0, false);
    while state.time < 0.6 {
        integrator.advance_step(&system, &mut forcing, &mut state, 0.6).unwrap();
        let (e, contacts) = energy(&forcing, &state);
        worst = worst.max((e - e0).abs());
        worst_residual = worst_residual.max(system.residual_norm(&state.q));
        if contacts > 0 && !was_in_contact {
            touchdowns += 1;
        }
        was_in_contact = contacts > 0;
    }
    // Energy scale: the kinetic energy at release plus the drop's potential energy.
    let scale = ke0 + (hindfoot.mass + toes.mass) * 9.81 * 0.04;
    assert!(touchdowns >= 3, "only {touchdowns} bounces");
    assert!(worst < 1e-4 * scale, "energy drift {worst:e} J of {scale:e} J");
    assert!(worst_residual < 1e-9, "constraint residual {worst_residual:e} m");
    eprintln!("dropped foot: {} steps, {} rejected, energy error {:.2e} of {:.3} J, residual {:.1e} m, {touchdowns} touchdowns", integrator.statistics.steps, integrator.statistics.rejected, worst, scale, worst_residual);
}

/// The bundled trial's columns (test-only reader: header row, comma-separated numbers).
fn read_csv(name: &str) -> HashMap<String, Vec<f64>> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/walking-overground/").to_string() + name;
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let mut columns: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
    for line in lines {
        for (c, v) in columns.iter_mut().zip(line.split(',')) {
            c.push(v.parse().unwrap_or(f64::NAN));
        }
    }
    header.into_iter().zip(columns).collect()
}

fn trial_sample(shank: &HashMap<String, Vec<f64>>, k: usize) -> DriveSample {
    let c = |n: &str| shank[n][k];
    let v = |p: &str| Vec3::new(c(&format!("{p}x")), c(&format!("{p}y")), c(&format!("{p}z")));
    let q = nalgebra::Quaternion::new(c("tibia_qw"), c("tibia_qx"), c("tibia_qy"), c("tibia_qz"));
    DriveSample::new(v("knee_p"), v("knee_v"), Quaternion::from_quaternion(q), v("tibia_w"), c("ankle_angle"), c("ankle_speed"))
}

#[test]
fn the_chain_rebuilds_the_trials_hindfoot_and_toes() {
    let shank = read_csv("shank_right.csv");
    let foot = read_csv("foot_kinematics_right.csv");
    let model = far_floor_model(MtpJoint { stiffness: 25.0, damping: 2.0, neutral_angle: 0.0 }, IntegratorSettings::default(), Formulation::Natural);
    let (mut position, mut angle, mut velocity, mut omega) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
    for k in 0..shank["time"].len() {
        let s = trial_sample(&shank, k);
        let (mtp_angle, mtp_speed) = (shank["mtp_angle"][k], shank["mtp_speed"][k]);
        let state = model.initial_state(shank["time"][k], &s, mtp_angle, mtp_speed);
        let natural = model.foot_kinematics(&state.q, &state.qd);
        // The minimal coordinate's own kinematics of the same chain.
        let frame = model.driven_hindfoot(&s);
        let minimal = [frame.hindfoot, model.toes_equation.toes_kinematics(&frame, mtp_angle, mtp_speed)];
        for (segment, prefix) in [(&natural.hindfoot, "calcn_"), (&natural.toes, "toes_"), (&minimal[0], "calcn_"), (&minimal[1], "toes_")] {
            let c = |n: &str| foot[&format!("{prefix}{n}")][k];
            let p = Vec3::new(c("px"), c("py"), c("pz"));
            let q = Quaternion::from_quaternion(nalgebra::Quaternion::new(c("qw"), c("qx"), c("qy"), c("qz")));
            position = position.max((segment.position - p).norm());
            angle = angle.max(segment.orientation.angle_to(&q));
            velocity = velocity.max((segment.velocity - Vec3::new(c("vx"), c("vy"), c("vz"))).norm());
            omega = omega.max((segment.angular_velocity - Vec3::new(c("wx"), c("wy"), c("wz"))).norm());
        }
    }
    assert!(position < 1e-6, "position {position:e} m");
    assert!(angle < 1e-6, "orientation {angle:e} rad");
    assert!(velocity < 1e-5 && omega < 1e-5, "velocity {velocity:e} m/s, angular velocity {omega:e} rad/s");
}

/// One stance of the trial through the dynamics (paper spheres, Hunt–Crossley, friction).
struct Stance {
    /// At every sample: vertical GRF, the toes' share of it, MTP angle.
    fy: Vec<f64>,
    toes_fy: Vec<f64>,
    mtp_angle: Vec<f64>,
    /// Knee load (force, moment) and kinetic energy.
    knee: Vec<(Vec3, Vec3)>,
    kinetic: Vec<f64>,
    steps: u64,
}

fn stance(settings: IntegratorSettings, formulation: Formulation, first: usize, last: usize) -> Stance {
    let shank = read_csv("shank_right.csv");
    let contact = ContactModel::new(
        crate::contact::sphere_preset("foot-model-paper-9").unwrap(),
        NormalLaw::HuntCrossley { stiffness: 2e6, exponent: 1.5, damping: 1e6 },
        FrictionLaw::CoulombViscous { coulomb: 0.8, viscous: 50.0, transition_velocity: 0.05 },
        floor(0.012),
        1.0,
    )
    .unwrap();
    let model = FootModel::new(parameters(MtpJoint { stiffness: 25.0, damping: 2.0, neutral_angle: 0.0 }, settings, formulation), contact).unwrap();
    let time = &shank["time"];
    let segment = |k: usize| Hermite { start: time[k], end: time[k + 1], a: trial_sample(&shank, k), b: trial_sample(&shank, k + 1) };
    let mut foot = FootDynamics::new(model, time[first], &segment(first), shank["mtp_angle"][first], shank["mtp_speed"][first]).unwrap();
    let mut stance = Stance { fy: vec![], toes_fy: vec![], mtp_angle: vec![], knee: vec![], kinetic: vec![], steps: 0 };
    for (k, &t) in time.iter().enumerate().take(last + 1).skip(first) {
        if k > first {
            foot.advance(&segment(k - 1), t).unwrap();
        }
        let o = foot.outputs();
        stance.fy.push(o.contact.ground.force.y);
        stance.toes_fy.push(o.contact.toes.force.y);
        stance.mtp_angle.push(o.mtp_angle);
        stance.knee.push((o.knee_force, o.knee_moment));
        stance.kinetic.push(o.kinetic_energy);
    }
    stance.steps = foot.integrator.statistics.steps;
    stance
}

fn largest(v: &[f64]) -> f64 {
    v.iter().fold(0.0_f64, |a, &b| a.max(b.abs()))
}

fn rms_difference(a: &[f64], b: &[f64]) -> f64 {
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
}

#[test]
fn halving_the_step_changes_the_vertical_grf_by_less_than_half_a_percent() {
    // Stance 1 of the trial (0.267–1.0235 s: samples 134..1647).
    let (first, last) = (134, 1647);
    let fixed = |h: f64| IntegratorSettings { max_step: h, tolerance: f64::INFINITY, ..Default::default() };
    for formulation in FORMULATIONS {
        let coarse = stance(fixed(5e-4), formulation, first, last);
        let fine = stance(fixed(2.5e-4), formulation, first, last);
        let peak = largest(&fine.fy);
        let rms = rms_difference(&coarse.fy, &fine.fy);
        assert!(peak > 300.0, "peak {peak}");
        assert!(rms < 0.005 * peak, "{formulation:?}: RMS change {rms} N of peak {peak} N");
        // The adaptive default is as accurate.
        let adaptive = stance(IntegratorSettings::default(), formulation, first, last);
        let rms = rms_difference(&adaptive.fy, &fine.fy);
        assert!(rms < 0.005 * peak, "{formulation:?} adaptive: RMS change {rms} N of peak {peak} N ({} steps)", adaptive.steps);
    }
}

#[test]
fn the_minimal_and_natural_formulations_agree() {
    // Two independent derivations of the chain's dynamics (the scalar Newton–Euler equation
    // of the toes about the moving MTP axis; the natural coordinates' constant mass matrix
    // and constraints), integrated by the same rule: over a stance of the trial, with the
    // toes loaded by the floor, they converge to the same motion as the step shrinks.
    let (first, last) = (134, 1647);
    let fixed = IntegratorSettings { max_step: 1.25e-4, tolerance: f64::INFINITY, ..Default::default() };
    let minimal = stance(fixed, Formulation::Minimal, first, last);
    let natural = stance(fixed, Formulation::Natural, first, last);
    let difference = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    // The toes really are loaded and really move.
    let (toes_peak, swing) = (largest(&natural.toes_fy), largest(&natural.mtp_angle));
    assert!(toes_peak > 100.0 && swing > 0.2, "toes load {toes_peak} N, MTP angle up to {swing} rad");
    let toes = difference(&minimal.toes_fy, &natural.toes_fy);
    let angle = difference(&minimal.mtp_angle, &natural.mtp_angle);
    println!("toes vertical force: peak {toes_peak:.1} N, largest difference {toes:e} N; MTP angle: up to {swing:.3} rad, largest difference {angle:e} rad");
    // Gates about 2x the measured: toes 1.5e-6 of the peak, MTP angle 3.7e-7 rad, knee force
    // 2.9e-7 and moment 4.1e-7 of their peaks, kinetic energy 1.0e-8 of its peak.
    assert!(toes < 3e-6 * toes_peak, "toes vertical force differs by up to {toes} N of {toes_peak} N");
    assert!(angle < 8e-7, "MTP angle differs by up to {angle:e} rad");
    // The outputs of each formulation's own derivation: the knee load (Newton–Euler of the
    // chain vs the natural coordinates' driver reaction) and the kinetic energy (rigid-body
    // sum vs ½ q̇ᵀ M q̇).
    let norms = |s: &Stance, k: usize| s.knee.iter().map(|x| if k == 0 { x.0 } else { x.1 }).collect::<Vec<_>>();
    for (k, what, limit) in [(0, "knee force", 6e-7), (1, "knee moment", 8e-7)] {
        let (a, b) = (norms(&minimal, k), norms(&natural, k));
        let peak = b.iter().fold(0.0_f64, |m, v| m.max(v.norm()));
        let diff = a.iter().zip(&b).fold(0.0_f64, |m, (x, y)| m.max((x - y).norm()));
        println!("{what}: peak {peak:.2}, largest difference {diff:e}");
        assert!(diff < limit * peak, "{what} differs by up to {diff} of {peak}");
    }
    let peak = largest(&natural.kinetic);
    let diff = difference(&minimal.kinetic, &natural.kinetic);
    println!("kinetic energy: peak {peak:.4} J, largest difference {diff:e} J");
    assert!(diff < 2e-8 * peak, "kinetic energy differs by up to {diff} J of {peak} J");
}

#[test]
fn snapshot_round_trip_continues_bit_identically() {
    let drive = still(Vec3::new(0.0, 0.5, 0.0), 0.1);
    for formulation in FORMULATIONS {
    let model = far_floor_model(MtpJoint { stiffness: 5.0, damping: 0.1, neutral_angle: 0.0 }, IntegratorSettings::default(), formulation);
    let mut a = FootDynamics::new(model, 0.0, &drive, 0.4, 0.0).unwrap();
    a.advance(&drive, 0.05).unwrap();
    // Through serde, as the FMU state stores it (float_roundtrip: every bit kept).
    let saved = serde_json::to_string(&a.snapshot()).unwrap();
    let mut b = a.clone();
    b.advance(&drive, 0.3).unwrap();
    a.restore(&serde_json::from_str::<DynamicsSnapshot>(&saved).unwrap()).unwrap();
    a.advance(&drive, 0.3).unwrap();
    assert_eq!(a.state(), b.state());
    assert_eq!(a.outputs(), b.outputs());
    }
}

#[test]
fn a_snapshot_of_one_formulation_is_refused_by_a_model_of_the_other() {
    let drive = still(Vec3::new(0.0, 0.5, 0.0), 0.1);
    let mtp = MtpJoint { stiffness: 5.0, damping: 0.1, neutral_angle: 0.0 };
    let foot = |formulation| FootDynamics::new(far_floor_model(mtp, IntegratorSettings::default(), formulation), 0.0, &drive, 0.4, 0.0).unwrap();
    let (mut minimal, mut natural) = (foot(Formulation::Minimal), foot(Formulation::Natural));
    let (from_minimal, from_natural) = (minimal.snapshot(), natural.snapshot());
    for (foot, snapshot) in [(&mut minimal, &from_natural), (&mut natural, &from_minimal)] {
        let before = foot.snapshot();
        let message = foot.restore(snapshot).unwrap_err().message;
        assert!(message.contains("other formulation"), "{message}");
        assert_eq!(foot.snapshot(), before, "a refused snapshot leaves the foot as it was");
    }
}

#[test]
fn a_natural_snapshot_of_other_lengths_is_refused() {
    let drive = still(Vec3::new(0.0, 0.5, 0.0), 0.1);
    let model = far_floor_model(MtpJoint { stiffness: 5.0, damping: 0.1, neutral_angle: 0.0 }, IntegratorSettings::default(), Formulation::Natural);
    let mut foot = FootDynamics::new(model, 0.0, &drive, 0.4, 0.0).unwrap();
    let good = foot.snapshot();
    // One vector at a time one entry short: q, q̇, q̈, the multipliers.
    for k in 0..4 {
        let mut snapshot = good.clone();
        let Coordinates::Natural(state) = &mut snapshot.coordinates else { panic!("natural") };
        let v = [&mut state.q, &mut state.qd, &mut state.qdd, &mut state.multipliers].into_iter().nth(k).unwrap();
        *v = v.rows(0, v.len() - 1).into_owned();
        let message = foot.restore(&snapshot).unwrap_err().message;
        assert!(message.contains("does not fit this model"), "{message}");
    }
    foot.restore(&good).unwrap();
}

#[test]
fn the_elastic_anchor_state_advances_once_per_accepted_step() {
    // Stance 1's forefoot roll with the stateful friction law: every accepted step's contact is
    // the contact model's own stateful evaluation of that step's kinematics in sequence (the
    // anchors advance once per accepted step, never in the Newton iterations or at a
    // re-attachment), and the law really differs from the regularised Coulomb law.
    let shank = read_csv("shank_right.csv");
    let (first, last) = (900, 1300);
    let anchor = FrictionLaw::ElasticAnchor(crate::contact::ElasticAnchor { static_coefficient: 0.8, kinetic_coefficient: 0.6, stiffness: 2e5, damping: 500.0 });
    let coulomb = FrictionLaw::CoulombViscous { coulomb: 0.6, viscous: 0.0, transition_velocity: 0.05 };
    let settings = IntegratorSettings { max_step: 5e-4, tolerance: f64::INFINITY, ..Default::default() };
    let run = |friction: FrictionLaw| {
        let contact = ContactModel::new(crate::contact::sphere_preset("foot-model-paper-9").unwrap(), NormalLaw::HuntCrossley { stiffness: 2e6, exponent: 1.5, damping: 1e6 }, friction, floor(0.012), 1.0).unwrap();
        let model = FootModel::new(parameters(MtpJoint { stiffness: 25.0, damping: 2.0, neutral_angle: 0.0 }, settings, Formulation::Minimal), contact).unwrap();
        let time = &shank["time"];
        let segment = |k: usize| Hermite { start: time[k], end: time[k + 1], a: trial_sample(&shank, k), b: trial_sample(&shank, k + 1) };
        let mut foot = FootDynamics::new(model, time[first], &segment(first), shank["mtp_angle"][first], shank["mtp_speed"][first]).unwrap();
        let mut states = vec![(foot.outputs(), *foot.contact())];
        for k in first..last {
            foot.advance(&segment(k), time[k + 1]).unwrap();
            states.push((foot.outputs(), *foot.contact()));
        }
        (foot.model.contact.clone(), states, foot.integrator.statistics.steps)
    };
    let (model, states, steps) = run(anchor);
    assert_eq!(steps as usize, last - first, "one internal step per sample");
    let mut replay = crate::contact::ContactState::default();
    let mut result = ContactResult::default();
    let mut sliding = 0;
    for (o, contact) in &states {
        model.evaluate_stateful(&crate::contact::FootKinematics { hindfoot: o.hindfoot, toes: o.toes }, &mut replay, &mut result);
        assert_eq!(result, *contact);
        sliding += replay.anchors.iter().filter(|a| a.attached && a.sliding).count();
    }
    let sticking = states.len() * 9 - sliding;
    assert!(sliding > 0 && sticking > 0, "the stance has both sticking and sliding spheres ({sliding} sliding)");
    let (_, coulomb_states, _) = run(coulomb);
    let difference = states.iter().zip(&coulomb_states).map(|(a, b)| (a.1.toes.force - b.1.toes.force).norm()).fold(0.0, f64::max);
    assert!(difference > 1.0, "the anchor law changes the toes' forces (by up to {difference} N)");
}

#[test]
fn the_natural_formulation_refuses_the_stateful_friction_law() {
    let anchor = FrictionLaw::ElasticAnchor(crate::contact::ElasticAnchor { static_coefficient: 0.8, kinetic_coefficient: 0.6, stiffness: 2e5, damping: 500.0 });
    let contact = ContactModel::new(crate::contact::sphere_preset("foot-model-paper-9").unwrap(), NormalLaw::HuntCrossley { stiffness: 2e6, exponent: 1.5, damping: 1e6 }, anchor, floor(0.0), 1.0).unwrap();
    let error = FootModel::new(parameters(MtpJoint { stiffness: 25.0, damping: 2.0, neutral_angle: 0.0 }, IntegratorSettings::default(), Formulation::Natural), contact).unwrap_err();
    assert!(error.message.contains("elastic-anchor") && error.message.contains("minimal"), "{}", error.message);
}
