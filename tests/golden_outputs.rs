//! The FMU's outputs on the bundled trial, bit for bit, against `tests/golden/outputs.tsv`: a
//! refactoring that is meant to change nothing must leave every output of every sample as it
//! was. Five set-ups through the C ABI of the packaged binaries: FootContact.fmu with its
//! defaults, with elastic-anchor friction and a fitted floor, with OpenSim's smooth law pair,
//! with the host's mobility coupling, and FootDynamics.fmu driven by the shank.
//!
//! The file holds one FNV-1a hash per set-up and output (of the output's f64 bits over all
//! samples). When a change is meant to alter the outputs, rewrite it with
//! `FOOTCONTACT_BLESS_GOLDEN=1 cargo test --release --test golden_outputs` and say why in the
//! commit.

mod common;

use std::collections::BTreeMap;

use common::*;
use model_description::{variables_of, Causality, VariableType};

const GOLDEN: &str = "tests/golden/outputs.tsv";

struct SetUp {
    fmu: Fmu,
    name: &'static str,
    integers: &'static [(&'static str, i32)],
    reals: &'static [(&'static str, f64)],
}

const SET_UPS: [SetUp; 5] = [
    SetUp { fmu: Fmu::Contact, name: "contact-defaults", integers: &[], reals: &[] },
    SetUp { fmu: Fmu::Contact, name: "contact-anchors", integers: &[("contact.friction_law", 4)], reals: &[("floor.height", -0.0076)] },
    SetUp { fmu: Fmu::Contact, name: "contact-smooth", integers: &[("contact.normal_law", 4), ("contact.friction_law", 5)], reals: &[("floor.height", -0.0076)] },
    SetUp {
        fmu: Fmu::Contact,
        name: "contact-mobility",
        integers: &[],
        // A foot's interface mobility: ~1.2 kg hindfoot, ~0.3 kg toes, rotational terms of a few
        // hundred 1/(kg.m2), and a small linear coupling between the segments.
        reals: &[
            ("floor.height", -0.0076),
            ("coupling.mobility[1,1]", 0.8),
            ("coupling.mobility[2,2]", 0.8),
            ("coupling.mobility[3,3]", 0.8),
            ("coupling.mobility[4,4]", 300.0),
            ("coupling.mobility[5,5]", 300.0),
            ("coupling.mobility[6,6]", 300.0),
            ("coupling.mobility[1,7]", 0.2),
            ("coupling.mobility[7,7]", 3.0),
            ("coupling.mobility[8,8]", 3.0),
            ("coupling.mobility[9,9]", 3.0),
            ("coupling.mobility[10,10]", 800.0),
            ("coupling.mobility[11,11]", 800.0),
            ("coupling.mobility[12,12]", 800.0),
        ],
    },
    SetUp { fmu: Fmu::Dynamics, name: "dynamics", integers: &[], reals: &[] },
];

/// The shank file's columns for the dynamics mode's 15 inputs, in the table's input order.
const SHANK_COLUMNS: [&str; 15] = [
    "knee_px", "knee_py", "knee_pz", "knee_vx", "knee_vy", "knee_vz", "tibia_qw", "tibia_qx", "tibia_qy", "tibia_qz", "tibia_wx", "tibia_wy", "tibia_wz", "ankle_angle", "ankle_speed",
];

fn shank_trial() -> Vec<(f64, Vec<f64>)> {
    let text = std::fs::read_to_string(workspace_root().join("data/walking-overground/shank_right.csv")).expect("the shank trial");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let index = SHANK_COLUMNS.map(|c| header.iter().position(|h| *h == c).unwrap_or_else(|| panic!("column {c}")));
    lines
        .map(|l| {
            let row: Vec<f64> = l.split(',').map(|v| v.parse().expect("number")).collect();
            (row[0], index.iter().map(|&i| row[i]).collect())
        })
        .collect()
}

/// FNV-1a over the little-endian bytes of each value's bits.
fn fnv1a(values: &[f64]) -> u64 {
    values.iter().flat_map(|v| v.to_bits().to_le_bytes()).fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3))
}

