//! Analytic partial derivatives of the contact model (what interface-Jacobian coupling and
//! `fmi2GetDirectionalDerivative` need): of every per-sphere result, of the segment wrenches and
//! of the ground reaction, with respect to each segment's kinematics.
//!
//! Coordinates of a segment's kinematics (12 columns): δr (origin position, 3), δθ (a small
//! rotation about the ground axes: the perturbed orientation is exp(δθ)·q, 3), v (3), ω (3).
//! The chain (DESIGN §1.2): a = Q c, δ = R − (r + a − p0)·n, arm = P − r = a − (R − δ/2) n,
//! v_P = v + ω × arm − v_floor, δ̇ = −v_P·n, v_t = v_P − (v_P·n) n; so ∂a/∂δθ = −[a]×,
//! ∂δ/∂r = −nᵀ, ∂δ/∂δθ = nᵀ[a]×, ∂arm = −∂a/… + ½ n ∂δ, ∂v_P/∂(r, δθ) = [ω]× ∂arm,
//! ∂v_P/∂ω = −[arm]×. Each law gives its partials in (δ, δ̇) and (f_n, v_t, P); the force
//! f = f_n n + f_t and its moment arm × f follow by the product rule.
//!
//! At the kinks of the non-smooth laws (contact onset δ = 0, the clamp f_n = 0, a friction law's
//! transition min(v/v_t0, 1) at v = v_t0, the Stribeck threshold, the elastic anchor's stick
//! limit, the COP threshold) the partials of the branch the point lies on are returned, with
//! ties going to the branch the evaluation takes (δ = 0 and f_n = 0: no contact, zero partials;
//! v = v_t0: the decaying branch; |f_trial| = limit: sticking; F_n = threshold: COP invalid).
//! At zero slip the regularised laws are differentiable (f_t ≈ −F'(0) v_t) and that slope is
//! returned; their friction *terms* (magnitudes) have a cone |v_t| there and give 0.
use nalgebra::{Matrix3, RowVector3, SMatrix};

use super::geometry::{Floor, SegmentKinematics, Sphere, UpAxis};
use super::model::{ContactModel, ContactState, FootKinematics, MAX_SPHERES};
use super::resultant::Wrench;
use super::{Anchor, ElasticAnchor, FrictionForce, FrictionLaw, Segment, Vec3};

/// A row of partials over one segment's 12 kinematic coordinates.
pub type Row12 = SMatrix<f64, 1, 12>;
/// Three rows (a vector quantity) over one segment's 12 coordinates.
pub type Block12 = SMatrix<f64, 3, 12>;
/// A row over both segments' coordinates: hindfoot 0..12, toes 12..24.
pub type Row24 = SMatrix<f64, 1, 24>;
/// Three rows over both segments' coordinates.
pub type Block24 = SMatrix<f64, 3, 24>;

/// Partials of one sphere's results with respect to its own segment's 12 coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SphereJacobian {
    pub penetration: Row12,
    pub penetration_rate: Row12,
    pub normal_force: Row12,
    /// The friction vector on the foot.
    pub friction: Block12,
    /// (coulomb, stribeck, viscous), as reported by [`FrictionForce`].
    pub terms: [Row12; 3],
    /// Normal + friction force on the foot.
    pub force: Block12,
    /// Moment of `force` about the segment origin.
    pub moment: Block12,
}

/// Partials of every output of [`ContactModel::evaluate_into`] with respect to both segments'
/// coordinates (hindfoot columns 0..12, toes 12..24).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootJacobian {
    pub spheres: [SphereJacobian; MAX_SPHERES],
    /// Which segment each sphere's partials refer to (its columns in the 24).
    pub segments: [Segment; MAX_SPHERES],
    pub sphere_count: usize,
    /// Segment wrenches, rows force then moment (about the segment origin), own 12 columns.
    pub hindfoot: SMatrix<f64, 6, 12>,
    pub toes: SMatrix<f64, 6, 12>,
    pub grf_force: Block24,
    /// About the ground origin.
    pub grf_moment: Block24,
    pub cop: Block24,
    pub free_moment: Row24,
}

impl Default for FootJacobian {
    fn default() -> Self {
        FootJacobian {
            spheres: [SphereJacobian::default(); MAX_SPHERES],
            segments: [Segment::Hindfoot; MAX_SPHERES],
            sphere_count: 0,
            hindfoot: SMatrix::zeros(),
            toes: SMatrix::zeros(),
            grf_force: Block24::zeros(),
            grf_moment: Block24::zeros(),
            cop: Block24::zeros(),
            free_moment: Row24::zeros(),
        }
    }
}

impl FootJacobian {
    /// A sphere's 12-column partials spread over the 24 columns (zero for the other segment).
    pub fn sphere_row(&self, sphere: usize, row: &Row12) -> Row24 {
        spread(self.segments[sphere], row)
    }
}

/// A sphere's force and moment partials added to its segment's wrench partials (rows force
/// then moment).
fn add_sphere(segment: &mut SMatrix<f64, 6, 12>, e: &SphereEvaluation) {
    for g in 0..4 {
        let mut force = segment.fixed_view_mut::<3, 3>(0, 3 * g);
        force += e.d_force[g];
        let mut moment = segment.fixed_view_mut::<3, 3>(3, 3 * g);
        moment += e.d_moment[g];
    }
}

