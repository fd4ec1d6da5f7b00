"""footcontact-closed-loop: workflow 2, closed-loop forward co-simulation of the full-body OpenSim
model with two FootContact FMU instances.

OpenSim integrates the subject's model with the muscles replaced by one CoordinateActuator
per independent coordinate (the pelvis's six included, i.e. residual actuators). Controller
(computed-torque tracking of the IK motion, 1 kHz, zero-order hold): tau = tau_ID(t) +
M(q) [w^2 (q_IK - q) + 2 w (u_IK - u)], where tau_ID is OpenSim's inverse dynamics of the IK
motion with the measured force-plate loads (the feedforward that would make the model walk if
the contact reproduced the plates), M(q) the model's mass matrix over the actuated coordinates
and w = 2 pi f (critically damped tracking error, f = 8 Hz by default; mass-scaled so that
light segments such as the toes do not get gains that a 1 ms zero-order hold cannot carry).

At every communication step H (a multiple of 1 ms) the master reads calcn/toes kinematics of
both feet, steps the FMU instances and applies their segment wrenches (hindfoot.force/moment,
toes.force/moment about each segment origin, ground axes) to calcn and toes, held over the step,
with one of four couplings (`--coupling`):
  mobility: the plain master (set, doStep, get; one OpenSim integration per step) with the FMU's
    mobility coupling: it also sets each foot's interface mobility J M^-1 J^T from OpenSim and
    holds the FMU's step-mean wrenches;
  linear: linearly implicit: the mobility master's step, then one 24 x 24 linear solve with the
    FMU's directional derivatives (fmi2GetDirectionalDerivative) and both feet's mobility for
    what each foot's instance cannot know (the other foot's wrench within the step, the master's
    own last correction); one integration per step, no iteration;
  implicit: Newton iterations on the held wrench (2-4 integrations per step), the reference;
  explicit: the plain master without the mobility (zero-order hold of the wrench at t).
The same simulation with OpenSim's SmoothSphereHalfSpaceForce contacts (the same six spheres
per foot and parameters, integrated continuously) runs for comparison.

    footcontact-closed-loop [--out DIR] [--start T0 --stop T1]
        [--steps 1,2,5,10] [--coupling mobility,linear,implicit,explicit] [--iterations 8]
        [--gain-hz 8] [--mobility-period 5] [--repeat N] [--floor-height H]
        [--no-opensim-contact] [--no-plot] [--fmu FILE]

--mobility-period: ms between the master's computations of J M^-1 J^T (mobility coupling);
--repeat N: every configuration N times, round after round, the fastest reported (the results
are the same each time). summary.json gives per run the wall and this process's CPU time per
simulated second and their ratios to OpenSim's contact of the same run.

Writes DIR (default target/opensim/closed_loop/): closed_loop_<coupling>_<H>ms.csv and
opensim_contact.csv (time, GRF of both feet, pelvis residual actuation, pelvis tracking error),
summary.json, closed_loop.png (not with --no-plot).
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

import footcontact_opensim as fo
from .inverse_dynamics import save_figure, workflow_arguments, write_summary
from .predict import rms

PROG = "footcontact-closed-loop"
CONTROL_STEP = 0.001  # s
# A run counts as blown up when a state is not finite, the pelvis leaves the IK track by more
# than this, or a foot's vertical GRF exceeds this many body weights.
MAX_PELVIS_ERROR = 0.10  # m
MAX_GRF_BW = 6.0
# The runs start from the IK pose, not from a contact equilibrium: GRF statistics skip the
# first SETTLE seconds of the window (the start transient) when the window is long enough.
SETTLE = 0.05  # s
# Implicit coupling: Newton iterations stop when no component of W_FMU(end state) - W exceeds
# this (N, N.m), after at most `--iterations`.
NEWTON_TOLERANCE = 1.0
# Mobility coupling: how long the master keeps J M^-1 J^T before computing it anew (the FMU
# holds the last one set). It follows the posture, which changes little in a few ms; see
# docs/coupling.md for what longer periods do to the GRF.
MOBILITY_PERIOD = 0.005  # s


def settle(duration: float) -> float:
    return SETTLE if duration > 4 * SETTLE else 0.0
DEFAULT_FLOOR = -0.00757  # m: the main job's floor fitted on right stance 1 (`footcontact walk`)


def build_model(contact: str, floor_height: float):
    """The model for forward simulation: muscles and the model's own actuators removed, one
    CoordinateActuator per independent coordinate, and either the FMU's wrench actuators
    (`contact='fmu'`) or SmoothSphereHalfSpaceForce spheres (`contact='opensim'`)."""
    import opensim as osim

    model = osim.Model(str(fo.MODEL_FILE))
    forces = model.getForceSet()
    for i in reversed(range(forces.getSize())):
        forces.remove(i)
    constraints = model.getConstraintSet()
    dependent = {
        osim.CoordinateCouplerConstraint.safeDownCast(constraints.get(i)).getDependentCoordinateName()
        for i in range(constraints.getSize())
    }
    coords = model.getCoordinateSet()
    actuators = {}
    for i in range(coords.getSize()):
        c = coords.get(i)
        if c.getName() in dependent:  # the patella's knee_angle_*_beta follow the knee
            continue
        a = osim.CoordinateActuator(c.getName())
        a.setName(f"tau_{c.getName()}")
        a.setOptimalForce(1.0)
        model.addForce(a)
        actuators[c.getName()] = a
    wrenches = None
    if contact == "fmu":
        wrenches = fo.SegmentWrenchActuators(model)
    else:
        add_opensim_contact(model, floor_height)
    return model, actuators, wrenches


def add_opensim_contact(model, floor_height: float):
    """OpenSim's own contact: the opensim-moco-6 spheres on each foot (left: z mirrored) against
    a half-space at the floor height, with the parameters of contact_spheres_opensim_moco.json."""
    import opensim as osim

    p = json.loads(fo.SPHERES_FILE.read_text())["opensim_parameters"]
    floor = osim.ContactHalfSpace(osim.Vec3(0, floor_height, 0), osim.Vec3(0, 0, -np.pi / 2), model.getGround(), "floor")
    model.addContactGeometry(floor)
    for side in fo.SIDES:
        for s in fo.moco_spheres_right():
            x, y, z = s["location"]
            body = model.getBodySet().get(s["body"].replace("_r", f"_{side}"))
            name = s["name"].replace("_r", f"_{side}")
            sphere = osim.ContactSphere(s["radius"], osim.Vec3(x, y, z if side == "r" else -z), body, name)
            model.addContactGeometry(sphere)
            f = osim.SmoothSphereHalfSpaceForce(f"contact_{name}", sphere, floor)
            f.set_stiffness(p["stiffness_E_N_per_m2"])
            f.set_dissipation(p["dissipation_s_per_m"])
            f.set_static_friction(p["static_friction"])
            f.set_dynamic_friction(p["dynamic_friction"])
            f.set_viscous_friction(p["viscous_friction"])
            f.set_transition_velocity(p["transition_velocity_m_per_s"])
            model.addForce(f)


def opensim_contact_forces(model) -> list:
    """(side, force) of every SmoothSphereHalfSpaceForce, looked up once: the loop reads them
    at every control step, and searching the model's 90-odd forces each time costs as much as
    the reading."""
    forces = model.getForceSet()
    found = [forces.get(i) for i in range(forces.getSize())]
    return [(f.getName()[-1], f) for f in found if f.getConcreteClassName() == "SmoothSphereHalfSpaceForce"]


def opensim_contact_grf(contacts: list, state) -> dict[str, np.ndarray]:
    """Total force of the floor on each foot from the SmoothSphereHalfSpaceForces (Dynamics)."""
    out = {side: np.zeros(3) for side in fo.SIDES}
    for side, f in contacts:
        v = f.getRecordValues(state)
        out[side] += np.array([v.get(j) for j in range(3)])  # force on the sphere
    return out


def feedforward(trajectory, t0, t1, tmp: Path) -> dict:
    """tau_ID(t): inverse dynamics of the filtered IK motion with the measured loads."""
    import opensim as osim

    coords = tmp / "coordinates_filtered.sto"
    trajectory.write_coordinates(coords, t0, t1)
    xml = tmp / "grf_measured.xml"
    ext = osim.ExternalLoads(str(fo.OPENSIM_DIR / "grf_walk.xml"), True)
    ext.setDataFileName(str(fo.GRF_FILE))
    ext.printToXML(str(xml))
    return fo.run_inverse_dynamics(fo.MODEL_FILE, coords, xml, t0, t1, tmp / "id_measured.sto")


def mass_matrix(model, state, index) -> np.ndarray:
    """The mass matrix restricted to the coordinates at `index` (mobility order)."""
    import opensim as osim

    m = osim.Matrix()
    model.getMatterSubsystem().calcM(state, m)
    return m.to_numpy()[np.ix_(index, index)]


def contact_rates(slaves, inputs, outputs, h) -> np.ndarray:
    """S = (h/2) D + (h^2/6) K for both feet (24 x 24 block diagonal, spatial order): the change
    of a foot's step-mean wrench per unit change of the host acceleration held over the step (it
    changes the velocity by tau da and the pose by tau^2/2 da, whose means over the step are h/2
    and h^2/6), from the FMU's wrench derivatives at t; zero for a foot without contact."""
    damping, g = contact_jacobians(slaves, inputs, outputs, h)
    return 0.5 * h * damping + h / 6 * (g - damping)


