//! The figures the README and docs/validation.md quote for `walk` and `dynamics` are the ones the
//! commands print and write, at the precision the docs give them: a change that moves a figure
//! fails here until the docs are updated.
//!
//! Checked: the README's "it prints" excerpt line by line against `walk`'s output (its wall time
//! masked); the walk table of docs/validation.md and the default-parameter rows of its validate
//! table cell by cell against `summary.json`; the identified rows of the validate table and the
//! figures of its text against `validate_summary.json` (default config and
//! `cli/config/identify-robust.json`); the dynamics table and its sentences against
//! `dynamics_summary.json` (default, `--knee-filter zero-lag`, `--formulation natural`).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// Runs the CLI with `args` and `--out DIR`; returns its stdout and the parsed `json` it wrote.
fn run(args: &[&str], dir: &str, json: &str) -> (String, Value) {
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(dir);
    let _ = std::fs::remove_dir_all(&out);
    let o = Command::new(env!("CARGO_BIN_EXE_footcontact"))
        .args(args)
        .arg("--out")
        .arg(&out)
        .current_dir(root())
        .output()
        .expect("running footcontact");
    let stdout = String::from_utf8(o.stdout).unwrap();
    assert!(o.status.success(), "{args:?}: {}\n{stdout}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(out.join(json)).unwrap_or_else(|e| panic!("{json}: {e}"));
    (stdout, serde_json::from_str(&text).unwrap())
}

/// Whitespace collapsed to single spaces (the docs wrap their sentences anywhere).
fn flat(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The part of a Markdown text from the heading `heading` to the next heading of the same level.
fn section<'a>(md: &'a str, heading: &str) -> &'a str {
    let start = md.find(heading).unwrap_or_else(|| panic!("no section {heading:?}"));
    let rest = &md[start + heading.len()..];
    let level = heading.split(' ').next().unwrap();
    let end = rest.find(&format!("\n{level} ")).unwrap_or(rest.len());
    &rest[..end]
}

/// The body rows of the first Markdown table in `text`, as trimmed cells.
fn table_rows(text: &str) -> Vec<Vec<String>> {
    let lines: Vec<&str> = text.lines().skip_while(|l| !l.starts_with('|')).take_while(|l| l.starts_with('|')).collect();
    assert!(lines.len() > 2, "no table in {text:?}");
    lines[2..]
        .iter()
        .map(|l| l.trim().trim_matches('|').split('|').map(|c| c.trim().to_string()).collect())
        .collect()
}

