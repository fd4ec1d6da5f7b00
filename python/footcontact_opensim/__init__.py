"""OpenSim <-> FootContact FMU: frames, units and forces done once.

The package of the project's OpenSim tools. This module is shared by the OpenSim workflows
(`footcontact_opensim.inverse_dynamics` and `.closed_loop`, the `footcontact-inverse-dynamics` and
`footcontact-closed-loop` commands), by the prediction tool (`footcontact_opensim.predict`, the
`footcontact-predict` command) and by the tests.

Conventions (both sides use them, so the mapping is an identity of quantities, not a
transformation): OpenSim ground is X forward, Y up, Z right, SI units. The FMU's inputs for a
segment are exactly what OpenSim's Frame API returns for the body: origin position in ground,
body-to-ground rotation (as a unit quaternion, scalar first), linear velocity of the origin and
angular velocity, both in ground axes. The FMU's `hindfoot.force/moment` and `toes.force/moment`
are the wrench of the floor on each segment reduced to the segment origin in ground axes, i.e.
a SimTK body force (torque about the body origin, force) in ground: apply the force at the
body origin and add the moment as a pure torque.

- `FootKinematics`: read the calcn/toes kinematics of one foot from an OpenSim state;
  `StateProbe`: where to read them from states that went through OpenSim's integrator.
- `CoordinateTrajectory`: the IK motion filtered and splined (the processing of the vendored
  `foot_kinematics_right.csv`), set into a state at any time.
- `FootContactFMU`: one FMU instance (one foot) driven through FMPy's `FMU2Slave`.
- `write_external_loads`: predicted ground reactions as an OpenSim ExternalLoads pair with the
  columns and conventions of `grf_walk.mot`.
- `SegmentWrenchActuators`: the FMU's segment wrenches applied to calcn/toes in a forward
  simulation (scalar Point/TorqueActuators with overridden actuation, one per axis);
  `FootContactFMU.wrench_jacobian`, `segment_mobility`: the FMU's wrench derivatives and the
  feet's mobility J M^-1 J^T, for an implicit coupling (`closed_loop`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
DATA_DIR = ROOT / "data" / "walking-overground"
OPENSIM_DIR = DATA_DIR / "opensim"
MODEL_FILE = OPENSIM_DIR / "subject_walk_scaled.osim"
IK_FILE = OPENSIM_DIR / "ik_walk.mot"
GRF_FILE = OPENSIM_DIR / "grf_walk.mot"
SPHERES_FILE = DATA_DIR / "contact_spheres_opensim_moco.json"

SIDES = ("r", "l")
# FMU segment -> OpenSim body name prefix.
SEGMENT_BODIES = {"hindfoot": "calcn", "toes": "toes"}
# The 13 inputs of one segment, in the variable table's order.
SEGMENT_QUANTITIES = [("position", "xyz"), ("orientation", "wxyz"), ("velocity", "xyz"), ("angular_velocity", "xyz")]
INPUT_NAMES = [f"{seg}.{q}.{c}" for seg in SEGMENT_BODIES for q, comps in SEGMENT_QUANTITIES for c in comps]
WRENCH_NAMES = [f"{seg}.{q}.{a}" for seg in SEGMENT_BODIES for q in ("force", "moment") for a in "xyz"]
# The step means of the segment wrenches (impulse / h over the last step), WRENCH_NAMES order.
MEAN_WRENCH_NAMES = [f"{seg}.mean_{q}.{a}" for seg in SEGMENT_BODIES for q in ("force", "moment") for a in "xyz"]
# The FMU's interface mobility parameters, upper triangle row by row; rows and columns are the
# segments' [linear, angular] accelerations, hindfoot then toes.
MOBILITY_NAMES = [f"coupling.mobility[{i + 1},{j + 1}]" for i in range(12) for j in range(i, 12)]
# The FMU's interface order [linear, angular] per segment from SimTK's spatial [angular, linear].
SPATIAL_TO_INTERFACE = [3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8]
GRF_NAMES = (
    [f"grf.force.{a}" for a in "xyz"] + [f"grf.moment.{a}" for a in "xyz"] + [f"grf.cop.{a}" for a in "xyz"]
    + ["grf.free_moment"]
)
OUTPUT_NAMES = GRF_NAMES + WRENCH_NAMES


def quiet_opensim():
    """OpenSim logs every missing mesh file and writes opensim.log into the working directory."""
    import opensim as osim

    osim.Logger.setLevelString("error")
    osim.Logger.removeFileSink()


def body_name(segment: str, side: str) -> str:
    return f"{SEGMENT_BODIES[segment]}_{side}"


# Foot side ------------------------------------------------------------------------------------
#
# The FMU's sphere sets are given for the right foot; `foot.side = 2` mirrors them across the
# sagittal plane (segment z negated, OpenSim: Y up, X forward, Z right), which is exactly how
# OpenSim's own left-foot contact spheres are defined. This is the ONE place that knows how a
# left foot is configured.


def side_parameters(side: str) -> dict:
    """FMU parameters that make an instance a right (`r`) or left (`l`) foot."""
    if side not in SIDES:
        raise ValueError(f"foot side must be 'r' or 'l', not {side!r}")
    return {"foot.side": 1 if side == "r" else 2}


def moco_spheres_right() -> list[dict]:
    """The opensim-moco-6 spheres (right foot, segment frames) from the vendored JSON: the
    FMU's default preset, and OpenSim's own contact spheres in `closed_loop`."""
    return json.loads(SPHERES_FILE.read_text())["spheres"]


# OpenSim kinematics -> FMU inputs -------------------------------------------------------------


def rotation_quaternion(rotation) -> np.ndarray:
    """SimTK Rotation (body to ground) -> unit quaternion (w, x, y, z)."""
    q = rotation.convertRotationToQuaternion()
    return np.array([q.get(i) for i in range(4)])


class FootKinematics:
    """Reads the FMU's 26 inputs of one foot (calcn_<side>, toes_<side>) from a realised state."""

    def __init__(self, model, side: str):
        bodies = model.getBodySet()
        self.bodies = [bodies.get(body_name(seg, side)) for seg in SEGMENT_BODIES]

    def inputs(self, state) -> np.ndarray:
        """The 26 inputs in `INPUT_NAMES` order; `state` realised to Velocity."""
        out = []
        for b in self.bodies:
            out.append(b.getPositionInGround(state).to_numpy())
            out.append(rotation_quaternion(b.getRotationInGround(state)))
            out.append(b.getLinearVelocityInGround(state).to_numpy())
            out.append(b.getAngularVelocityInGround(state).to_numpy())
        return np.concatenate(out)


