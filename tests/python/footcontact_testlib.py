"""Shared helpers of the FootContact Python tests: paths, the bundled walking trial as FMU input,
the `footcontact direct` reference CSV, and the element-wise comparison used by every
FMU-versus-library test.
"""

from __future__ import annotations

import csv
import ctypes
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
DATA_DIR = ROOT / "data" / "walking-overground"
KINEMATICS_CSV = DATA_DIR / "foot_kinematics_right.csv"
GRF_CSV = DATA_DIR / "grf_right.csv"


def target_dir() -> Path:
    """Cargo's target directory: $CARGO_TARGET_DIR when set (tests/run_all.sh exports it), else target/."""
    t = os.environ.get("CARGO_TARGET_DIR")
    if not t:
        return ROOT / "target"
    p = Path(t)
    return p if p.is_absolute() else ROOT / p


def fmu_file() -> Path:
    """FootContact.fmu (the contact mode)."""
    return Path(os.environ.get("FOOTCONTACT_FMU", target_dir() / "fmu" / "FootContact.fmu"))


def dynamics_fmu_file() -> Path:
    """FootDynamics.fmu (the forward dynamics), next to FootContact.fmu."""
    return Path(os.environ.get("FOOTDYNAMICS_FMU", fmu_file().with_name("FootDynamics.fmu")))


def cli_file() -> Path:
    return Path(os.environ.get("FOOTCONTACT_CLI", target_dir() / "release" / "footcontact"))


# The bundled trial and its time base (README of data/walking-overground).
START_TIME = 0.2
STOP_TIME = 2.25
STEP = 0.0005
N_SAMPLES = 4101

# The 26 inputs, in the order of the variable table (modelDescription/src/table.rs).
SEGMENTS = {"hindfoot": "calcn", "toes": "toes"}
QUANTITIES = [
    ("position", "p", "xyz"),
    ("orientation", "q", "wxyz"),
    ("velocity", "v", "xyz"),
    ("angular_velocity", "w", "xyz"),
]


def input_columns() -> list[tuple[str, str]]:
    """(FMU input name, foot_kinematics_right.csv column) for the 26 inputs."""
    pairs = []
    for segment, prefix in SEGMENTS.items():
        for quantity, letter, components in QUANTITIES:
            for c in components:
                pairs.append((f"{segment}.{quantity}.{c}", f"{prefix}_{letter}{c}"))
    return pairs


INPUT_NAMES = [name for name, _ in input_columns()]

# The outputs every FMU-versus-library comparison covers (the GRF, COP and segment wrenches).
CORE_OUTPUTS = (
    [f"grf.force.{a}" for a in "xyz"]
    + [f"grf.moment.{a}" for a in "xyz"]
    + [f"grf.cop.{a}" for a in "xyz"]
    + ["grf.free_moment", "grf.cop_valid"]
    + [f"{s}.{q}.{a}" for s in ("hindfoot", "toes") for q in ("force", "moment") for a in "xyz"]
    + ["contacts"]
)


def read_csv_columns(path: Path) -> dict[str, np.ndarray]:
    """A CSV with a header line as {column: float64 array}; booleans (true/false) become 1.0/0.0.

    Column names are kept verbatim (numpy.genfromtxt would mangle `grf.force.x` and `sphere[1]`).
    """
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = [h.strip() for h in next(reader)]
        rows = [row for row in reader if row]
    words = {"true": 1.0, "false": 0.0}
    columns: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        values = []
        for row in rows:
            cell = row[j].strip()
            values.append(words[cell.lower()] if cell.lower() in words else float(cell))
        columns[name] = np.array(values, dtype=np.float64)
    return columns


def trial_input_signal(kinematics: dict[str, np.ndarray]) -> np.ndarray:
    """The trial as FMPy's input signal: a structured array with `time` and the 26 input names."""
    dtype = [("time", np.float64)] + [(name, np.float64) for name in INPUT_NAMES]
    signal = np.zeros(len(kinematics["time"]), dtype=dtype)
    signal["time"] = kinematics["time"]
    for name, column in input_columns():
        signal[name] = kinematics[column]
    return signal


def fmpy_cs_aligned(reference: np.ndarray) -> np.ndarray:
    """A per-input-sample reference re-indexed to the rows of `fmpy.simulate_fmu` (FMI 2.0 CS):
    [ref_0, ref_0, ref_1, ..., ref_{N-2}]. Row 0 is read after exitInitializationMode with the
    inputs of t0; row k >= 1 is read right after doStep(t_{k-1}, h), while the inputs of t_{k-1}
    are still set (see test_simulate_fmu.py for the loop)."""
    reference = np.asarray(reference)
    return np.concatenate([reference[:1], reference[:-1]])