/// A 12-column row placed in its segment's columns of the 24.
pub fn spread(segment: Segment, row: &Row12) -> Row24 {
    let mut out = Row24::zeros();
    let offset = if segment == Segment::Hindfoot { 0 } else { 12 };
    out.fixed_view_mut::<1, 12>(0, offset).copy_from(row);
    out
}

/// The skew matrix [x]× (x × y = [x]× y).
fn skew(x: &Vec3) -> Matrix3<f64> {
    x.cross_matrix()
}

/// Partials of a friction law's result with respect to the normal force, the slip velocity
/// and (the elastic anchor's) contact point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrictionPartials {
    pub friction: FrictionForce,
    pub d_normal: Vec3,
    pub d_slip: Matrix3<f64>,
    pub d_point: Matrix3<f64>,
    /// (coulomb, stribeck, viscous): ∂/∂f_n and the gradients in v_t and P.
    pub terms_d_normal: [f64; 3],
    pub terms_d_slip: [Vec3; 3],
    pub terms_d_point: [Vec3; 3],
}

impl FrictionLaw {
    /// The terms (value, ∂/∂f_n, ∂/∂v) at slip speed v ≥ 0 of the regularised laws (as
    /// [`FrictionLaw::terms`]); the elastic anchor has no speed law and gives zeros.
    pub fn terms_partials(&self, normal_force: f64, speed: f64) -> [(f64, f64, f64); 3] {
        let (f_n, v) = (normal_force, speed);
        match *self {
            FrictionLaw::CoulombViscous { coulomb, viscous, transition_velocity } => {
                let below = v < transition_velocity;
                let ramp = (v / transition_velocity).min(1.0);
                [
                    (coulomb * f_n * ramp, coulomb * ramp, if below { coulomb * f_n / transition_velocity } else { 0.0 }),
                    (0.0, 0.0, 0.0),
                    (viscous * v, 0.0, viscous),
                ]
            }
            FrictionLaw::Stribeck { coulomb, breakaway_ratio, stribeck_velocity, threshold_velocity, viscous, .. } => {
                let f_coulomb = coulomb * f_n;
                let excess = (breakaway_ratio - 1.0) * coulomb; // (F_brk − F_C) / f_n
                if v < threshold_velocity {
                    let x = threshold_velocity / stribeck_velocity;
                    let decay = (-x * x).exp();
                    let scale = v / threshold_velocity;
                    [
                        (f_coulomb * scale, coulomb * scale, f_coulomb / threshold_velocity),
                        (excess * f_n * decay * scale, excess * decay * scale, excess * f_n * decay / threshold_velocity),
                        (viscous * threshold_velocity * scale, 0.0, viscous),
                    ]
                } else {
                    let x = v / stribeck_velocity;
                    let decay = (-x * x).exp();
                    [
                        (f_coulomb, coulomb, 0.0),
                        (excess * f_n * decay, excess * decay, -2.0 * x / stribeck_velocity * excess * f_n * decay),
                        (viscous * v, 0.0, viscous),
                    ]
                }
            }
            FrictionLaw::OpenSim { static_coefficient, dynamic_coefficient, viscous_coefficient, transition_velocity }
            | FrictionLaw::Smooth { static_coefficient, dynamic_coefficient, viscous_coefficient, transition_velocity, .. } => {
                let ratio = v / transition_velocity;
                let (ramp, d_ramp) = if ratio < 1.0 { (ratio, 1.0 / transition_velocity) } else { (1.0, 0.0) };
                let denominator = 1.0 + ratio * ratio;
                let peak = 2.0 * (static_coefficient - dynamic_coefficient);
                let shape = peak / denominator;
                let d_shape = -peak * 2.0 * ratio / (denominator * denominator) / transition_velocity;
                [
                    (f_n * ramp * dynamic_coefficient, ramp * dynamic_coefficient, f_n * d_ramp * dynamic_coefficient),
                    (f_n * ramp * shape, ramp * shape, f_n * (d_ramp * shape + ramp * d_shape)),
                    (f_n * viscous_coefficient * v, viscous_coefficient * v, f_n * viscous_coefficient),
                ]
            }
            FrictionLaw::ElasticAnchor(_) => [(0.0, 0.0, 0.0); 3],
        }
    }