class StateProbe:
    """A state for reading kinematics from states that come out of OpenSim's integrator.

    A State copied from `Manager.integrate` and passed to `Manager.initialize` again (what a
    master does every communication step to change the applied forces) keeps Frame poses in
    its cache that no longer match its Q: calcn's pose read from it stayed that of the first
    step while the pelvis coordinates moved on. Copying time, Q and U into this separate state
    and realising it gives the true poses and velocities (and a mass matrix of the right pose)."""

    def __init__(self, model, state):
        import opensim as osim

        self.model = model
        self.state = osim.State(state)

    def observe(self, state):
        """This probe at `state`'s time, Q and U, realised to Velocity."""
        import opensim as osim

        self.state.setTime(state.getTime())
        self.state.setQ(osim.Vector(state.getQ()))
        self.state.setU(osim.Vector(state.getU()))
        self.model.realizeVelocity(self.state)
        return self.state


class CoordinateTrajectory:
    """The IK coordinates, low-passed (4th-order Butterworth, zero lag, 10 Hz) and fitted with
    an interpolating quintic spline; speeds and accelerations are its analytic derivatives.

    This is the processing of the vendored `foot_kinematics_right.csv`: calcn_r/toes_r read
    from a state set by this class reproduce that file (tests/python/test_opensim.py)."""

    def __init__(self, model, ik_file: Path = IK_FILE, cutoff_hz: float = 10.0):
        import opensim as osim
        from scipy.interpolate import make_interp_spline
        from scipy.signal import butter, filtfilt

        table = osim.TimeSeriesTable(str(ik_file))
        self.labels = list(table.getColumnLabels())
        self.time = np.array(table.getIndependentColumn())
        values = table.getMatrix().to_numpy()
        coords = model.getCoordinateSet()
        in_degrees = table.getTableMetaDataAsString("inDegrees").strip().lower() == "yes"
        if in_degrees:
            rotational = np.array([coords.get(n).getMotionType() != 2 for n in self.labels])  # 2: translational
            values = np.where(rotational, np.deg2rad(values), values)
        rate = 1.0 / np.mean(np.diff(self.time))
        b, a = butter(4, cutoff_hz / (rate / 2))
        self.filtered = filtfilt(b, a, values, axis=0)
        self.spline = make_interp_spline(self.time, self.filtered, k=5)
        self.speed = self.spline.derivative()
        self.acceleration = self.speed.derivative()
        self.coordinates = [coords.get(n) for n in self.labels]
        self.model = model

    def values(self, t) -> np.ndarray:
        return self.spline(t)

    def speeds(self, t) -> np.ndarray:
        return self.speed(t)

    def set_state(self, state, t: float):
        """Pose and speeds of time t in `state` (constraints assembled), realised to Velocity."""
        q, u = self.spline(t), self.speed(t)
        state.setTime(t)
        for c, v in zip(self.coordinates, q):
            c.setValue(state, float(v), False)
        self.model.assemble(state)
        for c, v in zip(self.coordinates, u):
            c.setSpeedValue(state, float(v))
        self.model.realizeVelocity(state)

    def write_coordinates(self, path: Path, t0: float, t1: float):
        """The filtered coordinates (rad, m) on the IK time base within [t0, t1], for OpenSim tools."""
        import opensim as osim

        keep = (self.time >= t0 - 1e-9) & (self.time <= t1 + 1e-9)
        table = osim.TimeSeriesTable()
        table.setColumnLabels(self.labels)
        for t, row in zip(self.time[keep], self.filtered[keep]):
            table.appendRow(float(t), osim.RowVector(row.tolist()))
        table.addTableMetaDataString("inDegrees", "no")
        osim.STOFileAdapter.write(table, str(path))