def cross_corrected_wrench(means, rates, mobility, previous) -> np.ndarray:
    """The linear master's wrench to hold over [t, t + h] (spatial order, both feet): the FMU's
    step means M corrected, by one 24 x 24 solve, for the host acceleration that each foot's
    instance could not know at t.

    Each instance predicts its segments' motion from its own 12 x 12 block B of the mobility and
    from the acceleration it observed over the last step, taking the host to have held its own
    step means. It misses the other foot's change of wrench within the step (through the
    off-diagonal blocks C of the mobility) and the master's own correction of the last step (the
    host held F_prev, not M_prev): its host acceleration is off by
    da = C (F - F_prev) - B (F_prev - M_prev). A foot's step mean answers da through its own
    mobility with R = (I - S B)^-1 S (S from `contact_rates`), so F = M + R da is linear in F:
    (I - R C) F = M - R (C F_prev + B (F_prev - M_prev)), one solve and no iteration (nothing in
    it is nonlinear: the contact's nonlinearity within the step is the FMU's, solved in its step).
    `previous` = (F_prev, M_prev), or None at the first step (then F = M)."""
    if previous is None:
        return means
    from scipy.linalg import block_diag

    own = block_diag(*(mobility[12 * i:12 * i + 12, 12 * i:12 * i + 12] for i in range(len(fo.SIDES))))
    cross = mobility - own
    response = np.linalg.solve(np.eye(24) - rates @ own, rates)
    held_prev, means_prev = previous
    rhs = means - response @ (cross @ held_prev + own @ (held_prev - means_prev))
    return np.linalg.solve(np.eye(24) - response @ cross, rhs)


