"""Closed-loop stability of a plain explicit master with the mobility coupling.

An FMPy `FMU2Slave` loop drives the FMU the way most FMI hosts do (set inputs, `fmi2DoStep`,
get outputs, hold them over the step; no iteration, no rollback, no derivative calls) coupled to
the rigid-foot host of `rigid_foot_host.py` (hindfoot + toes of the bundled subject, MTP hinge,
body weight through the ankle), which the test integrates itself. With the host's interface
mobility set as `coupling.mobility[i,j]`, a drop from 2 cm, standing and a heel-to-toe roll stay
bounded and free of chatter at communication steps of 1, 2, 5 and 10 ms; without it the same
loop chatters at 1 ms and blows up at 2 ms and longer (the reason the coupling exists).

The same host also runs through libcosim (libcosimpy, the Open Simulation Platform's master):
libcosim has no Python-side slave, so the host stays in the test's loop and the FMU is a
libcosim slave whose inputs (and mobility) an override manipulator sets before each
`execution.step()` and whose step-mean wrenches a last-value observer reads after it.
"""

from __future__ import annotations

import platform
import sys

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from footcontact_testlib import dynamics_fmu_file, fmu_file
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


def host() -> RigidFoot:
    """The rigid foot with its ankle where the bundled subject's chain has it (FootDynamics.fmu's
    `chain.ankle_in_hindfoot` default; FootContact.fmu has no chain)."""
    chain = read_model_description(str(dynamics_fmu_file()))
    start = {v.name: float(v.start) for v in chain.modelVariables if v.start is not None and v.type == "Real"}
    return RigidFoot(ankle_in_hindfoot=np.array([start["chain.ankle_in_hindfoot.x"], start["chain.ankle_in_hindfoot.y"]]))


MASTERS = ["fmpy", "libcosim"]


class FmpyMaster:
    """FMPy's FMU2Slave, called as a fixed-step loop calls it."""

    def __init__(self, fmu, step: float):
        md, unzipped = fmu
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="foot")
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()
        self.step = step

    def exchange(self, t: float, inputs: dict[str, float]) -> np.ndarray:
        self.slave.setReal([self.vr[n] for n in inputs], list(inputs.values()))
        self.slave.doStep(t, self.step)
        return np.array(self.slave.getReal([self.vr[n] for n in WRENCH_OUTPUTS]))

    def close(self):
        self.slave.terminate()
        self.slave.freeInstance()


class LibcosimMaster:
    """libcosim's fixed-step execution with the FMU as its one slave: an override manipulator
    sets the inputs before each step, a last-value observer reads the outputs after it."""

    def __init__(self, fmu, step: float):
        if sys.version_info[:2] != (3, 11) or platform.machine() != "x86_64":
            pytest.skip("libcosimpy 0.0.6 has a wheel for CPython 3.11 on x86-64 only")
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimManipulator import CosimManipulator
        from libcosimpy.CosimObserver import CosimObserver
        from libcosimpy.CosimSlave import CosimLocalSlave

        log_output_level(CosimLogLevel.ERROR)
        self.execution = CosimExecution.from_step_size(int(round(step * 1e9)))
        self.index = self.execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu_file()), instance_name="foot"))
        self.vr = {v.name.decode(): v.reference for v in self.execution.slave_variables(self.index)}
        self.manipulator = CosimManipulator.create_override()
        assert self.execution.add_manipulator(self.manipulator)
        self.observer = CosimObserver.create_last_value()
        assert self.execution.add_observer(self.observer)
        self.outputs = [self.vr[n] for n in WRENCH_OUTPUTS]

    def exchange(self, t: float, inputs: dict[str, float]) -> np.ndarray:
        assert self.manipulator.slave_real_values(self.index, [self.vr[n] for n in inputs], list(inputs.values()))
        assert self.execution.step(), f"libcosim step at t = {t} failed: {self.execution.status()}"
        return np.array(self.observer.last_real_values(self.index, self.outputs))

    def close(self):
        pass


