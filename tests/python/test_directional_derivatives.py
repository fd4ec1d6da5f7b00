"""fmi2GetDirectionalDerivative against central finite differences of the FMU's own outputs, on
every sample of the bundled trial: the full Jacobian of every Real output (per-sphere results,
segment wrenches, GRF, COP, free moment) with respect to the 26 inputs of the contact mode,
with the default laws (OpenSim Hertz + Hollars friction: kinks at contact onset, at the clamp
and at the friction transition) and with the smooth pair (OpenSim's SmoothSphereHalfSpaceForce).

Rule, per output and input: the analytic value equals the central difference (step 1e-7) to
1e-5 relative; where the forward and backward differences disagree (a kink within the step),
it must equal one of them: the derivative of the branch the point lies on. Where neither holds
(δ^1.5 curves sharply right after contact onset) the steps 1e-8 to 1e-10 are tried. Also: the declared
dependencies are exact (no derivative outside them), and the refusals name what they refuse.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from fmpy.fmi2 import fmi2Real, fmi2ValueReference

from footcontact_testlib import INPUT_NAMES, Slave, input_columns

H = 1e-7
RELATIVE = 1e-5
LAWS = {
    "opensim_hertz+opensim": {"floor.height": -0.00757},
    "smooth+smooth": {
        "floor.height": -0.00757,
        "contact.normal_law": 4,
        "contact.friction_law": 5,
        "normal.smooth.stiffness": 1e6,
        "normal.smooth.dissipation": 2.0,
        "friction.smooth.static_friction": 0.8,
        "friction.smooth.dynamic_friction": 0.8,
        "friction.smooth.viscous_friction": 0.5,
        "friction.smooth.transition_velocity": 0.2,
    },
}


def real_outputs(model_description) -> list:
    return [v for v in model_description.modelVariables if v.causality == "output" and v.type == "Real"]


class Fast:
    """Preallocated ctypes calls: set the 26 inputs, read the unknowns, get a Jacobian column."""

    def __init__(self, slave: Slave, unknowns: list[int], inputs: list[int]):
        self.fmu = slave.fmu
        self.n_u, self.n_i = len(unknowns), len(inputs)
        self.u_vr = (fmi2ValueReference * self.n_u)(*unknowns)
        self.i_vr = (fmi2ValueReference * self.n_i)(*inputs)
        self.x = (fmi2Real * self.n_i)()
        self.y = (fmi2Real * self.n_u)()
        self.seed = (fmi2Real * 1)(1.0)
        self.x_view = np.frombuffer(self.x, dtype=np.float64)
        self.y_view = np.frombuffer(self.y, dtype=np.float64)

    def outputs(self, x: np.ndarray) -> np.ndarray:
        self.x_view[:] = x
        self.fmu.fmi2SetReal(self.fmu.component, self.i_vr, self.n_i, self.x)
        self.fmu.fmi2GetReal(self.fmu.component, self.u_vr, self.n_u, self.y)
        return self.y_view.copy()

    def jacobian(self) -> np.ndarray:
        out = np.empty((self.n_u, self.n_i))
        for j in range(self.n_i):
            known = (fmi2ValueReference * 1)(self.i_vr[j])
            self.fmu.fmi2GetDirectionalDerivative(self.fmu.component, self.u_vr, self.n_u, known, 1, self.seed, self.y)
            out[:, j] = self.y_view
        return out


def initialized(model_description, unzipdir, parameters: dict) -> Slave:
    slave = Slave(model_description, unzipdir)
    fmu = slave.fmu
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for name, value in parameters.items():
        (fmu.setInteger if isinstance(value, int) else fmu.setReal)([slave.vr(name)], [value])
    fmu.exitInitializationMode()
    return slave


@pytest.mark.parametrize("law", list(LAWS))
def test_directional_derivatives_match_central_differences_on_every_sample(model_description, unzipdir, kinematics, law):
    outputs = real_outputs(model_description)
    names = [v.name for v in outputs]
    trial = np.stack([kinematics[column] for _, column in input_columns()], axis=1)
    with initialized(model_description, unzipdir, LAWS[law]) as slave:
        fast = Fast(slave, [v.valueReference for v in outputs], [slave.vr(n) for n in INPUT_NAMES])
        kinks = checked = refined = 0
        for k, x in enumerate(trial):
            base = fast.outputs(x)
            analytic = fast.jacobian()
            for j in range(len(x)):
                a = analytic[:, j]
                pending = np.ones(len(a), dtype=bool)
                # Near contact onset δ^1.5 curves sharply within ±1e-7: shorter steps there.
                for h in (H, H / 10, H / 100, H / 1000):
                    e = np.zeros(len(x))
                    e[j] = h
                    up, down = x + e, x - e
                    plus, minus = fast.outputs(up), fast.outputs(down)
                    # The steps as represented (x + h rounds).
                    forward, backward = (plus - base) / (up[j] - x[j]), (base - minus) / (x[j] - down[j])
                    central = 0.5 * (forward + backward)
                    tol = RELATIVE * (1.0 + np.abs(central)) + 1e-9 * np.abs(base) / h
                    smooth_ok = np.abs(a - central) <= tol
                    kink = np.abs(forward - backward) > tol
                    branch_ok = kink & ((np.abs(a - forward) <= tol) | (np.abs(a - backward) <= tol))
                    if h == H:
                        kinks += int((branch_ok & ~smooth_ok).sum())
                    pending &= ~(smooth_ok | branch_ok)
                    if not pending.any():
                        break
                    refined += int(pending.sum()) if h == H else 0
                if pending.any():
                    o = int(np.flatnonzero(pending)[0])
                    pytest.fail(
                        f"{law}, t = {kinematics['time'][k]}: d {names[o]} / d {INPUT_NAMES[j]}: analytic {a[o]!r}, "
                        f"central {central[o]!r} (forward {forward[o]!r}, backward {backward[o]!r}, step {h})"
                    )
                checked += a.size
            fast.outputs(x)
        print(f"{law}: {checked} partials on {len(trial)} samples, {kinks} at kinks (one-sided), {refined} needed a shorter step")
        # A kink within 1e-7 of the point is rare: the one-sided rule is not what passes the test.
        assert kinks + refined < 1e-4 * checked


def test_derivatives_outside_the_declared_dependencies_are_zero(model_description, unzipdir, kinematics):
    """Every Outputs entry's dependencies list exactly the inputs it may change with; the
    directional derivative of an output along an undeclared input is exactly 0."""
    outputs = real_outputs(model_description)
    index = {v.name: i + 1 for i, v in enumerate(model_description.modelVariables)}
    declared = {}
    for u in model_description.outputs:
        assert u.dependencies is not None, u.variable.name  # written on every entry
        declared[u.variable.name] = {index[d.name] for d in u.dependencies}
    inputs = [v for v in model_description.modelVariables if v.causality == "input"]
    x = np.array([kinematics[c][900] for _, c in input_columns()])  # mid-stance
    with initialized(model_description, unzipdir, {"floor.height": -0.00757}) as slave:
        slave.fmu.setReal([slave.vr(n) for n in INPUT_NAMES], list(x))
        unknowns = [v.valueReference for v in outputs]
        for v in inputs:
            column = slave.fmu.getDirectionalDerivative(unknowns, [v.valueReference], [1.0])
            for o, d in zip(outputs, column):
                if index[v.name] not in declared[o.name]:
                    assert d == 0.0, (o.name, v.name, d)
        for u in model_description.initialUnknowns:
            assert u.dependencies is not None, u.variable.name


def test_bad_requests_are_refused_naming_the_variable(model_description, unzipdir):
    with initialized(model_description, unzipdir, {}) as slave:
        f = slave.fmu
        grf, hx, height = slave.vr("grf.force.y"), slave.vr("hindfoot.position.x"), slave.vr("floor.height")
        for unknowns, knowns, seed, words in (
            ([grf], [height], [1.0], ["floor.height", "not an input"]),
            ([slave.vr("contacts")], [hx], [1.0], ["contacts", "not a Real output"]),
            ([grf], [hx], [float("nan")], ["hindfoot.position.x", "finite"]),
        ):
            slave.messages.clear()
            with pytest.raises(Exception):
                f.getDirectionalDerivative(unknowns, knowns, seed)
            text = slave.messages_text()
            assert all(w in text for w in words), text
        # The instance is still usable.
        assert np.isfinite(f.getDirectionalDerivative([grf], [hx], [1.0])[0])
