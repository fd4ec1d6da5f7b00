//! The variable table. Every FMU variable is declared once, here, with its name, value
//! reference, causality, variability, initial, start, unit, display unit, bounds and
//! description, and with a [`Key`] that says what it *is*, so the engine can dispatch on
//! meaning instead of on numbers.

use std::fmt::Write as _;

use footcontact_physics::dynamics::presets::paper_segments;
use footcontact_physics::dynamics::ChainGeometry;

use crate::enumerations::{Enumeration, DAMPING_MODEL, FOOT_SIDE, FORMULATION, FRICTION_LAW, NORMAL_LAW, UP_AXIS};
use crate::fmu::{Fmu, Fmus};
use std::sync::OnceLock;

/// Largest sphere set the FMU carries (per-sphere variables exist for 1..=MAX_SPHERES).
pub use footcontact_physics::contact::MAX_SPHERES;
/// The foot segments that carry contact spheres (OpenSim `calcn` and `toes`).
pub use footcontact_physics::contact::Segment;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];
    pub fn index(self) -> usize {
        self as usize
    }
    pub fn name(self) -> &'static str {
        ["x", "y", "z"][self as usize]
    }
}

/// Quaternion component, scalar first (w, x, y, z), body-to-ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum QuaternionPart {
    W,
    X,
    Y,
    Z,
}

impl QuaternionPart {
    pub const ALL: [QuaternionPart; 4] =
        [QuaternionPart::W, QuaternionPart::X, QuaternionPart::Y, QuaternionPart::Z];
    pub fn index(self) -> usize {
        self as usize
    }
    pub fn name(self) -> &'static str {
        ["w", "x", "y", "z"][self as usize]
    }
}

/// Integer code of `sphere[i].segment`.
pub fn segment_code(segment: Segment) -> i32 {
    match segment {
        Segment::Hindfoot => 1,
        Segment::Toes => 2,
    }
}

/// The segment of a `sphere[i].segment` code; None for any other.
pub fn segment_from_code(code: i32) -> Option<Segment> {
    Segment::ALL.into_iter().find(|&s| segment_code(s) == code)
}

/// What a variable means. Sphere indices are 0-based here (`sphere[1]` is `Sphere*(0)`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Key {
    // --- inputs: segment kinematics, ground frame
    Position(Segment, Axis),
    Orientation(Segment, QuaternionPart),
    Velocity(Segment, Axis),
    AngularVelocity(Segment, Axis),

    // --- outputs
    GrfForce(Axis),
    GrfMoment(Axis),
    GrfCop(Axis),
    GrfFreeMoment,
    GrfCopValid,
    SegmentForce(Segment, Axis),
    SegmentMoment(Segment, Axis),
    Contacts,
    SpherePenetration(usize),
    SpherePenetrationRate(usize),
    SphereNormalForce(usize),
    SphereFriction(usize, Axis),
    SphereFrictionCoulomb(usize),
    SphereFrictionStribeck(usize),
    SphereFrictionViscous(usize),
    SphereInContact(usize),
    // Step-averaged outputs (impulse / h over the last communication step).
    MeanGrfForce(Axis),
    MeanGrfMoment(Axis),
    MeanSegmentForce(Segment, Axis),
    MeanSegmentMoment(Segment, Axis),

    // --- parameters
    FloorHeight,
    FloorUpAxis,
    FloorBeltVelocity(Axis),
    CopForceThreshold,
    NormalLaw,
    FrictionLaw,
    HuntCrossleyStiffness,
    HuntCrossleyExponent,
    HuntCrossleyDampingModel,
    HuntCrossleyDamping,
    HuntCrossleyRestitution,
    HuntCrossleyImpactVelocity,
    LinearStiffness,
    LinearDamping,
    LinearDampingExponent,
    OpenSimStiffness,
    OpenSimDissipation,
    CoulombViscousCoulomb,
    CoulombViscousViscous,
    CoulombViscousTransitionVelocity,
    StribeckCoulomb,
    StribeckBreakawayRatio,
    StribeckVelocity,
    StribeckThresholdVelocity,
    StribeckViscous,
    StribeckSigma,
    OpenSimStaticFriction,
    OpenSimDynamicFriction,
    OpenSimViscousFriction,
    OpenSimTransitionVelocity,
    ElasticAnchorStatic,
    ElasticAnchorKinetic,
    ElasticAnchorStiffness,
    ElasticAnchorDamping,
    MaxSubstep,
    SpheresPreset,
    SpheresCount,
    SphereSegment(usize),
    SphereCenter(usize, Axis),
    SphereRadius(usize),

    // --- forward dynamics
    /// A variable of the forward dynamics (FootDynamics only).
    Dynamics(DynamicsKey),

    // --- left foot, parameter file
    FootSide,
    ParametersFile,

    // OpenSim's SmoothSphereHalfSpaceForce (contact.normal_law / friction_law = smooth)
    SmoothStiffness,
    SmoothDissipation,
    SmoothConstantContactForce,
    SmoothHertzSmoothing,
    SmoothHuntCrossleySmoothing,
    SmoothStaticFriction,
    SmoothDynamicFriction,
    SmoothViscousFriction,
    SmoothTransitionVelocity,
    /// `coupling.mobility[i,j]`, 0-based, i <= j: the host's interface mobility (see
    /// [`MOBILITY_SIZE`]).
    CouplingMobility(usize, usize),
}

/// Size of the interface mobility: the twists of hindfoot and toes at their origins, ground
/// axes, in the order hindfoot linear (x, y, z), hindfoot angular, toes linear, toes angular;
/// power-conjugate to the segment wrenches (force, moment about the origin).
pub const MOBILITY_SIZE: usize = 12;

/// The quantity of row or column `i` of the interface mobility: segment, angular or linear, axis.
pub fn mobility_coordinate(i: usize) -> (Segment, bool, Axis) {
    (Segment::ALL[i / 6], i % 6 >= 3, Axis::ALL[i % 3])
}

// --- forward dynamics
/// The bodies of the forward-dynamics chain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ChainBody {
    Shank,
    Hindfoot,
    Toes,
}

impl ChainBody {
    pub const ALL: [ChainBody; 3] = [ChainBody::Shank, ChainBody::Hindfoot, ChainBody::Toes];
    pub fn name(self) -> &'static str {
        ["shank", "hindfoot", "toes"][self as usize]
    }
}

/// Components of a symmetric inertia tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum InertiaPart {
    Xx,
    Yy,
    Zz,
    Xy,
    Xz,
    Yz,
}

impl InertiaPart {
    pub const ALL: [InertiaPart; 6] = [InertiaPart::Xx, InertiaPart::Yy, InertiaPart::Zz, InertiaPart::Xy, InertiaPart::Xz, InertiaPart::Yz];
    pub fn name(self) -> &'static str {
        ["xx", "yy", "zz", "xy", "xz", "yz"][self as usize]
    }
    /// (row, column) in the tensor.
    pub fn index(self) -> (usize, usize) {
        [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)][self as usize]
    }
}