    /// The friction (as [`FrictionLaw::friction`], or from `anchor` for the elastic anchor,
    /// which is not advanced) and its partials, for normal force `normal_force` at contact point
    /// `point` with slip `slip`, floor normal e_UP.
    pub fn friction_partials<const UP: usize>(&self, normal_force: f64, point: &Vec3, slip: &Vec3, anchor: Option<&Anchor>) -> FrictionPartials {
        let f_n = normal_force;
        match self {
            FrictionLaw::ElasticAnchor(law) => match anchor {
                Some(anchor) if f_n > 0.0 => anchor_partials::<UP>(law, f_n, point, slip, anchor),
                _ if f_n > 0.0 => anchor_partials::<UP>(law, f_n, point, slip, &Anchor::default()),
                _ => FrictionPartials::default(),
            },
            FrictionLaw::Smooth { constant_contact_force, .. } => {
                if f_n == 0.0 {
                    return FrictionPartials::default();
                }
                let speed_squared = slip.norm_squared() + constant_contact_force;
                let v_s = speed_squared.sqrt();
                let terms = self.terms_partials(f_n, v_s);
                let magnitude: f64 = terms.iter().map(|t| t.0).sum();
                let d_magnitude_normal: f64 = terms.iter().map(|t| t.1).sum();
                let d_magnitude_speed: f64 = terms.iter().map(|t| t.2).sum();
                let direction = slip / v_s; // ∂v_s/∂v_t
                let outer = direction * direction.transpose();
                let d_slip = -(d_magnitude_speed * outer + magnitude / v_s * (Matrix3::identity() - outer));
                let speed = slip.norm();
                let share = speed / v_s; // the terms are reported scaled by |v_t| / v_s
                debug_assert!(speed.is_finite());
                let unit = if speed > 0.0 { slip / speed } else { Vec3::zeros() };
                let d_share = unit / v_s - slip * (speed / (v_s * speed_squared));
                let mut out = FrictionPartials {
                    friction: FrictionForce {
                        force: slip * (-magnitude / v_s),
                        coulomb: terms[0].0 * share,
                        stribeck: terms[1].0 * share,
                        viscous: terms[2].0 * share,
                    },
                    d_normal: -d_magnitude_normal * direction,
                    d_slip,
                    d_point: Matrix3::zeros(),
                    ..Default::default()
                };
                for (i, t) in terms.iter().enumerate() {
                    out.terms_d_normal[i] = t.1 * share;
                    out.terms_d_slip[i] = t.2 * share * direction + t.0 * d_share;
                }
                out
            }
            _ => {
                let speed = slip.norm();
                if !(f_n > 0.0 && speed.is_finite()) {
                    return FrictionPartials::default();
                }
                let terms = self.terms_partials(f_n, speed);
                let magnitude: f64 = terms.iter().map(|t| t.0).sum();
                let d_magnitude_normal: f64 = terms.iter().map(|t| t.1).sum();
                let d_magnitude_speed: f64 = terms.iter().map(|t| t.2).sum();
                let mut out = FrictionPartials::default();
                if speed > 0.0 {
                    let unit = slip / speed;
                    // As FrictionLaw::friction, from the same terms.
                    out.friction = FrictionForce { force: slip * (-magnitude / speed), coulomb: terms[0].0, stribeck: terms[1].0, viscous: terms[2].0 };
                    let outer = unit * unit.transpose();
                    out.d_normal = -d_magnitude_normal * unit;
                    out.d_slip = -(d_magnitude_speed * outer + magnitude / speed * (Matrix3::identity() - outer));
                    for (i, t) in terms.iter().enumerate() {
                        out.terms_d_normal[i] = t.1;
                        out.terms_d_slip[i] = t.2 * unit;
                    }
                } else {
                    // f_t ≈ −F'(0) v_t: linear through zero slip.
                    out.d_slip = -d_magnitude_speed * Matrix3::identity();
                }
                out
            }
        }
    }
}

/// The elastic anchor's partials from `anchor` (a detached one is set at `point`, so the
/// stretch is 0 and follows the point).
fn anchor_partials<const UP: usize>(law: &ElasticAnchor, f_n: f64, point: &Vec3, slip: &Vec3, anchor: &Anchor) -> FrictionPartials {
    let mut scratch = *anchor;
    let friction = law.friction::<UP>(f_n, point, slip, &mut scratch);
    // ∂e/∂P: the tangential projection while attached; 0 at onset (the anchor is P itself).
    let mut d_stretch = if anchor.attached { Matrix3::identity() } else { Matrix3::zeros() };
    d_stretch[(UP, UP)] = 0.0;
    let d_trial_point = -law.stiffness * d_stretch;
    let d_trial_slip = -law.damping * Matrix3::identity();
    let mut stretch = point - if anchor.attached { anchor.point() } else { *point };
    stretch[UP] = 0.0;
    let trial = -law.stiffness * stretch - law.damping * slip;
    let magnitude = trial.norm();
    let mut out = FrictionPartials { friction, ..Default::default() };
    if !scratch.sliding {
        // Sticking: f = f_trial; the Coulomb term is |f_trial|.
        out.d_point = d_trial_point;
        out.d_slip = d_trial_slip;
        if magnitude > 0.0 {
            let unit = trial / magnitude;
            out.terms_d_slip[0] = d_trial_slip.transpose() * unit;
            out.terms_d_point[0] = d_trial_point.transpose() * unit;
        }
        return out;
    }
    // Sliding: f = μ_k f_n f_trial / |f_trial|; the Coulomb term is μ_k f_n.
    let unit = trial / magnitude;
    let kinetic = law.kinetic_coefficient * f_n;
    let projector = (Matrix3::identity() - unit * unit.transpose()) * (kinetic / magnitude);
    out.d_point = projector * d_trial_point;
    out.d_slip = projector * d_trial_slip;
    out.d_normal = law.kinetic_coefficient * unit;
    out.terms_d_normal[0] = law.kinetic_coefficient;
    out
}

