//! Named parameter sets of the foot-model paper (Moreira, Silva & Flores 2010) and of the
//! bundled subject, and the paper's three foot types.
//!
//! What the paper prints and how it is read here:
//! - Masses: shank 4.76, main foot part 1.33, toes 0.35 kg (used as printed).
//! - Inertias: printed as 8.230, 2.250 and 0.471 "kg·m²", equal about all three axes. As kg·m²
//!   they are impossible (a 0.35-kg toes segment with 0.471 kg·m² would have a radius of
//!   gyration of 1.16 m). Read as 10⁻³ kg·m², the radii of gyration are 42, 41 and 37 mm:
//!   plausible for a foot (41 mm) and for the toes (37 mm; the bundled subject's toes: 60 mm
//!   about the MTP axis), and equal to the bundled tibia's about its long axis (37 mm); a
//!   shank's transverse inertia would be 5–10× larger, but the shank is prescribed, so its
//!   inertia only enters the knee reaction. This reading (×10⁻³, isotropic as printed) is
//!   used. Centres of mass are not printed: the bundled subject's are used (shank: tibia,
//!   hindfoot: calcn, toes: toes frames).
//! - Contact stiffness: not printed as a number, but the per-sphere table is consistent with
//!   one Hunt–Crossley stiffness K = 4.0e4 N/m^1.5 (m = 1.5): every printed pair gives
//!   f/δ^1.5 = 4.00e4 ± 0.1 % (e.g. 27 % of stance, sphere 2: 281.2 N at 36.69 mm) — the
//!   damping term is negligible at those instants. χ, μ_c, μ_d and the MTP spring–damper are
//!   not printed (see [`paper_contact`] and [`PAPER_MTP`]).
use nalgebra::Matrix3;

use super::chain::{ChainGeometry, FootParameters, Formulation, MtpJoint, SegmentInertia};
use super::model::FootModel;
use super::{DynamicsError, IntegratorSettings};
use crate::contact::{presets::sphere_preset, ContactModel, Floor, FrictionLaw, NormalLaw, Sphere, UpAxis, Vec3};

/// Hunt–Crossley stiffness consistent with the paper's per-sphere table, N/m^1.5.
pub const PAPER_STIFFNESS: f64 = 4.0e4;

/// The bundled subject's centres of mass (`foot_chain_right.json`), m.
pub const SHANK_COM: [f64; 3] = [0.0, -0.1867, 0.0];
pub const HINDFOOT_COM: [f64; 3] = [0.1, 0.03, 0.0];
pub const TOES_COM: [f64; 3] = [0.0346, 0.006, -0.0175];

/// MTP spring–damper (not printed in the paper): 25 N·m/rad and 2 N·m·s/rad, neutral at 0,
/// the values of the comparison systems (MuJoCo, OpenSim).
pub const PAPER_MTP: MtpJoint = MtpJoint { stiffness: 25.0, damping: 2.0, neutral_angle: 0.0 };

fn isotropic(mass: f64, com: [f64; 3], inertia: f64) -> SegmentInertia {
    SegmentInertia { mass, com: Vec3::from(com), inertia: Matrix3::identity() * inertia }
}

/// (shank, hindfoot, toes) of the paper: the printed principal moments read in 1e-3 kg·m² (see
/// the module documentation), written as such so that they are the FMU's start values exactly.
pub fn paper_segments() -> (SegmentInertia, SegmentInertia, SegmentInertia) {
    (isotropic(4.76, SHANK_COM, 8.230e-3), isotropic(1.33, HINDFOOT_COM, 2.250e-3), isotropic(0.35, TOES_COM, 0.471e-3))
}

/// (shank, hindfoot, toes) of the bundled subject: tibia; calcn with the welded talus;
/// toes (`foot_chain_right.json`).
pub fn bundled_segments() -> (SegmentInertia, SegmentInertia, SegmentInertia) {
    let diag = |a: f64, b: f64, c: f64| Matrix3::from_diagonal(&Vec3::new(a, b, c));
    let shank = SegmentInertia { mass: 4.1990359901, com: Vec3::from(SHANK_COM), inertia: diag(0.0570819727, 0.005776152, 0.0578747779) };
    let calcn = SegmentInertia { mass: 1.41572353, com: Vec3::from(HINDFOOT_COM), inertia: diag(0.0015856104, 0.0044170574, 0.0046435732) };
    let talus = SegmentInertia {
        mass: 0.1132578824,
        com: super::chain::ChainGeometry::bundled_subject().ankle_in_hindfoot,
        inertia: diag(0.0011325788, 0.0011325788, 0.0011325788),
    };
    let toes = SegmentInertia { mass: 0.2453165733, com: Vec3::from(TOES_COM), inertia: diag(0.0007140909, 0.0008273488, 0.0011325788) };
    (shank, calcn.combined(&talus), toes)
}

