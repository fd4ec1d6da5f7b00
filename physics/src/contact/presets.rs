//! Named sphere sets.
//!
//! All coordinates are in the segment frames of the bundled subject (OpenSim `calcn_r` for the
//! hindfoot, `toes_r` for the toes; x anterior, y up, z to the right, i.e. lateral for this
//! right foot), metres. The toes frame has its origin at the MTP joint centre, at
//! (0.1788, −0.002, 0.00108) in calcn, and is parallel to calcn at MTP angle 0
//! (`data/walking-overground/foot_geometry_right.json`).
use super::{Segment, Sphere, Vec3};

pub const PRESET_NAMES: [&str; 3] = ["opensim-moco-6", "foot-model-paper-9", "friction-study-5"];

/// The sole plane of the subject in calcn (`sole_plane_y_in_calcn`), m.
pub const SOLE_PLANE_Y_IN_CALCN: f64 = -0.005585421373166646;
/// The toes origin (MTP joint centre) in calcn, m.
pub const TOES_ORIGIN_IN_CALCN: [f64; 3] = [0.1788, -0.002, 0.00108];
/// The sole plane in the toes frame (at MTP angle 0), m.
pub const SOLE_PLANE_Y_IN_TOES: f64 = SOLE_PLANE_Y_IN_CALCN - TOES_ORIGIN_IN_CALCN[1];

/// The spheres of a named preset, or None for an unknown name.
pub fn sphere_preset(name: &str) -> Option<Vec<Sphere>> {
    match name {
        "opensim-moco-6" => Some(opensim_moco_6()),
        "foot-model-paper-9" => Some(foot_model_paper_9()),
        "friction-study-5" => Some(friction_study_5()),
        _ => None,
    }
}