def foot_mobility(mobility: np.ndarray, i: int) -> np.ndarray:
    """Foot i's own 12 x 12 block of the two feet's 24 x 24 mobility (the FMU instance of a foot
    predicts the motion its own wrench causes)."""
    return mobility[12 * i:12 * i + 12, 12 * i:12 * i + 12]


def contact_jacobians(slaves, inputs, outputs, h) -> tuple[np.ndarray, np.ndarray]:
    """D and D + h K for both feet (24x24 block diagonals, spatial order): the FMU's wrench
    derivatives by velocity and by pose at the step's start, zero for a foot without contact.
    From fmi2GetDirectionalDerivative (`FootContactFMU.wrench_jacobian`): the exact partials of
    the branch the contact is on, one call per column, where differences through the inputs
    cost an evaluation per column and straddle the kinks (contact onset, friction transition)."""
    from scipy.linalg import block_diag

    d, g = [], []
    for side in fo.SIDES:
        if fo.output(outputs[side], "grf.force.y") > 0:
            damping, stiffness = slaves[side].wrench_jacobian(inputs[side])
        else:
            damping = stiffness = np.zeros((12, 12))
        d.append(damping)
        g.append(damping + h * stiffness)
    return block_diag(*d), block_diag(*g)


class Tracker:
    """The 1 kHz computed-torque tracking controller and the integration of one control step."""

    def __init__(self, model, actuators, trajectory, feedforward_table, gain_hz, state, probe):
        import opensim as osim

        self.model, self.trajectory, self.probe = model, trajectory, probe
        self.names = list(actuators)
        self.actuators = list(actuators.values())
        self.coords = [model.getCoordinateSet().get(n) for n in self.names]
        self.columns = [trajectory.labels.index(n) for n in self.names]
        self.index = fo.mobility_indices(model, state, self.names)
        self.pelvis = [self.names.index(f"pelvis_t{a}") for a in "xyz"]
        self.w = 2 * np.pi * gain_hz
        kinds = ["force" if c.getMotionType() == 2 else "moment" for c in self.coords]
        self.ff_time = feedforward_table["time"]
        self.ff = np.stack([feedforward_table[f"{n}_{k}"] for n, k in zip(self.names, kinds)], axis=1)
        self.manager = osim.Manager(model)
        self.manager.setIntegratorMethod(osim.Manager.IntegratorMethod_RungeKuttaMerson)
        self.manager.setIntegratorAccuracy(1e-5)
        # The loop records its own rows: the Manager's storage of every state (and analyses)
        # would only cost time at each of the 1 kHz re-initialisations.
        self.manager.setWriteToStorage(False)
        self.manager.setPerformAnalyses(False)

    def step(self, state, t, seen=None):
        """Set the controls of time t in `state` and integrate to t + CONTROL_STEP. Returns
        (new state, pelvis actuation, pelvis tracking error) or raises FloatingPointError.
        `seen`: `state` as the probe already observed it at t (saves a second realisation)."""
        import opensim as osim

        q = np.array([c.getValue(state) for c in self.coords])
        u = np.array([c.getSpeedValue(state) for c in self.coords])
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(u))):
            raise FloatingPointError(f"non-finite state at t = {t:.4f} s")
        error = self.trajectory.values(t)[self.columns] - q
        pelvis_error = error[self.pelvis]
        if np.max(np.abs(pelvis_error)) > MAX_PELVIS_ERROR:
            raise FloatingPointError(f"pelvis {np.max(np.abs(pelvis_error)):.3f} m off the IK track at t = {t:.4f} s")
        k = int(np.clip(np.searchsorted(self.ff_time, t) - 1, 0, len(self.ff_time) - 2))
        a = (t - self.ff_time[k]) / (self.ff_time[k + 1] - self.ff_time[k])
        tau_ff = (1 - a) * self.ff[k] + a * self.ff[k + 1]  # linear between the ID samples
        speed_error = self.trajectory.speeds(t)[self.columns] - u
        inertia = mass_matrix(self.model, seen if seen is not None else self.probe.observe(state), self.index)
        tau = tau_ff + inertia @ (self.w ** 2 * error + 2 * self.w * speed_error)
        for a, v in zip(self.actuators, tau):
            a.setOverrideActuation(state, float(v))
        state.setTime(t)
        self.manager.initialize(state)
        end = osim.State(self.manager.integrate(t + CONTROL_STEP))
        if abs(end.getTime() - (t + CONTROL_STEP)) > 1e-9:  # the integrator gave up (it only logs)
            raise FloatingPointError(f"the integrator stopped at t = {end.getTime():.6f} s")
        return end, tau[:6], pelvis_error


