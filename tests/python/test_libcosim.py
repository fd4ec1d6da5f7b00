"""A second real host: libcosim (Open Simulation Platform, through libcosimpy; it loads FMUs with
FMI Library), two FootContact instances in one execution: the right foot on the bundled trial,
the left foot on the trial mirrored across the sagittal plane. Every output of every step equals
FMPy's (`FMU2Slave`, the same calls in the same order), bit for bit.

How libcosim feeds the inputs: an override manipulator (`slave_real_values`) holds values that
libcosim writes into the slave (fmi2SetReal) at the start of each step, before fmi2DoStep; after
the step it reads the outputs (fmi2GetReal), which an observer (`last_real_values`) returns. The
FMPy loop makes the same calls: set the sample's inputs, fmi2DoStep(t, h), get the outputs.

libcosim 0.0.6 ignores Enumeration variables ("FMI 2.0 Enumeration variable type not supported"),
so `foot.side` cannot be set from it directly: the left foot gets its mirrored sphere set as a
custom preset (`spheres.preset = custom`, the Moco spheres with z negated), and a third instance
gets `foot.side = 2` from a parameter file (`parameters.file`), the way a libcosim user can.

Tolerance: none between libcosim and FMPy (the same binary gets the same inputs, parameters and
calls; the contact outputs do not depend on the communication points, which libcosim counts in
integer nanoseconds). Between the two left feet 1e-9 relative: the preset's sphere centres and the
JSON's differ in the last digit.
"""

from __future__ import annotations

import json
import platform
import sys

import numpy as np
import pytest

from footcontact_testlib import CORE_OUTPUTS, DATA_DIR, INPUT_NAMES, STEP, Slave, input_columns

if sys.version_info[:2] != (3, 11) or platform.machine() != "x86_64":
    pytest.skip("libcosimpy 0.0.6 has a wheel for CPython 3.11 on x86-64 only", allow_module_level=True)

from libcosimpy.CosimEnums import CosimVariableType  # noqa: E402
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimManipulator import CosimManipulator  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402

# libcosim's time is integer nanoseconds: the trial's 2000 Hz is exactly 500 000 ns.
STEP_NS = 500_000
assert abs(STEP_NS * 1e-9 - STEP) < 1e-15
FLOOR = -0.008

# Under z -> -z (X forward, Y up, Z right): positions and velocities flip z, a quaternion
# (w, x, y, z) becomes (w, -x, -y, z), angular velocities flip x and y.
FLIPPED = {f"{s}.{q}" for s in ("hindfoot", "toes") for q in
           ("position.z", "velocity.z", "orientation.x", "orientation.y", "angular_velocity.x", "angular_velocity.y")}


def mirrored_spheres() -> dict[str, object]:
    """The Moco sphere set of data/walking-overground, mirrored for the left foot, as parameters."""
    spheres = json.loads((DATA_DIR / "contact_spheres_opensim_moco.json").read_text())["spheres"]
    params: dict[str, object] = {"spheres.preset": "custom", "spheres.count": len(spheres)}
    for i, s in enumerate(spheres, start=1):
        params[f"sphere[{i}].segment"] = 1 if s["body"].startswith("calcn") else 2
        x, y, z = s["location"]
        params.update({f"sphere[{i}].center.x": x, f"sphere[{i}].center.y": y, f"sphere[{i}].center.z": -z})
        params[f"sphere[{i}].radius"] = s["radius"]
    return params


@pytest.fixture(scope="module")
def feet(tmp_path_factory):
    """{instance: (parameters, mirrored inputs)}. A third instance shows the way to `foot.side`
    from libcosim: a parameter file, which sets enumerations too."""
    side_file = tmp_path_factory.mktemp("libcosim") / "left foot.json"
    side_file.write_text(json.dumps({"parameters": {"foot.side": 2}}))
    return {
        "right": ({"floor.height": FLOOR}, False),
        "left": ({"floor.height": FLOOR, **mirrored_spheres()}, True),
        "left, foot.side from a file": ({"parameters.file": str(side_file), "floor.height": FLOOR}, True),
    }


@pytest.fixture(scope="module")
def trial_inputs(kinematics, feet):
    """{instance: (n, 26) array of the inputs in INPUT_NAMES order}."""
    right = np.column_stack([kinematics[column] for _, column in input_columns()])
    signs = np.array([-1.0 if name in FLIPPED else 1.0 for name in INPUT_NAMES])
    return {foot: right * signs if mirrored else right for foot, (_, mirrored) in feet.items()}


OUTPUTS = [n for n in CORE_OUTPUTS if n not in ("grf.cop_valid", "contacts")]


