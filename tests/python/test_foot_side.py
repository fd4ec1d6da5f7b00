"""`foot.side`: the left foot is the right foot seen in a mirror.

The right-foot trial mirrored across the ground's sagittal plane (z -> -z; OpenSim's ground: X
forward, Y up, Z to the subject's right) is a left foot walking; with `foot.side = 2` the FMU
mirrors the same sphere parameters onto it and must give the mirrored ground reaction.
"""

import numpy as np
from fmpy import simulate_fmu

from footcontact_testlib import CORE_OUTPUTS, START_TIME, STEP, STOP_TIME

# Under z -> -z: polar vectors (position, velocity, force, COP) flip z; rotations R -> M R M, so a
# quaternion (w, x, y, z) -> (w, -x, -y, z); axial vectors (angular velocity, moment) flip x and y.
FLIPPED_INPUTS = [f"{s}.{q}" for s in ("hindfoot", "toes") for q in
                  ("position.z", "velocity.z", "orientation.x", "orientation.y",
                   "angular_velocity.x", "angular_velocity.y")]


def output_sign(name):
    if name.endswith("force.z") or name.endswith("cop.z") or name == "grf.free_moment":
        return -1.0
    if ".moment." in name and not name.endswith(".z"):
        return -1.0
    return 1.0


def run(fmu_path, signal, start_values):
    return simulate_fmu(fmu_path, start_time=START_TIME, stop_time=STOP_TIME, output_interval=STEP,
                        input=signal, output=list(CORE_OUTPUTS), start_values=start_values)


def test_left_foot_on_the_mirrored_trial_gives_the_mirrored_reaction(fmu_path, input_signal):
    mirrored = input_signal.copy()
    for name in FLIPPED_INPUTS:
        mirrored[name] = -mirrored[name]
    right = run(fmu_path, input_signal, {"floor.height": -0.008})
    left = run(fmu_path, mirrored, {"floor.height": -0.008, "foot.side": 2})
    assert right["grf.force.y"].max() > 500.0
    assert np.abs(right["grf.force.z"]).max() > 50.0
    for name in CORE_OUTPUTS:
        expected = output_sign(name) * right[name].astype(np.float64)
        got = left[name].astype(np.float64)
        err = np.abs(got - expected) / np.maximum(np.abs(expected), 1.0)
        assert err.max() <= 1e-12, f"{name}: worst relative error {err.max():.3g} at t = {left['time'][err.argmax()]}"
    # Without foot.side the mirrored trial puts the spheres on the wrong side of the foot.
    wrong = run(fmu_path, mirrored, {"floor.height": -0.008})
    assert np.abs(wrong["grf.force.z"] + right["grf.force.z"]).max() > 10.0


def test_foot_side_is_an_enumeration_right_by_default(variables, model_description):
    v = variables["foot.side"]
    assert v.causality == "parameter" and v.type == "Enumeration" and v.start == "1"
    items = {i.value: i.name for i in v.declaredType.items}
    assert items == {"1": "right", "2": "left"}