/// What a variable of the forward-dynamics mode means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DynamicsKey {
    // inputs
    KneePosition(Axis),
    KneeVelocity(Axis),
    ShankOrientation(QuaternionPart),
    ShankAngularVelocity(Axis),
    AnkleAngle,
    AnkleSpeed,
    // parameters
    KneeInShank(Axis),
    AnkleInShank(Axis),
    AnkleAxisInShank(Axis),
    HindfootInShank(QuaternionPart),
    AnkleInHindfoot(Axis),
    MtpInHindfoot(Axis),
    MtpAxisInHindfoot(Axis),
    ToesInHindfoot(QuaternionPart),
    Mass(ChainBody),
    Com(ChainBody, Axis),
    Inertia(ChainBody, InertiaPart),
    MtpStiffness,
    MtpDamping,
    MtpNeutralAngle,
    MtpStartAngle,
    MtpStartSpeed,
    Gravity,
    MaxStep,
    Tolerance,
    Formulation,
    // outputs
    MtpAngle,
    MtpSpeed,
    MtpMoment,
    ComputedPosition(Segment, Axis),
    ComputedOrientation(Segment, QuaternionPart),
    ComputedVelocity(Segment, Axis),
    ComputedAngularVelocity(Segment, Axis),
    KneeForce(Axis),
    KneeMoment(Axis),
    ConstraintResidual,
    KineticEnergy,
    SpringEnergy,
    ContactEnergy,
    ContactDissipated,
    FrictionDissipated,
    MtpDissipated,
    Steps,
}

/// The segment whose kinematics a contact-mode input is part of; None for other variables.
pub fn input_segment(key: Key) -> Option<Segment> {
    match key {
        Key::Position(s, _) | Key::Orientation(s, _) | Key::Velocity(s, _) | Key::AngularVelocity(s, _) => Some(s),
        _ => None,
    }
}

/// Whether output `output` can change, at the same instant, when input `input` is set: the
/// structure behind `ModelStructure`'s dependencies and the directional derivatives. The two
/// FMUs have disjoint inputs, so one rule serves both: in FootContact the contact outputs follow
/// the segment inputs (a segment's wrench its own segment's, the rest both); in FootDynamics
/// they and the chain's outputs follow the driving inputs, except the MTP state (angle, speed,
/// and the spring-damper's moment and energy, which the re-attached chain keeps), what
/// accumulates over steps (dissipated energies, step count) and the constraint residual (0 at
/// every re-attached point); the chain's pose and contact energy follow the pose inputs alone,
/// its orientations not the knee position, its velocities and kinetic energy not the knee
/// position, its angular velocities the shank's orientation and angular velocity and the ankle
/// speed (the toes' also the ankle angle, which turns the MTP axis). Step-averaged outputs are constant
/// between communication points but read the current values before the first step, so they
/// follow their instantaneous counterparts.
pub fn output_depends_on_input(output: Key, input: Key) -> bool {
    let drive = matches!(input, Key::Dynamics(_));
    match output {
        Key::SegmentForce(s, _) | Key::SegmentMoment(s, _) | Key::MeanSegmentForce(s, _) | Key::MeanSegmentMoment(s, _) => {
            drive || input_segment(input) == Some(s)
        }
        Key::Dynamics(
            DynamicsKey::MtpAngle
            | DynamicsKey::MtpSpeed
            | DynamicsKey::MtpMoment
            | DynamicsKey::SpringEnergy
            | DynamicsKey::ContactDissipated
            | DynamicsKey::FrictionDissipated
            | DynamicsKey::MtpDissipated
            | DynamicsKey::Steps,
        ) => false,
        // Re-attached by construction: the joints hold whatever the inputs.
        Key::Dynamics(DynamicsKey::ConstraintResidual) => false,
        Key::Dynamics(DynamicsKey::ComputedPosition(..) | DynamicsKey::ContactEnergy) => pose_input(input),
        Key::Dynamics(DynamicsKey::ComputedOrientation(..)) => pose_input(input) && !matches!(input, Key::Dynamics(DynamicsKey::KneePosition(_))),
        // The ankle's and MTP axes turn with the shank (and the MTP axis with the ankle angle).
        Key::Dynamics(DynamicsKey::ComputedVelocity(..) | DynamicsKey::KineticEnergy) => drive && !matches!(input, Key::Dynamics(DynamicsKey::KneePosition(_))),
        Key::Dynamics(DynamicsKey::ComputedAngularVelocity(s, _)) => match input {
            Key::Dynamics(DynamicsKey::ShankOrientation(_) | DynamicsKey::ShankAngularVelocity(_) | DynamicsKey::AnkleSpeed) => true,
            Key::Dynamics(DynamicsKey::AnkleAngle) => s == Segment::Toes,
            _ => false,
        },
        Key::Dynamics(_) => drive,
        // Where a sphere is, not how it moves.
        Key::SpherePenetration(_) | Key::SphereInContact(_) => pose_input(input) || matches!(input, Key::Position(..) | Key::Orientation(..)),
        _ => drive || input_segment(input).is_some(),
    }
}

/// Whether `input` is one of FootDynamics' pose inputs (knee position, shank orientation, ankle
/// angle): what the chain's pose follows.
fn pose_input(input: Key) -> bool {
    matches!(input, Key::Dynamics(DynamicsKey::KneePosition(_) | DynamicsKey::ShankOrientation(_) | DynamicsKey::AnkleAngle))
}

/// Whether parameter `parameter` can change the outputs at initialization (the Knowns of
/// `ModelStructure/InitialUnknowns`): all but the step controls and the host's mobility, which
/// act only inside steps.
pub fn parameter_affects_initial_outputs(parameter: Key) -> bool {
    !matches!(parameter, Key::MaxSubstep | Key::CouplingMobility(..) | Key::Dynamics(DynamicsKey::MaxStep | DynamicsKey::Tolerance))
}



#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    Input,
    Output,
}