def run_libcosim(fmu_path, feet, inputs, n_steps):
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(STEP_NS)
    index = {foot: execution.add_local_slave(CosimLocalSlave(fmu_path=fmu_path, instance_name=foot)) for foot in feet}
    refs = {}
    for foot, i in index.items():
        variables = {v.name.decode(): v for v in execution.slave_variables(i)}
        refs[foot] = variables
        params, _ = feet[foot]
        for name, value in params.items():
            v = variables[name]
            kind = CosimVariableType(v.type)
            if kind == CosimVariableType.REAL:
                assert execution.real_initial_value(i, v.reference, float(value)), name
            elif kind == CosimVariableType.INTEGER:
                assert execution.integer_initial_value(i, v.reference, int(value)), name
            else:
                assert execution.string_initial_value(i, v.reference, str(value)), name
    manipulator = CosimManipulator.create_override()
    assert execution.add_manipulator(manipulator)
    observer = CosimObserver.create_last_value()
    assert execution.add_observer(observer)
    input_refs = {foot: [refs[foot][n].reference for n in INPUT_NAMES] for foot in feet}
    output_refs = {foot: [refs[foot][n].reference for n in OUTPUTS] for foot in feet}
    contacts_ref = {foot: [refs[foot]["contacts"].reference] for foot in feet}
    results = {foot: np.empty((n_steps, len(OUTPUTS))) for foot in feet}
    contacts = {foot: np.empty(n_steps, dtype=int) for foot in feet}
    for k in range(n_steps):
        for foot, i in index.items():
            assert manipulator.slave_real_values(i, input_refs[foot], list(inputs[foot][k]))
        assert execution.step(), f"libcosim step {k} failed: {execution.status()}"
        for foot, i in index.items():
            results[foot][k] = observer.last_real_values(i, output_refs[foot])
            contacts[foot][k] = observer.last_integer_values(i, contacts_ref[foot])[0]
    status = execution.status()
    assert status.current_time == n_steps * STEP_NS, status
    return results, contacts


def run_fmpy(model_description, unzipdir, foot, params, inputs, n_steps):
    with Slave(model_description, unzipdir, foot) as s:
        fmu = s.fmu
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        for name, value in params.items():
            vr = [s.vr(name)]
            if isinstance(value, str):
                fmu.setString(vr, [value])
            elif isinstance(value, int):
                fmu.setInteger(vr, [value])
            else:
                fmu.setReal(vr, [value])
        fmu.exitInitializationMode()
        in_vrs = [s.vr(n) for n in INPUT_NAMES]
        out_vrs = [s.vr(n) for n in OUTPUTS]
        out = np.empty((n_steps, len(OUTPUTS)))
        contacts = np.empty(n_steps, dtype=int)
        for k in range(n_steps):
            fmu.setReal(in_vrs, list(inputs[k]))
            fmu.doStep(currentCommunicationPoint=k * STEP_NS * 1e-9, communicationStepSize=STEP_NS * 1e-9)
            out[k] = fmu.getReal(out_vrs)
            contacts[k] = fmu.getInteger([s.vr("contacts")])[0]
        fmu.terminate()
        return out, contacts


def test_two_feet_in_one_libcosim_execution_equal_fmpy(fmu_path, model_description, unzipdir, feet, trial_inputs):
    n_steps = len(trial_inputs["right"])
    cosim, cosim_contacts = run_libcosim(fmu_path, feet, trial_inputs, n_steps)
    for foot, (params, _) in feet.items():
        ref, ref_contacts = run_fmpy(model_description, unzipdir, foot, params, trial_inputs[foot], n_steps)
        assert ref[:, OUTPUTS.index("grf.force.y")].max() > 500.0, f"{foot}: a stance was stepped through"
        # Same binary, same inputs, same calls: the same bits.
        for j, name in enumerate(OUTPUTS):
            diff = np.flatnonzero(cosim[foot][:, j] != ref[:, j])
            assert diff.size == 0, (
                f"{foot} {name}: libcosim and FMPy differ at {diff.size} steps, first k = {diff[0]}: "
                f"{cosim[foot][diff[0], j]!r} vs {ref[diff[0], j]!r}"
            )
        assert np.array_equal(cosim_contacts[foot], ref_contacts), foot
    # The left foot is the mirrored right foot (the FMU's own mirror test is test_foot_side.py).
    fz = OUTPUTS.index("grf.force.z")
    fy = OUTPUTS.index("grf.force.y")
    assert np.allclose(cosim["left"][:, fy], cosim["right"][:, fy], rtol=1e-9, atol=1e-6)
    assert np.allclose(cosim["left"][:, fz], -cosim["right"][:, fz], rtol=1e-9, atol=1e-6)
    # foot.side = 2 from the file mirrors the preset as the custom set does (their centres differ
    # in the last digit: the preset's 0.02301399999999999 is the JSON's 0.023014).
    from_file = cosim["left, foot.side from a file"]
    assert np.allclose(from_file, cosim["left"], rtol=1e-9, atol=1e-6)


