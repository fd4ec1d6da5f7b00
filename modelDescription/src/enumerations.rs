//! The enumerations of the table: each is declared once, as a Rust type whose variants carry
//! the code, the item name and the description that `TypeDefinitions` lists, so that the engine
//! decodes a code by matching on variants and its messages list the allowed items from here.

/// An enumeration declared in `TypeDefinitions`: (value, item name, description).
#[derive(Debug, Clone)]
pub struct Enumeration {
    pub name: &'static str,
    pub description: &'static str,
    pub items: &'static [(i32, &'static str, &'static str)],
}

impl Enumeration {
    /// "1 (right), 2 (left)": the allowed codes, for messages.
    pub fn allowed(&self) -> String {
        self.items.iter().map(|(code, item, _)| format!("{code} ({item})")).collect::<Vec<_>>().join(", ")
    }
}

/// A Rust type of one of the table's enumerations.
pub trait Choice: Sized + Copy + 'static {
    const ENUMERATION: &'static Enumeration;
    const ALL: &'static [Self];
    fn code(self) -> i32;

    fn from_code(code: i32) -> Option<Self> {
        Self::ALL.iter().copied().find(|c| c.code() == code)
    }

    /// The item name (`"right"`).
    fn item(self) -> &'static str {
        let code = self.code();
        Self::ENUMERATION.items.iter().find(|(c, _, _)| *c == code).map(|(_, item, _)| *item).expect("every variant is an item")
    }

    /// The choice of `code` for the variable `name`, or the message that names both and lists
    /// the allowed codes.
    fn decode(name: &str, code: i32) -> Result<Self, String> {
        Self::from_code(code).ok_or_else(|| format!("{name} = {code} is not allowed: {}", Self::ENUMERATION.allowed()))
    }
}

macro_rules! enumeration {
    ($(#[$doc:meta])* $ty:ident, $constant:ident, $name:literal, $description:literal, [$($variant:ident = $code:literal, $item:literal, $item_description:literal;)+]) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $ty {
            $($variant),+
        }

        pub const $constant: Enumeration = Enumeration { name: $name, description: $description, items: &[$(($code, $item, $item_description)),+] };

        impl Choice for $ty {
            const ENUMERATION: &'static Enumeration = &$constant;
            const ALL: &'static [Self] = &[$($ty::$variant),+];
            fn code(self) -> i32 {
                match self {
                    $($ty::$variant => $code),+
                }
            }
        }
    };
}
enumeration!(
    /// The ground axis normal to the floor (`floor.up_axis`).
    UpAxisChoice, UP_AXIS, "UpAxis", "The ground axis normal to the floor", [
        Y = 2, "y", "Y up (OpenSim)";
        Z = 3, "z", "Z up (MuJoCo, Modelica, the foot-model paper)";
]);

enumeration!(
    /// The normal force law (`contact.normal_law`).
    NormalLawChoice, NORMAL_LAW, "NormalLaw", "Normal (penetration) force law", [
        HuntCrossley = 1, "hunt_crossley", "Hunt-Crossley: K d^m + chi d^m d_dot (foot-model paper)";
        LinearSpring = 2, "linear_spring", "Linear spring, nonlinear damping: k d + chi d^p d_dot (friction study, Eq. 1)";
        OpensimHertz = 3, "opensim_hertz", "OpenSim/Simbody HuntCrossleyForce: (sqrt(2)/3) E sqrt(R) d^1.5 (1 + 1.5 c d_dot)";
        Smooth = 4, "smooth", "OpenSim/Simbody SmoothSphereHalfSpaceForce: Hertz on sqrt(d^2 + eps) and Hunt-Crossley, each switched by a tanh (smooth everywhere, acts slightly before contact)";
]);

enumeration!(
    /// The friction law (`contact.friction_law`).
    FrictionLawChoice, FRICTION_LAW, "FrictionLaw", "Tangential (friction) force law", [
        CoulombViscous = 1, "coulomb_viscous", "Coulomb + viscous, mu_c f_n + mu_d v, regularised below the transition velocity (foot-model paper)";
        Stribeck = 2, "stribeck", "Coulomb + Stribeck break-away + viscous, linear below the threshold velocity (friction study, Eq. 2)";
        Opensim = 3, "opensim", "OpenSim/Simbody (Hollars) static, dynamic and viscous friction";
        ElasticAnchor = 4, "elastic_anchor", "Elastic anchor: damped tangential spring to an anchor on the floor that slides beyond mu_s f_n with mu_k f_n (stateful, no creep)";
        Smooth = 5, "smooth", "OpenSim/Simbody SmoothSphereHalfSpaceForce friction: the Hollars law on the slip speed sqrt(v^2 + eps)";
]);

enumeration!(
    /// How the Hunt–Crossley hysteresis damping is obtained (`normal.hunt_crossley.damping_model`).
    DampingModelChoice, DAMPING_MODEL, "DampingModel", "How the Hunt-Crossley hysteresis damping chi is obtained", [
        Direct = 1, "direct", "chi given directly by normal.hunt_crossley.damping";
        HuntCrossley = 2, "hunt_crossley", "chi = 3K(1-e)/(2 v0) (Hunt and Crossley 1975)";
        LankaraniNikravesh = 3, "lankarani_nikravesh", "chi = 3K(1-e^2)/(4 v0) (Lankarani and Nikravesh 1990; e near 1)";
        Flores = 4, "flores", "chi = 8K(1-e)/(5 e v0) (Flores et al. 2011; soft contacts)";
]);

enumeration!(
    /// Which foot an instance models (`foot.side`).
    FootSideChoice, FOOT_SIDE, "FootSide", "Which foot the instance models", [
        Right = 1, "right", "Right foot: the sphere set as given (segment z lateral)";
        Left = 2, "left", "Left foot: the sphere set mirrored across the sagittal plane (segment z negated), in the same ground frame (lateral axis Z to the subject's right, as OpenSim)";
]);

enumeration!(
    /// The coordinates the forward dynamics integrates (`dynamics.formulation`).
    FormulationChoice, FORMULATION, "Formulation", "Coordinates the forward dynamics integrates", [
        Minimal = 1, "minimal", "The MTP angle alone: one scalar equation of motion of the toes about the MTP axis (fast)";
        Natural = 2, "natural", "Natural (fully Cartesian) coordinates of shank, hindfoot and toes, index-3 augmented Lagrangian (the general multibody formulation, the reference)";
]);

/// Every enumeration, in the order `TypeDefinitions` lists them.
pub fn enumerations() -> [&'static Enumeration; 6] {
    [&UP_AXIS, &NORMAL_LAW, &FRICTION_LAW, &DAMPING_MODEL, &FOOT_SIDE, &FORMULATION]
}

/// The enumerations the variables of FMU `fmu` use, in the same order (its `TypeDefinitions`).
pub fn enumerations_of(fmu: crate::Fmu) -> Vec<&'static Enumeration> {
    let used = |e: &Enumeration| crate::variables_of(fmu).iter().any(|v| v.var_type == crate::VariableType::Enumeration(e.name));
    enumerations().into_iter().filter(|e| used(e)).collect()
}