/// (name, segment, centre, radius) rows.
type Row = (&'static str, Segment, [f64; 3], f64);

fn spheres(rows: &[Row]) -> Vec<Sphere> {
    rows.iter().map(|&(name, segment, c, r)| Sphere::new(name, segment, Vec3::new(c[0], c[1], c[2]), r)).collect()
}

/// OpenSim Moco `example3DWalking`, right foot (`contact_spheres_opensim_moco.json`, from
/// `subject_walk_scaled_ContactGeometrySet.xml`): four spheres on calcn, two on toes, radius
/// 0.035 m, in the JSON's order. The centres lie on y = 0 of their bodies, so the sphere
/// bottoms are 29.4 mm below this subject's sole plane: the Moco example pairs them with
/// SmoothSphereHalfSpaceForce (E = 1e6 Pa, c = 2 s/m, μ_s = μ_d = 0.8, μ_v = 0.5 s/m,
/// v_t = 0.2 m/s) and, on the bundled data, needs a floor offset (see the data README).
pub const OPENSIM_MOCO_6: [Row; 6] = [
    ("heel", Segment::Hindfoot, [0.0146421, 0.0, -0.0122799], 0.035),
    ("lateral_rearfoot", Segment::Hindfoot, [0.0849291, 0.0, 0.0338649], 0.035),
    ("lateral_midfoot", Segment::Hindfoot, [0.153362, 0.0, 0.0594829], 0.035),
    ("lateral_toe", Segment::Toes, [0.02301399999999999, 0.0, 0.0670461], 0.035),
    ("medial_toe", Segment::Toes, [0.07436300000000003, 0.0, -0.026039], 0.035),
    ("medial_midfoot", Segment::Hindfoot, [0.203637, 0.0, -0.0398688], 0.035),
];

fn opensim_moco_6() -> Vec<Sphere> {
    spheres(&OPENSIM_MOCO_6)
}

/// The nine spheres of the foot-model presentation (Moreira, Silva & Flores 2010), as printed
/// in segment coordinates (ξ anterior, η lateral, ζ vertical; mm) with their radii (mm).
/// Spheres 1–6 on the hindfoot (1–3 the heel, 4–6 towards the metatarsal heads), 7–9 on the
/// toes (the presentation's table labels them 1–3; its text names them 7–9).
pub const FOOT_MODEL_PAPER_9_MM: [(&str, Segment, [f64; 3], f64); 9] = [
    ("heel_1", Segment::Hindfoot, [-94.70, 0.00, -15.34], 30.81),
    ("heel_2", Segment::Hindfoot, [-94.70, 0.00, -15.89], 39.53),
    ("heel_3", Segment::Hindfoot, [-75.20, 0.00, -22.89], 31.10),
    ("metatarsal_4", Segment::Hindfoot, [0.00, 0.00, -25.89], 15.10),
    ("metatarsal_5", Segment::Hindfoot, [26.97, 0.00, -32.36], 12.94),
    ("metatarsal_6", Segment::Hindfoot, [56.09, 0.00, -34.52], 15.10),
    ("toe_7", Segment::Toes, [-22.70, 0.00, -15.10], 12.94),
    ("toe_8", Segment::Toes, [0.00, 0.00, -17.26], 10.78),
    ("toe_9", Segment::Toes, [21.602, 0.00, -12.94], 10.79),
];

/// Translation from the paper's hindfoot frame to calcn, m: x puts sphere 6 (the most anterior
/// hindfoot sphere, ξ = 56.09 mm) directly under the MTP joint centre (x = 0.1788), so spheres
/// 4–6 lie at x = 0.1227–0.1788 under the metatarsals and the heel spheres at x = 0.0280 and
/// 0.0475 (sphere 2, radius 39.5 mm, reaches back to x = −0.0115, inside the heel's posterior
/// sole landmark at −0.0231); y puts the bottom of the lowest sphere (2, ζ − R = −55.42 mm)
/// on the sole plane; z = 0: the paper's model is planar (η = 0), and calcn's z = 0 plane runs
/// between the heel landmark (z = −13 mm) and the MTP joint centre (z = +1 mm).
pub fn foot_model_paper_hindfoot_offset() -> Vec3 {
    let sphere_6 = FOOT_MODEL_PAPER_9_MM[5];
    let lowest_bottom_mm = FOOT_MODEL_PAPER_9_MM[..6].iter().map(|s| s.2[2] - s.3).fold(f64::INFINITY, f64::min);
    Vec3::new(
        TOES_ORIGIN_IN_CALCN[0] - sphere_6.2[0] * 1e-3,
        SOLE_PLANE_Y_IN_CALCN - lowest_bottom_mm * 1e-3,
        0.0,
    )
}

/// Translation from the paper's toes frame to the toes frame, m: x = 0.044 centres the three
/// toe spheres (ξ from −22.70 to 21.60 mm, midpoint −0.55 mm) on the plantar length of the toes,
/// half of R.ToeGround's x = 0.08699 (so sphere 7 starts 8.4 mm in front of the MTP axis and
/// sphere 9 ends 10.6 mm behind the toe tip); y puts the lowest toe spheres (7 and 8, both
/// ζ − R = −28.04 mm) on the sole plane in the toes frame (y = −0.0035854); z = 0.
pub fn foot_model_paper_toes_offset() -> Vec3 {
    let lowest_bottom_mm = FOOT_MODEL_PAPER_9_MM[6..].iter().map(|s| s.2[2] - s.3).fold(f64::INFINITY, f64::min);
    Vec3::new(0.044, SOLE_PLANE_Y_IN_TOES - lowest_bottom_mm * 1e-3, 0.0)
}

/// The foot-model presentation's nine spheres placed on this subject's calcn and toes frames.
///
/// Axes: ξ (anterior) → x, ζ (vertical) → y, η (lateral) → z. The presentation does not print
/// its segment origins, so each segment gets one translation (the printed relative geometry
/// and the radii are kept exactly): hindfoot + (0.12271, 0.0498346, 0) m
/// ([`foot_model_paper_hindfoot_offset`]), toes + (0.044, 0.0244546, 0) m
/// ([`foot_model_paper_toes_offset`]). Consequence of keeping the printed geometry: with the sole
/// flat, the heel spheres 1 and 3 bottom 9.3 and 1.4 mm above the sole plane and the metatarsal
/// spheres 4–6 14.4, 10.1 and 5.8 mm above it, so the forefoot loads only once the heel sinks
/// that far, as in the presentation's own mid-stance (heel penetrations 20–30 mm, metatarsal
/// ones 0.5 mm). Calibrate the heights on one stance before use (DESIGN §4).
fn foot_model_paper_9() -> Vec<Sphere> {
    let (hindfoot, toes) = (foot_model_paper_hindfoot_offset(), foot_model_paper_toes_offset());
    FOOT_MODEL_PAPER_9_MM
        .iter()
        .map(|&(name, segment, [xi, eta, zeta], r)| {
            let offset = if segment == Segment::Hindfoot { hindfoot } else { toes };
            Sphere::new(name, segment, Vec3::new(xi, zeta, eta) * 1e-3 + offset, r * 1e-3)
        })
        .collect()
}

/// The friction study's five plantar point contacts (radius 0), on the sole plane
/// (y = [`SOLE_PLANE_Y_IN_CALCN`] in calcn, [`SOLE_PLANE_Y_IN_TOES`] in toes). The study does
/// not print their locations; each is taken from this subject's landmarks
/// (`foot_geometry_right.json`), x and z in metres:
/// - `heel`, hindfoot: R.HeelGround, (−0.02311217326, −0.013052527858).
/// - `fifth_metatarsal`, hindfoot: R.MT5Ground expressed in calcn, (0.18489739, 0.0652626).
///   The model attaches the marker to toes_r because it lies 6 mm in front of the MTP axis,
///   but the 5th metatarsal head belongs to the main foot part, which carries the ball of the
///   foot through heel-off while the toes dorsiflex.
/// - `first_metatarsal`, hindfoot: no marker; estimated on the metatarsal-head line through
///   R.MT5Ground and the MTP joint centre (the note in the geometry file), at z = −0.0398688,
///   the medial forefoot z of the subject's fitted Moco contact set (sphere `medialMidfoot_r`):
///   (0.17490984, −0.0398688). Ball width MT5–MT1 0.105 m = 0.364 foot lengths, a typical
///   ratio. (Mirroring R.MT5Ground across the heel–toe line instead gives z = −0.102, a ball
///   width of 0.58 foot lengths: rejected.)
/// - `lateral_midfoot`, hindfoot: no marker; the midpoint of R.HeelGround and R.MT5Ground, on
///   the lateral column (cuboid / 5th metatarsal base), (0.08089261, 0.02610504).
/// - `hallux`, toes: R.ToeGround in the toes frame, (0.08699, −0.021964).
pub const FRICTION_STUDY_5: [Row; 5] = [
    ("heel", Segment::Hindfoot, [-0.02311217326, SOLE_PLANE_Y_IN_CALCN, -0.013052527858], 0.0),
    ("fifth_metatarsal", Segment::Hindfoot, [0.18489739000000002, SOLE_PLANE_Y_IN_CALCN, 0.06526259999999999], 0.0),
    ("first_metatarsal", Segment::Hindfoot, [0.17490983656579817, SOLE_PLANE_Y_IN_CALCN, -0.0398688], 0.0),
    ("lateral_midfoot", Segment::Hindfoot, [0.08089260837000001, SOLE_PLANE_Y_IN_CALCN, 0.026105036070999996], 0.0),
    ("hallux", Segment::Toes, [0.08699, SOLE_PLANE_Y_IN_TOES, -0.021964], 0.0),
];

fn friction_study_5() -> Vec<Sphere> {
    spheres(&FRICTION_STUDY_5)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(s: &[Sphere], seg: Segment) -> usize {
        s.iter().filter(|x| x.segment == seg).count()
    }

    #[test]
    fn every_name_loads_with_its_counts_and_segments() {
        for name in PRESET_NAMES {
            let s = sphere_preset(name).unwrap();
            assert!(!s.is_empty() && s.len() <= super::super::MAX_SPHERES);
            let mut names: Vec<_> = s.iter().map(|x| x.name.as_str()).collect();
            names.sort();
            names.dedup();
            assert_eq!(names.len(), s.len(), "{name}: duplicate sphere names");
        }
        let moco = sphere_preset("opensim-moco-6").unwrap();
        assert_eq!((moco.len(), count(&moco, Segment::Hindfoot), count(&moco, Segment::Toes)), (6, 4, 2));
        let paper = sphere_preset("foot-model-paper-9").unwrap();
        assert_eq!((paper.len(), count(&paper, Segment::Hindfoot), count(&paper, Segment::Toes)), (9, 6, 3));
        assert!(paper[..6].iter().all(|s| s.segment == Segment::Hindfoot));
        let points = sphere_preset("friction-study-5").unwrap();
        assert_eq!((points.len(), count(&points, Segment::Hindfoot), count(&points, Segment::Toes)), (5, 4, 1));
        assert!(points.iter().all(|s| s.radius == 0.0));
        assert!(sphere_preset("custom").is_none());
    }

    #[test]
    fn moco_spheres_match_the_vendored_json() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/walking-overground/contact_spheres_opensim_moco.json")).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        let rows = json["spheres"].as_array().unwrap();
        let ours = sphere_preset("opensim-moco-6").unwrap();
        assert_eq!(rows.len(), ours.len());
        for (row, s) in rows.iter().zip(&ours) {
            let body = row["body"].as_str().unwrap();
            assert_eq!(s.segment, if body == "calcn_r" { Segment::Hindfoot } else { Segment::Toes });
            let loc: Vec<f64> = row["location"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            assert!((s.center - Vec3::new(loc[0], loc[1], loc[2])).norm() < 1e-15, "{}", s.name);
            assert_eq!(s.radius, row["radius"].as_f64().unwrap());
        }
    }

    #[test]
    fn friction_study_points_sit_on_the_sole_and_match_the_landmarks() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/walking-overground/foot_geometry_right.json")).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert!((json["landmarks_in_calcn"]["sole_plane_y_in_calcn"].as_f64().unwrap() - SOLE_PLANE_Y_IN_CALCN).abs() < 1e-17);
        let marker = |name: &str, key: &str| -> Vec<f64> {
            json["markers"][name][key].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()
        };
        let points = sphere_preset("friction-study-5").unwrap();
        let by_name = |n: &str| points.iter().find(|s| s.name == n).unwrap();
        // serde_json (without float_roundtrip) may parse 1 ulp off: compare to 1e-15 m.
        let same_xz = |s: &Sphere, m: &[f64]| (s.center.x - m[0]).abs() < 1e-15 && (s.center.z - m[2]).abs() < 1e-15;
        let heel = marker("R.HeelGround", "in_calcn");
        assert!(same_xz(by_name("heel"), &heel));
        let mt5 = marker("R.MT5Ground", "in_calcn");
        assert!(same_xz(by_name("fifth_metatarsal"), &mt5));
        let toe = marker("R.ToeGround", "location_in_body");
        let hallux = by_name("hallux");
        assert!(same_xz(hallux, &toe));
        assert!((hallux.center.y - toe[1]).abs() < 1e-8);
        let origin: Vec<f64> = json["toes_origin_in_calcn"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        for (a, b) in origin.iter().zip(TOES_ORIGIN_IN_CALCN) {
            assert!((a - b).abs() < 1e-15);
        }
        for s in &points {
            let y = if s.segment == Segment::Hindfoot { SOLE_PLANE_Y_IN_CALCN } else { SOLE_PLANE_Y_IN_TOES };
            assert_eq!(s.center.y, y);
        }
        // The 1st metatarsal estimate lies on the line through R.MT5Ground and the MTP centre.
        let mt1 = by_name("first_metatarsal").center;
        let (dx, dz) = (TOES_ORIGIN_IN_CALCN[0] - mt5[0], TOES_ORIGIN_IN_CALCN[2] - mt5[2]);
        assert!(((mt1.x - mt5[0]) * dz - (mt1.z - mt5[2]) * dx).abs() < 1e-14);
    }

    #[test]
    fn paper_spheres_keep_the_printed_geometry_and_the_documented_placement() {
        let paper = sphere_preset("foot-model-paper-9").unwrap();
        let bottom = |s: &Sphere| s.center.y - s.radius;
        // Radii as printed.
        let radii: Vec<f64> = paper.iter().map(|s| (s.radius * 1e5).round() / 100.0).collect();
        assert_eq!(radii, vec![30.81, 39.53, 31.10, 15.10, 12.94, 15.10, 12.94, 10.78, 10.79]);
        // Lowest hindfoot and toe spheres bottom on the sole plane.
        assert!((bottom(&paper[1]) - SOLE_PLANE_Y_IN_CALCN).abs() < 1e-15);
        assert!((bottom(&paper[6]) - SOLE_PLANE_Y_IN_TOES).abs() < 1e-15);
        assert!((bottom(&paper[7]) - SOLE_PLANE_Y_IN_TOES).abs() < 1e-15);
        for s in &paper[..6] {
            assert!(bottom(s) >= SOLE_PLANE_Y_IN_CALCN - 1e-15);
        }
        // Sphere 6 under the MTP joint centre, 4–6 in x ≈ 0.12–0.18, heel behind x = 0.05.
        assert!((paper[5].center.x - TOES_ORIGIN_IN_CALCN[0]).abs() < 1e-15);
        assert!(paper[3..6].iter().all(|s| s.center.x > 0.12 && s.center.x < 0.18 + 1e-9));
        assert!(paper[..3].iter().all(|s| s.center.x < 0.05));
        // Toe spheres in front of the MTP axis and behind the toe tip.
        assert!(paper[6..].iter().all(|s| s.center.x - s.radius > 0.0 && s.center.x + s.radius < 0.08699));
        // Relative positions as printed (mm), ξ → x, ζ → y.
        let d = (paper[2].center - paper[0].center) * 1e3;
        assert!((d - Vec3::new(19.5, -7.55, 0.0)).norm() < 1e-9);
        assert!(paper.iter().all(|s| s.center.z == 0.0));
    }
}
