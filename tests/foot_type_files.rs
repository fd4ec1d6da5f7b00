//! The foot-model paper's foot types as FMU parameter sets: `data/foot-types/{normal,flat,cavus}.json`
//! (packed into the FMU as `resources/foot-types/*.json`, so `parameters.file =
//! "foot-types/flat.json"` selects one). Read by the FMU's own parameter-file reader, each must
//! give the library's foot type (`footcontact::dynamics::presets::FootType`): spheres, normal
//! and friction laws. `FOOTCONTACT_WRITE_FOOT_TYPES=1 cargo test --release --test
//! foot_type_files` rewrites the files from the library.
use std::path::PathBuf;

use footcontact::contact::{FrictionLaw, NormalLaw, Segment};
use footcontact::dynamics::presets::{paper_model, FootType, PAPER_STIFFNESS};
use footcontact::engine::ParameterSet;
use serde_json::{json, Map, Value};

fn file(foot: FootType) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/foot-types").join(format!("{}.json", foot.name()))
}

/// The parameter file of a foot type, from the library's preset.
fn parameters(foot: FootType) -> Value {
    let model = paper_model(foot, 0.0).expect("paper model");
    let mut p = Map::new();
    p.insert("spheres.preset".into(), json!("custom"));
    p.insert("spheres.count".into(), json!(model.contact.spheres.len()));
    for (i, s) in model.contact.spheres.iter().enumerate() {
        let n = i + 1;
        p.insert(format!("sphere[{n}].segment"), json!(if s.segment == Segment::Hindfoot { 1 } else { 2 }));
        for (axis, value) in ["x", "y", "z"].iter().zip(s.center.iter()) {
            p.insert(format!("sphere[{n}].center.{axis}"), json!(value));
        }
        p.insert(format!("sphere[{n}].radius"), json!(s.radius));
    }
    let NormalLaw::HuntCrossley { stiffness, exponent, damping } = model.contact.normal_law else { panic!("the paper's law is Hunt-Crossley") };
    p.insert("contact.normal_law".into(), json!("hunt_crossley"));
    p.insert("normal.hunt_crossley.damping_model".into(), json!("direct"));
    p.insert("normal.hunt_crossley.stiffness".into(), json!(stiffness));
    p.insert("normal.hunt_crossley.exponent".into(), json!(exponent));
    p.insert("normal.hunt_crossley.damping".into(), json!(damping));
    let FrictionLaw::CoulombViscous { coulomb, viscous, transition_velocity } = model.contact.friction_law else { panic!("the paper's law is Coulomb + viscous") };
    p.insert("contact.friction_law".into(), json!("coulomb_viscous"));
    p.insert("friction.coulomb_viscous.coulomb".into(), json!(coulomb));
    p.insert("friction.coulomb_viscous.viscous".into(), json!(viscous));
    p.insert("friction.coulomb_viscous.transition_velocity".into(), json!(transition_velocity));
    let mtp = model.parameters.mtp;
    p.insert("mtp.stiffness".into(), json!(mtp.stiffness));
    p.insert("mtp.damping".into(), json!(mtp.damping));
    p.insert("mtp.neutral_angle".into(), json!(mtp.neutral_angle));
    json!({
        "description": format!(
            "Foot-model paper (Moreira, Silva & Flores 2010), {} foot: its nine spheres, Hunt-Crossley K = {:.1e} N/m^1.5 x {}, Coulomb friction, MTP spring-damper. Set floor.height yourself; the paper's application is FootDynamics.fmu (FootContact.fmu takes the spheres and contact laws).",
            foot.name(),
            PAPER_STIFFNESS,
            foot.stiffness_factor()
        ),
        "provenance": { "source": "footcontact::dynamics::presets::FootType", "written_by": "tests/foot_type_files.rs" },
        "parameters": Value::Object(p),
    })
}

#[test]
fn the_foot_type_files_are_the_librarys_foot_types() {
    if std::env::var_os("FOOTCONTACT_WRITE_FOOT_TYPES").is_some() {
        for foot in FootType::ALL {
            std::fs::create_dir_all(file(foot).parent().unwrap()).unwrap();
            std::fs::write(file(foot), serde_json::to_string_pretty(&parameters(foot)).unwrap() + "\n").unwrap();
        }
    }
    let mut peaks = Vec::new();
    for foot in FootType::ALL {
        let read = ParameterSet::from_file(&file(foot)).unwrap_or_else(|e| panic!("{}: {}", file(foot).display(), e.message));
        let from_file = read.contact_model().expect("a valid contact model");
        let library = paper_model(foot, 0.0).unwrap().contact;
        assert_eq!(from_file.normal_law, library.normal_law, "{}", foot.name());
        assert_eq!(from_file.friction_law, library.friction_law, "{}", foot.name());
        assert_eq!(from_file.spheres.len(), library.spheres.len());
        for (a, b) in from_file.spheres.iter().zip(&library.spheres) {
            assert_eq!((a.segment, a.center, a.radius), (b.segment, b.center, b.radius), "{}", foot.name());
        }
        peaks.push(from_file.normal_law);
    }
    assert!(peaks[0] != peaks[1] && peaks[0] != peaks[2], "the types differ");
}