# FootDynamics.fmu in libcosim: the paper's model driven by the bundled trial's shank over
# stance 1 (its time shifted to start at 0, where libcosim starts). Enumerations go through a
# parameter file, as above; the result must equal FMPy's bit for bit too. Unlike the contact
# outputs the chain's depend on the communication points, so the FMPy loop passes the ones
# libcosim passes: its integer nanoseconds as seconds (ns / 1e9, std::chrono's conversion) and
# the step as the difference of two such points.
PAPER = {
    "spheres.preset": "foot-model-paper-9",
    "contact.normal_law": 1,
    "normal.hunt_crossley.stiffness": 4.0e4,
    "normal.hunt_crossley.damping": 1.0e3,
    "contact.friction_law": 1,
    "floor.height": 0.0352,
}
SHANK_INPUTS = (
    [(f"knee.position.{c}", f"knee_p{c}") for c in "xyz"] + [(f"knee.velocity.{c}", f"knee_v{c}") for c in "xyz"]
    + [(f"shank.orientation.{c}", f"tibia_q{c}") for c in "wxyz"] + [(f"shank.angular_velocity.{c}", f"tibia_w{c}") for c in "xyz"]
    + [("ankle.angle", "ankle_angle"), ("ankle.speed", "ankle_speed")]
)
DYNAMICS_OUTPUTS = ["grf.force.y", "toes.force.y", "mtp.angle", "mtp.speed", "knee.force.y", "knee.moment.z", "energy.dissipated_mtp"]


def test_footdynamics_in_libcosim_equals_fmpy(dynamics_fmu_path, dynamics_unzipdir, tmp_path):
    import fmpy

    shank = np.genfromtxt(DATA_DIR / "shank_right.csv", delimiter=",", names=True)
    first, n_steps = 134, 1500  # stance 1
    inputs = np.column_stack([shank[column][first:first + n_steps + 1] for _, column in SHANK_INPUTS])
    file = tmp_path / "paper.json"
    file.write_text(json.dumps({"parameters": {**PAPER, "mtp.start_angle": float(shank["mtp_angle"][first]),
                                               "mtp.start_speed": float(shank["mtp_speed"][first])}}))
    names = [name for name, _ in SHANK_INPUTS]

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(STEP_NS)
    i = execution.add_local_slave(CosimLocalSlave(fmu_path=dynamics_fmu_path, instance_name="dynamics"))
    variables = {v.name.decode(): v for v in execution.slave_variables(i)}
    assert not [n for n in variables if n.startswith(("hindfoot.position", "toes.position"))], "FootContact's inputs"
    assert execution.string_initial_value(i, variables["parameters.file"].reference, str(file))
    for j, name in enumerate(names):  # the inputs at the start, for the chain's initial state
        assert execution.real_initial_value(i, variables[name].reference, float(inputs[0, j])), name
    manipulator = CosimManipulator.create_override()
    assert execution.add_manipulator(manipulator)
    observer = CosimObserver.create_last_value()
    assert execution.add_observer(observer)
    in_refs = [variables[n].reference for n in names]
    out_refs = [variables[n].reference for n in DYNAMICS_OUTPUTS]
    cosim = np.empty((n_steps, len(DYNAMICS_OUTPUTS)))
    for k in range(n_steps):
        assert manipulator.slave_real_values(i, in_refs, list(inputs[k]))
        assert execution.step(), f"libcosim step {k} failed: {execution.status()}"
        cosim[k] = observer.last_real_values(i, out_refs)

    md = fmpy.read_model_description(dynamics_fmu_path)
    with Slave(md, dynamics_unzipdir, "dynamics") as s:
        fmu = s.fmu
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setString([s.vr("parameters.file")], [str(file)])
        fmu.setReal([s.vr(n) for n in names], list(inputs[0]))
        fmu.exitInitializationMode()
        ref = np.empty_like(cosim)
        for k in range(n_steps):
            fmu.setReal([s.vr(n) for n in names], list(inputs[k]))
            t, t_next = k * STEP_NS / 1e9, (k + 1) * STEP_NS / 1e9
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=t_next - t)
            ref[k] = fmu.getReal([s.vr(n) for n in DYNAMICS_OUTPUTS])
        fmu.terminate()
    assert 860 < ref[:, 0].max() < 890, ref[:, 0].max()  # the paper's model carries body weight (875 N)
    assert np.ptp(ref[:, 2]) > np.radians(5)  # the toes move
    for j, name in enumerate(DYNAMICS_OUTPUTS):
        diff = np.flatnonzero(cosim[:, j] != ref[:, j])
        assert diff.size == 0, f"{name}: libcosim and FMPy differ at {diff.size} steps, first k = {diff[0]}: {cosim[diff[0], j]!r} vs {ref[diff[0], j]!r}"
