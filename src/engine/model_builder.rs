//! Builds the contact model from the parameter values (the FMU's parameters → the library's
//! types). Range checks of single values happen when they are set; here the choices are
//! resolved and the library checks the whole model.

use model_description::{Axis, DampingModelChoice, Segment, FootSideChoice, FrictionLawChoice, Key, NormalLawChoice, UpAxisChoice, MAX_SPHERES};

use crate::contact::normal_law::hysteresis_damping;
use crate::contact::presets::{sphere_preset, PRESET_NAMES};
use crate::contact::{ContactModel, DampingModel, ElasticAnchor, Floor, FootSide, FrictionLaw, NormalLaw, Sphere, UpAxis, Vec3};

use super::{EngineError, VariableStore};

pub const CUSTOM_PRESET: &str = "custom";

fn vector(store: &VariableStore, key: impl Fn(Axis) -> Key) -> Vec3 {
    Vec3::new(store.real(key(Axis::X)), store.real(key(Axis::Y)), store.real(key(Axis::Z)))
}

fn floor(store: &VariableStore) -> Result<Floor, EngineError> {
    let up = match store.choice(Key::FloorUpAxis)? {
        UpAxisChoice::Y => UpAxis::Y,
        UpAxisChoice::Z => UpAxis::Z,
    };
    Ok(Floor { height: store.real(Key::FloorHeight), up, belt_velocity: vector(store, Key::FloorBeltVelocity) })
}

fn normal_law(store: &VariableStore) -> Result<NormalLaw, EngineError> {
    Ok(match store.choice(Key::NormalLaw)? {
        NormalLawChoice::HuntCrossley => {
            let stiffness = store.real(Key::HuntCrossleyStiffness);
            let model = match store.choice(Key::HuntCrossleyDampingModel)? {
                DampingModelChoice::Direct => DampingModel::Direct,
                DampingModelChoice::HuntCrossley => DampingModel::HuntCrossley,
                DampingModelChoice::LankaraniNikravesh => DampingModel::LankaraniNikravesh,
                DampingModelChoice::Flores => DampingModel::Flores,
            };
            NormalLaw::HuntCrossley {
                stiffness,
                exponent: store.real(Key::HuntCrossleyExponent),
                damping: hysteresis_damping(
                    model,
                    stiffness,
                    store.real(Key::HuntCrossleyRestitution),
                    store.real(Key::HuntCrossleyImpactVelocity),
                    store.real(Key::HuntCrossleyDamping),
                ),
            }
        }
        NormalLawChoice::LinearSpring => NormalLaw::LinearSpring {
            stiffness: store.real(Key::LinearStiffness),
            damping: store.real(Key::LinearDamping),
            damping_exponent: store.real(Key::LinearDampingExponent),
        },
        NormalLawChoice::OpensimHertz => NormalLaw::OpenSimHertz {
            modulus: store.real(Key::OpenSimStiffness),
            dissipation: store.real(Key::OpenSimDissipation),
        },
        NormalLawChoice::Smooth => NormalLaw::Smooth {
            stiffness: store.real(Key::SmoothStiffness),
            dissipation: store.real(Key::SmoothDissipation),
            constant_contact_force: store.real(Key::SmoothConstantContactForce),
            hertz_smoothing: store.real(Key::SmoothHertzSmoothing),
            hunt_crossley_smoothing: store.real(Key::SmoothHuntCrossleySmoothing),
        },
    })
}