/// Partials over one segment's 12 coordinates as four 3×3 blocks (δr, δθ, v, ω): the chain is
/// sparse by block (the arm does not move with v or ω, ∂v_P/∂v = I, ∂δ/∂r and ∂arm/∂r touch the
/// up axis alone), and products taken by block skip the zero ones.
type Blocks = [Matrix3<f64>; 4];
/// A row's partials by block.
type RowBlocks = [RowVector3<f64>; 4];

fn block12(blocks: &Blocks) -> Block12 {
    let mut out = Block12::zeros();
    for (g, b) in blocks.iter().enumerate() {
        out.fixed_view_mut::<3, 3>(0, 3 * g).copy_from(b);
    }
    out
}

fn row12(blocks: &RowBlocks) -> Row12 {
    let mut out = Row12::zeros();
    for (g, b) in blocks.iter().enumerate() {
        out.fixed_view_mut::<1, 3>(0, 3 * g).copy_from(b);
    }
    out
}

/// [x]× m, column by column as cross products (the skew matrix's zeros skipped).
fn skew_times(x: &Vec3, m: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::from_columns(&[x.cross(&m.column(0)), x.cross(&m.column(1)), x.cross(&m.column(2))])
}

/// The matrix whose only non-zero column is column `column`, `x`.
fn only_column(column: usize, x: &Vec3) -> Matrix3<f64> {
    let mut m = Matrix3::zeros();
    m.set_column(column, x);
    m
}

/// One sphere's force, its moment about the segment origin and their partials.
struct SphereEvaluation {
    force: Vec3,
    moment: Vec3,
    d_force: Blocks,
    d_moment: Blocks,
}

impl ContactModel {
    /// One sphere's force and moment and their partials; with `full`, also every other
    /// per-sphere result's partials written there (what the segment wrenches alone do not need).
    fn sphere_jacobian<const UP: usize>(&self, sphere: &Sphere, rotation: &Matrix3<f64>, kinematics: &SegmentKinematics, anchor: Option<&Anchor>, full: Option<&mut SphereJacobian>) -> SphereEvaluation {
        let floor: &Floor = &self.floor;
        let n = Vec3::ith(UP, 1.0);
        let a = rotation * sphere.center;
        let center = kinematics.position + a;
        let penetration = sphere.radius - (center[UP] - floor.height);
        let mut arm = a;
        arm[UP] -= sphere.radius - 0.5 * penetration;
        let point = kinematics.position + arm;
        let point_velocity = kinematics.velocity + kinematics.angular_velocity.cross(&arm) - floor.belt_velocity;
        let rate = -point_velocity[UP];
        let mut slip = point_velocity;
        slip[UP] = 0.0;

        // Geometry chain over (δr, δθ, v, ω). ∂δ/∂r = −nᵀ, so ∂arm/∂r = −½ n nᵀ and ∂v_P/∂r =
        // [ω]× ∂arm/∂r have the up column alone.
        let zero = RowVector3::zeros();
        let skew_a = skew(&a);
        let d_penetration: RowBlocks = [-n.transpose(), skew_a.row(UP).into_owned(), zero, zero];
        let d_arm_r = only_column(UP, &(-0.5 * n));
        let d_arm_theta = 0.5 * n * d_penetration[1] - skew_a;
        let skew_w = skew(&kinematics.angular_velocity);
        let d_velocity: Blocks = [only_column(UP, &(-0.5 * skew_w.column(UP))), skew_times(&kinematics.angular_velocity, &d_arm_theta), Matrix3::identity(), -skew(&arm)];
        let d_rate: RowBlocks = d_velocity.map(|m| -m.row(UP));
        let d_slip: Blocks = d_velocity.map(|mut m| {
            m.row_mut(UP).fill(0.0);
            m
        });

        let (f_n, f_d, f_r) = self.normal_law.normal_force_partials(penetration, rate, sphere.radius);
        let d_normal: RowBlocks = std::array::from_fn(|g| f_d * d_penetration[g] + f_r * d_rate[g]);
        if f_n == 0.0 {
            if let Some(out) = full {
                *out = SphereJacobian { penetration: row12(&d_penetration), penetration_rate: row12(&d_rate), ..Default::default() };
            }
            let zero = [Matrix3::zeros(); 4];
            return SphereEvaluation { force: Vec3::zeros(), moment: Vec3::zeros(), d_force: zero, d_moment: zero };
        }
        let p = self.friction_law.friction_partials::<UP>(f_n, &point, &slip, anchor);
        // ∂f_t = ∂f_t/∂f_n ∂f_n + ∂f_t/∂v_t ∂v_t; ∂v_t/∂r has the up column alone, ∂v_t/∂v is
        // the identity without the up row.
        let mut d_slip_v = p.d_slip;
        d_slip_v.column_mut(UP).fill(0.0);
        let slip_part = [only_column(UP, &(p.d_slip * d_slip[0].column(UP))), p.d_slip * d_slip[1], d_slip_v, p.d_slip * d_slip[3]];
        let mut friction: Blocks = std::array::from_fn(|g| p.d_normal * d_normal[g] + slip_part[g]);
        let stateful = self.friction_law.is_stateful();
        // Only the elastic anchor depends on where the contact point is: ∂P/∂r = I + ∂arm/∂r,
        // ∂P/∂θ = ∂arm/∂θ.
        let d_point = [Matrix3::identity() + d_arm_r, d_arm_theta];
        if stateful {
            for (f, d) in friction.iter_mut().zip(&d_point) {
                *f += p.d_point * d;
            }
        }
        let mut force = p.friction.force;
        force[UP] += f_n;
        let d_force: Blocks = std::array::from_fn(|g| {
            let mut b = friction[g];
            let mut up = b.row_mut(UP);
            up += d_normal[g];
            b
        });
        // ∂(arm × f) = −[f]× ∂arm + [arm]× ∂f; ∂arm is zero in v and ω.
        let d_moment: Blocks = [
            skew_times(&arm, &d_force[0]) - only_column(UP, &(-0.5 * skew(&force).column(UP))),
            skew_times(&arm, &d_force[1]) - skew_times(&force, &d_arm_theta),
            skew_times(&arm, &d_force[2]),
            skew_times(&arm, &d_force[3]),
        ];
        if let Some(out) = full {
            let mut terms: [RowBlocks; 3] = std::array::from_fn(|i| std::array::from_fn(|g| p.terms_d_normal[i] * d_normal[g] + p.terms_d_slip[i].transpose() * d_slip[g]));
            if stateful {
                for (t, d) in terms[0].iter_mut().zip(&d_point) {
                    *t += p.terms_d_point[0].transpose() * d;
                }
            }
            *out = SphereJacobian {
                penetration: row12(&d_penetration),
                penetration_rate: row12(&d_rate),
                normal_force: row12(&d_normal),
                friction: block12(&friction),
                terms: terms.map(|t| row12(&t)),
                force: block12(&d_force),
                moment: block12(&d_moment),
            };
        }
        SphereEvaluation { force, moment: arm.cross(&force), d_force, d_moment }
    }

