"""A host that is not Python: fmi-sim 0.7.0 (crates.io: the fmi-rs project's simulator, which
follows the FMI cross-check rules), running FootContact.fmu on the bundled trial from an input
CSV and FootDynamics.fmu from its start values, against FMPy on the same inputs.

fmi-sim's co-simulation loop (fmi-sim 0.7.0, src/sim/fmi2/cs.rs): the inputs at the start time
are set during initialisation; then at t_k = start + k h it records the outputs, sets the inputs
interpolated linearly at t_k and calls fmi2DoStep(t_k, h). So its row k >= 1 holds the outputs
for the inputs of t_{k-1} and row 0 those of t0, as FMPy's rows do (test_simulate_fmu.py).
Tolerance: RELATIVE_TOLERANCE (the same binary on the same doubles; the only difference the two
hosts may make is the interpolation weight at grid times an ulp away from the CSV's times).

fmi-sim is installed by .ci/run (`cargo install --locked fmi-sim --version 0.7.0`, which needs
libclang for its bindings); without it these tests skip unless FOOTCONTACT_REQUIRE_FMI_SIM=1.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess

import numpy as np
import pytest
from fmpy import simulate_fmu

from footcontact_testlib import (
    CORE_OUTPUTS,
    N_SAMPLES,
    START_TIME,
    STEP,
    STOP_TIME,
    compare,
    read_csv_columns,
    units_by_name,
)

FMI_SIM = os.environ.get("FOOTCONTACT_FMI_SIM") or shutil.which("fmi-sim")
if FMI_SIM is None:
    if os.environ.get("FOOTCONTACT_REQUIRE_FMI_SIM") == "1":
        pytest.fail("fmi-sim is missing (cargo install --locked fmi-sim --version 0.7.0; .ci/run does)", pytrace=False)
    pytest.skip("fmi-sim is not installed (cargo install --locked fmi-sim --version 0.7.0)", allow_module_level=True)


def fmi_sim(fmu: str, tmp_path, inputs: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """fmi-sim's co-simulation of `fmu` over the default experiment (0.2-2.25 s, 0.5 ms), every
    output recorded at every step; `inputs`: a structured array written as its input CSV."""
    command = [FMI_SIM, "--model", fmu, "-o", str(tmp_path / "outputs.csv")]
    if inputs is not None:
        with open(tmp_path / "inputs.csv", "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(inputs.dtype.names)
            writer.writerows([repr(float(x)) for x in row] for row in inputs)
        command += ["-i", str(tmp_path / "inputs.csv")]
    command += ["co-simulation", "-n", "0"]
    run = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, f"{' '.join(command)} failed ({run.returncode}):\n{run.stdout}\n{run.stderr}"
    return read_csv_columns(tmp_path / "outputs.csv")


def fmpy_run(fmu: str, names, inputs: np.ndarray | None = None):
    return simulate_fmu(fmu, start_time=START_TIME, stop_time=STOP_TIME, output_interval=STEP, input=inputs, output=list(names))


def assert_same(hosts: dict[str, np.ndarray], reference, names, units, rows: slice):
    times = reference["time"][rows]
    assert np.allclose(hosts["time"][rows], times, rtol=0, atol=1e-12), "the two hosts' time grids differ"
    mismatches = [m for name in names if (m := compare(name, hosts[name][rows], reference[name][rows], times, units[name]))]
    assert not mismatches, "fmi-sim vs FMPy:\n" + "\n".join(map(str, mismatches))


@pytest.fixture(scope="module")
def contact_run(fmu_path, input_signal, tmp_path_factory):
    return fmi_sim(fmu_path, tmp_path_factory.mktemp("fmi-sim-contact"), input_signal)


def test_fmi_sim_runs_the_trial_as_fmpy_does(contact_run, fmu_path, input_signal, units):
    assert len(contact_run["time"]) == N_SAMPLES
    reference = fmpy_run(fmu_path, CORE_OUTPUTS, input_signal)
    assert_same(contact_run, reference, CORE_OUTPUTS, units, slice(0, None))
    # The trial is in it: the stance's vertical force, not the start values' pose.
    assert contact_run["grf.force.y"].max() > 500.0


def test_fmi_sim_runs_foot_dynamics_as_fmpy_does(dynamics_fmu_path, tmp_path):
    import fmpy

    units = units_by_name(fmpy.read_model_description(dynamics_fmu_path))
    run = fmi_sim(dynamics_fmu_path, tmp_path)
    names = [n for n in run if n != "time" and n in units]
    assert "knee.force.y" in names and "mtp.angle" in names, sorted(names)[:20]
    reference = fmpy_run(dynamics_fmu_path, names)
    assert_same(run, reference, names, units, slice(0, None))