def simulate(contact: str, fmu, t0: float, t1: float, comm_step: float, floor_height: float, ff: dict,
             gain_hz: float = 8.0, coupling: str = "implicit", iterations: int = 8, mobility_period: float = MOBILITY_PERIOD) -> dict:
    """One closed-loop run over [t0, t1].

    contact = 'fmu': at each communication point t the master reads both feet's kinematics,
    evaluates the FMU instances and holds their segment wrenches over [t, t + H]:
      coupling = 'mobility': the plain master with the FMU's mobility coupling: set the inputs
        and each foot's interface mobility (its 12 x 12 block of J M^-1 J^T), doStep, hold the
        step-mean wrenches (one integration per step);
      coupling = 'linear': linearly implicit: the mobility master's step (the FMU integrates the
        contact along the host's predicted motion within the step), then `cross_corrected_wrench`:
        one linear solve with the FMU's directional derivatives at t and the 24 x 24 mobility of
        both feet (one integration per step, no iteration);
      coupling = 'explicit': the FMU's wrenches of time t (zero-order hold, the plain scheme);
      coupling = 'implicit': implicit Euler coupling. The wrench W held over [t, t + H] is the
        FMU's wrench at the step's end state. After a predictor step with W(t), up to
        `iterations` Newton steps W += (I - H (D + H K) A)^-1 r, each redoing the step (until
        |r| < NEWTON_TOLERANCE; D, K re-derived at the iterate when |r| falls by less than half:
        a contact came or went), with D, K the FMU's
        wrench derivatives by velocity and pose (the FMU's directional derivatives at t),
        A = J M^-1 J^T the segments' mobility from
        OpenSim, and r = D (V1 - V0) + H K V1 (the linearised change, first iteration: robust
        when the predictor overshoots) or W_FMU(x(t + H)) - W (later ones; the FMU evaluated at
        the end state at the current communication point: set inputs, get outputs, no doStep,
        as contact mode holds no state between steps).
    `mobility_period` (mobility coupling): J M^-1 J^T is computed anew at a communication point
    once this much time has passed since the last (0: every step); in between the FMU keeps the
    last one (it changes with the posture, slowly against 1 ms).
    contact = 'opensim': SmoothSphereHalfSpaceForce contacts, integrated continuously."""
    import opensim as osim

    model, actuators, wrenches = build_model(contact, floor_height)
    state = model.initSystem()
    trajectory = fo.CoordinateTrajectory(model)
    for a in actuators.values():
        a.overrideActuation(state, True)
    if wrenches is not None:
        wrenches.enable(state)
    trajectory.set_state(state, t0)
    probe = fo.StateProbe(model, state)  # where the master reads kinematics (see StateProbe)
    tracker = Tracker(model, actuators, trajectory, ff, gain_hz, state, probe)
    feet = {side: fo.FootKinematics(model, side) for side in fo.SIDES}
    contacts = opensim_contact_forces(model) if contact == "opensim" else []
    slaves = {}
    if contact == "fmu":
        slaves = {side: fo.FootContactFMU(fmu, side, {"floor.height": floor_height}, start_time=t0) for side in fo.SIDES}
    per_comm = int(round(comm_step / CONTROL_STEP)) if contact == "fmu" else 1
    n_comm = int(round((t1 - t0) / (per_comm * CONTROL_STEP)))
    body_weight = model.getTotalMass(state) * 9.80665

    def run_steps(start, t, grf, seen=None):
        """`seen`: `start` as the probe observed it at t, or None."""
        s, out = start, []
        for j in range(per_comm):
            tj = t + j * CONTROL_STEP
            if contact == "opensim":
                seen = probe.observe(s)
                model.realizeDynamics(seen)
                grf = opensim_contact_grf(contacts, seen)
            s_next, tau, err = tracker.step(s, tj, seen if j == 0 or contact == "opensim" else None)
            out.append([tj, *grf["r"], *grf["l"], *tau, *err])
            s = s_next
        return s, out

    rows, status = [], "stable"
    previous = None  # the linear master's (held wrench, FMU step means) of the last step
    newton = {"iterations": 0, "jacobian_refreshes": 0, "unconverged_steps": 0}
    grf = {side: np.zeros(3) for side in fo.SIDES}
    mobility_time = -np.inf  # when the mobility coupling's W was last computed
    seen = None
    wall, cpu = time.perf_counter(), time.process_time()
    try:
        for k in range(n_comm):
            t = t0 + k * per_comm * CONTROL_STEP
            h = per_comm * CONTROL_STEP
            if contact == "fmu":
                seen = probe.observe(state)
                inputs = {side: feet[side].inputs(seen) for side in fo.SIDES}
            if contact == "fmu" and coupling in ("mobility", "linear"):
                mobility = None  # (the FMU keeps the W set last)
                if t - mobility_time >= mobility_period - 1e-9:
                    mobility, mobility_time = fo.segment_mobility(model, seen), t
                    both_feet = mobility  # (the linear master also uses the blocks between the feet)
                if coupling == "linear":  # the wrench derivatives at t, before the FMU steps on
                    outs = {side: slaves[side].evaluate(inputs[side]) for side in fo.SIDES}
                    # One foot in the air: its wrench stays zero, nothing couples the feet and
                    # the solve is skipped (the FMU's own step holds), with its derivative calls.
                    double_support = all(fo.output(outs[side], "grf.force.y") > 0 for side in fo.SIDES)
                    rates = contact_rates(slaves, inputs, outs, h) if double_support else None
                held = {side: slaves[side].coupled_step(t, h, inputs[side], None if mobility is None else foot_mobility(mobility, i))
                        for i, side in enumerate(fo.SIDES)}
                if coupling == "linear":
                    means = np.concatenate([fo.wrench_from_spatial(held[side]) for side in fo.SIDES])
                    spatial = cross_corrected_wrench(means, rates, both_feet, previous) if double_support else means
                    previous = (spatial, means)
                    held = {side: fo.wrench_from_spatial(spatial[12 * i:12 * i + 12]) for i, side in enumerate(fo.SIDES)}
                grf = {side: held[side][0:3] + held[side][6:9] for side in fo.SIDES}
                for side in fo.SIDES:
                    wrenches.apply(state, side, held[side])
            elif contact == "fmu":
                outs = {side: slaves[side].evaluate(inputs[side]) for side in fo.SIDES}
                grf = {side: fo.outputs_block(outs[side], "grf.force") for side in fo.SIDES}
                for side in fo.SIDES:
                    wrenches.apply(state, side, outs[side])
            if max(grf["r"][1], grf["l"][1]) > MAX_GRF_BW * body_weight or not all(np.all(np.isfinite(g)) for g in grf.values()):
                raise FloatingPointError(f"GRF {max(grf['r'][1], grf['l'][1]):.0f} N at t = {t:.4f} s")
            if contact == "fmu" and coupling == "implicit":  # (it redoes the step from `start`)
                start = osim.State(state)
                state, out = run_steps(osim.State(start), t, grf)
            else:
                state, out = run_steps(state, t, grf, seen)
            if contact == "fmu" and coupling == "implicit":
                # Newton iterations on W = W_FMU(x(t + H; W)), the wrench held over the step
                # equal to the FMU's wrench at the step's end (implicit Euler coupling), with
                # the FMU evaluated at the end state at the current communication point.
                damping, g = contact_jacobians(slaves, inputs, outs, h)
                seen = probe.observe(start)
                v0 = np.concatenate([fo.segment_spatial_velocities(model, seen, side) for side in fo.SIDES])
                mobility = fo.segment_mobility(model, seen)
                lhs = np.eye(24) - h * g @ mobility
                held = np.concatenate([fo.spatial_wrench(outs[side]) for side in fo.SIDES])
                last = np.inf
                for it in range(iterations):
                    seen = probe.observe(state)
                    if it == 0:  # linearised end-of-step wrench: robust when the predictor overshoots
                        v1 = np.concatenate([fo.segment_spatial_velocities(model, seen, side) for side in fo.SIDES])
                        residual = damping @ (v1 - v0) + (g - damping) @ v1  # D dV + h K V1
                    else:  # the FMU at the end state
                        end_inputs = {side: feet[side].inputs(seen) for side in fo.SIDES}
                        end_outs = {side: slaves[side].evaluate(end_inputs[side]) for side in fo.SIDES}
                        residual = np.concatenate([fo.spatial_wrench(end_outs[side]) for side in fo.SIDES]) - held
                        size = np.abs(residual).max()
                        if size < NEWTON_TOLERANCE:
                            break
                        if size > 0.5 * last:  # slow or diverging (a contact came or went): fresh derivatives
                            g = contact_jacobians(slaves, end_inputs, end_outs, h)[1]
                            lhs = np.eye(24) - h * g @ mobility
                            newton["jacobian_refreshes"] += 1
                        last = size
                    held = held + np.linalg.solve(lhs, residual)
                    newton["iterations"] += 1
                    corrected = osim.State(start)
                    for i, side in enumerate(fo.SIDES):
                        wrenches.apply(corrected, side, fo.wrench_from_spatial(held[12 * i:12 * i + 12]))
                    state, out = run_steps(corrected, t, grf)
                else:
                    newton["unconverged_steps"] += 1
            if coupling not in ("mobility", "linear"):  # (the mobility coupling stepped the FMU above)
                for side, slave in slaves.items():
                    slave.do_step(t, h)
            rows += out
    except FloatingPointError as e:
        status = f"blew up: {e}"
    except FMICallException as e:  # a step the FMU refused (its message is in the log)
        status = f"failed at t = {t:.4f} s: {e}"
    finally:
        for s in slaves.values():
            s.free()
    elapsed, cpu = time.perf_counter() - wall, time.process_time() - cpu
    simulated = len(rows) * CONTROL_STEP
    return {
        "contact": contact,
        "coupling": coupling if contact == "fmu" else "continuous",
        "comm_step_s": comm_step if contact == "fmu" else None,
        "status": status,
        "simulated_s": simulated,
        "wall_s": elapsed,
        "wall_per_simulated_s": elapsed / simulated if simulated else None,
        # This process's CPU time: what the run costs, less disturbed than the wall time by other
        # processes on a shared machine.
        "cpu_per_simulated_s": cpu / simulated if simulated else None,
        "columns": ["time"] + [f"grf_{s}_{a}" for s in fo.SIDES for a in "xyz"]
        + [f"tau_{n}" for n in tracker.names[:6]] + [f"pelvis_t{a}_error" for a in "xyz"],
        "rows": np.array(rows),
        "newton": newton if contact == "fmu" and coupling == "implicit" else None,
        "body_weight_N": body_weight,
    }