    /// The wrench of one segment's spheres about the segment origin (as
    /// [`ContactModel::segment_wrench`]) and its partials: rows force x, y, z then moment x, y, z
    /// (ground axes); columns δr, δθ (ground axes), v, ω. A stateful friction law acts from
    /// `state`'s anchors (not advanced), or as at contact onset without a state.
    pub fn segment_wrench_jacobian(&self, segment: Segment, kinematics: &SegmentKinematics, state: Option<&ContactState>) -> (Wrench, SMatrix<f64, 6, 12>) {
        match self.floor.up {
            UpAxis::Y => self.segment_wrench_jacobian_axis::<1>(segment, kinematics, state),
            UpAxis::Z => self.segment_wrench_jacobian_axis::<2>(segment, kinematics, state),
        }
    }

    fn segment_wrench_jacobian_axis<const UP: usize>(&self, segment: Segment, kinematics: &SegmentKinematics, state: Option<&ContactState>) -> (Wrench, SMatrix<f64, 6, 12>) {
        let rotation: Matrix3<f64> = kinematics.orientation.to_rotation_matrix().into_inner();
        let mut wrench = Wrench::default();
        let mut jacobian = SMatrix::<f64, 6, 12>::zeros();
        for (i, sphere) in self.spheres.iter().enumerate().filter(|(_, s)| s.segment == segment) {
            let e = self.sphere_jacobian::<UP>(sphere, &rotation, kinematics, state.map(|s| &s.anchors[i]), None);
            wrench.force += e.force;
            wrench.moment += e.moment;
            add_sphere(&mut jacobian, &e);
        }
        (wrench, jacobian)
    }

    /// Partials of every output of an evaluation at `kinematics` from `state` (as
    /// [`ContactModel::evaluate_stateful`] computes them, without advancing the state; `None`:
    /// as [`ContactModel::evaluate_into`]).
    pub fn foot_jacobian(&self, kinematics: &FootKinematics, state: Option<&ContactState>) -> FootJacobian {
        let mut out = FootJacobian::default();
        self.foot_jacobian_into(kinematics, state, &mut out);
        out
    }

    /// [`ContactModel::foot_jacobian`] written into `out` (no copy of the large result).
    pub fn foot_jacobian_into(&self, kinematics: &FootKinematics, state: Option<&ContactState>, out: &mut FootJacobian) {
        match self.floor.up {
            UpAxis::Y => self.foot_jacobian_axis::<1>(kinematics, state, out),
            UpAxis::Z => self.foot_jacobian_axis::<2>(kinematics, state, out),
        }
    }