impl Causality {
    pub fn as_str(self) -> &'static str {
        match self {
            Causality::Parameter => "parameter",
            Causality::Input => "input",
            Causality::Output => "output",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    /// Set before `fmi2ExitInitializationMode` only.
    Fixed,
    /// May also be set between steps.
    Tunable,
    Discrete,
    Continuous,
}

impl Variability {
    pub fn as_str(self) -> &'static str {
        match self {
            Variability::Fixed => "fixed",
            Variability::Tunable => "tunable",
            Variability::Discrete => "discrete",
            Variability::Continuous => "continuous",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Initial {
    Exact,
    Calculated,
}

impl Initial {
    pub fn as_str(self) -> &'static str {
        match self {
            Initial::Exact => "exact",
            Initial::Calculated => "calculated",
        }
    }
}

/// The FMI base type; enumerations are accessed through `fmi2Get/SetInteger`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VariableType {
    Real,
    Integer,
    Boolean,
    String,
    Enumeration(&'static str),
}

impl VariableType {
    /// The `fmi2Get*/Set*` family that reads and writes it.
    pub fn access(self) -> VariableType {
        match self {
            VariableType::Enumeration(_) => VariableType::Integer,
            t => t,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum Start {
    Real(f64),
    Integer(i32),
    Boolean(bool),
    String(&'static str),
}


#[derive(Debug, Clone)]
pub struct Variable {
    pub name: String,
    pub value_reference: u32,
    pub key: Key,
    pub causality: Causality,
    pub variability: Variability,
    pub initial: Option<Initial>,
    pub var_type: VariableType,
    pub start: Option<Start>,
    pub unit: Option<&'static str>,
    pub display_unit: Option<&'static str>,
    /// Inclusive bounds, written as `min`/`max` and enforced by the engine when set.
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub description: String,
    /// The FMU(s) that declare it; the value reference is the same in each.
    pub fmus: Fmus,
}

impl Variable {
    /// Every field that reaches the XML, as one line, for the GUID.
    pub fn canonical_line(&self) -> String {
        let mut s = String::new();
        let _ = write!(
            s,
            "{}|{}|{:?}|{}|{}|{:?}|{:?}|{:?}|{:?}|{:?}|{:?}|{:?}|{}|{:?}",
            self.name,
            self.value_reference,
            self.key,
            self.causality.as_str(),
            self.variability.as_str(),
            self.initial.map(|i| i.as_str()),
            self.var_type,
            self.start,
            self.unit,
            self.display_unit,
            self.min,
            self.max,
            self.description,
            self.fmus
        );
        s
    }

    pub fn is_parameter(&self) -> bool {
        self.causality == Causality::Parameter
    }

    /// Whether FMU `fmu` declares it.
    pub fn is_in(&self, fmu: Fmu) -> bool {
        self.fmus.contains(fmu)
    }
}

/// Which value references FMU `fmu` declares (indexed by value reference): for the check that
/// every get and set makes of each value reference it is passed.
pub fn declared_mask(fmu: Fmu) -> &'static [bool] {
    static MASKS: OnceLock<[Vec<bool>; 2]> = OnceLock::new();
    &MASKS.get_or_init(|| Fmu::ALL.map(|f| variables().iter().map(|v| v.is_in(f)).collect()))[fmu as usize]
}

/// The variables FMU `fmu` declares, in table order (its `ModelVariables`).
pub fn variables_of(fmu: Fmu) -> &'static [&'static Variable] {
    static LISTS: OnceLock<[Vec<&'static Variable>; 2]> = OnceLock::new();
    let lists = LISTS.get_or_init(|| Fmu::ALL.map(|f| variables().iter().filter(|v| v.is_in(f)).collect()));
    &lists[fmu as usize]
}






/// The table, built once per process (immutable afterwards).
pub fn variables() -> &'static [Variable] {
    static TABLE: OnceLock<Vec<Variable>> = OnceLock::new();
    TABLE.get_or_init(build)
}

struct Builder {
    vars: Vec<Variable>,
    /// The FMU(s) of the variables pushed next.
    fmus: Fmus,
}

impl Builder {
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        name: String,
        key: Key,
        causality: Causality,
        variability: Variability,
        var_type: VariableType,
        start: Option<Start>,
        unit: Option<&'static str>,
        description: String,
    ) -> &mut Variable {
        let initial = match causality {
            Causality::Parameter => Some(Initial::Exact),
            Causality::Output => Some(Initial::Calculated),
            Causality::Input => None,
        };
        let value_reference = self.vars.len() as u32;
        self.vars.push(Variable {
            name,
            value_reference,
            key,
            causality,
            variability,
            initial,
            var_type,
            start,
            unit,
            display_unit: None,
            min: None,
            max: None,
            description,
            fmus: self.fmus,
        });
        self.vars.last_mut().expect("just pushed")
    }

    fn input(&mut self, name: String, key: Key, start: f64, unit: &'static str, description: String) {
        self.push(
            name,
            key,
            Causality::Input,
            Variability::Continuous,
            VariableType::Real,
            Some(Start::Real(start)),
            Some(unit),
            description,
        );
    }

    fn output(&mut self, name: String, key: Key, unit: Option<&'static str>, description: String) -> &mut Variable {
        self.push(name, key, Causality::Output, Variability::Continuous, VariableType::Real, None, unit, description)
    }

    fn discrete_output(&mut self, name: String, key: Key, var_type: VariableType, description: String) {
        self.push(name, key, Causality::Output, Variability::Discrete, var_type, None, None, description);
    }

    fn discrete_real_output(&mut self, name: String, key: Key, unit: &'static str, description: String) {
        self.push(name, key, Causality::Output, Variability::Discrete, VariableType::Real, None, Some(unit), description);
    }

    #[allow(clippy::too_many_arguments)]
    fn real_parameter(
        &mut self,
        name: &str,
        key: Key,
        variability: Variability,
        start: f64,
        unit: Option<&'static str>,
        min: Option<f64>,
        max: Option<f64>,
        description: &str,
    ) -> &mut Variable {
        let v = self.push(
            name.to_string(),
            key,
            Causality::Parameter,
            variability,
            VariableType::Real,
            Some(Start::Real(start)),
            unit,
            description.to_string(),
        );
        v.min = min;
        v.max = max;
        v
    }

    fn enum_parameter(&mut self, name: &str, key: Key, e: &'static Enumeration, start: i32, description: &str) {
        let min = e.items.iter().map(|i| i.0).min().map(f64::from);
        let max = e.items.iter().map(|i| i.0).max().map(f64::from);
        let v = self.push(
            name.to_string(),
            key,
            Causality::Parameter,
            Variability::Fixed,
            VariableType::Enumeration(e.name),
            Some(Start::Integer(start)),
            None,
            description.to_string(),
        );
        v.min = min;
        v.max = max;
    }
}

// --- forward dynamics
/// The variables of the forward-dynamics mode. Defaults: the bundled subject's chain
/// (`foot_chain_right.json`) and the foot-model paper's segments (masses as printed, inertias
/// read as 1e-3 kg m2, the subject's centres of mass; see `physics/src/dynamics/presets.rs`).
fn dynamics_variables(b: &mut Builder) {
    use Variability::Fixed;
    let d = Key::Dynamics;
    let shared = std::mem::replace(&mut b.fmus, Fmus::Dynamics);
    let knee_start = [0.0, 0.55, 0.0];
    for a in Axis::ALL {
        b.input(format!("knee.position.{}", a.name()), d(DynamicsKey::KneePosition(a)), knee_start[a.index()], "m", format!("Knee joint centre in ground, {} component", a.name()));
    }
    for a in Axis::ALL {
        b.input(format!("knee.velocity.{}", a.name()), d(DynamicsKey::KneeVelocity(a)), 0.0, "m/s", format!("Knee joint centre velocity, ground axes, {} component (its input derivative is the acceleration)", a.name()));
    }
    for q in QuaternionPart::ALL {
        b.input(format!("shank.orientation.{}", q.name()), d(DynamicsKey::ShankOrientation(q)), if q == QuaternionPart::W { 1.0 } else { 0.0 }, "1", format!("Shank orientation, unit quaternion body-to-ground (scalar first), {} component; normalised on input", q.name()));
    }
    for a in Axis::ALL {
        b.input(format!("shank.angular_velocity.{}", a.name()), d(DynamicsKey::ShankAngularVelocity(a)), 0.0, "rad/s", format!("Shank angular velocity, ground axes, {} component (its input derivative is the angular acceleration)", a.name()));
    }
    b.input("ankle.angle".into(), d(DynamicsKey::AnkleAngle), 0.0, "rad", "Ankle angle (> 0 dorsiflexion, about chain.ankle_axis)".into());
    b.input("ankle.speed".into(), d(DynamicsKey::AnkleSpeed), 0.0, "rad/s", "Ankle angular speed (its input derivative is the angular acceleration)".into());

    // The defaults are the physics' own: the bundled subject's chain and the paper's segments.
    let geometry = ChainGeometry::bundled_subject();
    let segments = paper_segments();
    let segments = [segments.0, segments.1, segments.2];
    let vector = |b: &mut Builder, name: &str, key: fn(Axis) -> DynamicsKey, v: [f64; 3], unit: &'static str, what: &str| {
        for a in Axis::ALL {
            b.real_parameter(&format!("{name}.{}", a.name()), Key::Dynamics(key(a)), Fixed, v[a.index()], Some(unit), Some(-10.0), Some(10.0), &format!("{what}, {} component", a.name()));
        }
    };
    vector(b, "chain.knee_in_shank", DynamicsKey::KneeInShank, geometry.knee_in_shank.into(), "m", "Knee joint centre (the driven point) in the shank frame");
    vector(b, "chain.ankle_in_shank", DynamicsKey::AnkleInShank, geometry.ankle_in_shank.into(), "m", "Ankle joint centre in the shank frame");
    vector(b, "chain.ankle_axis", DynamicsKey::AnkleAxisInShank, geometry.ankle_axis_in_shank.into(), "1", "Ankle axis in the shank frame (unit; positive angle by the right-hand rule)");
    for q in QuaternionPart::ALL {
        b.real_parameter(&format!("chain.hindfoot_in_shank.{}", q.name()), d(DynamicsKey::HindfootInShank(q)), Fixed, if q == QuaternionPart::W { 1.0 } else { 0.0 }, Some("1"), Some(-1.0), Some(1.0), &format!("Hindfoot frame relative to the shank frame at ankle angle 0, unit quaternion, {} component", q.name()));
    }
    vector(b, "chain.ankle_in_hindfoot", DynamicsKey::AnkleInHindfoot, geometry.ankle_in_hindfoot.into(), "m", "Ankle joint centre in the hindfoot frame");
    vector(b, "chain.mtp_in_hindfoot", DynamicsKey::MtpInHindfoot, geometry.mtp_in_hindfoot.into(), "m", "MTP joint centre (the toes origin) in the hindfoot frame");
    vector(b, "chain.mtp_axis", DynamicsKey::MtpAxisInHindfoot, geometry.mtp_axis_in_hindfoot.into(), "1", "MTP axis in the hindfoot frame (unit; positive angle: toes dorsiflexion)");
    for q in QuaternionPart::ALL {
        b.real_parameter(&format!("chain.toes_in_hindfoot.{}", q.name()), d(DynamicsKey::ToesInHindfoot(q)), Fixed, if q == QuaternionPart::W { 1.0 } else { 0.0 }, Some("1"), Some(-1.0), Some(1.0), &format!("Toes frame relative to the hindfoot frame at MTP angle 0, unit quaternion, {} component", q.name()));
    }
    for body in ChainBody::ALL {
        let n = body.name();
        let i = body as usize;
        b.real_parameter(&format!("{n}.mass"), d(DynamicsKey::Mass(body)), Fixed, segments[i].mass, Some("kg"), Some(0.0), Some(1000.0), &format!("Mass of the {n} (foot-model paper)"));
        for a in Axis::ALL {
            b.real_parameter(&format!("{n}.com.{}", a.name()), d(DynamicsKey::Com(body, a)), Fixed, segments[i].com[a.index()], Some("m"), Some(-10.0), Some(10.0), &format!("Centre of mass of the {n} in its frame, {} component", a.name()));
        }
        for part in InertiaPart::ALL {
            let diagonal = matches!(part, InertiaPart::Xx | InertiaPart::Yy | InertiaPart::Zz);
            b.real_parameter(&format!("{n}.inertia.{}", part.name()), d(DynamicsKey::Inertia(body, part)), Fixed, segments[i].inertia[part.index()], Some("kg.m2"), Some(if diagonal { 0.0 } else { -1e3 }), Some(1e3), &format!("Inertia of the {n} about its centre of mass, its axes, {} component", part.name()));
        }
    }
    b.real_parameter("mtp.stiffness", d(DynamicsKey::MtpStiffness), Fixed, 25.0, Some("N.m/rad"), Some(0.0), Some(1e6), "MTP torsional spring stiffness");
    b.real_parameter("mtp.damping", d(DynamicsKey::MtpDamping), Fixed, 2.0, Some("N.m.s/rad"), Some(0.0), Some(1e6), "MTP torsional damping");
    b.real_parameter("mtp.neutral_angle", d(DynamicsKey::MtpNeutralAngle), Fixed, 0.0, Some("rad"), Some(-3.0), Some(3.0), "MTP angle of zero spring moment");
    b.real_parameter("mtp.start_angle", d(DynamicsKey::MtpStartAngle), Fixed, 0.0, Some("rad"), Some(-3.0), Some(3.0), "MTP angle at the start time");
    b.real_parameter("mtp.start_speed", d(DynamicsKey::MtpStartSpeed), Fixed, 0.0, Some("rad/s"), Some(-1e3), Some(1e3), "MTP angular speed at the start time");
    b.real_parameter("dynamics.gravity", d(DynamicsKey::Gravity), Fixed, 9.81, Some("m/s2"), Some(0.0), Some(100.0), "Gravitational acceleration, against the floor normal");
    b.real_parameter("dynamics.max_step", d(DynamicsKey::MaxStep), Fixed, 1e-3, Some("s"), Some(1e-7), Some(1.0), "Largest internal step of the forward dynamics (implicit trapezoidal, error-controlled)")
        .display_unit = Some("ms");
    b.real_parameter("dynamics.tolerance", d(DynamicsKey::Tolerance), Fixed, 1e-6, Some("m"), Some(1e-12), Some(1.0), "Local position error per internal step that the step-size control keeps");
    b.enum_parameter("dynamics.formulation", d(DynamicsKey::Formulation), &FORMULATION, 1, "1 = minimal (the MTP angle alone, fast), 2 = natural coordinates (the reference multibody formulation); both integrate the same dynamics with the same trapezoidal rule and step control");