def grf_vs_plates(run: dict, measured: dict, window) -> dict:
    r = run["rows"]
    t = r[:, 0]
    sel = (t >= window[0] + settle(window[1] - window[0])) & (t <= window[1])
    out = {}
    for j, side in enumerate(fo.SIDES):
        m = np.stack([np.interp(t, measured["time"], measured[f"ground_force_{side}_v{a}"]) for a in "xyz"], axis=1)
        p = r[:, 1 + 3 * j: 4 + 3 * j]
        out[side] = {f"F{a}_rms_N": rms(p[sel, i] - m[sel, i]) for i, a in enumerate("xyz")}
        # Step-to-step oscillation (what an unstable explicit coupling shows first): RMS of the
        # second difference of Fy over the window, at the control rate.
        out[side]["Fy_chatter_rms_N"] = rms(np.diff(p[sel, 1], 2) / 2) if sel.sum() > 2 else None
        out[side]["Fy_peak_simulated_N"] = float(p[sel, 1].max()) if sel.any() else None
        out[side]["Fy_peak_measured_N"] = float(m[sel, 1].max()) if sel.any() else None
    return out


def grf_difference(a: dict, b: dict) -> dict:
    n = min(len(a["rows"]), len(b["rows"]))
    first = int(round(settle(n * CONTROL_STEP) / CONTROL_STEP))
    out = {}
    for j, side in enumerate(fo.SIDES):
        d = a["rows"][first:n, 1 + 3 * j: 4 + 3 * j] - b["rows"][first:n, 1 + 3 * j: 4 + 3 * j]
        out[side] = {f"F{x}_rms_N": rms(d[:, i]) for i, x in enumerate("xyz")}
    return out