    fn foot_jacobian_axis<const UP: usize>(&self, kinematics: &FootKinematics, state: Option<&ContactState>, out: &mut FootJacobian) {
        let rotations = [kinematics.hindfoot.orientation.to_rotation_matrix().into_inner(), kinematics.toes.orientation.to_rotation_matrix().into_inner()];
        out.sphere_count = self.spheres.len().min(MAX_SPHERES);
        out.hindfoot = SMatrix::zeros();
        out.toes = SMatrix::zeros();
        let mut wrenches = [Wrench::default(); 2];
        for (i, sphere) in self.spheres.iter().enumerate().take(MAX_SPHERES) {
            let k = (sphere.segment == Segment::Toes) as usize;
            let e = self.sphere_jacobian::<UP>(sphere, &rotations[k], kinematics.segment(sphere.segment), state.map(|s| &s.anchors[i]), Some(&mut out.spheres[i]));
            wrenches[k].force += e.force;
            wrenches[k].moment += e.moment;
            add_sphere(if k == 0 { &mut out.hindfoot } else { &mut out.toes }, &e);
            out.segments[i] = sphere.segment;
        }
        // Ground reaction: F = Σ F_s, M_O = Σ (M_s + r_s × F_s).
        let mut force = Vec3::zeros();
        let mut moment = Vec3::zeros();
        for (k, (segment_jacobian, segment)) in [(&out.hindfoot, &kinematics.hindfoot), (&out.toes, &kinematics.toes)].into_iter().enumerate() {
            let w = wrenches[k];
            force += w.force;
            moment += w.moment + segment.position.cross(&w.force);
            let d_force = segment_jacobian.fixed_view::<3, 12>(0, 0);
            let mut d_moment = segment_jacobian.fixed_view::<3, 12>(3, 0) + skew(&segment.position) * d_force;
            let mut shifted = d_moment.fixed_view_mut::<3, 3>(0, 0);
            shifted -= skew(&w.force);
            out.grf_force.fixed_view_mut::<3, 12>(0, 12 * k).copy_from(&d_force);
            out.grf_moment.fixed_view_mut::<3, 12>(0, 12 * k).copy_from(&d_moment);
        }
        self.ground_reaction_jacobian(out, force, moment);
    }