    b.output("mtp.angle".into(), d(DynamicsKey::MtpAngle), Some("rad"), "MTP angle (toes dorsiflexion > 0)".into());
    b.output("mtp.speed".into(), d(DynamicsKey::MtpSpeed), Some("rad/s"), "MTP angular speed".into());
    b.output("mtp.moment".into(), d(DynamicsKey::MtpMoment), Some("N.m"), "Spring-damper moment on the toes about the MTP axis".into());
    for seg in Segment::ALL {
        let s = seg.name();
        for a in Axis::ALL {
            b.output(format!("dynamics.{s}.position.{}", a.name()), d(DynamicsKey::ComputedPosition(seg, a)), Some("m"), format!("Computed {s} origin in ground, {} component", a.name()));
        }
        for q in QuaternionPart::ALL {
            b.output(format!("dynamics.{s}.orientation.{}", q.name()), d(DynamicsKey::ComputedOrientation(seg, q)), Some("1"), format!("Computed {s} orientation (unit quaternion body-to-ground), {} component", q.name()));
        }
        for a in Axis::ALL {
            b.output(format!("dynamics.{s}.velocity.{}", a.name()), d(DynamicsKey::ComputedVelocity(seg, a)), Some("m/s"), format!("Computed {s} origin velocity, {} component", a.name()));
        }
        for a in Axis::ALL {
            b.output(format!("dynamics.{s}.angular_velocity.{}", a.name()), d(DynamicsKey::ComputedAngularVelocity(seg, a)), Some("rad/s"), format!("Computed {s} angular velocity, {} component", a.name()));
        }
    }
    for a in Axis::ALL {
        b.output(format!("knee.force.{}", a.name()), d(DynamicsKey::KneeForce(a)), Some("N"), format!("Load of the modelled chain on the host at the knee joint centre (apply it to the host's segment there), {} component", a.name()));
    }
    for a in Axis::ALL {
        b.output(format!("knee.moment.{}", a.name()), d(DynamicsKey::KneeMoment(a)), Some("N.m"), format!("Moment of that load about the knee joint centre, {} component", a.name()));
    }
    b.output("constraint.residual".into(), d(DynamicsKey::ConstraintResidual), Some("m"), "Norm of the natural-coordinates constraint residual".into());
    b.output("energy.kinetic".into(), d(DynamicsKey::KineticEnergy), Some("J"), "Kinetic energy of shank, hindfoot and toes".into());
    b.output("energy.spring".into(), d(DynamicsKey::SpringEnergy), Some("J"), "MTP spring energy".into());
    b.output("energy.contact_elastic".into(), d(DynamicsKey::ContactEnergy), Some("J"), "Elastic energy stored in the contacts".into());
    b.output("energy.dissipated_contact".into(), d(DynamicsKey::ContactDissipated), Some("J"), "Energy dissipated by the contact damping since the start".into());
    b.output("energy.dissipated_friction".into(), d(DynamicsKey::FrictionDissipated), Some("J"), "Energy dissipated by friction since the start".into());
    b.output("energy.dissipated_mtp".into(), d(DynamicsKey::MtpDissipated), Some("J"), "Energy dissipated by the MTP damper since the start".into());
    b.discrete_output("dynamics.steps".into(), d(DynamicsKey::Steps), VariableType::Integer, "Internal integration steps since the start".into());
    b.fmus = shared;
}


fn build() -> Vec<Variable> {
    use Causality::*;
    use Variability::*;
    // The segment poses are FootContact's inputs only (FootDynamics computes them).
    let mut b = Builder { vars: Vec::new(), fmus: Fmus::Contact };

    // Inputs: the 13 kinematic values of each segment, ground axes.
    for seg in Segment::ALL {
        let s = seg.name();
        for a in Axis::ALL {
            b.input(
                format!("{s}.position.{}", a.name()),
                Key::Position(seg, a),
                0.0,
                "m",
                format!("{s} origin position in ground, {} component", a.name()),
            );
        }
        for q in QuaternionPart::ALL {
            b.input(
                format!("{s}.orientation.{}", q.name()),
                Key::Orientation(seg, q),
                if q == QuaternionPart::W { 1.0 } else { 0.0 },
                "1",
                format!("{s} orientation, unit quaternion body-to-ground (scalar first), {} component; normalised on input", q.name()),
            );
        }
        for a in Axis::ALL {
            b.input(
                format!("{s}.velocity.{}", a.name()),
                Key::Velocity(seg, a),
                0.0,
                "m/s",
                format!("{s} origin velocity, ground axes, {} component", a.name()),
            );
        }
        for a in Axis::ALL {
            b.input(
                format!("{s}.angular_velocity.{}", a.name()),
                Key::AngularVelocity(seg, a),
                0.0,
                "rad/s",
                format!("{s} angular velocity, ground axes, {} component", a.name()),
            );
        }
    }

    // Outputs: ground reaction, segment wrenches, per-sphere detail; both FMUs compute them, and
    // both take the contact model's parameters below.
    b.fmus = Fmus::Both;
    for a in Axis::ALL {
        b.output(format!("grf.force.{}", a.name()), Key::GrfForce(a), Some("N"), format!("Ground reaction force on the foot (floor on foot), {} component", a.name()));
    }
    for a in Axis::ALL {
        b.output(format!("grf.moment.{}", a.name()), Key::GrfMoment(a), Some("N.m"), format!("Moment of the ground reaction about the ground origin, {} component", a.name()));
    }
    for a in Axis::ALL {
        b.output(format!("grf.cop.{}", a.name()), Key::GrfCop(a), Some("m"), format!("Centre of pressure on the floor plane, {} component (hindfoot origin projected on the floor while unloaded, see grf.cop_valid)", a.name()));
    }
    b.output("grf.free_moment".into(), Key::GrfFreeMoment, Some("N.m"), "Free moment: the up component of the ground reaction moment about the centre of pressure".into());
    b.discrete_output("grf.cop_valid".into(), Key::GrfCopValid, VariableType::Boolean, "true when the normal force exceeds grf.cop_force_threshold and grf.cop is the centre of pressure".into());
    for seg in Segment::ALL {
        let s = seg.name();
        for a in Axis::ALL {
            b.output(format!("{s}.force.{}", a.name()), Key::SegmentForce(seg, a), Some("N"), format!("Contact force on the {s}, ground axes, {} component", a.name()));
        }
        for a in Axis::ALL {
            b.output(format!("{s}.moment.{}", a.name()), Key::SegmentMoment(seg, a), Some("N.m"), format!("Contact moment on the {s} about its origin, ground axes, {} component", a.name()));
        }
    }
    b.discrete_output("contacts".into(), Key::Contacts, VariableType::Integer, "Number of spheres in contact (penetration > 0)".into());
    for i in 0..MAX_SPHERES {
        let n = i + 1;
        b.output(format!("sphere[{n}].penetration"), Key::SpherePenetration(i), Some("m"), format!("Penetration of sphere {n} into the floor (negative: clearance)")).display_unit = Some("mm");
        b.output(format!("sphere[{n}].penetration_rate"), Key::SpherePenetrationRate(i), Some("m/s"), format!("Penetration rate of sphere {n}"));
        b.output(format!("sphere[{n}].normal_force"), Key::SphereNormalForce(i), Some("N"), format!("Normal force of sphere {n} (>= 0; the smooth law pulls slightly during fast withdrawal, as OpenSim)"));
        for a in Axis::ALL {
            b.output(format!("sphere[{n}].friction.{}", a.name()), Key::SphereFriction(i, a), Some("N"), format!("Friction force of sphere {n} on the foot, ground axes, {} component", a.name()));
        }
        b.output(format!("sphere[{n}].friction_term.coulomb"), Key::SphereFrictionCoulomb(i), Some("N"), format!("Coulomb term of the friction magnitude of sphere {n}"));
        b.output(format!("sphere[{n}].friction_term.stribeck"), Key::SphereFrictionStribeck(i), Some("N"), format!("Stribeck (break-away) term of the friction magnitude of sphere {n}"));
        b.output(format!("sphere[{n}].friction_term.viscous"), Key::SphereFrictionViscous(i), Some("N"), format!("Viscous term of the friction magnitude of sphere {n}"));
        b.discrete_output(format!("sphere[{n}].in_contact"), Key::SphereInContact(i), VariableType::Boolean, format!("true while sphere {n} penetrates the floor"));
    }

    // Step-averaged outputs: impulse / h over the last communication step (what a master needs
    // for energy-consistent coupling). Constant between communication points, hence discrete.
    let mean = "mean over the last communication step (impulse / h; the value at the current inputs before the first step)";
    for a in Axis::ALL {
        b.discrete_real_output(format!("grf.mean_force.{}", a.name()), Key::MeanGrfForce(a), "N", format!("Ground reaction force on the foot, {} component, {mean}", a.name()));
    }
    for a in Axis::ALL {
        b.discrete_real_output(format!("grf.mean_moment.{}", a.name()), Key::MeanGrfMoment(a), "N.m", format!("Ground reaction moment about the ground origin, {} component, {mean}", a.name()));
    }
    for seg in Segment::ALL {
        let s = seg.name();
        for a in Axis::ALL {
            b.discrete_real_output(format!("{s}.mean_force.{}", a.name()), Key::MeanSegmentForce(seg, a), "N", format!("Contact force on the {s}, ground axes, {} component, {mean}", a.name()));
        }
        for a in Axis::ALL {
            b.discrete_real_output(format!("{s}.mean_moment.{}", a.name()), Key::MeanSegmentMoment(seg, a), "N.m", format!("Contact moment on the {s} about its origin, ground axes, {} component, {mean}", a.name()));
        }
    }

    // Parameters. Defaults: OpenSim's Moco example3DWalking contact parameters, which match the
    // bundled walking trial; the other laws default to equivalents (see documentation).
    b.real_parameter("floor.height", Key::FloorHeight, Tunable, 0.0, Some("m"), Some(-10.0), Some(10.0), "Height of the floor plane along the up axis");
    b.enum_parameter("floor.up_axis", Key::FloorUpAxis, &UP_AXIS, 2, "Ground axis normal to the floor: 2 = Y (OpenSim), 3 = Z");
    for a in Axis::ALL {
        b.real_parameter(&format!("floor.belt_velocity.{}", a.name()), Key::FloorBeltVelocity(a), Tunable, 0.0, Some("m/s"), Some(-100.0), Some(100.0), &format!("Floor (treadmill belt) velocity, ground axes, {} component; slip is measured against it. The belt moves in the floor plane: the up-axis component must be 0", a.name()));
    }
    b.real_parameter("grf.cop_force_threshold", Key::CopForceThreshold, Tunable, 1.0, Some("N"), Some(0.0), Some(1e6), "Normal force below which the centre of pressure is undefined (grf.cop_valid = false)");

    b.enum_parameter("contact.normal_law", Key::NormalLaw, &NORMAL_LAW, 3, "Normal force law");
    b.enum_parameter("contact.friction_law", Key::FrictionLaw, &FRICTION_LAW, 3, "Friction force law");

    // Hunt-Crossley defaults: the OpenSim default (E = 1e6 Pa, c = 2 s/m, R = 0.035 m) rewritten
    // as K = (sqrt(2)/3) E sqrt(R) and chi = 1.5 c K.
    b.real_parameter("normal.hunt_crossley.stiffness", Key::HuntCrossleyStiffness, Tunable, 88_191.710_368_819_7, None, Some(0.0), Some(1e12), "Hunt-Crossley stiffness K (N/m^m)");
    b.real_parameter("normal.hunt_crossley.exponent", Key::HuntCrossleyExponent, Tunable, 1.5, Some("1"), Some(1.0), Some(3.0), "Hunt-Crossley exponent m (1.5: Hertz)");
    b.enum_parameter("normal.hunt_crossley.damping_model", Key::HuntCrossleyDampingModel, &DAMPING_MODEL, 1, "How the hysteresis damping chi is obtained");
    b.real_parameter("normal.hunt_crossley.damping", Key::HuntCrossleyDamping, Tunable, 264_575.131_106_459_1, None, Some(0.0), Some(1e14), "Hunt-Crossley hysteresis damping chi (N s/m^(m+1)), used when damping_model = direct");
    b.real_parameter("normal.hunt_crossley.restitution", Key::HuntCrossleyRestitution, Tunable, 0.5, Some("1"), Some(0.01), Some(1.0), "Coefficient of restitution e, used by the hunt_crossley, lankarani_nikravesh and flores damping models");
    b.real_parameter("normal.hunt_crossley.impact_velocity", Key::HuntCrossleyImpactVelocity, Tunable, 1.0, Some("m/s"), Some(0.01), Some(100.0), "Reference impact velocity v0 for the restitution-based damping models");

    b.real_parameter("normal.linear.stiffness", Key::LinearStiffness, Tunable, 1.5e4, Some("N/m"), Some(0.0), Some(1e12), "Linear spring stiffness k (friction study, Table 1)");
    b.real_parameter("normal.linear.damping", Key::LinearDamping, Tunable, 1.0e4, None, Some(0.0), Some(1e14), "Nonlinear damping chi in c(d) = chi d^p (N s/m^(p+1))");
    b.real_parameter("normal.linear.damping_exponent", Key::LinearDampingExponent, Tunable, 1.0, Some("1"), Some(0.0), Some(3.0), "Exponent p of the penetration-dependent damping c(d) = chi d^p");

    b.real_parameter("normal.opensim.stiffness", Key::OpenSimStiffness, Tunable, 1.0e6, Some("Pa"), Some(0.0), Some(1e12), "Plane-strain modulus E of OpenSim's HuntCrossleyForce (Moco example: 1e6)");
    b.real_parameter("normal.opensim.dissipation", Key::OpenSimDissipation, Tunable, 2.0, Some("s/m"), Some(0.0), Some(1e4), "Hunt-Crossley dissipation c of OpenSim's HuntCrossleyForce (Moco example: 2)");

    b.real_parameter("friction.coulomb_viscous.coulomb", Key::CoulombViscousCoulomb, Tunable, 0.8, Some("1"), Some(0.0), Some(10.0), "Coulomb coefficient mu_c");
    b.real_parameter("friction.coulomb_viscous.viscous", Key::CoulombViscousViscous, Tunable, 0.0, Some("N.s/m"), Some(0.0), Some(1e6), "Viscous coefficient mu_d (force per slip speed)");
    b.real_parameter("friction.coulomb_viscous.transition_velocity", Key::CoulombViscousTransitionVelocity, Tunable, 0.05, Some("m/s"), Some(1e-9), Some(10.0), "Slip speed below which the Coulomb term grows linearly from zero (regularisation)");

    b.real_parameter("friction.stribeck.coulomb", Key::StribeckCoulomb, Tunable, 0.25, Some("1"), Some(0.0), Some(10.0), "Coulomb coefficient mu, F_C = mu f_n (friction study, Table 1)");
    b.real_parameter("friction.stribeck.breakaway_ratio", Key::StribeckBreakawayRatio, Tunable, 1.2, Some("1"), Some(1.0), Some(10.0), "Break-away force over Coulomb force, F_brk / F_C (Table 1: 1.2)");
    b.real_parameter("friction.stribeck.stribeck_velocity", Key::StribeckVelocity, Tunable, 0.85, Some("m/s"), Some(1e-9), Some(100.0), "Stribeck velocity v_str (Table 1: 0.85)");
    b.real_parameter("friction.stribeck.threshold_velocity", Key::StribeckThresholdVelocity, Tunable, 1e-6, Some("m/s"), Some(1e-12), Some(10.0), "Threshold velocity v_th below which the law is linear in v (Table 1: 1e-6)");
    b.real_parameter("friction.stribeck.viscous", Key::StribeckViscous, Tunable, 0.1, Some("N.s/m"), Some(0.0), Some(1e6), "Viscous coefficient c_v, F_v = c_v v (Table 1: 0.1)");
    b.real_parameter("friction.stribeck.sigma", Key::StribeckSigma, Tunable, 1.0, Some("1"), Some(0.0), Some(1e6), "sigma of the friction study's Table 1, printed there without a definition; recorded, has no effect on the forces");

    b.real_parameter("friction.opensim.static", Key::OpenSimStaticFriction, Tunable, 0.8, Some("1"), Some(0.0), Some(10.0), "Static friction coefficient mu_s (Moco example: 0.8)");
    b.real_parameter("friction.opensim.dynamic", Key::OpenSimDynamicFriction, Tunable, 0.8, Some("1"), Some(0.0), Some(10.0), "Dynamic friction coefficient mu_d (Moco example: 0.8)");
    b.real_parameter("friction.opensim.viscous", Key::OpenSimViscousFriction, Tunable, 0.5, Some("s/m"), Some(0.0), Some(1e4), "Viscous friction coefficient mu_v (Moco example: 0.5)");
    b.real_parameter("friction.opensim.transition_velocity", Key::OpenSimTransitionVelocity, Tunable, 0.2, Some("m/s"), Some(1e-9), Some(10.0), "Transition velocity v_t0 (Moco example: 0.2)");

    // Elastic-anchor friction (contact.friction_law = elastic_anchor): per sphere.
    b.real_parameter("friction.elastic_anchor.static", Key::ElasticAnchorStatic, Tunable, 0.8, Some("1"), Some(0.0), Some(10.0), "Static coefficient mu_s: the anchor holds while the spring force is at most mu_s f_n");
    b.real_parameter("friction.elastic_anchor.kinetic", Key::ElasticAnchorKinetic, Tunable, 0.6, Some("1"), Some(0.0), Some(10.0), "Kinetic coefficient mu_k (<= mu_s): friction while the anchor slides is mu_k f_n");
    b.real_parameter("friction.elastic_anchor.stiffness", Key::ElasticAnchorStiffness, Tunable, 2.0e5, Some("N/m"), Some(1e-3), Some(1e12), "Tangential spring stiffness k between a sphere's contact point and its anchor");
    b.real_parameter("friction.elastic_anchor.damping", Key::ElasticAnchorDamping, Tunable, 500.0, Some("N.s/m"), Some(0.0), Some(1e9), "Tangential damping c acting on the slip velocity while anchored");

    // Stepping inside fmi2DoStep.
    // FootContact's sub-steps; FootDynamics' integrator has dynamics.max_step.
    let substep = b.real_parameter("cosimulation.max_substep", Key::MaxSubstep, Tunable, 1e-4, Some("s"), Some(1e-7), Some(1.0), "Longest sub-step inside fmi2DoStep when the inputs move within the step (input derivatives set) or the friction state evolves; with the elastic-anchor law sub-steps are also short enough that a sphere slips by at most a quarter of its stick range mu_k f_n / k");
    substep.display_unit = Some("ms");
    substep.fmus = Fmus::Contact;

    b.push(
        "spheres.preset".into(),
        Key::SpheresPreset,
        Parameter,
        Fixed,
        VariableType::String,
        Some(Start::String("opensim-moco-6")),
        None,
        "Sphere set: opensim-moco-6, foot-model-paper-9, friction-study-5, or custom (then spheres.count and sphere[i].* apply)".into(),
    );
    let count = b.push(
        "spheres.count".into(),
        Key::SpheresCount,
        Parameter,
        Fixed,
        VariableType::Integer,
        Some(Start::Integer(0)),
        None,
        format!("Number of spheres when spheres.preset = custom (1..{MAX_SPHERES})"),
    );
    count.min = Some(0.0);
    count.max = Some(MAX_SPHERES as f64);
    for i in 0..MAX_SPHERES {
        let n = i + 1;
        let seg = b.push(
            format!("sphere[{n}].segment"),
            Key::SphereSegment(i),
            Parameter,
            Fixed,
            VariableType::Integer,
            Some(Start::Integer(1)),
            None,
            format!("Segment that carries sphere {n} when spheres.preset = custom: 1 hindfoot, 2 toes"),
        );
        seg.min = Some(1.0);
        seg.max = Some(2.0);
        for a in Axis::ALL {
            b.real_parameter(&format!("sphere[{n}].center.{}", a.name()), Key::SphereCenter(i, a), Tunable, 0.0, Some("m"), Some(-1.0), Some(1.0), &format!("Centre of sphere {n} in its segment's frame, {} component (custom preset)", a.name()));
        }
        b.real_parameter(&format!("sphere[{n}].radius"), Key::SphereRadius(i), Tunable, 0.035, Some("m"), Some(0.0), Some(1.0), &format!("Radius of sphere {n} (custom preset; 0 = point contact)"))
            .display_unit = Some("mm");
    }

    // --- forward dynamics (FootDynamics)
    dynamics_variables(&mut b);

    // --- left foot, parameter file
    b.enum_parameter("foot.side", Key::FootSide, &FOOT_SIDE, 1, "Which foot: 1 = right (default), 2 = left. Sphere sets (presets and sphere[i].center.*) are given for the right foot; on the left foot their segment z is negated (mirrored across the sagittal plane), so one parameter set serves both feet in a ground frame with Z to the subject's right (OpenSim)");
    b.push(
        "parameters.file".into(),
        Key::ParametersFile,
        Parameter,
        Fixed,
        VariableType::String,
        Some(Start::String("")),
        None,
        "JSON parameter file ({\"parameters\": {FMU parameter name: value}}), e.g. one written by `footcontact identify`; a relative path is resolved against the FMU's resources directory. Read and checked when set. Parameters set individually take precedence over the file's values, whatever the order; \"\" = none".into(),
    );

    // OpenSim's SmoothSphereHalfSpaceForce, with OpenSim's names and OpenSim 4.6's defaults
    // (Moco's example3DWalking sets stiffness 1e6, dissipation 2, friction 0.8/0.8/0.5, 0.2).
    b.real_parameter("normal.smooth.stiffness", Key::SmoothStiffness, Tunable, 1.0, Some("Pa"), Some(0.0), Some(1e12), "SmoothSphereHalfSpaceForce stiffness: plane-strain modulus E (OpenSim default 1; Moco example: 1e6)");
    b.real_parameter("normal.smooth.dissipation", Key::SmoothDissipation, Tunable, 0.0, Some("s/m"), Some(0.0), Some(1e4), "SmoothSphereHalfSpaceForce dissipation c (OpenSim default 0; Moco example: 2)");
    b.real_parameter("normal.smooth.constant_contact_force", Key::SmoothConstantContactForce, Tunable, 1e-5, None, Some(0.0), Some(1.0), "SmoothSphereHalfSpaceForce constant_contact_force eps, added to d^2 (m^2) in the Hertz force and to v^2 (m^2/s^2) in the friction's slip speed, as OpenSim does (default 1e-5); must be > 0");
    b.real_parameter("normal.smooth.hertz_smoothing", Key::SmoothHertzSmoothing, Tunable, 300.0, Some("1/m"), Some(0.0), Some(1e8), "SmoothSphereHalfSpaceForce hertz_smoothing b_d: the Hertz force is blended by (1 + tanh(b_d d))/2 (default 300); must be > 0");
    b.real_parameter("normal.smooth.hunt_crossley_smoothing", Key::SmoothHuntCrossleySmoothing, Tunable, 50.0, Some("s/m"), Some(0.0), Some(1e8), "SmoothSphereHalfSpaceForce hunt_crossley_smoothing b_v: the damped force is blended by (1 + tanh(b_v (d_dot + 2/(3c))))/2 (default 50); must be > 0");
    b.real_parameter("friction.smooth.static_friction", Key::SmoothStaticFriction, Tunable, 0.0, Some("1"), Some(0.0), Some(10.0), "SmoothSphereHalfSpaceForce static_friction mu_s (OpenSim default 0; Moco example: 0.8)");
    b.real_parameter("friction.smooth.dynamic_friction", Key::SmoothDynamicFriction, Tunable, 0.0, Some("1"), Some(0.0), Some(10.0), "SmoothSphereHalfSpaceForce dynamic_friction mu_d (OpenSim default 0; Moco example: 0.8)");
    b.real_parameter("friction.smooth.viscous_friction", Key::SmoothViscousFriction, Tunable, 0.0, Some("s/m"), Some(0.0), Some(1e4), "SmoothSphereHalfSpaceForce viscous_friction mu_v (OpenSim default 0; Moco example: 0.5)");
    b.real_parameter("friction.smooth.transition_velocity", Key::SmoothTransitionVelocity, Tunable, 0.01, Some("m/s"), Some(1e-9), Some(10.0), "SmoothSphereHalfSpaceForce transition_velocity v_t0 (OpenSim default 0.01; Moco example: 0.2)");
    // Interface mobility of the host (mobility coupling), upper triangle: FootContact's, whose
    // inputs are the segments' poses.
    b.fmus = Fmus::Contact;
    for i in 0..MOBILITY_SIZE {
        for j in i..MOBILITY_SIZE {
            let (row, col) = (mobility_coordinate(i), mobility_coordinate(j));
            let unit = match (row.1, col.1) {
                (false, false) => "1/kg",
                (true, true) => "1/(kg.m2)",
                _ => "1/(kg.m)",
            };
            let quantity = |(segment, angular, axis): (Segment, bool, Axis)| {
                format!("{} {} {}", segment.name(), if angular { "angular" } else { "linear" }, axis.name())
            };
            b.real_parameter(
                &format!("coupling.mobility[{},{}]", i + 1, j + 1),
                Key::CouplingMobility(i, j),
                Tunable,
                0.0,
                Some(unit),
                (i == j).then_some(0.0),
                None,
                &format!(
                    "Host's interface mobility (J M^-1 J^T at the segment origins, symmetric positive semi-definite; only i <= j is declared), row {} ({}) by column {} ({}): the change of that acceleration per unit of that wrench component. All zero (default): no coupling, the inputs are taken as they are",
                    i + 1,
                    quantity(row),
                    j + 1,
                    quantity(col)
                ),
            );
        }
    }
    b.vars
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn names_and_keys_are_unique_and_value_references_are_indices() {
        let vars = variables();
        let names: HashSet<_> = vars.iter().map(|v| v.name.as_str()).collect();
        let keys: HashSet<_> = vars.iter().map(|v| v.key).collect();
        assert_eq!(names.len(), vars.len());
        assert_eq!(keys.len(), vars.len());
        for (i, v) in vars.iter().enumerate() {
            assert_eq!(v.value_reference as usize, i);
        }
    }

    #[test]
    fn every_input_and_parameter_has_a_start_inside_its_bounds() {
        for v in variables() {
            if v.causality == Causality::Output {
                assert!(v.start.is_none(), "{}", v.name);
                continue;
            }
            let start = match v.start.clone().expect("start") {
                Start::Real(x) => x,
                Start::Integer(i) => f64::from(i),
                _ => continue,
            };
            if let Some(min) = v.min {
                assert!(start >= min, "{}", v.name);
            }
            if let Some(max) = v.max {
                assert!(start <= max, "{}", v.name);
            }
        }
    }

    #[test]
    fn guid_is_stable() {
        for fmu in Fmu::ALL {
            assert_eq!(crate::guid(fmu), crate::guid(fmu));
            assert_eq!(crate::guid(fmu).len(), 38);
        }
    }
}
