//! `documentation/index.html` of the FMU: the hand-written prose of `documentation.html`
//! (a template with `{{placeholder}}`s) and the tables generated from the variable table by
//! [`crate::reference`] (the renderer of `docs/reference.md` too), so the documented inputs,
//! outputs and parameters are always those of the FMU.

use model_description::{guid, Fmu, GENERATION_TOOL, MAX_SPHERES};

use crate::reference::{self, esc, Format, Spheres};

const TEMPLATE: &str = include_str!("documentation.html");

/// The complete, self-contained `documentation/index.html` of FMU `fmu` (no external assets):
/// its variables only.
pub fn documentation_html(fmu: Fmu) -> String {
    use model_description::Causality::{Input, Output, Parameter};
    let html = Format::Html;
    let replacements: [(&str, String); 13] = [
        ("version", esc(env!("CARGO_PKG_VERSION"), html)),
        ("model_identifier", esc(fmu.model_identifier(), html)),
        ("guid", esc(&guid(fmu), html)),
        ("max_spheres", MAX_SPHERES.to_string()),
        ("inputs", reference::variable_table(Some(fmu), Input, Spheres::Folded, html)),
        ("outputs", reference::variable_table(Some(fmu), Output, Spheres::Folded, html)),
        ("parameters", reference::variable_table(Some(fmu), Parameter, Spheres::Folded, html)),
        ("enumerations", reference::enumeration_tables(Some(fmu), html)),
        ("capabilities", reference::capabilities_table(html)),
        ("log_categories", reference::log_categories_table(html)),
        ("default_experiment", reference::default_experiment()),
        ("generation_tool", esc(GENERATION_TOOL, html)),
        ("model_name", esc(fmu.model_name(), html)),
    ];
    let mut page = TEMPLATE.to_string();
    for (key, value) in replacements {
        page = page.replace(&format!("{{{{{key}}}}}"), &value);
    }
    debug_assert!(!page.contains("{{"), "unfilled placeholder in documentation.html");
    page
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::sphere_index;
    use model_description::{enumerations_of, variables, LOG_CATEGORIES};

    #[test]
    fn every_placeholder_is_filled_and_the_page_is_self_contained() {
        for fmu in Fmu::ALL {
            let html = documentation_html(fmu);
            assert!(!html.contains("{{"), "unfilled placeholder");
            assert!(html.starts_with("<!DOCTYPE html>"));
            for external in ["src=\"http", "href=\"http", "<script", "<link", "@import", "url("] {
                assert!(!html.contains(external), "external asset: {external}");
            }
            assert!(html.contains(&guid(fmu)));
        }
    }

    #[test]
    fn tables_list_every_non_sphere_variable_of_the_fmu_and_sphere_1() {
        for fmu in Fmu::ALL {
            let html = documentation_html(fmu);
            for v in variables() {
                let shown = format!("<td class=\"var\">{}</td>", esc(&v.name, Format::Html));
                match sphere_index(&v.name) {
                    _ if !v.is_in(fmu) => assert!(!html.contains(&shown), "{} is not a variable of {fmu:?}", v.name),
                    Some(1) | None => assert!(html.contains(&shown), "{} missing", v.name),
                    Some(_) => assert!(!html.contains(&shown), "{} should be folded into sphere[1]", v.name),
                }
            }
            for (name, _) in LOG_CATEGORIES {
                assert!(html.contains(name));
            }
            for e in enumerations_of(fmu) {
                assert!(html.contains(&format!("id=\"type-{}\"", e.name)));
            }
        }
    }

    #[test]
    fn the_laws_and_references_are_documented() {
        let html = documentation_html(Fmu::Contact);
        for needle in [
            "Hunt and Crossley (1975)",
            "Lankarani and Nikravesh (1990)",
            "Flores et al. (2011)",
            "HuntCrossleyForce",
            "Stribeck",
            "σ",
            "min(v / v<sub>tr</sub>, 1)",
            "opensim-moco-6",
            "foot-model-paper-9",
            "friction-study-5",
            "Rajagopal",
            "Serrancolí",
            "SmoothSphereHalfSpaceForce",
            "scalar first, body-to-ground",
        ] {
            assert!(html.contains(needle), "{needle} missing");
        }
    }
}