# Element-wise comparison ---------------------------------------------------------------------
#
# |fmu - ref| <= RELATIVE_TOLERANCE * max(|ref|, floor(unit)), sample by sample.
# Relative to each sample (not to the peak), so stance values are checked to 9 significant
# digits; the floor only matters near zero (swing, contact onset), where it is 1e-9 N or N.m, or
# 1e-12 m or m/s. FMU and library run the same Rust code on the same doubles; the only
# legitimate difference is FMPy's linear input interpolation at grid times that differ from the
# CSV times by one ulp (weights ~1e-12), worth < 1e-12 relative. Integer and Boolean outputs
# must agree exactly.
RELATIVE_TOLERANCE = 1e-9
ABSOLUTE_FLOOR = {"N": 1.0, "N.m": 1.0, "m": 1e-3, "m/s": 1e-3}


@dataclass
class Mismatch:
    name: str
    index: int
    time: float
    value: float
    reference: float
    error: float  # relative to max(|ref|, floor)

    def __str__(self) -> str:
        return (
            f"{self.name}: worst at row {self.index} (t = {self.time:.4f} s): "
            f"FMU {self.value!r} vs library {self.reference!r} (relative error {self.error:.3g})"
        )


def compare(
    name: str,
    values: np.ndarray,
    reference: np.ndarray,
    times: np.ndarray,
    unit: str | None,
    tolerance: float = RELATIVE_TOLERANCE,
) -> Mismatch | None:
    """None if `values` match `reference` element-wise, else the worst sample."""
    values = np.asarray(values, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    assert values.shape == reference.shape, f"{name}: {values.shape} vs {reference.shape}"
    if not np.all(np.isfinite(values)):
        i = int(np.flatnonzero(~np.isfinite(values))[0])
        return Mismatch(name, i, float(times[i]), float(values[i]), float(reference[i]), float("inf"))
    if unit is None:  # Integer / Boolean
        err = (values != reference).astype(np.float64)
        tol = 0.0
    else:
        floor = ABSOLUTE_FLOOR.get(unit, 1.0)
        err = np.abs(values - reference) / np.maximum(np.abs(reference), floor)
        tol = tolerance
    i = int(np.argmax(err))
    if err[i] > tol:
        return Mismatch(name, i, float(times[i]), float(values[i]), float(reference[i]), float(err[i]))
    return None


def units_by_name(model_description) -> dict[str, str | None]:
    """Variable name -> unit ("" for a Real without one), None for non-Real variables."""
    out: dict[str, str | None] = {}
    for v in model_description.modelVariables:
        if v.type != "Real":
            out[v.name] = None
            continue
        unit = v.unit
        if unit is None and v.declaredType is not None:
            unit = v.declaredType.unit
        out[v.name] = unit or ""
    return out


# FMU2Slave with a recording logger ------------------------------------------------------------


@dataclass
class LogMessage:
    instance: str
    status: int
    category: str
    message: str


class Slave:
    """An `fmpy.fmi2.FMU2Slave` instantiated with a logger that records every message.

    FMPy's own pattern (fmpy.simulation.instantiate_fmu): a fmi2CallbackFunctions struct whose
    logger is a Python CFUNCTYPE, passed through `addLoggerProxy` (a native proxy that formats the
    variadic message, which ctypes cannot), then `FMU2Slave.instantiate(callbacks=...)`.
    """

    def __init__(self, model_description, unzipdir, instance_name="footcontact-test", logging_on=False):
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.logging import addLoggerProxy

        self.messages: list[LogMessage] = []

        def logger(component_environment, instance_name, status, category, message):
            decode = lambda b: b.decode("utf-8", "replace") if b is not None else ""
            self.messages.append(LogMessage(decode(instance_name), int(status), decode(category), decode(message)))

        self._logger = fmi2CallbackLoggerTYPE(logger)  # keep the ctypes thunk alive
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(callbacks))
        self._callbacks = callbacks

        self.md = model_description
        self.vars = {v.name: v for v in model_description.modelVariables}
        self.fmu = FMU2Slave(
            guid=model_description.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=model_description.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self.fmu.instantiate(callbacks=callbacks, loggingOn=logging_on)
        self.freed = False

    def vr(self, name: str) -> int:
        return self.vars[name].valueReference

    def free(self):
        if not self.freed:
            self.freed = True
            self.fmu.freeInstance()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.free()
        return False

    def messages_text(self) -> str:
        return "\n".join(f"[{m.status}] {m.category}: {m.message}" for m in self.messages)


class OutputReader:
    """Reads a list of outputs of any of the Real/Integer/Boolean types in three calls."""

    def __init__(self, slave: Slave, names: list[str]):
        self.slave = slave
        self.names = list(names)
        self.groups: dict[str, tuple[list[int], list[int]]] = {}
        for i, name in enumerate(self.names):
            t = slave.vars[name].type
            t = "Integer" if t == "Enumeration" else t
            idx, vrs = self.groups.setdefault(t, ([], []))
            idx.append(i)
            vrs.append(slave.vr(name))

    def read(self) -> np.ndarray:
        row = np.empty(len(self.names))
        for t, (idx, vrs) in self.groups.items():
            getter = {"Real": self.slave.fmu.getReal, "Integer": self.slave.fmu.getInteger,
                      "Boolean": self.slave.fmu.getBoolean}[t]
            row[idx] = np.asarray(getter(vrs), dtype=np.float64)
        return row
