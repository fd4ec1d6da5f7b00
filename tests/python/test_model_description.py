"""The FMU archives (FootContact.fmu, FootDynamics.fmu) and their modelDescription.xml, as FMPy
reads and validates them."""

import re
import zipfile

import fmpy
import pytest
from fmpy.validation import validate_fmu

from footcontact_testlib import CORE_OUTPUTS, INPUT_NAMES

BOTH = pytest.mark.parametrize("which", ["FootContact", "FootDynamics"])


def path_of(request, which):
    return request.getfixturevalue("fmu_path" if which == "FootContact" else "dynamics_fmu_path")


@BOTH
def test_validate_fmu_reports_no_problems(request, which):
    # XSD schema, variable names, ModelStructure, start values, causality/variability, units.
    problems = validate_fmu(path_of(request, which))
    assert problems == [], f"fmpy.validation.validate_fmu problems of {which}.fmu:\n" + "\n".join(map(str, problems))


@BOTH
def test_archive_layout(request, which):
    with zipfile.ZipFile(path_of(request, which)) as zf:
        names = set(zf.namelist())
    assert "modelDescription.xml" in names
    assert f"binaries/linux64/{which}.so" in names
    assert f"binaries/win64/{which}.dll" in names
    assert "documentation/index.html" in names
    # The foot-model paper's foot types as parameters.file sets (relative to resources/).
    assert {f"resources/foot-types/{t}.json" for t in ("normal", "flat", "cavus")} <= names


@BOTH
def test_fmpy_sees_the_linux_and_windows_binaries(request, which):
    # What FMPy checks before it loads an FMU on a platform; no darwin64 (docs/guide.md: Platforms).
    assert sorted(fmpy.supported_platforms(path_of(request, which))) == ["linux64", "win64"]


@BOTH
def test_fmi_version_co_simulation_and_identifier(request, which):
    md = fmpy.read_model_description(path_of(request, which), validate=True)
    assert md.fmiVersion == "2.0"
    assert md.modelName == which
    assert md.coSimulation is not None, "no <CoSimulation> element"
    assert md.coSimulation.modelIdentifier == which
    assert md.modelExchange is None


def test_guid_is_a_braced_uuid(model_description):
    guid = model_description.guid
    assert guid, "empty GUID"
    assert re.fullmatch(r"\{[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}\}", guid), guid


# FootDynamics' 15 inputs (FootContact has the 26 segment inputs).
DYNAMICS_INPUT_NAMES = (
    [f"knee.position.{c}" for c in "xyz"] + [f"knee.velocity.{c}" for c in "xyz"]
    + [f"shank.orientation.{c}" for c in "wxyz"] + [f"shank.angular_velocity.{c}" for c in "xyz"]
    + ["ankle.angle", "ankle.speed"]
)


def test_the_26_kinematic_inputs_and_the_15_driving_ones(model_description, dynamics_fmu_path):
    dynamics = fmpy.read_model_description(dynamics_fmu_path, validate=True)
    for md, names, segments in [(model_description, INPUT_NAMES, ("hindfoot", "toes")), (dynamics, DYNAMICS_INPUT_NAMES, ("shank",))]:
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        assert [v.name for v in inputs] == names
        for v in inputs:
            assert v.type == "Real" and v.variability == "continuous", v.name
            assert v.start is not None, f"{v.name} has no start value"
        starts = {v.name: float(v.start) for v in inputs}
        # identity orientation by default, so an unconnected input is still a valid quaternion
        for seg in segments:
            assert [starts[f"{seg}.orientation.{c}"] for c in "wxyz"] == [1.0, 0.0, 0.0, 0.0]


def test_each_fmu_declares_only_its_own_variables_with_shared_value_references(model_description, dynamics_fmu_path):
    dynamics = fmpy.read_model_description(dynamics_fmu_path, validate=True)
    contact = {v.name: v.valueReference for v in model_description.modelVariables}
    driven = {v.name: v.valueReference for v in dynamics.modelVariables}
    assert model_description.guid != dynamics.guid
    assert "mode" not in contact and "mode" not in driven
    assert not [n for n in contact if n.startswith(("knee.", "shank.", "ankle.", "mtp.", "chain.", "dynamics.", "energy."))]
    assert not [n for n in driven if n.startswith(("hindfoot.position", "toes.position", "coupling.", "cosimulation."))]
    shared = contact.keys() & driven.keys()
    assert {"grf.force.y", "floor.height", "spheres.preset", "sphere[16].normal_force"} <= shared
    assert all(contact[n] == driven[n] for n in shared), "a variable of both FMUs has one value reference"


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
