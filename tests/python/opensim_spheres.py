"""The Moco sphere set on two free bodies (calcn, toes) of a bare OpenSim model, with one OpenSim
contact force per sphere against a floor half-space: the reference the FMU's OpenSim-compatible
law pairs are compared with, sample by sample, in the poses and velocities of the bundled trial's
right foot (tests/python/test_opensim_hunt_crossley.py, test_opensim_smooth_contact.py)."""

from __future__ import annotations

import json
from typing import Callable

import numpy as np
import opensim as osim
from scipy.spatial.transform import Rotation

import footcontact_opensim as fo

SEGMENTS = ("hindfoot", "toes")
PREFIX = {"hindfoot": "calcn", "toes": "toes"}
COLUMNS = {"position": "p", "orientation": "q", "velocity": "v", "angular_velocity": "w"}


def moco_parameters() -> dict:
    """The bundled Moco contact parameters, under OpenSim's property names."""
    p = json.loads(fo.SPHERES_FILE.read_text())["opensim_parameters"]
    return {
        "stiffness": p["stiffness_E_N_per_m2"],
        "dissipation": p["dissipation_s_per_m"],
        "static_friction": p["static_friction"],
        "dynamic_friction": p["dynamic_friction"],
        "viscous_friction": p["viscous_friction"],
        "transition_velocity": p["transition_velocity_m_per_s"],
    }


def input_column(name: str) -> str:
    """The trial's column of an FMU segment input (hindfoot.position.x -> calcn_px)."""
    segment, quantity, component = name.split(".")
    return f"{PREFIX[segment]}_{COLUMNS[quantity]}{component}"


def pose(kinematics: dict, k: int) -> dict:
    """pose[segment] = (p, q, v, w) at sample k."""
    return {s: tuple(np.array([kinematics[f"{PREFIX[s]}_{c}{a}"][k] for a in ("xyz" if c != "q" else "wxyz")]) for c in "pqvw") for s in SEGMENTS}


class OpenSimSpheres:
    """`make_force(name, sphere, floor)` gives the OpenSim force of one sphere (its geometry
    added to the model already)."""

    def __init__(self, floor_height: float, make_force: Callable):
        model = osim.Model()
        model.setGravity(osim.Vec3(0, 0, 0))
        self.bodies, self.joints = {}, {}
        for segment, name in (("hindfoot", "calcn_r"), ("toes", "toes_r")):
            body = osim.Body(name, 1.0, osim.Vec3(0), osim.Inertia(0.01, 0.01, 0.01))
            model.addBody(body)
            joint = osim.FreeJoint(f"{name}_free", model.getGround(), body)
            model.addJoint(joint)
            self.bodies[segment], self.joints[segment] = body, joint
        floor = osim.ContactHalfSpace(osim.Vec3(0, floor_height, 0), osim.Vec3(0, 0, -np.pi / 2), model.getGround(), "floor")
        model.addContactGeometry(floor)
        self.forces, self.sphere_segments = [], []
        for s in fo.moco_spheres_right():
            segment = "hindfoot" if s["body"].startswith("calcn") else "toes"
            sphere = osim.ContactSphere(s["radius"], osim.Vec3(*s["location"]), self.bodies[segment], s["name"])
            model.addContactGeometry(sphere)
            force = make_force(f"contact_{s['name']}", sphere, floor)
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
            coordinates = list(Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_euler("XYZ")) + list(p)
            speeds = np.concatenate([w, v])
            joint = self.joints[segment]
            for i in range(6):
                joint.get_coordinates(i).setValue(self.state, coordinates[i], False)
                joint.get_coordinates(i).setSpeedValue(self.state, float(speeds[i]))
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


def compare(model_description, unzipdir, kinematics, fmu_parameters: dict, opensim: OpenSimSpheres, force_tolerance: float, moment_tolerance: float) -> dict:
    """Steps the FMU (with `fmu_parameters` set at initialisation) through every sample of the
    trial, compares its per-sphere forces and segment moments with OpenSim's at each one (asserting
    the tolerances, N and N·m) and returns the worst differences and how loaded the trial was."""
    from footcontact_testlib import OutputReader, Slave

    n_spheres = len(opensim.forces)
    names = [f"sphere[{i}].{q}" for i in range(1, n_spheres + 1) for q in ("normal_force", "friction.x", "friction.y", "friction.z")]
    names += [f"{s}.moment.{a}" for s in SEGMENTS for a in "xyz"]
    inputs = [v for v in model_description.modelVariables if v.causality == "input" and v.name.split(".")[0] in SEGMENTS]
    worst = {"force": 0.0, "moment": 0.0, "peak": 0.0, "peak_friction": 0.0, "in_contact": 0}
    with Slave(model_description, unzipdir) as slave:
        fmu = slave.fmu
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        for name, value in fmu_parameters.items():
            (fmu.setInteger if isinstance(value, int) else fmu.setReal)([slave.vr(name)], [value])
        fmu.exitInitializationMode()
        reader = OutputReader(slave, names)
        input_vrs = [v.valueReference for v in inputs]
        for k in range(len(kinematics["time"])):
            fmu.setReal(input_vrs, [float(kinematics[input_column(v.name)][k]) for v in inputs])
            row = reader.read()
            forces, torques = opensim.loads(pose(kinematics, k))
            # The FMU's sphere force: the normal force along the floor normal (Y up) plus the friction vector.
            ours = row[: 4 * n_spheres].reshape(n_spheres, 4)
            ours = ours[:, 1:] + np.outer(ours[:, 0], [0.0, 1.0, 0.0])
            err = np.abs(ours - forces).max()
            assert err <= force_tolerance, (kinematics["time"][k], ours, forces)
            worst["force"] = max(worst["force"], err)
            worst["peak"] = max(worst["peak"], forces[:, 1].sum())
            worst["peak_friction"] = max(worst["peak_friction"], np.abs(forces[:, [0, 2]]).max())
            worst["in_contact"] += bool(forces[:, 1].max() > 1.0)
            moments = row[4 * n_spheres:].reshape(2, 3)
            for j, s in enumerate(SEGMENTS):
                e = np.abs(moments[j] - torques[s]).max()
                assert e <= moment_tolerance, (kinematics["time"][k], s, moments[j], torques[s])
                worst["moment"] = max(worst["moment"], e)
    print(f"worst per-sphere force difference {worst['force']:.3g} N, segment moment {worst['moment']:.3g} N.m, "
          f"peak vertical {worst['peak']:.0f} N, peak friction component {worst['peak_friction']:.0f} N, {worst['in_contact']} samples in contact")
    return worst
