"""`floor.belt_velocity.*`: a treadmill is the overground floor seen from a moving frame.

The bundled overground trial, shifted by a frame velocity u (positions + u (t - t0), velocities
+ u), is a walk on a belt moving at u: with floor.belt_velocity = u the FMU must give the same
forces, and the COP must move with the frame.
"""

import numpy as np
from fmpy import simulate_fmu

from footcontact_testlib import START_TIME, STEP, STOP_TIME

U = {"x": -1.3, "y": 0.0, "z": 0.04}
FORCES = [f"{w}.{a}" for w in ("grf.force", "hindfoot.force", "toes.force", "hindfoot.moment", "toes.moment")
          for a in "xyz"]


def run(fmu_path, signal, start_values):
    return simulate_fmu(fmu_path, start_time=START_TIME, stop_time=STOP_TIME, output_interval=STEP,
                        input=signal, output=FORCES + ["grf.cop.x", "grf.cop.z", "grf.cop_valid"],
                        start_values=start_values)


def test_galilean_shift_with_a_matching_belt_gives_the_same_forces(fmu_path, input_signal):
    shifted = input_signal.copy()
    dt = input_signal["time"] - START_TIME
    for seg in ("hindfoot", "toes"):
        for a, u in U.items():
            shifted[f"{seg}.position.{a}"] += u * dt
            shifted[f"{seg}.velocity.{a}"] += u
    overground = run(fmu_path, input_signal, {"floor.height": -0.008})
    belt = {f"floor.belt_velocity.{a}": u for a, u in U.items()}
    treadmill = run(fmu_path, shifted, {"floor.height": -0.008, **belt})
    assert overground["grf.force.y"].max() > 500.0
    for name in FORCES:
        o, t = overground[name], treadmill[name]
        err = np.abs(t - o) / np.maximum(np.abs(o), 1.0)
        assert err.max() <= 1e-9, f"{name}: worst relative error {err.max():.3g}"
    valid = overground["grf.cop_valid"].astype(bool)
    assert np.array_equal(valid, treadmill["grf.cop_valid"].astype(bool))
    # simulate_fmu rows lag the inputs by one sample (see test_simulate_fmu.py): row k shows the
    # inputs of sample k - 1, so the frame has moved by u * (t_k - STEP - t0) (row 0: t0).
    moved = np.maximum(treadmill["time"] - STEP - START_TIME, 0.0)
    for a in "xz":
        shift = treadmill[f"grf.cop.{a}"][valid] - overground[f"grf.cop.{a}"][valid]
        assert np.abs(shift - U[a] * moved[valid]).max() < 1e-9, a
    # The same shifted trial on a still floor slides: false shear of hundreds of newtons.
    still = run(fmu_path, shifted, {"floor.height": -0.008})
    assert np.abs(still["grf.force.x"] - overground["grf.force.x"]).max() > 100.0
