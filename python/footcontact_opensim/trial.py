"""A user's trial read and checked: OpenSim model, IK motion, measured ExternalLoads (optional).

Every check raises `InputError` with a message that names the file and what is wrong, before
anything is computed or written (the prediction tool turns it into one line and exit status 2).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


class InputError(Exception):
    """Bad input: the message names the file and what is wrong."""


def load_model(path: Path):
    """The OpenSim model of `path`, with its system initialised (muscles kept, see `Kinematics`)."""
    import opensim as osim

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: model file not found")
    try:
        model = osim.Model(str(path))
        model.initSystem()
    except Exception as e:  # OpenSim raises RuntimeError with its own text
        raise InputError(f"{path}: OpenSim cannot load this model: {first_line(e)}") from None
    return model


def first_line(e: Exception) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def check_bodies(model, model_file: Path, feet: dict[str, tuple[str, str]]):
    """Each foot's (hindfoot, toes) bodies exist in the model."""
    bodies = model.getBodySet()
    names = [bodies.get(i).getName() for i in range(bodies.getSize())]
    for side, pair in feet.items():
        for b in pair:
            if b not in names:
                raise InputError(f"{model_file}: no body {b!r} (foot {side}); the model's bodies: {', '.join(names)}")


@dataclass
class Motion:
    """The coordinates of an IK motion (.mot/.sto): time, {coordinate: values in rad or m}."""

    path: Path
    time: np.ndarray
    values: dict[str, np.ndarray]


def read_motion(path: Path, model) -> Motion:
    """Coordinates of `path` that the model has (labels as coordinate names or state paths
    `/jointset/<joint>/<coordinate>/value`), converted to rad where `inDegrees=yes`."""
    import opensim as osim

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: motion file not found")
    try:
        table = osim.TimeSeriesTable(str(path))
    except Exception as e:
        raise InputError(f"{path}: not a readable OpenSim motion (.mot/.sto): {first_line(e)}") from None
    time = np.array(table.getIndependentColumn())
    if len(time) < 8:
        raise InputError(f"{path}: {len(time)} rows; at least 8 are needed")
    if np.any(np.diff(time) <= 0):
        k = int(np.flatnonzero(np.diff(time) <= 0)[0])
        raise InputError(f"{path}: time does not increase at row {k + 2} (t = {time[k + 1]})")
    labels = list(table.getColumnLabels())
    data = table.getMatrix().to_numpy()
    coords = model.getCoordinateSet()
    in_degrees = table.hasTableMetaDataKey("inDegrees") and table.getTableMetaDataAsString("inDegrees").strip().lower() == "yes"
    values = {}
    for j, label in enumerate(labels):
        name = label
        if label.startswith("/"):
            parts = label.strip("/").split("/")
            if parts[-1] != "value":
                continue  # speeds and other state variables
            name = parts[-2]
        if not coords.contains(name):
            continue
        column = data[:, j]
        bad = ~np.isfinite(column)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise InputError(f"{path}: column {label!r} is {column[k]} at t = {time[k]} (row {k + 1}); {int(bad.sum())} such rows")
        if in_degrees and coords.get(name).getMotionType() != 2:  # 2: translational
            column = np.deg2rad(column)
        values[name] = column
    if not values:
        raise InputError(f"{path}: none of its columns is a coordinate of the model")
    return Motion(path, time, values)


def chain_coordinates(model, body: str) -> list[str]:
    """Coordinates of the joints between ground and `body`."""
    joints = model.getJointSet()
    child_of = {}
    for i in range(joints.getSize()):
        j = joints.get(i)
        child_of[j.getChildFrame().findBaseFrame().getName()] = j
    out, name = [], body
    while name in child_of:
        j = child_of[name]
        out += [j.get_coordinates(k).getName() for k in range(j.numCoordinates())]
        name = j.getParentFrame().findBaseFrame().getName()
    return out