def simulate(fmu, foot: RigidFoot, q, step: float, duration: float, coupled: bool, master: str = "fmpy") -> dict:
    """The plain master: set the segments' kinematics (and, coupled, the host's mobility at
    the current configuration), fmi2DoStep(t, h), read the step-mean segment wrenches, hold them
    over [t, t + h] in the host. Returns the vertical force per step, or where it blew up."""
    slave = (FmpyMaster if master == "fmpy" else LibcosimMaster)(fmu, step)
    try:
        u = np.zeros(4)
        force = []
        for k in range(int(round(duration / step))):
            t = k * step
            inputs = foot.fmu_inputs(q, u)
            if coupled:
                inputs.update(mobility_values(foot.mobility(q)))
            wrench = slave.exchange(t, inputs)
            force.append(wrench[1] + wrench[7])
            if not np.all(np.isfinite(wrench)) or np.abs(wrench).max() > 20 * foot.weight:
                return {"blew_up": t, "force": np.array(force)}
            q, u = foot.integrate(t, q, u, wrench, step)
            if not (np.all(np.isfinite(q)) and abs(q[1]) < 1.0):
                return {"blew_up": t, "force": np.array(force)}
        return {"blew_up": None, "force": np.array(force), "q": q}
    finally:
        slave.close()


def at_rest(run: dict, foot: RigidFoot, step: float):
    """Bounded, no chatter (step-to-step change of the vertical force below 1 % of the load),
    static equilibrium within 0.5 % of the load, over the last SETTLED seconds."""
    assert run["blew_up"] is None, f"blew up at t = {run['blew_up']:.3f} s"
    tail = run["force"][-int(round(SETTLED / step)):]
    chatter = np.abs(np.diff(tail)).max() / foot.load
    equilibrium = abs(tail.mean() - foot.weight) / foot.load
    assert chatter < 0.01, f"step-to-step change {100 * chatter:.3f} % of the load"
    assert equilibrium < 0.005, f"mean vertical force {tail.mean():.2f} N against {foot.weight:.2f} N"


@pytest.mark.parametrize("master", MASTERS)
@pytest.mark.parametrize("step", STEPS)
def test_a_drop_from_2_cm_comes_to_rest(fmu, step, master):
    foot = host()
    at_rest(simulate(fmu, foot, np.array([0.0, CONTACT_HEIGHT + 0.02, 0.0, 0.0]), step, 0.8, coupled=True, master=master), foot, step)


@pytest.mark.parametrize("master", MASTERS)
@pytest.mark.parametrize("step", STEPS)
def test_standing_stays_at_rest(fmu, step, master):
    foot = host()
    at_rest(simulate(fmu, foot, np.array([0.0, CONTACT_HEIGHT - 0.012, 0.0, 0.0]), step, 0.6, coupled=True, master=master), foot, step)


def test_without_the_mobility_a_plain_master_chatters_and_blows_up(fmu):
    """The same loop with coupling.mobility left at zero (the exchange as it was): what the
    coupling is for. At 1 and 2 ms the vertical force jumps by more than 10 % of the load from
    step to step; at 5 ms the loop blows up."""
    foot = host()
    standing = np.array([0.0, CONTACT_HEIGHT - 0.012, 0.0, 0.0])
    for step in (0.001, 0.002):
        run = simulate(fmu, foot, standing, step, 0.6, coupled=False)
        tail = run["force"][-int(round(SETTLED / step)):]
        assert run["blew_up"] is not None or np.abs(np.diff(tail)).max() > 0.1 * foot.load
    assert simulate(fmu, foot, standing, 0.005, 0.6, coupled=False)["blew_up"] is not None


def roll(fmu, step: float, master: str = "fmpy") -> tuple[dict, RigidFoot]:
    foot = host()
    foot.ankle_target = lambda t: -0.3 * min(max(t - 0.2, 0.0) / 0.5, 1.0)  # 17 deg plantarflexion
    return simulate(fmu, foot, np.array([0.0, CONTACT_HEIGHT - 0.012, 0.0, 0.0]), step, 1.2, coupled=True, master=master), foot


@pytest.fixture(scope="module")
def roll_reference(fmu):
    run, _ = roll(fmu, 0.001)
    assert run["blew_up"] is None
    return run


@pytest.mark.parametrize("master", MASTERS)
@pytest.mark.parametrize("step", STEPS)
def test_a_heel_to_toe_roll_is_smooth_and_agrees_across_steps(fmu, roll_reference, step, master):
    """From standing (settled by 0.2 s), the muscles turn the hindfoot 17 degrees into
    plantarflexion over 0.5 s: the heel lifts and the load moves to the forefoot. Bounded, no
    chatter (the step-to-step change of the vertical force changes by less than 1 % of the load
    from one step to the next), within 5 % of the load (RMS) of the 1 ms run."""
    run, foot = roll(fmu, step, master)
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