# The FMU --------------------------------------------------------------------------------------


@dataclass
class FMUFile:
    """An extracted FootContact FMU: model description + unzip directory, shared by instances."""

    path: Path
    model_description: object
    unzipdir: str

    @classmethod
    def open(cls, fmu_path, unzipdir=None) -> "FMUFile":
        import fmpy

        md = fmpy.read_model_description(str(fmu_path))
        return cls(Path(fmu_path), md, fmpy.extract(str(fmu_path), unzipdir=unzipdir))


class FootContactFMU:
    """One FootContact instance (one foot) as an FMI 2.0 co-simulation slave.

    Call order: `FootContactFMU(fmu, side, parameters, t0)`, then per communication point
    `outputs = step(t, h, inputs)`: sets the inputs of time t, reads the outputs of those
    inputs (direct feedthrough, no lag), then `doStep(t, h)`."""

    def __init__(self, fmu: FMUFile, side: str, parameters: dict | None = None, start_time: float = 0.0):
        from fmpy.fmi2 import FMU2Slave

        md = fmu.model_description
        self.vars = {v.name: v for v in md.modelVariables}
        self.side = side
        self.fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=fmu.unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=f"foot_{side}",
        )
        self.fmu.instantiate(loggingOn=False)
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        self.set_parameters({**side_parameters(side), **(parameters or {})})
        self.fmu.exitInitializationMode()
        self.input_vrs = [self.vars[n].valueReference for n in INPUT_NAMES]
        self.output_vrs = [self.vars[n].valueReference for n in OUTPUT_NAMES]
        # Preallocated ctypes buffers for the per-step calls (FMPy's setReal/getReal build new
        # arrays from lists each call; FMPy's fmi2SetReal/fmi2GetReal still check the status).
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        self._in_vr = (fmi2ValueReference * len(self.input_vrs))(*self.input_vrs)
        self._out_vr = (fmi2ValueReference * len(self.output_vrs))(*self.output_vrs)
        self._in = (fmi2Real * len(self.input_vrs))()
        self._out = (fmi2Real * len(self.output_vrs))()
        self._in_view = np.frombuffer(self._in, dtype=np.float64)
        self._out_view = np.frombuffer(self._out, dtype=np.float64)

    def set_parameters(self, parameters: dict):
        """Set FMU parameters by name (in initialization mode for fixed ones)."""
        for name, value in parameters.items():
            if name not in self.vars:
                raise KeyError(f"FootContact has no variable {name!r}")
            v = self.vars[name]
            vr = [v.valueReference]
            if v.type == "Real":
                self.fmu.setReal(vr, [float(value)])
            elif v.type in ("Integer", "Enumeration"):
                self.fmu.setInteger(vr, [int(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                self.fmu.setString(vr, [str(value)])

    def evaluate(self, inputs: np.ndarray) -> np.ndarray:
        """Set the inputs and read the outputs at the current communication point (FMI 2.0
        allows repeated set/get between doStep calls; the outputs feed through directly)."""
        self._in_view[:] = inputs
        self.fmu.fmi2SetReal(self.fmu.component, self._in_vr, len(self._in_vr), self._in)
        self.fmu.fmi2GetReal(self.fmu.component, self._out_vr, len(self._out_vr), self._out)
        return self._out_view.copy()

    def do_step(self, t: float, h: float):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def step(self, t: float, h: float, inputs: np.ndarray) -> np.ndarray:
        """Outputs (`OUTPUT_NAMES` order) for the inputs of time t, then advance to t + h."""
        out = self.evaluate(inputs)
        self.do_step(t, h)
        return out

    def coupled_step(self, t: float, h: float, inputs: np.ndarray, mobility: np.ndarray | None) -> np.ndarray:
        """The plain master with the FMU's mobility coupling: sets the inputs of time t and the
        host's interface mobility (12 x 12, SimTK spatial order as `segment_mobility` gives
        it; None: keep the one set last), steps to t + h and returns the step-mean segment
        wrenches (`WRENCH_NAMES` order) to hold over [t, t + h]."""
        if not hasattr(self, "_mobility_vr"):  # preallocated buffers, as for `evaluate`
            from fmpy.fmi2 import fmi2Real, fmi2ValueReference

            mobility_vrs = [self.vars[n].valueReference for n in MOBILITY_NAMES]
            mean_vrs = [self.vars[n].valueReference for n in MEAN_WRENCH_NAMES]
            self._mobility_vr = (fmi2ValueReference * len(mobility_vrs))(*mobility_vrs)
            self._mobility = (fmi2Real * len(mobility_vrs))()
            self._mean_vr = (fmi2ValueReference * len(mean_vrs))(*mean_vrs)
            self._mean = (fmi2Real * len(mean_vrs))()
            self._upper = np.triu_indices(12)
        if mobility is not None:
            w = np.asarray(mobility)[np.ix_(SPATIAL_TO_INTERFACE, SPATIAL_TO_INTERFACE)]
            w = 0.5 * (w + w.T)  # exactly symmetric: the FMU takes the upper triangle
            np.frombuffer(self._mobility, dtype=np.float64)[:] = w[self._upper]
            self.fmu.fmi2SetReal(self.fmu.component, self._mobility_vr, len(self._mobility_vr), self._mobility)
        self._in_view[:] = inputs
        self.fmu.fmi2SetReal(self.fmu.component, self._in_vr, len(self._in_vr), self._in)
        self.do_step(t, h)
        self.fmu.fmi2GetReal(self.fmu.component, self._mean_vr, len(self._mean_vr), self._mean)
        return np.frombuffer(self._mean, dtype=np.float64).copy()

    def wrench_jacobian(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Partial derivatives of the segment wrenches at the inputs, from the FMU's directional
        derivatives (`fmi2GetDirectionalDerivative`: exact, one call per column, no extra
        evaluation of the contact).

        Both 12x12, in the spatial order [hindfoot (moment, force), toes (moment, force)] by
        [hindfoot (angular, linear), toes (angular, linear)]: `damping` = d wrench / d spatial
        velocity (angular velocity, origin velocity), `stiffness` = d wrench / d pose
        displacement (small rotation about the ground axes, origin displacement; a rotation
        by the small angle vector e changes the orientation quaternion q by (0, e / 2) * q)."""
        if not hasattr(self, "_jac_unknown"):  # preallocated buffers, as for `evaluate`
            from fmpy.fmi2 import fmi2Real, fmi2ValueReference

            spatial = [f"{seg}.{q}.{a}" for seg in SEGMENT_BODIES for q in ("moment", "force") for a in "xyz"]
            unknown = [self.vars[n].valueReference for n in spatial]
            self._jac_unknown = (fmi2ValueReference * 12)(*unknown)
            self._jac_known = (fmi2ValueReference * len(self.input_vrs))(*self.input_vrs)
            self._jac_seed = (fmi2Real * len(self.input_vrs))()
            self._jac_column = (fmi2Real * 12)()
            self._jac_seed_view = np.frombuffer(self._jac_seed, dtype=np.float64)
            self._jac_column_view = np.frombuffer(self._jac_column, dtype=np.float64)
        self.evaluate(inputs)

        def column(seed: np.ndarray) -> np.ndarray:
            self._jac_seed_view[:] = seed
            self.fmu.fmi2GetDirectionalDerivative(self.fmu.component, self._jac_unknown, 12, self._jac_known,
                                                  len(self.input_vrs), self._jac_seed, self._jac_column)
            return self._jac_column_view.copy()

        damping, stiffness = np.empty((12, 12)), np.empty((12, 12))
        for b, seg in enumerate(SEGMENT_BODIES):
            k = INPUT_NAMES.index(f"{seg}.orientation.w")
            for a, axis in enumerate(np.eye(3)):
                for kind, quantity in ((0, "angular_velocity"), (1, "velocity")):
                    seed = np.zeros(len(INPUT_NAMES))
                    seed[INPUT_NAMES.index(f"{seg}.{quantity}.{'xyz'[a]}")] = 1.0
                    damping[:, 6 * b + 3 * kind + a] = column(seed)
                seed = np.zeros(len(INPUT_NAMES))
                seed[k:k + 4] = quaternion_product(np.concatenate([[0.0], 0.5 * axis]), inputs[k:k + 4])
                stiffness[:, 6 * b + a] = column(seed)
                seed = np.zeros(len(INPUT_NAMES))
                seed[INPUT_NAMES.index(f"{seg}.position.{'xyz'[a]}")] = 1.0
                stiffness[:, 6 * b + 3 + a] = column(seed)
        return damping, stiffness

    def free(self):
        if self.fmu is not None:
            self.fmu.terminate()
            self.fmu.freeInstance()
            self.fmu = None


def quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (w, x, y, z) quaternions (a applied after b)."""
    w1, v1, w2, v2 = a[0], a[1:], b[0], b[1:]
    return np.concatenate([[w1 * w2 - v1 @ v2], w1 * v2 + w2 * v1 + np.cross(v1, v2)])


def spatial_wrench(outputs: np.ndarray) -> np.ndarray:
    """The segment wrenches of one FMU output row as SimTK spatial forces, 12 values:
    [hindfoot moment, hindfoot force, toes moment, toes force] (about each segment origin,
    ground axes), the order OpenSim's frame Jacobians use ([angular, linear])."""
    return np.concatenate([outputs_block(outputs, f"{seg}.{q}") for seg in SEGMENT_BODIES for q in ("moment", "force")])


def wrench_from_spatial(spatial: np.ndarray) -> np.ndarray:
    """Inverse of `spatial_wrench`: the 12 values in `WRENCH_NAMES` order."""
    sp = np.asarray(spatial)
    return np.concatenate([sp[3:6], sp[0:3], sp[9:12], sp[6:9]])


def output(outputs: np.ndarray, name: str) -> np.ndarray:
    """Column `name` of an (N, len(OUTPUT_NAMES)) array of FMU outputs (or one row)."""
    return np.asarray(outputs)[..., OUTPUT_NAMES.index(name)]


def outputs_block(outputs: np.ndarray, prefix: str) -> np.ndarray:
    """The x, y, z columns of `prefix` (e.g. 'grf.force', 'toes.moment')."""
    return np.stack([output(outputs, f"{prefix}.{a}") for a in "xyz"], axis=-1)


# FMU outputs -> OpenSim ExternalLoads (inverse dynamics) ----------------------------------------


def grf_columns(side: str) -> list[str]:
    """The grf_walk.mot columns of one foot: force (floor on foot), point (COP), torque."""
    return (
        [f"ground_force_{side}_v{a}" for a in "xyz"]
        + [f"ground_force_{side}_p{a}" for a in "xyz"]
        + [f"ground_torque_{side}_{a}" for a in "xyz"]
    )


def external_load_rows(outputs: np.ndarray) -> np.ndarray:
    """FMU outputs -> the nine grf_walk.mot values of one foot, as the force plates report them:
    the total ground reaction applied at the centre of pressure plus the free moment about the
    vertical axis (x and z torques are zero at the COP). Applied to calcn, as grf_walk.xml does;
    the toes' share then acts through the model's mtp joint, which only changes the mtp moment."""
    outputs = np.atleast_2d(outputs)
    torque = np.zeros((len(outputs), 3))
    torque[:, 1] = output(outputs, "grf.free_moment")
    return np.hstack([outputs_block(outputs, "grf.force"), outputs_block(outputs, "grf.cop"), torque])


def write_external_loads(mot: Path, xml: Path, time: np.ndarray, loads: dict[str, np.ndarray], name="grf_predicted",
                         bodies: dict[str, str] | None = None, relative_data_file: bool = False):
    """Write an ExternalLoads pair: `mot` with the grf_walk.mot columns of each side in `loads`
    ({side: (N, 9) rows from `external_load_rows`}) and `xml` applying them to calcn_<side>
    (or `bodies[side]`; force and point in ground), like grf_walk.xml. The xml names the data
    file by its absolute path, or by its name alone (`relative_data_file`: OpenSim's tools look
    for it next to the xml, so the pair can be moved together)."""
    import opensim as osim

    labels, columns = [], []
    for side in SIDES:
        if side in loads:
            labels += grf_columns(side)
            columns.append(np.asarray(loads[side]))
    data = np.hstack(columns)
    table = osim.TimeSeriesTable()
    table.setColumnLabels(labels)
    for t, row in zip(time, data):
        table.appendRow(float(t), osim.RowVector(row.tolist()))
    table.addTableMetaDataString("inDegrees", "no")
    osim.STOFileAdapter.write(table, str(mot))

    ext = osim.ExternalLoads()
    ext.setName(name)
    for side in SIDES:
        if side not in loads:
            continue
        f = osim.ExternalForce()
        f.setName(f"{'Right' if side == 'r' else 'Left'}_GRF")
        f.setAppliedToBodyName(bodies[side] if bodies else f"calcn_{side}")
        f.setForceExpressedInBodyName("ground")
        f.setPointExpressedInBodyName("ground")
        f.setForceIdentifier(f"ground_force_{side}_v")
        f.setPointIdentifier(f"ground_force_{side}_p")
        f.setTorqueIdentifier(f"ground_torque_{side}_")
        ext.cloneAndAppend(f)
    ext.setDataFileName(Path(mot).name if relative_data_file else str(Path(mot).resolve()))
    ext.printToXML(str(xml))


def read_sto(path: Path) -> dict[str, np.ndarray]:
    """An OpenSim .sto/.mot as {column: array} with 'time'."""
    import opensim as osim

    table = osim.TimeSeriesTable(str(path))
    out = {"time": np.array(table.getIndependentColumn())}
    m = table.getMatrix().to_numpy()
    for j, label in enumerate(table.getColumnLabels()):
        out[label] = m[:, j]
    return out


def run_inverse_dynamics(model, coordinates: Path, loads_xml: Path | None, t0: float, t1: float, out: Path) -> dict:
    """OpenSim's InverseDynamicsTool (muscles excluded, coordinates used as given) -> {column: array}.
    `model`: a model file, or a loaded `opensim.Model` (the tool runs on a copy of it);
    `loads_xml` None: no external loads."""
    import opensim as osim

    tool = osim.InverseDynamicsTool()
    tool.setName(Path(out).stem)
    if isinstance(model, osim.Model):
        copy = osim.Model(model)  # kept referenced: the tool holds a pointer to it
        tool.setModel(copy)
    else:
        tool.setModelFileName(str(model))
    tool.setCoordinatesFileName(str(coordinates))
    tool.setLowpassCutoffFrequency(-1.0)
    if loads_xml is not None:
        tool.setExternalLoadsFileName(str(loads_xml))
    excluded = osim.ArrayStr()
    excluded.append("Muscles")
    tool.setExcludedForces(excluded)
    tool.setStartTime(t0)
    tool.setEndTime(t1)
    tool.setResultsDir(str(Path(out).parent))
    tool.setOutputGenForceFileName(Path(out).name)
    ok = tool.run()
    del tool
    if not ok:
        raise RuntimeError(f"OpenSim's InverseDynamicsTool failed with {loads_xml}")
    return read_sto(out)


# FMU outputs -> OpenSim forces (forward simulation) -------------------------------------------


class SegmentWrenchActuators:
    """Applies FMU segment wrenches to calcn_<side>/toes_<side> in a forward simulation.

    Per segment, three PointActuators (force along ground x, y, z at the body origin) and three
    TorqueActuators (about ground x, y, z), all with overridden actuation: the wrench is a
    discrete state variable that the master sets between integration intervals, held constant
    over each interval (zero-order hold, as a co-simulation master does). Add before
    `initSystem()`; `enable(state)` once, then `apply(state, side, wrench)` each step."""

    def __init__(self, model, sides=SIDES):
        import opensim as osim

        self.actuators: dict[str, list] = {}
        for side in sides:
            acts = []
            for seg in SEGMENT_BODIES:
                body = body_name(seg, side)
                for a, axis in zip("xyz", np.eye(3)):
                    p = osim.PointActuator(body)
                    p.setName(f"contact_{body}_F{a}")
                    p.set_point(osim.Vec3(0, 0, 0))
                    p.set_point_is_global(False)
                    p.set_direction(osim.Vec3(*axis))
                    p.set_force_is_global(True)
                    p.setOptimalForce(1.0)
                    model.addForce(p)
                    acts.append(p)
                for a, axis in zip("xyz", np.eye(3)):
                    m = osim.TorqueActuator()
                    m.setName(f"contact_{body}_M{a}")
                    m.setBodyA(model.getBodySet().get(body))
                    m.setBodyB(model.getGround())
                    m.setAxis(osim.Vec3(*axis))
                    m.setTorqueIsGlobal(True)
                    m.setOptimalForce(1.0)
                    model.addForce(m)
                    acts.append(m)
            # Order: hindfoot F, hindfoot M, toes F, toes M = WRENCH_NAMES order.
            self.actuators[side] = acts

    def enable(self, state):
        for acts in self.actuators.values():
            for a in acts:
                a.overrideActuation(state, True)
                a.setOverrideActuation(state, 0.0)

    def apply(self, state, side: str, wrench: np.ndarray):
        """`wrench`: the 12 values of `WRENCH_NAMES` (or a full FMU output row)."""
        wrench = np.asarray(wrench)
        if wrench.shape[-1] == len(OUTPUT_NAMES):
            wrench = np.array([output(wrench, n) for n in WRENCH_NAMES])
        for a, v in zip(self.actuators[side], wrench):
            a.setOverrideActuation(state, float(v))


def mobility_indices(model, state, names) -> list[int]:
    """Index in the state's U (and in the mass matrix, in inverse dynamics' generalised forces)
    of each named coordinate's speed."""
    import opensim as osim

    probe = osim.State(state)
    out = []
    for n in names:
        c = model.getCoordinateSet().get(n)
        saved = c.getSpeedValue(probe)
        before = probe.getU().to_numpy().copy()
        c.setSpeedValue(probe, saved + 1.0)
        out.append(int(np.argmax(np.abs(probe.getU().to_numpy() - before))))
        c.setSpeedValue(probe, saved)
    return out


def segment_spatial_velocities(model, state, side: str) -> np.ndarray:
    """[angular velocity, origin velocity] of hindfoot then toes (ground axes), 12 values."""
    out = []
    for seg in SEGMENT_BODIES:
        b = model.getBodySet().get(body_name(seg, side))
        out += [b.getAngularVelocityInGround(state).to_numpy(), b.getLinearVelocityInGround(state).to_numpy()]
    return np.concatenate(out)


def segment_mobility(model, state, sides=SIDES) -> np.ndarray:
    """J M^-1 J^T of the feet's segments (24x24 for both feet, the order of
    `segment_spatial_velocities` side after side): the change of their spatial velocities per
    unit spatial impulse applied at their origins (constraints ignored)."""
    import opensim as osim

    matter = model.getMatterSubsystem()
    minv = osim.Matrix()
    matter.calcMInv(state, minv)
    rows = []
    for side in sides:
        for seg in SEGMENT_BODIES:
            j = osim.Matrix()
            b = model.getBodySet().get(body_name(seg, side))
            matter.calcFrameJacobian(state, b.getMobilizedBodyIndex(), osim.Vec3(0, 0, 0), j)
            rows.append(j.to_numpy())
    jac = np.vstack(rows)
    return jac @ minv.to_numpy() @ jac.T


def total_wrench(outputs: np.ndarray, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The FMU's two segment wrenches (about each segment origin) summed: total force and moment
    about the ground origin, for one output row and its input row (the segment origins)."""
    origins = {seg: inputs[INPUT_NAMES.index(f"{seg}.position.x"):][:3] for seg in SEGMENT_BODIES}
    force, moment = np.zeros(3), np.zeros(3)
    for seg in SEGMENT_BODIES:
        f, m = outputs_block(outputs, f"{seg}.force"), outputs_block(outputs, f"{seg}.moment")
        force += f
        moment += m + np.cross(origins[seg], f)
    return force, moment


def centre_of_pressure(force: np.ndarray, moment: np.ndarray, floor_height: float = 0.0) -> np.ndarray:
    """COP on the floor plane y = floor_height (Y up) of a force with a moment about the ground
    origin: the point where the moment's horizontal part vanishes."""
    fy = force[1]
    # Moment about the floor point P = (x, h, z): M_P = M - P x F; solve M_P.x = M_P.z = 0.
    x = (moment[2] + floor_height * force[0]) / fy
    z = (floor_height * force[2] - moment[0]) / fy
    return np.array([x, floor_height, z])
