"""The FMU archive and its modelDescription.xml, as FMPy reads and validates them."""

import re
import zipfile

import fmpy
from fmpy.validation import validate_fmu

from footcontact_testlib import CORE_OUTPUTS, INPUT_NAMES


def test_validate_fmu_reports_no_problems(fmu_path):
    # XSD schema, variable names, ModelStructure, start values, causality/variability, units.
    problems = validate_fmu(fmu_path)
    assert problems == [], "fmpy.validation.validate_fmu problems:\n" + "\n".join(map(str, problems))


def test_archive_layout(fmu_path):
    with zipfile.ZipFile(fmu_path) as zf:
        names = set(zf.namelist())
    assert "modelDescription.xml" in names
    assert "binaries/linux64/FootContact.so" in names
    assert "binaries/win64/FootContact.dll" in names
    assert "documentation/index.html" in names
    # The foot-model paper's foot types as parameters.file sets (relative to resources/).
    assert {f"resources/foot-types/{t}.json" for t in ("normal", "flat", "cavus")} <= names


def test_fmpy_sees_the_linux_and_windows_binaries(fmu_path):
    # What FMPy checks before it loads an FMU on a platform; no darwin64 (docs/guide.md: Platforms).
    assert sorted(fmpy.supported_platforms(fmu_path)) == ["linux64", "win64"]


def test_fmi_version_co_simulation_and_identifier(model_description):
    md = model_description
    assert md.fmiVersion == "2.0"
    assert md.modelName == "FootContact"
    assert md.coSimulation is not None, "no <CoSimulation> element"
    assert md.coSimulation.modelIdentifier == "FootContact"
    assert md.modelExchange is None


def test_guid_is_a_braced_uuid(model_description):
    guid = model_description.guid
    assert guid, "empty GUID"
    assert re.fullmatch(r"\{[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}\}", guid), guid


# The dynamics mode's inputs follow the contact mode's 26.
DYNAMICS_INPUT_NAMES = (
    [f"knee.position.{c}" for c in "xyz"] + [f"knee.velocity.{c}" for c in "xyz"]
    + [f"shank.orientation.{c}" for c in "wxyz"] + [f"shank.angular_velocity.{c}" for c in "xyz"]
    + ["ankle.angle", "ankle.speed"]
)


def test_the_26_kinematic_inputs(model_description):
    inputs = [v for v in model_description.modelVariables if v.causality == "input"]
    assert [v.name for v in inputs] == INPUT_NAMES + DYNAMICS_INPUT_NAMES
    for v in inputs:
        assert v.type == "Real" and v.variability == "continuous", v.name
        assert v.start is not None, f"{v.name} has no start value"
    starts = {v.name: float(v.start) for v in inputs}
    # identity orientation by default, so an unconnected input is still a valid quaternion
    for seg in ("hindfoot", "toes", "shank"):
        assert [starts[f"{seg}.orientation.{c}"] for c in "wxyz"] == [1.0, 0.0, 0.0, 0.0]


def test_outputs_present(variables):
    expected = list(CORE_OUTPUTS)
    for i in range(1, 17):
        expected += [
            f"sphere[{i}].penetration",
            f"sphere[{i}].penetration_rate",
            f"sphere[{i}].normal_force",
            f"sphere[{i}].friction.x",
            f"sphere[{i}].friction.y",
            f"sphere[{i}].friction.z",
            f"sphere[{i}].in_contact",
        ]
    missing = [n for n in expected if n not in variables]
    assert not missing, f"missing variables: {missing}"
    wrong = [n for n in expected if variables[n].causality != "output"]
    assert not wrong, f"not outputs: {wrong}"
    assert variables["grf.cop_valid"].type == "Boolean"
    assert variables["contacts"].type == "Integer"
    assert variables["grf.force.y"].unit == "N"
    assert variables["grf.moment.z"].unit == "N.m"
    assert variables["grf.cop.x"].unit == "m"


def test_outputs_are_listed_in_model_structure(model_description):
    outputs = {v.name for v in model_description.modelVariables if v.causality == "output"}
    listed = {u.variable.name for u in model_description.outputs}
    assert listed == outputs


def test_key_parameters(variables):
    fh = variables["floor.height"]
    assert fh.causality == "parameter" and fh.type == "Real" and fh.unit == "m"
    assert float(fh.start) == 0.0
    preset = variables["spheres.preset"]
    assert preset.causality == "parameter" and preset.type == "String"
    assert preset.start == "opensim-moco-6"