/// The paper's contact laws: Hunt–Crossley with K = [`PAPER_STIFFNESS`], m = 1.5 and the
/// hysteresis damping χ given; Coulomb + viscous friction with μ_c and μ_d given (not printed;
/// v_tr = 0.05 m/s regularises the Coulomb term, as the FMU's default).
pub fn paper_contact(damping: f64, coulomb: f64, viscous: f64) -> (NormalLaw, FrictionLaw) {
    (
        NormalLaw::HuntCrossley { stiffness: PAPER_STIFFNESS, exponent: 1.5, damping },
        FrictionLaw::CoulombViscous { coulomb, viscous, transition_velocity: 0.05 },
    )
}

/// Hunt–Crossley χ of the paper's application here, N·s/m^2.5 (not printed; the paper's
/// damping is small: its sphere-6 hysteresis loop peaks at 0.03 N of damping force at 11 mm,
/// 0.06 % of the elastic force).
pub const PAPER_DAMPING: f64 = 1.0e3;
/// Friction of the paper's application here (not printed): the FMU's Coulomb + viscous defaults.
pub const PAPER_COULOMB: f64 = 0.8;
pub const PAPER_VISCOUS: f64 = 0.0;

/// The paper's model on the bundled subject's chain (Y up, floor at `floor_height`): its
/// segments and spheres for the foot type, Hunt–Crossley (K and χ scaled by the foot type's
/// stiffness factor), Coulomb + viscous friction, the MTP of [`PAPER_MTP`], default integrator.
pub fn paper_model(foot: FootType, floor_height: f64) -> Result<FootModel, DynamicsError> {
    let k = foot.stiffness_factor();
    let (_, friction) = paper_contact(PAPER_DAMPING, PAPER_COULOMB, PAPER_VISCOUS);
    let normal = NormalLaw::HuntCrossley { stiffness: PAPER_STIFFNESS * k, exponent: 1.5, damping: PAPER_DAMPING * k };
    let floor = Floor { height: floor_height, up: UpAxis::Y, belt_velocity: Vec3::zeros() };
    let contact = ContactModel::new(foot.spheres(), normal, friction, floor, 20.0).map_err(|e| DynamicsError::new(e.to_string()))?;
    let (shank, hindfoot, toes) = paper_segments();
    let parameters = FootParameters { geometry: ChainGeometry::bundled_subject(), shank, hindfoot, toes, mtp: PAPER_MTP, gravity: 9.81, integrator: IntegratorSettings::default(), formulation: Formulation::default() };
    FootModel::new(parameters, contact)
}

/// The paper's foot types. The paper obtained them "by changing relative stiffness, damping
/// coefficient, radius and local coordinates" by trial and error, without printing the values;
/// these sets change the same quantities in the anatomically expected direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FootType {
    /// The paper's nine spheres as printed.
    Normal,
    /// Pes planus: the arch collapses, so the midfoot/metatarsal spheres 4–5 sit 6 and 3 mm
    /// lower with radii +20 %, and the softer plantar tissue has 0.8 × the stiffness.
    Flat,
    /// Pes cavus: the high arch lifts spheres 4–5 by 5 and 3 mm, radii −15 %, and the load
    /// concentrates on heel and forefoot with 1.25 × the stiffness.
    Cavus,
}

impl FootType {
    pub const ALL: [FootType; 3] = [FootType::Normal, FootType::Flat, FootType::Cavus];

    pub fn name(self) -> &'static str {
        match self {
            FootType::Normal => "normal",
            FootType::Flat => "flat",
            FootType::Cavus => "cavus",
        }
    }

    pub fn from_name(name: &str) -> Option<FootType> {
        FootType::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Stiffness factor relative to the normal foot.
    pub fn stiffness_factor(self) -> f64 {
        match self {
            FootType::Normal => 1.0,
            FootType::Flat => 0.8,
            FootType::Cavus => 1.25,
        }
    }

    /// The paper's spheres (`foot-model-paper-9`) for this foot type.
    pub fn spheres(self) -> Vec<Sphere> {
        let mut spheres = sphere_preset("foot-model-paper-9").expect("preset exists");
        let (lowering, radius_factor) = match self {
            FootType::Normal => ([0.0, 0.0], 1.0),
            FootType::Flat => ([0.006, 0.003], 1.2),
            FootType::Cavus => ([-0.005, -0.003], 0.85),
        };
        for (sphere, drop) in spheres[3..5].iter_mut().zip(lowering) {
            sphere.center.y -= drop;
            sphere.radius *= radius_factor;
        }
        spheres
    }
}
