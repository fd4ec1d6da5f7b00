"""Session fixtures: the built FMUs (FootContact.fmu; FootDynamics.fmu as `dynamics_fmu_path`),
their model descriptions, extracted copies for FMU2Slave, the bundled walking trial, and the Rust
library's own evaluation of the trial (`footcontact direct`).

Build everything first with `bash tests/run_all.sh` (it builds target/fmu/FootContact.fmu,
target/fmu/FootDynamics.fmu and target/release/footcontact, then runs these tests).
"""

from __future__ import annotations

import subprocess

import fmpy
import pytest

from footcontact_testlib import (
    KINEMATICS_CSV,
    N_SAMPLES,
    ROOT,
    cli_file,
    dynamics_fmu_file,
    fmu_file,
    read_csv_columns,
    trial_input_signal,
    units_by_name,
)


def _built(path):
    if not path.is_file():
        pytest.fail(
            f"{path} is missing: build it and run the tests with `bash tests/run_all.sh` "
            "(or `cargo run --release -p fmu_build`)",
            pytrace=False,
        )
    return str(path)


@pytest.fixture(scope="session")
def fmu_path():
    """FootContact.fmu."""
    return _built(fmu_file())


@pytest.fixture(scope="session")
def dynamics_fmu_path():
    """FootDynamics.fmu."""
    return _built(dynamics_fmu_file())


@pytest.fixture(scope="session")
def model_description(fmu_path):
    return fmpy.read_model_description(fmu_path, validate=True)


@pytest.fixture(scope="session")
def units(model_description):
    return units_by_name(model_description)


@pytest.fixture(scope="session")
def variables(model_description):
    """Variable name -> fmpy ModelVariable."""
    return {v.name: v for v in model_description.modelVariables}


@pytest.fixture(scope="session")
def unzipdir(fmu_path, tmp_path_factory):
    """FootContact.fmu extracted once, for FMU2Slave instances."""
    return fmpy.extract(fmu_path, unzipdir=str(tmp_path_factory.mktemp("FootContact.fmu")))


@pytest.fixture(scope="session")
def dynamics_unzipdir(dynamics_fmu_path, tmp_path_factory):
    """FootDynamics.fmu extracted once, for FMU2Slave instances."""
    return fmpy.extract(dynamics_fmu_path, unzipdir=str(tmp_path_factory.mktemp("FootDynamics.fmu")))


@pytest.fixture(scope="session")
def kinematics():
    columns = read_csv_columns(KINEMATICS_CSV)
    assert len(columns["time"]) == N_SAMPLES
    return columns


@pytest.fixture(scope="session")
def input_signal(kinematics):
    return trial_input_signal(kinematics)


@pytest.fixture(scope="session")
def run_direct(tmp_path_factory):
    """`footcontact direct --out FILE [--floor-height H]`: the Rust library evaluated on the
    bundled trial with the default parameters (floor.height = H if given), one row per input
    sample, columns `time` + FMU output names. Returns {column: array}; each run is cached."""
    exe = cli_file()
    cache = {}

    def run(floor_height=None):
        if floor_height in cache:
            return cache[floor_height]
        if not exe.is_file():
            pytest.fail(
                f"{exe} is missing: build it with `cargo build --release -p footcontact-cli` "
                "(tests/run_all.sh does)",
                pytrace=False,
            )
        out = tmp_path_factory.mktemp("direct") / "direct.csv"
        cmd = [str(exe), "direct", "--out", str(out)]
        if floor_height is not None:
            cmd += ["--floor-height", repr(float(floor_height))]
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
        if proc.returncode != 0 or not out.is_file():
            pytest.fail(
                f"`{' '.join(cmd)}` failed (exit {proc.returncode}):\n"
                f"stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}",
                pytrace=False,
            )
        columns = read_csv_columns(out)
        assert "time" in columns, f"direct CSV has no `time` column: {list(columns)[:10]}"
        assert len(columns["time"]) == N_SAMPLES, f"direct CSV has {len(columns['time'])} rows, expected {N_SAMPLES}"
        cache[floor_height] = columns
        return columns

    return run


@pytest.fixture(scope="session")
def direct(run_direct):
    """The library's outputs with the default parameters."""
    return run_direct()


@pytest.fixture(scope="session")
def direct_outputs(direct, variables):
    """The columns of the direct CSV that are FMU outputs (all of them must be)."""
    names = [n for n in direct if n != "time"]
    unknown = [n for n in names if n not in variables or variables[n].causality != "output"]
    assert not unknown, f"direct CSV columns that are not FMU outputs: {unknown}"
    return names