def plot(path: Path, runs: list[dict], measured: dict):
    """GRF of both feet: force plates, OpenSim's contact, the stable FMU runs and the explicit
    1 ms run (the plain scheme), y limits from the plates (blown-up runs leave the frame)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # The explicit 1 ms run (the plain scheme) first, faint: it chatters over the others.
    shown = [r for r in runs if r["coupling"] == "explicit" and r["comm_step_s"] == CONTROL_STEP]
    shown += [r for r in runs if r["status"] == "stable" and r not in shown]
    fig, axes = plt.subplots(3, 2, figsize=(12, 10), sharex=True)
    t0, t1 = runs[0]["rows"][0, 0], runs[0]["rows"][-1, 0]
    sel = (measured["time"] >= t0) & (measured["time"] <= t1)
    for col, side in enumerate(fo.SIDES):
        for i, a in enumerate("yxz"):
            ax = axes[i, col]
            m = measured[f"ground_force_{side}_v{a}"][sel]
            ax.plot(measured["time"][sel], m, "k", lw=2, label="force plate")
            for run in shown:
                j = 1 + 3 * col + "xyz".index(a)
                if run["contact"] == "fmu":
                    label = f"FMU, {run['coupling']} coupling, H = {run['comm_step_s'] * 1e3:g} ms"
                else:
                    label = "OpenSim SmoothSphereHalfSpaceForce"
                faint = run["coupling"] == "explicit"
                ax.plot(run["rows"][:, 0], run["rows"][:, j], lw=0.5 if faint else 1.0, alpha=0.35 if faint else 1.0,
                        label=label + ("" if run["status"] == "stable" else " (blew up)"))
            span = max(m.max() - m.min(), 100.0)
            ax.set_ylim(m.min() - 0.6 * span, m.max() + 0.6 * span)
            ax.set_ylabel(f"F{a} {side} (N)")
    axes[0, 0].legend(fontsize=7, loc="upper left")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    save_figure(fig, path)


def workflow(argv=None) -> dict:
    """The workflow with the command's options `argv`; returns what it writes to summary.json."""
    ap = workflow_arguments(PROG, __doc__, "closed_loop", 0.45, 1.95)
    ap.add_argument("--steps", default="1,2,5,10", help="communication steps in ms (multiples of 1 ms)")
    ap.add_argument("--floor-height", type=float, default=DEFAULT_FLOOR, help="floor height (m; default: %(default)s)")
    ap.add_argument("--coupling", default="mobility,linear,implicit,explicit", help="FMU coupling schemes to run: mobility, linear, implicit, explicit")
    ap.add_argument("--iterations", type=int, default=8, help="at most this many Newton iterations per step (implicit coupling)")
    ap.add_argument("--gain-hz", type=float, default=8.0, help="tracking controller's frequency f (Hz; default: %(default)s)")
    ap.add_argument("--mobility-period", type=float, default=MOBILITY_PERIOD * 1e3,
                    help="mobility coupling: recompute J M^-1 J^T after this many ms (0: every step)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="run every configuration this many times, interleaved, and report the fastest "
                    "(timings on a shared machine; the results are the same every time)")
    ap.add_argument("--no-opensim-contact", action="store_true", help="skip the comparison run with OpenSim's own contact")
    args = ap.parse_args(argv)

    import opensim as osim

    fo.quiet_opensim()
    args.out.mkdir(parents=True, exist_ok=True)
    fmu = fo.FMUFile.open(args.fmu)
    model = osim.Model(str(fo.MODEL_FILE))
    model.initSystem()
    with tempfile.TemporaryDirectory() as tmp:
        ff = feedforward(fo.CoordinateTrajectory(model), max(args.start - 0.05, 0.0), args.stop + 0.05, Path(tmp))
    measured = fo.read_sto(fo.GRF_FILE)
    window = (args.start, args.stop)

    configurations = [("fmu", coupling, float(h_ms) * 1e-3) for coupling in args.coupling.split(",") for h_ms in args.steps.split(",")]
    if not args.no_opensim_contact:
        configurations.append(("opensim", "continuous", CONTROL_STEP))
    # Round after round, so that a change of the machine's load falls on every configuration.
    trials = [[] for _ in configurations]
    for _ in range(max(args.repeat, 1)):
        for trial, (contact, coupling, h) in zip(trials, configurations):
            trial.append(simulate(contact, fmu if contact == "fmu" else None, args.start, args.stop, h, args.floor_height, ff,
                                  args.gain_hz, coupling, args.iterations, args.mobility_period * 1e-3))
    runs = []
    for trial in trials:
        run = min(trial, key=lambda r: r["wall_s"])
        run["wall_s_repeats"] = [r["wall_s"] for r in trial]
        run["cpu_per_simulated_s"] = min(r["cpu_per_simulated_s"] or np.inf for r in trial)
        runs.append(run)

    summary = {
        "command": f"{PROG} " + " ".join(argv if argv is not None else sys.argv[1:]),
        "window_s": list(window),
        "floor_height_m": args.floor_height,
        "controller": {"control_step_s": CONTROL_STEP, "gain_hz": args.gain_hz, "feedforward": "OpenSim ID with measured loads"},
        "implicit_coupling_iterations": args.iterations,
        "mobility_period_s": args.mobility_period * 1e-3,
        "repeat": args.repeat,
        "statistics_skip_start_s": settle(args.stop - args.start),
        "runs": [],
    }
    for run in runs:
        name = f"closed_loop_{run['coupling']}_{run['comm_step_s'] * 1e3:g}ms" if run["contact"] == "fmu" else "opensim_contact"
        np.savetxt(args.out / f"{name}.csv", run["rows"], delimiter=",", header=",".join(run["columns"]), comments="")
        entry = {k: run[k] for k in ("contact", "coupling", "comm_step_s", "status", "simulated_s", "wall_s", "wall_s_repeats",
                                     "wall_per_simulated_s", "cpu_per_simulated_s", "newton")}
        if osim_run_for_ratio := next((r for r in runs if r["contact"] == "opensim"), None):
            for k in ("wall_per_simulated_s", "cpu_per_simulated_s"):
                if run[k] and osim_run_for_ratio[k]:
                    entry[k.replace("_per_simulated_s", "_ratio_to_opensim_contact")] = run[k] / osim_run_for_ratio[k]
        if len(run["rows"]):
            entry["grf_vs_force_plates"] = grf_vs_plates(run, measured, window)
            entry["pelvis_residual_rms"] = {c: rms(run["rows"][:, 7 + i]) for i, c in enumerate(run["columns"][7:13])}
            entry["pelvis_track_error_max_m"] = float(np.max(np.abs(run["rows"][:, 13:16])))
        summary["runs"].append(entry)
    osim_run = next((r for r in runs if r["contact"] == "opensim"), None)
    if osim_run is not None:
        summary["fmu_vs_opensim_contact_grf_difference"] = {
            f"{r['coupling']} {r['comm_step_s'] * 1e3:g} ms": grf_difference(r, osim_run)
            for r in runs if r["contact"] == "fmu" and r["status"] == "stable"
        }
    if not args.no_plot:
        plot(args.out / "closed_loop.png", runs, measured)
    return write_summary(args.out, summary)



def main(argv=None) -> int:
    workflow(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