/// A signed figure as the docs write it (U+2212 for the minus sign).
fn signed(x: f64, decimals: usize) -> String {
    format!("{x:.decimals$}").replace('-', "\u{2212}")
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Masks the wall time of the floor-fit line (", 0.5 s)"): it is the only figure that varies.
fn mask_time(line: &str) -> String {
    let mut s = line.trim_end().to_string();
    if let Some(i) = s.find(" FMU runs over stance 1, ") {
        let from = i + " FMU runs over stance 1, ".len();
        if let Some(j) = s[from..].find(" s)") {
            s.replace_range(from..from + j, "T");
        }
    }
    s
}

#[test]
fn walk_figures_in_the_docs_are_the_commands() {
    let (stdout, s) = run(&["walk"], "docs_figures_walk", "summary.json");
    let printed: Vec<String> = stdout.lines().map(mask_time).collect();

    // README: every line of the excerpt is a line the walk prints.
    let readme = read("README.md");
    let after = &readme[readme.find("It prints").expect("README: no 'It prints' excerpt")..];
    let block = &after[after.find("```text\n").unwrap() + 8..];
    let block = &block[..block.find("```").unwrap()];
    assert!(block.lines().count() >= 6, "{block}");
    for line in block.lines() {
        let line = mask_time(line);
        assert!(printed.contains(&line), "README line not printed by walk:\n  {line}\nwalk printed:\n{stdout}");
    }

    let runs = s["runs"].as_array().unwrap();
    let (plate, fitted) = (&runs[0], &runs[1]);
    assert_eq!(plate["name"], "plate_height");
    assert_eq!(fitted["name"], "fitted_floor");
    let floor_mm = signed(1000.0 * f(&s["floor_fit"]["floor_height"]), 2);
    let stance = |run: &Value, k: usize| run["stances"][k].clone();

    let val = read("docs/validation.md");

    // validation.md, the walk table: % of the peak |F|, as the walk prints it.
    let walk = section(&val, "## The main job: walk");
    let rows = table_rows(walk);
    assert_eq!(rows.len(), 4, "{rows:?}");
    for row in &rows {
        let run = if row[0].starts_with("plate height") {
            plate
        } else {
            assert!(row[0].contains(&format!("({floor_mm} mm)")), "walk table, floor {floor_mm} mm: {row:?}");
            fitted
        };
        let st = stance(run, if row[1].starts_with('1') { 0 } else { 1 });
        let expected = [
            format!("{:.0} N ({:.1} %)", f(&st["vertical"]["rms_error"]), f(&st["vertical"]["pct_of_peak_force"])),
            format!("{:.0} N", f(&st["ap"]["rms_error"])),
            format!("{:.0} N", f(&st["ml"]["rms_error"])),
            format!("{:.1} cm", f(&st["cop"]["rms_cm"])),
            format!("{:.0} N ({:.0})", f(&st["peak_vertical_predicted"]), f(&st["peak_vertical_measured"])),
        ];
        assert_eq!(&row[2..7], &expected[..], "validation.md walk table row {row:?}");
    }
    let walk = flat(walk);
    let both = format!(
        "{:.0} N at plate height, {:.0} N with the stance-1 floor",
        f(&stance(plate, 2)["vertical"]["rms_error"]),
        f(&stance(fitted, 2)["vertical"]["rms_error"])
    );
    assert!(walk.contains(&both), "validation.md: expected {both:?}");
    let diff = f(&s["fmu_vs_library_max_abs_diff"]);
    assert_eq!(diff, 0.0, "validation.md and README quote FMU vs library max |difference| 0");
    assert!(walk.contains("(max |difference| 0)"));

    // validation.md, the validate table's default-parameter rows (% of the peak Fy; AP % of the
    // peak-to-peak): the same two runs as the walk's.
    let rows = table_rows(section(&val, "## Identification: validate"));
    let defaults: Vec<_> = rows.iter().filter(|r| r[0].starts_with("default,")).collect();
    assert_eq!(defaults.len(), 4, "{rows:?}");
    for row in defaults {
        let run = if row[0] == "default, plate height" {
            plate
        } else {
            assert_eq!(row[0], format!("default, floor {floor_mm} mm (fitted on 1)"));
            fitted
        };
        let st = stance(run, if row[1].starts_with('1') { 0 } else { 1 });
        let expected = [
            format!("{:.0} N ({:.1} %)", f(&st["vertical"]["rms_error"]), f(&st["vertical_pct_of_peak_vertical"])),
            format!("{:.0} N ({:.1} %)", f(&st["ap"]["rms_error"]), f(&st["ap"]["pct_of_peak_to_peak"])),
            format!("{:.0} N", f(&st["ml"]["rms_error"])),
            format!("{:.2} cm", f(&st["cop"]["rms_cm"])),
            format!("{:.0} / {:.0} N", f(&st["peak_vertical_predicted"]), f(&st["peak_vertical_measured"])),
        ];
        assert_eq!(&row[2..7], &expected[..], "validation.md validate table row {row:?}");
    }
    // The sentence under it: the two percentages of the same RMS.
    let cal = stance(fitted, 0);
    let note = format!(
        "hence {:.1} % here for the walk's {:.1} % (the same {:.0} N)",
        f(&cal["vertical_pct_of_peak_vertical"]),
        f(&cal["vertical"]["pct_of_peak_force"]),
        f(&cal["vertical"]["rms_error"])
    );
    assert!(flat(&val).contains(&note), "validation.md: expected {note:?}");

    // OpenSim's own contact on the same data: the data README's figures, as walk reports them
    // and as the README and the validate table quote them.
    let r = &s["opensim_reference"];
    let data = flat(&read("data/walking-overground/README.md"));
    let offset_mm = signed(1000.0 * f(&r["fitted_floor_offset"]), 1);
    let source = format!(
        "predicts {:.0} N peak (vertical RMS error {:.0} N over the stances); with one fitted floor offset of {offset_mm} mm, {:.0} N peak and {:.0} N RMS ({:.1} % of peak), AP RMS {:.0} N, ML RMS {:.0} N.",
        f(&r["plate_height_peak_vertical"]),
        f(&r["plate_height_vertical_rms"]),
        f(&r["fitted_floor_peak_vertical"]),
        f(&r["fitted_floor_vertical_rms"]),
        f(&r["fitted_floor_vertical_pct_of_peak"]),
        f(&r["fitted_floor_ap_rms"]),
        f(&r["fitted_floor_ml_rms"])
    );
    assert!(data.contains(&source), "data/walking-overground/README.md: expected {source:?}");
    let in_readme = format!(
        "{:.0} N vertical RMS at plate height, {:.0} N with a floor of {offset_mm} mm",
        f(&r["plate_height_vertical_rms"]),
        f(&r["fitted_floor_vertical_rms"])
    );
    assert!(flat(&readme).contains(&in_readme), "README: expected {in_readme:?}");
    let opensim_row: Vec<_> = rows.iter().filter(|r| r[0].starts_with("OpenSim SmoothSphereHalfSpaceForce")).collect();
    assert_eq!(opensim_row.len(), 1, "{rows:?}");
    let expected = [
        format!(
            "{:.0} N at plate height; {:.0} N ({:.1} %) with floor {offset_mm} mm",
            f(&r["plate_height_vertical_rms"]),
            f(&r["fitted_floor_vertical_rms"]),
            f(&r["fitted_floor_vertical_pct_of_peak"])
        ),
        format!("{:.0} N", f(&r["fitted_floor_ap_rms"])),
        format!("{:.0} N", f(&r["fitted_floor_ml_rms"])),
        String::new(),
        format!("{:.0} / {:.0} N", f(&r["plate_height_peak_vertical"]), f(&r["fitted_floor_peak_vertical"])),
    ];
    assert_eq!(&opensim_row[0][2..7], &expected[..], "validation.md validate table, OpenSim row");

    // The guide quotes the fitted floor too.
    assert!(read("docs/guide.md").contains(&format!("{floor_mm} mm (the main job's stance-1 fit)")));
}

/// The dynamics table as its rows would read for `summary`.
fn dynamics_rows(summary: &Value) -> Vec<Vec<String>> {
    let stances = summary["stances"].as_array().unwrap();
    assert_eq!(stances.len(), 2);
    stances
        .iter()
        .zip(["1 (calibration)", "2 (held out)"])
        .map(|(st, label)| {
            vec![
                label.to_string(),
                format!("{:.0} N ({:.1} %)", f(&st["vertical_rms"]), f(&st["vertical_rms_percent"])),
                format!("{:.0} N", f(&st["ap_rms"])),
                format!("{:.1} cm", f(&st["cop_x_rms_cm"])),
                format!("{:.0} N ({:.0})", f(&st["simulated_peak_fy"]), f(&st["measured_peak_fy"])),
                format!("{:.1}°", f(&st["mtp_angle_rms_deg"])),
            ]
        })
        .collect()
}

#[test]
fn dynamics_figures_in_the_docs_are_the_commands() {
    let val = read("docs/validation.md");
    let text = section(&val, "## Forward dynamics: dynamics");
    let doc_rows = table_rows(text);
    let text = flat(text);

    let (_, s) = run(&["dynamics"], "docs_figures_dynamics", "dynamics_summary.json");
    assert_eq!(doc_rows, dynamics_rows(&s), "validation.md dynamics table");
    let floor = format!("Floor fitted on stance 1 at {:+.1} mm", 1000.0 * f(&s["floor_height_fitted_on_stance_1"]));
    assert!(text.contains(&floor), "validation.md: expected {floor:?}");

    // "`--formulation natural` gives the same table."
    let (_, n) = run(&["dynamics", "--formulation", "natural"], "docs_figures_dynamics_natural", "dynamics_summary.json");
    assert!(text.contains("`--formulation natural` gives the same table."));
    assert_eq!(doc_rows, dynamics_rows(&n), "validation.md dynamics table, natural coordinates");

    // The zero-lag knee filter's sentence.
    let (_, z) = run(&["dynamics", "--knee-filter", "zero-lag"], "docs_figures_dynamics_zero_lag", "dynamics_summary.json");
    let st = |k: usize, key: &str| f(&z["stances"][k][key]);
    let zero_lag = format!(
        "(`--knee-filter zero-lag`): {:.1} % / {:.1} % vertical, AP RMS {:.0} / {:.0} N",
        st(0, "vertical_rms_percent"),
        st(1, "vertical_rms_percent"),
        st(0, "ap_rms"),
        st(1, "ap_rms")
    );
    assert!(text.contains(&zero_lag), "validation.md: expected {zero_lag:?}");
}

/// A validate-table row's cells as the docs write them for one stance of `run_stats`: the
/// identified runs give ML with its % of the peak-to-peak.
fn identified_cells(st: &Value) -> Vec<String> {
    vec![
        format!("{:.0} N ({:.1} %)", f(&st["vertical"]["rms_error"]), f(&st["vertical_pct_of_peak_vertical"])),
        format!("{:.0} N ({:.1} %)", f(&st["ap"]["rms_error"]), f(&st["ap"]["pct_of_peak_to_peak"])),
        format!("{:.1} N ({:.0} %)", f(&st["ml"]["rms_error"]), f(&st["ml"]["pct_of_peak_to_peak"])),
        format!("{:.2} cm", f(&st["cop"]["rms_cm"])),
        format!("{:.0} / {:.0} N", f(&st["peak_vertical_predicted"]), f(&st["peak_vertical_measured"])),
    ]
}

/// The validate table's rows whose run starts with `run`, cells without the Markdown bold.
fn validate_rows(val: &str, run: &str) -> Vec<Vec<String>> {
    let rows: Vec<Vec<String>> = table_rows(section(val, "## Identification: validate"))
        .into_iter()
        .map(|r| r.into_iter().map(|c| c.replace("**", "")).collect())
        .filter(|r: &Vec<String>| r[0].starts_with(run))
        .collect();
    assert_eq!(rows.len(), 2, "validation.md: two rows for {run:?}: {rows:?}");
    assert!(rows[0][1].starts_with('1') && rows[1][1].starts_with('2'), "{rows:?}");
    rows
}

/// The identified rows of validation.md's validate table and the figures its text quotes, against
/// `validate`'s `validate_summary.json` (default config; ~40 s).
#[test]
fn validate_figures_in_the_docs_are_the_commands() {
    let (_, s) = run(&["validate"], "docs_figures_validate", "validate_summary.json");
    let val = read("docs/validation.md");
    let identified = &s["runs"][2];
    assert_eq!(identified["name"], "identified");
    let (cal, held) = (&identified["calibration"], &identified["held_out"]);
    for (row, st) in validate_rows(&val, "identified on stance 1").iter().zip([cal, held]) {
        assert_eq!(&row[2..7], &identified_cells(st)[..], "validation.md validate table row {row:?}");
    }

    let text = flat(section(&val, "## Identification: validate"));
    let id = &s["identified"];
    let opt = &id["optimiser"];
    let config = format!(
        "{} starts × {} generations, {} evaluations",
        opt["starts"],
        opt["max_generations"],
        thousands(id["optimum"]["evaluations"].as_u64().unwrap())
    );
    let pct = |st: &Value, key: &str| f(&st[key]["pct_of_peak_to_peak"]);
    let ev = &s["evidence"];
    let stance_ev = |k: usize, key: &str| f(&ev["stances"][k][key]);
    let quoted = [
        config,
        format!(
            "**not met** ({:.1} %, {:.1} %, {:.2} cm)",
            f(&held["vertical_pct_of_peak_vertical"]),
            pct(held, "ap"),
            f(&held["cop"]["rms_cm"])
        ),
        format!("reaches AP {:.1} % and COP {:.1} cm on the stance it was fitted on", pct(cal, "ap"), f(&cal["cop"]["rms_cm"])),
        // The offset is stance 2 minus stance 1 (negative: deeper); the docs give its size.
        format!("The two stances' kinematics disagree by {:.1} mm.", f(&ev["between_stance_offset_mm"]).abs()),
        format!(
            "Under the same mean load ({:.0} N and {:.0} N while Fy > 500 N) the identified spheres' lowest point sits {:.1} mm below the floor in stance 1 and {:.1} mm in stance 2.",
            stance_ev(0, "mean_vertical_loaded"),
            stance_ev(1, "mean_vertical_loaded"),
            -stance_ev(0, "sole_clearance_mm_loaded"),
            -stance_ev(1, "sole_clearance_mm_loaded")
        ),
        format!(
            "brings the identified model's stance-2 vertical RMS from {:.0} N to {:.0} N",
            f(&held["vertical"]["rms_error"]),
            f(&ev["held_out_vertical_rms_offset_removed"])
        ),
        format!("calibration stance the vertical RMS stays at {:.1} %", f(&cal["vertical_pct_of_peak_vertical"])),
        signed(stance_ev(0, "braking_slip_cm_s"), 1) + " cm/s during Fx < −50 N",
        format!("is why AP reaches {:.1} % / {:.1} %", pct(cal, "ap"), pct(held, "ap")),
    ];
    for q in quoted {
        assert!(text.contains(&q), "validation.md \"## Identification: validate\": expected {q:?}");
    }
}

/// The robust variant's rows and sentence (`--config cli/config/identify-robust.json`; three
/// model evaluations per candidate, ~80 s).
#[test]
fn robust_validate_figures_in_the_docs_are_the_commands() {
    let (_, s) =
        run(&["validate", "--config", "cli/config/identify-robust.json"], "docs_figures_validate_robust", "validate_summary.json");
    let val = read("docs/validation.md");
    let identified = &s["runs"][2];
    let (cal, held) = (&identified["calibration"], &identified["held_out"]);
    for (row, st) in validate_rows(&val, "robust variant (`identify-robust.json`)").iter().zip([cal, held]) {
        assert_eq!(&row[2..7], &identified_cells(st)[..], "validation.md validate table row {row:?}");
    }
    let text = flat(section(&val, "## Identification: validate"));
    let quoted = format!(
        "stance 2 vertical RMS {:.0} N ({:.1} %, below the floor-only fit's {:.0} N and OpenSim's {:.0} N), ML {:.0} N, but AP {:.0} %",
        f(&held["vertical"]["rms_error"]),
        f(&held["vertical_pct_of_peak_vertical"]),
        f(&s["runs"][1]["held_out"]["vertical"]["rms_error"]),
        f(&s["opensim_reference"]["fitted_floor_vertical_rms"]),
        f(&held["ml"]["rms_error"]),
        f(&held["ap"]["pct_of_peak_to_peak"])
    );
    assert!(text.contains(&quoted), "validation.md \"## Identification: validate\": expected {quoted:?}");
}

/// 38400 as the docs write it: "38 400".
fn thousands(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}
