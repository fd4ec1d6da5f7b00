"""The FMU's smooth contact law pair (contact.normal_law = smooth, contact.friction_law = smooth)
against OpenSim 4.6's own SmoothSphereHalfSpaceForce: the Moco sphere set on two free bodies
(calcn, toes) put, sample by sample, in the poses and velocities of the bundled trial's right
foot; OpenSim's force on each sphere against the FMU's per-sphere normal and friction outputs,
and the torques OpenSim applies to the bodies against the FMU's segment moments (which checks
the contact point OpenSim applies the force at)."""

from __future__ import annotations

import json

import numpy as np
import opensim as osim
import pytest
from scipy.spatial.transform import Rotation

import footcontact_opensim as fo
from footcontact_testlib import OutputReader, Slave

fo.quiet_opensim()
FLOOR = -0.00757  # a floor height at which the trial's stances load the Moco spheres
TOLERANCE_N = 1e-2  # OpenSim's force per sphere, N (the requirement)
SEGMENTS = ("hindfoot", "toes")


def moco_parameters() -> dict:
    """The bundled Moco contact parameters, under OpenSim's property names (smoothing at OpenSim's defaults)."""
    p = json.loads(fo.SPHERES_FILE.read_text())["opensim_parameters"]
    return {
        "stiffness": p["stiffness_E_N_per_m2"],
        "dissipation": p["dissipation_s_per_m"],
        "static_friction": p["static_friction"],
        "dynamic_friction": p["dynamic_friction"],
        "viscous_friction": p["viscous_friction"],
        "transition_velocity": p["transition_velocity_m_per_s"],
        "constant_contact_force": 1e-5,
        "hertz_smoothing": 300.0,
        "hunt_crossley_smoothing": 50.0,
    }


def fmu_parameters(p: dict) -> dict:
    normal = ("stiffness", "dissipation", "constant_contact_force", "hertz_smoothing", "hunt_crossley_smoothing")
    friction = ("static_friction", "dynamic_friction", "viscous_friction", "transition_velocity")
    out = {"contact.normal_law": 4, "contact.friction_law": 5, "floor.height": FLOOR}
    out.update({f"normal.smooth.{k}": p[k] for k in normal})
    out.update({f"friction.smooth.{k}": p[k] for k in friction})
    return out


class OpenSimSpheres:
    """calcn and toes as free bodies of a bare OpenSim model, with the Moco spheres and one
    SmoothSphereHalfSpaceForce each against a half-space at the floor height (as Moco's
    example3DWalking and footcontact-closed-loop build it)."""

    def __init__(self, p: dict):
        model = osim.Model()
        model.setGravity(osim.Vec3(0, 0, 0))
        self.bodies, self.joints = {}, {}
        for segment, name in (("hindfoot", "calcn_r"), ("toes", "toes_r")):
            body = osim.Body(name, 1.0, osim.Vec3(0), osim.Inertia(0.01, 0.01, 0.01))
            model.addBody(body)
            joint = osim.FreeJoint(f"{name}_free", model.getGround(), body)
            model.addJoint(joint)
            self.bodies[segment], self.joints[segment] = body, joint
        floor = osim.ContactHalfSpace(osim.Vec3(0, FLOOR, 0), osim.Vec3(0, 0, -np.pi / 2), model.getGround(), "floor")
        model.addContactGeometry(floor)
        self.forces, self.sphere_segments = [], []
        for s in fo.moco_spheres_right():
            segment = "hindfoot" if s["body"].startswith("calcn") else "toes"
            sphere = osim.ContactSphere(s["radius"], osim.Vec3(*s["location"]), self.bodies[segment], s["name"])
            model.addContactGeometry(sphere)
            force = osim.SmoothSphereHalfSpaceForce(f"contact_{s['name']}", sphere, floor)
            for key, value in p.items():
                getattr(force, f"set_{key}")(value)
            model.addForce(force)
            self.forces.append(force)
            self.sphere_segments.append(segment)
        self.model = model
        self.state = model.initSystem()

    def loads(self, pose: dict) -> tuple[np.ndarray, dict]:
        """Per-sphere force on the sphere (ground axes, N) and per-segment torque about the body
        origin (the sum of OpenSim's body torques) for pose[segment] = (p, q, v, w)."""
        for segment, (p, q, v, w) in pose.items():
            # FreeJoint: body-fixed XYZ angles and the origin; speeds ω and v in ground axes.
            rotation = Rotation.from_quat([q[1], q[2], q[3], q[0]])
            coordinates = list(rotation.as_euler("XYZ")) + list(p)
            joint = self.joints[segment]
            for i in range(6):
                joint.get_coordinates(i).setValue(self.state, coordinates[i], False)
                joint.get_coordinates(i).setSpeedValue(self.state, float(np.concatenate([w, v])[i]))
        self.model.realizeDynamics(self.state)
        for segment, (p, q, v, w) in pose.items():
            # The bodies are where the FMU's inputs put the segments.
            transform = self.bodies[segment].getTransformInGround(self.state)
            matrix = transform.R().asMat33()
            got = np.array([[matrix.get(i, j) for j in range(3)] for i in range(3)])
            want = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
            origin = transform.p()
            assert np.abs(got - want).max() < 1e-12 and np.abs([origin.get(i) - p[i] for i in range(3)]).max() < 1e-12
        forces = np.empty((len(self.forces), 3))
        torques = {s: np.zeros(3) for s in SEGMENTS}
        for i, (f, segment) in enumerate(zip(self.forces, self.sphere_segments)):
            values = f.getRecordValues(self.state)
            forces[i] = [values.get(j) for j in range(3)]
            torques[segment] += [values.get(j) for j in range(3, 6)]
        return forces, torques


