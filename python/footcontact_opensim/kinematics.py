"""The motion through the model in one pass: the feet's segment kinematics (the FMU's inputs),
the total external wrench the motion needs and the centre of mass, at every sample.

Coordinates are low-passed (4th-order Butterworth, zero lag) and fitted with an interpolating
quintic spline whose derivatives give speeds and accelerations. Each sample is set into one
state by `setQ`/`setU` (each coordinate is one of Simbody's q and one u, checked; a ball joint's u
is its angular velocity: `StateMap`),
realised to Velocity, and read in bulk: the Frame API for the feet, `InverseDynamicsSolver` for
the generalised forces, the root body's frame Jacobian for the wrench. No `assemble` and no
per-coordinate `setValue` (which invalidate the state each call): IK motions satisfy the model's
constraints already. About 0.5 ms per sample with the bundled model (initSystem included).

Total external wrench: inverse dynamics with no external load gives the generalised forces τ
the motion needs; those of the root joint (the 6-dof joint of the root body to ground) are what
an external load would have to supply, τ_root = J_rootᵀ W, with J_root the root body's frame
Jacobian over its own six mobilities (a base body's velocity depends on no other mobility). W =
(moment about the root origin, force), ground axes, is moved to the ground origin. Internal
forces (muscles, joints, constraints) cancel, so W is the sum of all the ground reactions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import INPUT_NAMES
from .trial import InputError, Motion


@dataclass
class TrialKinematics:
    time: np.ndarray  # (N,)
    q: np.ndarray  # (N, ncoord) filtered coordinates, model's CoordinateSet order
    coordinate_names: list
    feet: dict  # {side: (N, 26)} FMU inputs
    total_force: np.ndarray  # (N, 3)
    total_moment: np.ndarray  # (N, 3) about the ground origin
    com: np.ndarray  # (N, 3)
    foot_points: dict  # {side: (N, 3)} hindfoot origin (for fallbacks)


class CoordinateSplines:
    """Filtered, splined coordinates of a motion, for every coordinate of the model (those the
    motion lacks stay at their default values)."""

    def __init__(self, model, motion: Motion, cutoff_hz: float):
        from scipy.interpolate import make_interp_spline
        from scipy.signal import butter, filtfilt

        coords = model.getCoordinateSet()
        self.names = [coords.get(i).getName() for i in range(coords.getSize())]
        self.missing = [n for n in self.names if n not in motion.values]
        state = model.getWorkingState()
        values = np.stack([motion.values[n] if n in motion.values else np.full(len(motion.time), coords.get(n).getValue(state)) for n in self.names], axis=1)
        rate = 1.0 / float(np.mean(np.diff(motion.time)))
        if cutoff_hz > 0:
            if cutoff_hz >= rate / 2:
                raise InputError(f"{motion.path}: filter cut-off {cutoff_hz} Hz is not below the motion's Nyquist frequency {rate / 2:.1f} Hz")
            b, a = butter(4, cutoff_hz / (rate / 2))
            if len(motion.time) <= 3 * max(len(a), len(b)):
                raise InputError(f"{motion.path}: {len(motion.time)} rows are too few to filter")
            values = filtfilt(b, a, values, axis=0)
        self.spline = make_interp_spline(motion.time, values, k=5)
        self.speed = self.spline.derivative()
        self.acceleration = self.speed.derivative()


@dataclass
class StateMap:
    """Where the coordinates' values and speeds go in Simbody's q and u. Every coordinate has
    its own q and u entry (`qi`, `ui`; OpenSim runs Simbody's ball and free mobilizers on Euler
    angles, with a quaternion's fourth q slot allocated and unused). The u of a ball joint's
    three rotations (OpenSim's body-fixed X-Y-Z angles of the child frame in the parent frame) is
    not the angles' rates but the child's angular velocity in the parent (`balls`: those
    coordinates' indices, in X-Y-Z order; a free joint's three rotations the same, its
    translations are plain), expressed in the parent frame (checked against the same
    rotations as a CustomJoint: tests/python/test_predict.py)."""

    qi: np.ndarray  # (n,) q index of each coordinate
    ui: np.ndarray  # (n,) u index of each coordinate
    balls: list  # [coordinate indices (3)]


def xyz_angular_velocity(angles, rates, accelerations) -> tuple[np.ndarray, np.ndarray]:
    """Angular velocity and acceleration, in the parent frame, of body-fixed X-Y-Z angles with
    their first and second time derivatives (each (..., 3)): w = J(a, b) θ', w' = J θ'' + J' θ'."""
    a, b = angles[..., 0], angles[..., 1]
    da, db = rates[..., 0], rates[..., 1]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    zero, one = np.zeros_like(a), np.ones_like(a)
    cols = [np.stack([one, zero, zero], -1), np.stack([zero, ca, sa], -1), np.stack([sb, -sa * cb, ca * cb], -1)]
    dcols = [np.stack([zero, zero, zero], -1), np.stack([zero, -sa * da, ca * da], -1),
             np.stack([cb * db, -ca * cb * da + sa * sb * db, -sa * cb * da - ca * sb * db], -1)]
    w = sum(cols[k] * rates[..., k:k + 1] for k in range(3))
    dw = sum(cols[k] * accelerations[..., k:k + 1] + dcols[k] * rates[..., k:k + 1] for k in range(3))
    return w, dw


def state_indices(model, state) -> StateMap:
    """For each coordinate (CoordinateSet order) its q and u entry, found by setting each
    coordinate on a copy of the state and seeing what changes."""
    import opensim as osim

    name = model.getDocumentFileName()
    coords = model.getCoordinateSet()
    n = coords.getSize()
    if state.getNU() != n:
        raise InputError(f"{name}: {state.getNU()} u for {n} coordinates: not supported")
    probe = osim.State(state)
    qi, ui = np.empty(n, dtype=int), np.empty(n, dtype=int)
    balls = {}
    for i in range(n):
        c = coords.get(i)
        q0, u0 = probe.getQ().to_numpy().copy(), probe.getU().to_numpy().copy()
        c.setValue(probe, c.getValue(probe) + 0.1, False)
        c.setSpeedValue(probe, c.getSpeedValue(probe) + 1.0)
        dq, du = np.abs(probe.getQ().to_numpy() - q0), np.abs(probe.getU().to_numpy() - u0)
        if np.count_nonzero(dq > 1e-12) != 1 or np.count_nonzero(du > 1e-12) != 1:
            raise InputError(f"{name}: coordinate '{c.getName()}' is not one q and one u (quaternion joint): not supported")
        qi[i], ui[i] = int(np.argmax(dq)), int(np.argmax(du))
        probe.setQ(osim.Vector(q0.tolist()))
        probe.setU(osim.Vector(u0.tolist()))
        joint = c.getJoint()
        if joint.getConcreteClassName() in ("BallJoint", "FreeJoint") and c.getMotionType() == 1:  # rotational
            balls.setdefault(joint.getName(), []).append(i)
    if len(set(qi)) != n or len(set(ui)) != n:
        raise InputError(f"{name}: coordinates do not map one-to-one onto q and u: not supported")
    if any(len(idx) != 3 for idx in balls.values()):
        raise InputError(f"{name}: a ball or free joint without its three rotations: not supported")
    return StateMap(qi, ui, [np.array(sorted(idx, key=lambda i: ui[i])) for idx in balls.values()])


def root_joint(model):
    """The joint of the root body to ground with 6 coordinates, and the root body."""
    joints = model.getJointSet()
    for i in range(joints.getSize()):
        j = joints.get(i)
        if j.getParentFrame().findBaseFrame().getName() == "ground" and j.numCoordinates() == 6:
            return j, model.getBodySet().get(j.getChildFrame().findBaseFrame().getName())
    raise InputError(f"{model.getDocumentFileName()}: no 6-dof joint between ground and a body; the total external load needs one")


def disable_muscles(model):
    """Muscles out, as the InverseDynamicsTool's excluded 'Muscles' group: their forces are
    internal to the body. They are removed from the force set (their paths would be computed
    at every realisation: 2x the cost of a sample with the bundled model's 80); where the model
    does not initialise without them (a component refers to one), they stay, not applying
    force."""
    import opensim as osim

    forces = model.getForceSet()
    muscles = [i for i in range(forces.getSize()) if osim.Muscle.safeDownCast(forces.get(i)) is not None]
    kept = osim.Model(model)
    for i in reversed(muscles):
        forces.remove(i)
    try:
        model.initSystem()
        return model
    except Exception:
        forces = kept.getForceSet()
        for i in muscles:
            forces.get(i).set_appliesForce(False)
        kept.initSystem()
        return kept


def sampled_states(model, splines: CoordinateSplines, times: np.ndarray):
    """The model's working state and, per sample, its q, u and u' (rows), from the splines."""
    state = model.initSystem()
    smap = state_indices(model, state)
    q, u, udot = splines.spline(times), splines.speed(times), splines.acceleration(times)
    n, nq, nu = len(times), state.getNQ(), state.getNU()
    qs, us, udots = np.zeros((n, nq)), np.zeros((n, nu)), np.zeros((n, nu))
    qs[:, smap.qi], us[:, smap.ui], udots[:, smap.ui] = q, u, udot
    for idx in smap.balls:
        us[:, smap.ui[idx]], udots[:, smap.ui[idx]] = xyz_angular_velocity(q[:, idx], u[:, idx], udot[:, idx])
    return state, smap, qs, us, udots


def inverse_dynamics(model, splines: CoordinateSplines, times: np.ndarray, loads: dict, bodies: dict) -> dict:
    """Inverse dynamics with external loads, for models with ball joints, whose speeds OpenSim's
    InverseDynamicsTool takes as the rates of their coordinates (they are the angular velocity):
    the generalised forces of `InverseDynamicsSolver` on the states of `sampled_states`, with each
    foot's load (`loads`: {side: (N, 9) force, point, torque; ground}) applied to its body
    (`bodies`: {side: name}). Columns named as the tool's (`<coordinate>_moment` for rotations,
    `_force` for translations), and "time"."""
    import opensim as osim

    state, smap, qs, us, udots = sampled_states(model, splines, times)
    coords = model.getCoordinateSet()
    solver = osim.InverseDynamicsSolver(model)
    body = {s: model.getBodySet().get(bodies[s]) for s in loads}
    nb = model.getBodySet().getSize() + 1  # the mobilised bodies, ground included
    zero = osim.Vector(state.getNU(), 0.0)
    none = osim.VectorOfSpatialVec(nb, osim.SpatialVec(osim.Vec3(0), osim.Vec3(0)))
    out = np.empty((len(times), coords.getSize()))
    for k in range(len(times)):
        state.setTime(float(times[k]))
        state.setQ(osim.Vector(qs[k].tolist()))
        state.setU(osim.Vector(us[k].tolist()))
        model.realizeVelocity(state)
        applied = osim.VectorOfSpatialVec(nb, osim.SpatialVec(osim.Vec3(0), osim.Vec3(0)))
        for s, b in body.items():
            f, p, tq = loads[s][k, 0:3], loads[s][k, 3:6], loads[s][k, 6:9]
            m = np.cross(p - b.getPositionInGround(state).to_numpy(), f) + tq
            i = int(b.getMobilizedBodyIndex())
            old = applied.get(i)
            applied.set(i, osim.SpatialVec(osim.Vec3(*(old.get(0).to_numpy() + m)), osim.Vec3(*(old.get(1).to_numpy() + f))))
        # The two-argument solve includes the model's own forces (gravity, ...); the four-argument
        # one only the forces given, so the loads' share is its difference with none given.
        loaded = solver.solve(state, zero, zero, applied).to_numpy() - solver.solve(state, zero, zero, none).to_numpy()
        out[k] = (solver.solve(state, osim.Vector(udots[k].tolist())).to_numpy() + loaded)[smap.ui]
    cols = {"time": np.asarray(times)}
    for i in range(coords.getSize()):
        c = coords.get(i)
        cols[f"{c.getName()}_{'force' if c.getMotionType() == 2 else 'moment'}"] = out[:, i]
    return cols


def evaluate(model, splines: CoordinateSplines, times: np.ndarray, feet: dict[str, tuple[str, str]]) -> TrialKinematics:
    """One pass over the samples (module docstring). `model`: as `disable_muscles` returns it."""
    import opensim as osim

    state, smap, qs, us, udots = sampled_states(model, splines, times)
    ui = smap.ui
    q = splines.spline(times)
    joint, root = root_joint(model)
    root_u = []
    for k in range(6):
        c = joint.get_coordinates(k)
        root_u.append(int(ui[splines.names.index(c.getName())]))
    bodies = model.getBodySet()
    foot_bodies = {side: [bodies.get(b) for b in pair] for side, pair in feet.items()}
    matter = model.getMatterSubsystem()
    solver = osim.InverseDynamicsSolver(model)
    n = len(times)
    out_feet = {side: np.empty((n, len(INPUT_NAMES))) for side in feet}
    force, moment, com = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    jac = osim.Matrix()
    origin = osim.Vec3(0, 0, 0)
    mbi = root.getMobilizedBodyIndex()
    for k in range(n):
        state.setTime(float(times[k]))
        state.setQ(osim.Vector(qs[k].tolist()))
        state.setU(osim.Vector(us[k].tolist()))
        model.realizeVelocity(state)
        for side, pair in foot_bodies.items():
            row = out_feet[side][k]
            for j, b in enumerate(pair):
                o = 13 * j
                row[o:o + 3] = b.getPositionInGround(state).to_numpy()
                quat = b.getRotationInGround(state).convertRotationToQuaternion()
                row[o + 3:o + 7] = [quat.get(i) for i in range(4)]
                row[o + 7:o + 10] = b.getLinearVelocityInGround(state).to_numpy()
                row[o + 10:o + 13] = b.getAngularVelocityInGround(state).to_numpy()
        tau = solver.solve(state, osim.Vector(udots[k].tolist())).to_numpy()
        matter.calcFrameJacobian(state, mbi, origin, jac)
        j_root = jac.to_numpy()[:, root_u]  # 6 x 6: [angular; linear] of the root by its mobilities
        w = np.linalg.solve(j_root.T, tau[root_u])  # (moment about the root origin, force)
        r = root.getPositionInGround(state).to_numpy()
        force[k] = w[3:]
        moment[k] = w[:3] + np.cross(r, w[3:])
        com[k] = model.calcMassCenterPosition(state).to_numpy()
    points = {side: out_feet[side][:, 0:3] for side in feet}
    return TrialKinematics(times, q, splines.names, out_feet, force, moment, com, points)