fn friction_law(store: &VariableStore) -> Result<FrictionLaw, EngineError> {
    Ok(match store.choice(Key::FrictionLaw)? {
        FrictionLawChoice::CoulombViscous => FrictionLaw::CoulombViscous {
            coulomb: store.real(Key::CoulombViscousCoulomb),
            viscous: store.real(Key::CoulombViscousViscous),
            transition_velocity: store.real(Key::CoulombViscousTransitionVelocity),
        },
        FrictionLawChoice::Stribeck => FrictionLaw::Stribeck {
            coulomb: store.real(Key::StribeckCoulomb),
            breakaway_ratio: store.real(Key::StribeckBreakawayRatio),
            stribeck_velocity: store.real(Key::StribeckVelocity),
            threshold_velocity: store.real(Key::StribeckThresholdVelocity),
            viscous: store.real(Key::StribeckViscous),
            sigma: store.real(Key::StribeckSigma),
        },
        FrictionLawChoice::Opensim => FrictionLaw::OpenSim {
            static_coefficient: store.real(Key::OpenSimStaticFriction),
            dynamic_coefficient: store.real(Key::OpenSimDynamicFriction),
            viscous_coefficient: store.real(Key::OpenSimViscousFriction),
            transition_velocity: store.real(Key::OpenSimTransitionVelocity),
        },
        FrictionLawChoice::ElasticAnchor => FrictionLaw::ElasticAnchor(ElasticAnchor {
            static_coefficient: store.real(Key::ElasticAnchorStatic),
            kinetic_coefficient: store.real(Key::ElasticAnchorKinetic),
            stiffness: store.real(Key::ElasticAnchorStiffness),
            damping: store.real(Key::ElasticAnchorDamping),
        }),
        // OpenSim uses one constant_contact_force for the Hertz depth and the slip speed.
        FrictionLawChoice::Smooth => FrictionLaw::Smooth {
            static_coefficient: store.real(Key::SmoothStaticFriction),
            dynamic_coefficient: store.real(Key::SmoothDynamicFriction),
            viscous_coefficient: store.real(Key::SmoothViscousFriction),
            transition_velocity: store.real(Key::SmoothTransitionVelocity),
            constant_contact_force: store.real(Key::SmoothConstantContactForce),
        },
    })
}

fn spheres(store: &VariableStore) -> Result<Vec<Sphere>, EngineError> {
    let preset = store.string(Key::SpheresPreset);
    if preset != CUSTOM_PRESET {
        return sphere_preset(preset).ok_or_else(|| {
            EngineError::new(format!(
                "spheres.preset = \"{preset}\" is not allowed: one of {}, {CUSTOM_PRESET}",
                PRESET_NAMES.join(", ")
            ))
        });
    }
    let count = store.integer(Key::SpheresCount);
    if !(1..=MAX_SPHERES as i32).contains(&count) {
        return Err(EngineError::new(format!(
            "spheres.count = {count} is not allowed with spheres.preset = custom: 1..{MAX_SPHERES}"
        )));
    }
    (0..count as usize)
        .map(|i| {
            let code = store.integer(Key::SphereSegment(i));
            let segment = model_description::segment_from_code(code).ok_or_else(|| {
                let allowed: Vec<String> = Segment::ALL.iter().map(|&s| format!("{} ({})", model_description::segment_code(s), s.name())).collect();
                EngineError::new(format!("sphere[{}].segment = {code} is not allowed: {}", i + 1, allowed.join(", ")))
            })?;
            Ok(Sphere {
                name: format!("sphere[{}]", i + 1),
                segment,
                center: vector(store, |a| Key::SphereCenter(i, a)),
                radius: store.real(Key::SphereRadius(i)),
            })
        })
        .collect()
}

/// `foot.side`: the sphere parameters describe the right foot; the left one is its mirror.
fn foot_side(store: &VariableStore) -> Result<FootSide, EngineError> {
    Ok(match store.choice(Key::FootSide)? {
        FootSideChoice::Right => FootSide::Right,
        FootSideChoice::Left => FootSide::Left,
    })
}

/// The contact model that the parameter values describe.
pub fn contact_model(store: &VariableStore) -> Result<ContactModel, EngineError> {
    Ok(ContactModel::new(
        foot_side(store)?.place(spheres(store)?),
        normal_law(store)?,
        friction_law(store)?,
        floor(store)?,
        store.real(Key::CopForceThreshold),
    )?)
}