def test_fmu_smooth_law_equals_opensim_smooth_sphere_half_space_force(fmu_path, model_description, unzipdir, kinematics):
    p = moco_parameters()
    opensim = OpenSimSpheres(p)
    n_spheres = len(opensim.forces)
    names = [f"sphere[{i}].{q}" for i in range(1, n_spheres + 1) for q in ("normal_force", "friction.x", "friction.y", "friction.z")]
    names += [f"{s}.moment.{a}" for s in SEGMENTS for a in "xyz"]
    inputs = [v for v in model_description.modelVariables if v.causality == "input" and v.name.split(".")[0] in SEGMENTS]
    columns = {"position": "p", "orientation": "q", "velocity": "v", "angular_velocity": "w"}
    prefix = {"hindfoot": "calcn", "toes": "toes"}

    def column(name: str) -> str:
        segment, quantity, component = name.split(".")
        return f"{prefix[segment]}_{columns[quantity]}{component}"

    with Slave(model_description, unzipdir) as slave:
        fmu = slave.fmu
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        for name, value in fmu_parameters(p).items():
            (fmu.setInteger if isinstance(value, int) else fmu.setReal)([slave.vr(name)], [value])
        fmu.exitInitializationMode()
        reader = OutputReader(slave, names)
        input_vrs = [v.valueReference for v in inputs]
        worst_force = worst_moment = 0.0
        peak = 0.0
        for k in range(len(kinematics["time"])):
            fmu.setReal(input_vrs, [float(kinematics[column(v.name)][k]) for v in inputs])
            row = reader.read()
            pose = {s: tuple(np.array([kinematics[f"{prefix[s]}_{c}{a}"][k] for a in ("xyz" if c != "q" else "wxyz")]) for c in "pqvw") for s in SEGMENTS}
            forces, torques = opensim.loads(pose)
            # The FMU's sphere force: the normal force along the floor normal (Y up) plus the friction vector.
            ours = row[: 4 * n_spheres].reshape(n_spheres, 4)
            ours_vec = ours[:, 1:] + np.outer(ours[:, 0], [0.0, 1.0, 0.0])
            err = np.abs(ours_vec - forces).max()
            assert err <= TOLERANCE_N, (kinematics["time"][k], ours_vec, forces)
            worst_force = max(worst_force, err)
            peak = max(peak, forces[:, 1].sum())
            moments = row[4 * n_spheres:].reshape(2, 3)
            for j, s in enumerate(SEGMENTS):
                e = np.abs(moments[j] - torques[s]).max()
                assert e <= TOLERANCE_N * 0.1, (kinematics["time"][k], s, moments[j], torques[s])
                worst_moment = max(worst_moment, e)
        print(f"worst per-sphere force difference {worst_force:.3g} N, segment moment {worst_moment:.3g} N.m, peak vertical {peak:.0f} N")
    assert peak > 500.0  # the stances are in contact, not only the swing's tails


def test_smooth_parameters_carry_opensim_names_and_defaults(variables):
    defaults = osim.SmoothSphereHalfSpaceForce()
    for key in ("stiffness", "dissipation", "constant_contact_force", "hertz_smoothing", "hunt_crossley_smoothing"):
        assert float(variables[f"normal.smooth.{key}"].start) == getattr(defaults, f"get_{key}")(), key
    for key in ("static_friction", "dynamic_friction", "viscous_friction", "transition_velocity"):
        assert float(variables[f"friction.smooth.{key}"].start) == getattr(defaults, f"get_{key}")(), key


@pytest.mark.parametrize("name,value", [("normal.smooth.constant_contact_force", 0.0), ("normal.smooth.hunt_crossley_smoothing", 0.0)])
def test_a_zero_smoothing_is_refused_naming_it(model_description, unzipdir, name, value):
    with Slave(model_description, unzipdir) as slave:
        fmu = slave.fmu
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setInteger([slave.vr("contact.normal_law"), slave.vr("contact.friction_law")], [4, 5])
        fmu.setReal([slave.vr(name)], [value])
        with pytest.raises(Exception):
            fmu.exitInitializationMode()
        assert name in slave.messages_text(), slave.messages_text()