    /// COP and free moment partials (DESIGN §1.5), from those of the force and the moment.
    fn ground_reaction_jacobian(&self, out: &mut FootJacobian, force: Vec3, moment: Vec3) {
        let n = self.floor.normal();
        let origin = self.floor.origin();
        let moment_at_floor = moment - origin.cross(&force);
        let d_moment_at_floor = out.grf_moment - skew(&origin) * out.grf_force;
        let normal_force = force.dot(&n);
        if normal_force > self.cop_force_threshold.max(0.0) && normal_force.is_finite() {
            let s = n.cross(&moment_at_floor) / normal_force;
            let d_normal = n.transpose() * out.grf_force;
            let d_s = (skew(&n) * d_moment_at_floor - s * d_normal) / normal_force;
            out.cop = d_s;
            out.free_moment = n.transpose() * (d_moment_at_floor + skew(&force) * d_s - skew(&s) * out.grf_force);
        } else {
            // The hindfoot origin projected onto the floor.
            let mut d_cop = Block24::zeros();
            d_cop.fixed_view_mut::<3, 3>(0, 0).copy_from(&(Matrix3::identity() - n * n.transpose()));
            out.cop = d_cop;
            out.free_moment = n.transpose() * d_moment_at_floor;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{friction_study_table_1, sphere_preset, ContactResult, NormalLaw, Quaternion};
    use super::*;
    use nalgebra::{SVector, Unit};

    /// Every Real output of an evaluation, in a fixed order (per sphere: δ, δ̇, f_n, friction,
    /// terms; segment wrenches; GRF force, moment, COP, free moment).
    fn outputs(model: &ContactModel, kinematics: &FootKinematics, state: Option<&ContactState>) -> Vec<f64> {
        let mut r = ContactResult::default();
        match state {
            Some(s) => model.evaluate_stateful(kinematics, &mut s.clone(), &mut r),
            None => model.evaluate_into(kinematics, &mut r),
        }
        let mut out = Vec::new();
        for s in r.sphere_results() {
            out.extend([s.contact.penetration, s.contact.penetration_rate, s.normal_force]);
            out.extend(s.friction.force.iter());
            out.extend([s.friction.coulomb, s.friction.stribeck, s.friction.viscous]);
        }
        for w in [r.hindfoot, r.toes] {
            out.extend(w.force.iter().chain(w.moment.iter()));
        }
        out.extend(r.ground.force.iter().chain(r.ground.moment.iter()).chain(r.ground.cop.iter()));
        out.push(r.ground.free_moment);
        out
    }

    /// The same order from the analytic partials: one 24-column row per output.
    fn analytic(model: &ContactModel, j: &FootJacobian) -> Vec<Row24> {
        let mut rows = Vec::new();
        for i in 0..model.spheres.len() {
            let s = &j.spheres[i];
            let mut r12 = vec![s.penetration, s.penetration_rate, s.normal_force];
            r12.extend((0..3).map(|k| s.friction.row(k).into_owned()));
            r12.extend(s.terms);
            rows.extend(r12.iter().map(|r| j.sphere_row(i, r)));
        }
        for (k, w) in [j.hindfoot, j.toes].iter().enumerate() {
            let segment = if k == 0 { Segment::Hindfoot } else { Segment::Toes };
            rows.extend((0..6).map(|m| spread(segment, &w.row(m).into_owned())));
        }
        for b in [j.grf_force, j.grf_moment, j.cop] {
            rows.extend((0..3).map(|m| b.row(m).into_owned()));
        }
        rows.push(j.free_moment);
        rows
    }

    fn perturbed(kinematics: &FootKinematics, column: usize, h: f64) -> FootKinematics {
        let mut k = *kinematics;
        let s = if column < 12 { &mut k.hindfoot } else { &mut k.toes };
        let (group, axis) = ((column % 12) / 3, column % 3);
        let e = Vec3::ith(axis, h);
        match group {
            0 => s.position += e,
            1 => s.orientation = Quaternion::from_scaled_axis(e) * s.orientation,
            2 => s.velocity += e,
            _ => s.angular_velocity += e,
        }
        k
    }

    /// Analytic against central differences (h = 1e-7), column by column; where the one-sided
    /// differences disagree (a kink within ±h), the analytic value must be one of them.
    fn check(model: &ContactModel, kinematics: &FootKinematics, state: Option<&ContactState>, label: &str) {
        let rows = analytic(model, &model.foot_jacobian(kinematics, state));
        let base = outputs(model, kinematics, state);
        assert_eq!(rows.len(), base.len());
        let h = 1e-7;
        for c in 0..24 {
            let plus = outputs(model, &perturbed(kinematics, c, h), state);
            let minus = outputs(model, &perturbed(kinematics, c, -h), state);
            for (o, row) in rows.iter().enumerate() {
                let (fwd, bwd) = ((plus[o] - base[o]) / h, (base[o] - minus[o]) / h);
                let central = 0.5 * (fwd + bwd);
                let a = row[c];
                let tol = 1e-5 * (1.0 + central.abs()) + 1e-9 * base[o].abs() / h;
                let one_sided = (fwd - bwd).abs() > tol;
                let ok = (a - central).abs() <= tol || (one_sided && ((a - fwd).abs() <= tol || (a - bwd).abs() <= tol));
                assert!(ok, "{label}: output {o}, column {c}: analytic {a}, central {central} (forward {fwd}, backward {bwd})");
            }
        }
    }

    fn walking_foot(up: UpAxis) -> FootKinematics {
        // The bundled trial's right foot at mid-stance (t = 0.87 s), Y up; rotated for Z up.
        let hindfoot = SegmentKinematics {
            position: Vec3::new(0.6021, 0.0338, -0.1327),
            orientation: Quaternion::from_axis_angle(&Unit::new_normalize(Vec3::new(0.1, -0.3, 1.0)), 0.05),
            velocity: Vec3::new(0.12, -0.05, 0.02),
            angular_velocity: Vec3::new(0.3, -0.4, 1.5),
        };
        let toes = SegmentKinematics {
            position: hindfoot.position + Vec3::new(0.18, 0.0, 0.0),
            orientation: Quaternion::from_axis_angle(&Unit::new_normalize(Vec3::new(0.0, 0.2, 1.0)), -0.02),
            velocity: Vec3::new(0.35, 0.01, -0.03),
            angular_velocity: Vec3::new(-0.2, 0.6, -0.8),
        };
        let foot = FootKinematics { hindfoot, toes };
        match up {
            UpAxis::Y => foot,
            UpAxis::Z => {
                let rot = nalgebra::Rotation3::from_axis_angle(&Vec3::x_axis(), std::f64::consts::FRAC_PI_2);
                let turn = |s: &SegmentKinematics| SegmentKinematics {
                    position: rot * s.position,
                    orientation: Quaternion::from_rotation_matrix(&rot) * s.orientation,
                    velocity: rot * s.velocity,
                    angular_velocity: rot * s.angular_velocity,
                };
                FootKinematics { hindfoot: turn(&foot.hindfoot), toes: turn(&foot.toes) }
            }
        }
    }

    fn laws() -> Vec<(NormalLaw, FrictionLaw)> {
        let smooth = NormalLaw::Smooth { stiffness: 1e6, dissipation: 2.0, constant_contact_force: 1e-5, hertz_smoothing: 300.0, hunt_crossley_smoothing: 50.0 };
        let smooth_friction = FrictionLaw::Smooth { static_coefficient: 0.8, dynamic_coefficient: 0.6, viscous_coefficient: 0.5, transition_velocity: 0.2, constant_contact_force: 1e-5 };
        let opensim = FrictionLaw::OpenSim { static_coefficient: 0.9, dynamic_coefficient: 0.7, viscous_coefficient: 0.5, transition_velocity: 0.2 };
        vec![
            (NormalLaw::OpenSimHertz { modulus: 1e6, dissipation: 2.0 }, opensim),
            (smooth, smooth_friction),
            (NormalLaw::HuntCrossley { stiffness: 2e5, exponent: 1.5, damping: 3e5 }, FrictionLaw::CoulombViscous { coulomb: 0.8, viscous: 20.0, transition_velocity: 0.05 }),
            (NormalLaw::LinearSpring { stiffness: 1.5e4, damping: 1e5, damping_exponent: 1.0 }, friction_study_table_1()),
            (NormalLaw::HuntCrossley { stiffness: 2e5, exponent: 1.3, damping: 3e5 }, FrictionLaw::Stribeck { coulomb: 0.4, breakaway_ratio: 1.5, stribeck_velocity: 0.1, threshold_velocity: 0.05, viscous: 20.0, sigma: 1.0 }),
            (NormalLaw::OpenSimHertz { modulus: 1e6, dissipation: 2.0 }, FrictionLaw::ElasticAnchor(ElasticAnchor { static_coefficient: 0.8, kinetic_coefficient: 0.6, stiffness: 2e4, damping: 500.0 })),
        ]
    }

    #[test]
    fn partials_match_central_differences_for_every_law_and_up_axis() {
        for up in [UpAxis::Y, UpAxis::Z] {
            for (normal, friction) in laws() {
                for (preset, lift) in [("opensim-moco-6", -0.015), ("foot-model-paper-9", -0.045)] {
                    let floor = Floor { height: 0.002, up, belt_velocity: Vec3::new(-0.3, 0.0, 0.0) };
                    let model = ContactModel::new(sphere_preset(preset).unwrap(), normal, friction, floor, 1.0).unwrap();
                    let mut kin = walking_foot(up);
                    let n = floor.normal();
                    kin.hindfoot.position += lift * n;
                    kin.toes.position += lift * n;
                    assert!(model.evaluate(&kin).contacts >= 2, "{preset} {up:?}");
                    check(&model, &kin, None, &format!("{normal:?} {friction:?} {preset} {up:?}"));
                    if friction.is_stateful() {
                        // From anchors set a little earlier: some stick, some slide.
                        let mut earlier = kin;
                        earlier.hindfoot.position.x -= 4e-4;
                        earlier.toes.position.x -= 1e-2;
                        let mut state = ContactState::default();
                        model.evaluate_stateful(&earlier, &mut state, &mut ContactResult::default());
                        check(&model, &kin, Some(&state), &format!("{friction:?} {preset} {up:?} stateful"));
                    }
                }
            }
        }
    }

    #[test]
    fn segment_wrench_jacobian_is_the_foot_jacobians_segment_block() {
        for (normal, friction) in laws() {
            let model = ContactModel::new(sphere_preset("opensim-moco-6").unwrap(), normal, friction, Floor { height: 0.0, up: UpAxis::Y, belt_velocity: Vec3::zeros() }, 1.0).unwrap();
            let mut kin = walking_foot(UpAxis::Y);
            kin.hindfoot.position.y -= 0.015;
            kin.toes.position.y -= 0.015;
            let j = model.foot_jacobian(&kin, None);
            let r = model.evaluate(&kin);
            for (segment, block, wrench) in [(Segment::Hindfoot, j.hindfoot, r.hindfoot), (Segment::Toes, j.toes, r.toes)] {
                let (w, jw) = model.segment_wrench_jacobian(segment, kin.segment(segment), None);
                assert_eq!(jw, block);
                let expected = SVector::<f64, 6>::from_iterator(wrench.force.iter().chain(wrench.moment.iter()).copied());
                let got = SVector::<f64, 6>::from_iterator(w.force.iter().chain(w.moment.iter()).copied());
                assert!((got - expected).norm() <= 1e-12 * (1.0 + expected.norm()));
            }
        }
    }

    #[test]
    fn at_the_kinks_the_partials_are_those_of_the_branch_taken() {
        // Onset exactly at δ = 0: no contact, zero partials (the non-smooth laws).
        let law = NormalLaw::LinearSpring { stiffness: 1.5e4, damping: 1e5, damping_exponent: 1.0 };
        assert_eq!(law.normal_force_partials(0.0, 0.3, 0.02), (0.0, 0.0, 0.0));
        let (_, slope, _) = law.normal_force_partials(1e-12, 0.0, 0.02);
        assert!((slope - 1.5e4).abs() < 1e-6, "the right-hand slope k just inside");
        // The clamp: f = 0 where the damping would pull.
        let hertz = NormalLaw::OpenSimHertz { modulus: 1e6, dissipation: 2.0 };
        assert_eq!(hertz.normal_force_partials(0.004, -1.0 / 3.0, 0.035), (0.0, 0.0, 0.0));
        // The smooth law has no kink in δ or δ̇: finite partials before contact.
        let smooth = NormalLaw::Smooth { stiffness: 1e6, dissipation: 2.0, constant_contact_force: 1e-5, hertz_smoothing: 300.0, hunt_crossley_smoothing: 50.0 };
        let (f, d, r) = smooth.normal_force_partials(-0.002, -0.5, 0.035);
        assert!(f < 0.0 && d != 0.0 && d.is_finite() && r.is_finite(), "{f} {d} {r}");
        // The Hollars transition v = v_t0: the decaying branch (no ramp slope).
        let friction = FrictionLaw::OpenSim { static_coefficient: 0.9, dynamic_coefficient: 0.7, viscous_coefficient: 0.0, transition_velocity: 0.2 };
        let terms = friction.terms_partials(100.0, 0.2);
        let slope: f64 = terms.iter().map(|t| t.2).sum();
        assert!((slope - (-100.0 * (0.9 - 0.7) / 0.2)).abs() < 1e-9, "−f_n (μ_s − μ_d) / v_t0: {slope}");
        // Zero slip: f_t = −F'(0) v_t, the limit slope.
        let p = friction.friction_partials::<1>(100.0, &Vec3::zeros(), &Vec3::zeros(), None);
        let expected = -100.0 * (0.7 + 2.0 * 0.2) / 0.2;
        assert!((p.d_slip - Matrix3::<f64>::identity() * expected).norm() < 1e-9, "{}", p.d_slip);
        assert_eq!(p.friction.force, Vec3::zeros());
    }
}
