"""The motion through the model in one pass: the feet's segment kinematics (the FMU's inputs),
the total external wrench the motion needs and the centre of mass, at every sample.

Coordinates are low-passed (4th-order Butterworth, zero lag) and fitted with an interpolating
quintic spline whose derivatives give speeds and accelerations. Each sample is set into one
state by `setQ`/`setU` (the model's coordinates map one-to-one onto Simbody's q and u, checked),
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


def state_indices(model, state) -> tuple[np.ndarray, np.ndarray]:
    """For each coordinate (CoordinateSet order) its index in the state's Q and in its U."""
    import opensim as osim

    coords = model.getCoordinateSet()
    n = coords.getSize()
    if state.getNQ() != n or state.getNU() != n:
        raise InputError(
            f"{model.getDocumentFileName()}: {state.getNQ()} q, {state.getNU()} u for {n} coordinates "
            "(quaternion joints): not supported")
    probe = osim.State(state)
    qi, ui = np.empty(n, dtype=int), np.empty(n, dtype=int)
    for i in range(n):
        c = coords.get(i)
        q0, u0 = probe.getQ().to_numpy().copy(), probe.getU().to_numpy().copy()
        c.setValue(probe, c.getValue(probe) + 0.1, False)
        c.setSpeedValue(probe, c.getSpeedValue(probe) + 1.0)
        qi[i] = int(np.argmax(np.abs(probe.getQ().to_numpy() - q0)))
        ui[i] = int(np.argmax(np.abs(probe.getU().to_numpy() - u0)))
        probe.setQ(osim.Vector(q0.tolist()))
        probe.setU(osim.Vector(u0.tolist()))
    if len(set(qi)) != n or len(set(ui)) != n:
        raise InputError(f"{model.getDocumentFileName()}: coordinates do not map one-to-one onto q and u: not supported")
    return qi, ui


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


def evaluate(model, splines: CoordinateSplines, times: np.ndarray, feet: dict[str, tuple[str, str]]) -> TrialKinematics:
    """One pass over the samples (module docstring). `model`: as `disable_muscles` returns it."""
    import opensim as osim

    state = model.initSystem()
    qi, ui = state_indices(model, state)
    q = splines.spline(times)
    u = splines.speed(times)
    udot = splines.acceleration(times)
    joint, root = root_joint(model)
    root_u = []
    for k in range(6):
        c = joint.get_coordinates(k)
        root_u.append(int(ui[splines.names.index(c.getName())]))
    bodies = model.getBodySet()
    foot_bodies = {side: [bodies.get(b) for b in pair] for side, pair in feet.items()}
    matter = model.getMatterSubsystem()
    solver = osim.InverseDynamicsSolver(model)
    n, nq = len(times), state.getNQ()
    out_feet = {side: np.empty((n, len(INPUT_NAMES))) for side in feet}
    force, moment, com = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    qs, us, udots = np.zeros((n, nq)), np.zeros((n, nq)), np.zeros((n, nq))
    qs[:, qi], us[:, ui], udots[:, ui] = q, u, udot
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
