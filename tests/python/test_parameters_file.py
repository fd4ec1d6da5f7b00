"""`parameters.file`: FMU parameters from a JSON file, through real FMPy hosts.

Precedence: parameters set individually win over the file's values, whatever the order of the
calls; a relative path is resolved against the FMU's resources directory.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException

from footcontact_testlib import CORE_OUTPUTS, START_TIME, STEP, STOP_TIME, Slave

FMI2_ERROR = 3


def write(path: Path, parameters: dict) -> str:
    path.write_text(json.dumps({"description": "test", "parameters": parameters}))
    return str(path)


def simulate(fmu_path, input_signal, start_values):
    return simulate_fmu(fmu_path, start_time=START_TIME, stop_time=STOP_TIME, output_interval=STEP,
                        input=input_signal, output=list(CORE_OUTPUTS), start_values=start_values)


def assert_same(a, b):
    for name in CORE_OUTPUTS:
        assert np.array_equal(a[name], b[name]), name


def test_a_file_gives_what_the_same_start_values_give(fmu_path, input_signal, tmp_path):
    values = {"floor.height": -0.0085, "normal.opensim.stiffness": 1.3e6, "friction.opensim.dynamic": 0.6,
              "contact.friction_law": "opensim"}
    path = write(tmp_path / "p.json", values)
    from_file = simulate(fmu_path, input_signal, {"parameters.file": path})
    direct = simulate(fmu_path, input_signal, {**values, "contact.friction_law": 3})
    assert from_file["grf.force.y"].max() > 300.0
    assert_same(from_file, direct)
    # FMPy sets start values in the order of the model variables (floor.height long before
    # parameters.file); the individually set value still wins.
    mixed = simulate(fmu_path, input_signal, {"parameters.file": path, "floor.height": -0.0095})
    expected = simulate(fmu_path, input_signal, {**values, "contact.friction_law": 3, "floor.height": -0.0095})
    assert_same(mixed, expected)
    assert not np.array_equal(mixed["grf.force.y"], from_file["grf.force.y"])


def stepping_with_file(model_description, unzipdir, name, file_value):
    s = Slave(model_description, unzipdir, name)
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.setString([s.vr("parameters.file")], [file_value])
    return s


def test_a_relative_path_is_resolved_against_the_resources(model_description, unzipdir):
    resources = Path(unzipdir) / "resources"
    resources.mkdir(exist_ok=True)
    write(resources / "test_relative.json", {"floor.height": -0.0042, "foot.side": "left"})
    s = stepping_with_file(model_description, unzipdir, "relative-file", "test_relative.json")
    try:
        s.fmu.enterInitializationMode()
        s.fmu.exitInitializationMode()
        assert s.fmu.getReal([s.vr("floor.height")]) == [-0.0042]
        assert s.fmu.getInteger([s.vr("foot.side")]) == [2]
    finally:
        s.free()


@pytest.mark.parametrize("case,content,words", [
    ("missing", None, ["missing.json", "cannot be read"]),
    ("bad-json", "{\"parameters\": {\"floor.height\": }", ["bad-json.json", "not valid JSON"]),
    ("unknown-name", {"floor.hieght": -0.01}, ["unknown-name.json", "floor.hieght", "-0.01"]),
    ("out-of-range", {"floor.height": 25.0}, ["out-of-range.json", "floor.height", "25"]),
    ("wrong-type", {"spheres.preset": 3}, ["wrong-type.json", "spheres.preset", "3"]),
    # Refused before reading: larger than the 4 MiB limit, or not a regular file at all.
    ("too-large", "{\"parameters\": {}}" + " " * (4 * 1024 * 1024), ["too-large.json", "4194322 bytes", "4 MiB"]),
    ("directory", "directory", ["directory.json", "not a regular file"]),
])
def test_a_bad_file_is_an_error_naming_file_parameter_and_value(model_description, unzipdir, tmp_path, case, content, words):
    path = tmp_path / f"{case}.json"
    if isinstance(content, dict):
        write(path, content)
    elif content == "directory":
        path.mkdir()
    elif content is not None:
        path.write_text(content)
    s = Slave(model_description, unzipdir, f"bad-file-{case}")
    try:
        s.fmu.setupExperiment(startTime=0.0)
        with pytest.raises(FMICallException) as e:
            s.fmu.setString([s.vr("parameters.file")], [str(path)])
        assert e.value.status == FMI2_ERROR
        hits = [m for m in s.messages if m.status == FMI2_ERROR and all(w in m.message for w in words)]
        assert hits, f"no error naming {words}:\n{s.messages_text()}"
        # Nothing was changed: the instance initialises with the start values.
        s.fmu.enterInitializationMode()
        assert s.fmu.getString([s.vr("parameters.file")]) == [b""]
        s.fmu.exitInitializationMode()
        assert s.fmu.getReal([s.vr("floor.height")]) == [0.0]
    finally:
        s.free()