def check_motion_covers(motion: Motion, model, feet: dict[str, tuple[str, str]], window: tuple[float, float]):
    """The motion has every coordinate that moves the feet, and the window lies inside it."""
    for side, pair in feet.items():
        for body in pair:
            missing = [c for c in chain_coordinates(model, body) if c not in motion.values]
            if missing:
                raise InputError(f"{motion.path}: no column for {', '.join(missing)}, which move(s) {body} (foot {side})")
    t0, t1 = window
    a, b = float(motion.time[0]), float(motion.time[-1])
    if not (t0 < t1):
        raise InputError(f"time window {t0}..{t1} s is empty")
    if t0 < a - 1e-9 or t1 > b + 1e-9:
        raise InputError(f"{motion.path}: time window {t0}..{t1} s is outside the motion ({a}..{b} s)")


@dataclass
class MeasuredLoads:
    """Measured ground reactions per foot, resampled later: time, {side: (N, 9)} in the columns
    force (3), point (3), torque (3), ground frame."""

    xml: Path
    data: Path
    time: np.ndarray
    feet: dict[str, np.ndarray] = field(default_factory=dict)


def read_external_loads(xml: Path, data: Path | None, feet: dict[str, tuple[str, str]]) -> MeasuredLoads:
    """An ExternalLoads pair: each ExternalForce applied to a foot's body, force and point in
    ground; its identifiers must be columns of the data file."""
    import opensim as osim

    xml = Path(xml)
    if not xml.is_file():
        raise InputError(f"{xml}: ExternalLoads file not found")
    try:
        loads = osim.ExternalLoads(str(xml), True)
    except Exception as e:
        raise InputError(f"{xml}: not a readable ExternalLoads file: {first_line(e)}") from None
    if data is None:
        name = loads.getDataFileName()
        if not name:
            raise InputError(f"{xml}: names no data file; give it with --loads-data")
        data = Path(name) if Path(name).is_absolute() else xml.parent / name
    data = Path(data)
    if not data.is_file():
        raise InputError(f"{data}: ExternalLoads data file not found (named by {xml})")
    try:
        table = osim.TimeSeriesTable(str(data))
    except Exception as e:
        raise InputError(f"{data}: not a readable OpenSim data file: {first_line(e)}") from None
    labels = list(table.getColumnLabels())
    m = table.getMatrix().to_numpy()
    time = np.array(table.getIndependentColumn())
    body_side = {b: side for side, pair in feet.items() for b in pair}
    out = MeasuredLoads(xml, data, time)
    for i in range(loads.getSize()):
        f = loads.get(i)
        body = f.getAppliedToBodyName()
        if body not in body_side:
            raise InputError(f"{xml}: ExternalForce {f.getName()!r} is applied to {body!r}, not to a foot body ({', '.join(body_side)})")
        for what, frame in (("force", f.getForceExpressedInBodyName()), ("point", f.getPointExpressedInBodyName())):
            if frame != "ground":
                raise InputError(f"{xml}: ExternalForce {f.getName()!r} has its {what} expressed in {frame!r}; only 'ground' is supported")
        cols = []
        for prefix in (f.getForceIdentifier(), f.getPointIdentifier(), f.getTorqueIdentifier()):
            for a in "xyz":
                label = prefix + a
                if label not in labels:
                    raise InputError(f"{data}: no column {label!r} (ExternalForce {f.getName()!r} of {xml}); columns: {', '.join(labels)}")
                cols.append(m[:, labels.index(label)])
        block = np.stack(cols, axis=1)
        block[~np.isfinite(block)] = 0.0  # plates write NaN points where there is no load
        side = body_side[body]
        if side in out.feet:
            raise InputError(f"{xml}: more than one ExternalForce on foot {side}; one per foot is supported")
        out.feet[side] = block
    missing = [s for s in feet if s not in out.feet]
    if missing:
        raise InputError(f"{xml}: no ExternalForce on foot {', '.join(missing)}")
    return out