/// Every output's series over the set-up's trial, by output name (integer outputs as f64).
fn run(set_up: &SetUp) -> BTreeMap<String, Vec<f64>> {
    let lib = library_of(set_up.fmu);
    let inst = instantiate_fmu(&lib, set_up.fmu, set_up.name);
    for (name, value) in set_up.integers {
        assert_eq!(inst.set_integer(&[vr(name)], &[*value]), OK, "{name}: {}", inst.log_text());
    }
    for (name, value) in set_up.reals {
        assert_eq!(inst.set_real(&[vr(name)], &[*value]), OK, "{name}: {}", inst.log_text());
    }
    let dynamics = set_up.fmu == Fmu::Dynamics;
    let samples: Vec<(f64, Vec<f64>)> = if dynamics { shank_trial() } else { trial().iter().map(|(t, x)| (*t, x.to_vec())).collect() };
    let input_names: Vec<String> = if dynamics {
        variables_of(set_up.fmu).iter().filter(|v| v.causality == Causality::Input).map(|v| v.name.clone()).collect()
    } else {
        input_names()
    };
    assert_eq!(input_names.len(), samples[0].1.len(), "{} inputs", set_up.name);
    let inputs = vrs(&input_names.iter().map(String::as_str).collect::<Vec<_>>());
    // Every output of the FMU (FootContact's do not include FootDynamics' knee load and MTP).
    let outputs: Vec<&model_description::Variable> = variables_of(set_up.fmu).iter().copied().filter(|v| v.causality == Causality::Output).collect();

    assert_eq!(inst.set_real(&inputs, &samples[0].1), OK, "{}", inst.log_text());
    assert_eq!(inst.setup_experiment(None, samples[0].0, None), OK);
    assert_eq!(inst.enter_initialization_mode(), OK);
    assert_eq!(inst.exit_initialization_mode(), OK, "{}", inst.log_text());
    let mut series: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for k in 0..samples.len() {
        let (t, x) = &samples[k];
        if k > 0 {
            let h = t - samples[k - 1].0;
            assert_eq!(inst.set_real(&inputs, x), OK, "{}", inst.log_text());
            let status = inst.do_step(samples[k - 1].0, h, true);
            assert!(status == OK || status == WARNING, "{} at sample {k}: {}", set_up.name, inst.log_text());
        }
        for v in &outputs {
            let value = match v.var_type.access() {
                VariableType::Integer => f64::from(inst.get_integer(&[v.value_reference]).1[0]),
                VariableType::Boolean => f64::from(u8::from(inst.get_boolean(&[v.value_reference]).1[0])),
                _ => {
                    let (status, y) = inst.get_real(&[v.value_reference]);
                    assert_eq!(status, OK, "{} {} at sample {k}: {}", set_up.name, v.name, inst.log_text());
                    y[0]
                }
            };
            series.entry(v.name.clone()).or_default().push(value);
        }
    }
    series
}

fn hashes() -> BTreeMap<(String, String), String> {
    SET_UPS
        .iter()
        .flat_map(|s| run(s).into_iter().map(move |(output, values)| ((s.name.to_string(), output), format!("{:016x}", fnv1a(&values)))))
        .collect()
}

#[test]
fn outputs_on_the_bundled_trial_are_as_recorded() {
    let path = workspace_root().join(GOLDEN);
    let now = hashes();
    if std::env::var_os("FOOTCONTACT_BLESS_GOLDEN").is_some() {
        let mut text = String::from("set_up\toutput\tfnv1a\n");
        for ((set_up, output), hash) in &now {
            text.push_str(&format!("{set_up}\t{output}\t{hash}\n"));
        }
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, text).unwrap();
        return;
    }
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut changed = Vec::new();
    for line in text.lines().skip(1) {
        let cols: Vec<&str> = line.split('\t').collect();
        let key = (cols[0].to_string(), cols[1].to_string());
        match now.get(&key) {
            Some(hash) if hash == cols[2] => {}
            Some(_) => changed.push(format!("{} {}: changed", key.0, key.1)),
            None => changed.push(format!("{} {}: no longer an output", key.0, key.1)),
        }
    }
    assert!(text.lines().count() > 100, "{GOLDEN} holds too few entries");
    assert!(changed.is_empty(), "{} of the recorded outputs differ from {GOLDEN}:\n{}", changed.len(), changed.join("\n"));
}
