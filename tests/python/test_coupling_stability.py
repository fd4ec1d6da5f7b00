"""Closed-loop stability of a plain explicit master with the mobility coupling.

An FMPy `FMU2Slave` loop drives the FMU the way most FMI hosts do (set inputs, `fmi2DoStep`,
get outputs, hold them over the step; no iteration, no rollback, no derivative calls) coupled to
the rigid-foot host of `rigid_foot_host.py` (hindfoot + toes of the bundled subject, MTP hinge,
body weight through the ankle), which the test integrates itself. With the host's interface
mobility set as `coupling.mobility[i,j]`, a drop from 2 cm, standing and a heel-to-toe roll stay
bounded and free of chatter at communication steps of 1, 2, 5 and 10 ms; without it the same
loop chatters at 1 ms and blows up at 2 ms and longer (the reason the coupling exists).
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from footcontact_testlib import fmu_file
from rigid_foot_host import WRENCH_OUTPUTS, RigidFoot, mobility_values

STEPS = [0.001, 0.002, 0.005, 0.01]
CONTACT_HEIGHT = 0.035  # hindfoot origin height at which the (radius 35 mm) spheres touch the floor
SETTLED = 0.3  # s: the last part of a drop or a stand, where the foot must be at rest


@pytest.fixture(scope="module")
def fmu():
    path = fmu_file()
    md = read_model_description(str(path))
    unzipped = extract(str(path))
    return md, unzipped


def host(md) -> RigidFoot:
    start = {v.name: float(v.start) for v in md.modelVariables if v.start is not None and v.type == "Real"}
    return RigidFoot(ankle_in_hindfoot=np.array([start["chain.ankle_in_hindfoot.x"], start["chain.ankle_in_hindfoot.y"]]))


def simulate(fmu, foot: RigidFoot, q, step: float, duration: float, coupled: bool) -> dict:
    """The plain master: set the segments' kinematics (and, coupled, the host's mobility at
    the current configuration), fmi2DoStep(t, h), read the step-mean segment wrenches, hold them
    over [t, t + h] in the host. Returns the vertical force per step, or where it blew up."""
    md, unzipped = fmu
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="foot")
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        u = np.zeros(4)
        names = list(foot.fmu_inputs(q, u))
        inputs = [vr[n] for n in names]
        mobility_names = list(mobility_values(np.zeros((12, 12))))
        mobility = [vr[n] for n in mobility_names]
        outputs = [vr[n] for n in WRENCH_OUTPUTS]
        force = []
        for k in range(int(round(duration / step))):
            t = k * step
            values = foot.fmu_inputs(q, u)
            slave.setReal(inputs, [values[n] for n in names])
            if coupled:
                w = mobility_values(foot.mobility(q))
                slave.setReal(mobility, [w[n] for n in mobility_names])
            slave.doStep(t, step)
            wrench = np.array(slave.getReal(outputs))
            force.append(wrench[1] + wrench[7])
            if not np.all(np.isfinite(wrench)) or np.abs(wrench).max() > 20 * foot.weight:
                return {"blew_up": t, "force": np.array(force)}
            q, u = foot.integrate(t, q, u, wrench, step)
            if not (np.all(np.isfinite(q)) and abs(q[1]) < 1.0):
                return {"blew_up": t, "force": np.array(force)}
        slave.terminate()
        return {"blew_up": None, "force": np.array(force), "q": q}
    finally:
        slave.freeInstance()


def at_rest(run: dict, foot: RigidFoot, step: float):
    """Bounded, no chatter (step-to-step change of the vertical force below 1 % of the load),
    static equilibrium within 0.5 % of the load, over the last SETTLED seconds."""
    assert run["blew_up"] is None, f"blew up at t = {run['blew_up']:.3f} s"
    tail = run["force"][-int(round(SETTLED / step)):]
    chatter = np.abs(np.diff(tail)).max() / foot.load
    equilibrium = abs(tail.mean() - foot.weight) / foot.load
    assert chatter < 0.01, f"step-to-step change {100 * chatter:.3f} % of the load"
    assert equilibrium < 0.005, f"mean vertical force {tail.mean():.2f} N against {foot.weight:.2f} N"


@pytest.mark.parametrize("step", STEPS)
def test_a_drop_from_2_cm_comes_to_rest(fmu, step):
    foot = host(fmu[0])
    at_rest(simulate(fmu, foot, np.array([0.0, CONTACT_HEIGHT + 0.02, 0.0, 0.0]), step, 0.8, coupled=True), foot, step)


@pytest.mark.parametrize("step", STEPS)
def test_standing_stays_at_rest(fmu, step):
    foot = host(fmu[0])
    at_rest(simulate(fmu, foot, np.array([0.0, CONTACT_HEIGHT - 0.012, 0.0, 0.0]), step, 0.6, coupled=True), foot, step)


def test_without_the_mobility_a_plain_master_chatters_and_blows_up(fmu):
    """The same loop with coupling.mobility left at zero (the exchange as it was): what the
    coupling is for. At 1 and 2 ms the vertical force jumps by more than 10 % of the load from
    step to step; at 5 ms the loop blows up."""
    foot = host(fmu[0])
    standing = np.array([0.0, CONTACT_HEIGHT - 0.012, 0.0, 0.0])
    for step in (0.001, 0.002):
        run = simulate(fmu, foot, standing, step, 0.6, coupled=False)
        tail = run["force"][-int(round(SETTLED / step)):]
        assert run["blew_up"] is not None or np.abs(np.diff(tail)).max() > 0.1 * foot.load
    assert simulate(fmu, foot, standing, 0.005, 0.6, coupled=False)["blew_up"] is not None


def roll(fmu, step: float) -> tuple[dict, RigidFoot]:
    foot = host(fmu[0])
    foot.ankle_target = lambda t: -0.3 * min(max(t - 0.2, 0.0) / 0.5, 1.0)  # 17 deg plantarflexion
    return simulate(fmu, foot, np.array([0.0, CONTACT_HEIGHT - 0.012, 0.0, 0.0]), step, 1.2, coupled=True), foot


@pytest.fixture(scope="module")
def roll_reference(fmu):
    run, _ = roll(fmu, 0.001)
    assert run["blew_up"] is None
    return run


@pytest.mark.parametrize("step", STEPS)
def test_a_heel_to_toe_roll_is_smooth_and_agrees_across_steps(fmu, roll_reference, step):
    """From standing (settled by 0.2 s), the muscles turn the hindfoot 17 degrees into
    plantarflexion over 0.5 s: the heel lifts and the load moves to the forefoot. Bounded, no
    chatter (the step-to-step change of the vertical force changes by less than 1 % of the load
    from one step to the next), within 5 % of the load (RMS) of the 1 ms run."""
    run, foot = roll(fmu, step)
    assert run["blew_up"] is None, f"blew up at t = {run['blew_up']:.3f} s"
    force = run["force"]
    rolling = slice(int(round(0.2 / step)), None)  # from the end of the start's settling
    chatter = np.abs(np.diff(force[rolling], 2)).max()
    assert chatter < 0.01 * foot.load, f"chatter {chatter:.2f} N"
    n = int(round(step / 0.001))
    # The step means of the 1 ms run over the same steps.
    reference = roll_reference["force"][: len(force) * n].reshape(-1, n).mean(axis=1)
    rms = np.sqrt(np.mean((force[rolling] - reference[rolling]) ** 2))
    assert rms < 0.05 * foot.load, f"{rms:.2f} N RMS from the 1 ms run"
    # The heel is up: the hindfoot turned (6 degrees) and the toes bent up (16 degrees) under it.
    assert run["q"][2] < -0.08 and run["q"][3] > 0.2, f"hindfoot and MTP angles {run['q'][2:]}"
