"""The FMU's OpenSim-compatible law pair (contact.normal_law = opensim_hertz, contact.friction_law
= opensim, the main job's defaults) against OpenSim 4.6's own HuntCrossleyForce: the Moco sphere
set on two free bodies (calcn, toes) put, sample by sample, in the poses and velocities of the
bundled trial's right foot; OpenSim's force on each sphere against the FMU's per-sphere normal and
friction outputs, and the torques OpenSim applies to the bodies against the FMU's segment moments
(which checks the contact point, δ/2 above the sphere's lowest point, where Simbody applies it)."""

from __future__ import annotations

import json

import numpy as np
import opensim as osim
from scipy.spatial.transform import Rotation

import footcontact_opensim as fo
from footcontact_testlib import OutputReader, Slave

fo.quiet_opensim()
FLOOR = -0.00757  # the main job's fitted floor: the trial's stances load the Moco spheres
# Measured over the trial: 2.5e-12 N per sphere force, 8.0e-13 N·m per segment moment (peak
# vertical 1264 N, 2937 samples in contact): rounding only; the tolerances leave room for other
# compilers and OpenSim builds, and sit far below any physics change.
TOLERANCE_N = 1e-10
TOLERANCE_NM = 1e-10
SEGMENTS = ("hindfoot", "toes")


def moco_parameters() -> dict:
    """The bundled Moco contact parameters (the FMU's defaults for the OpenSim law pair)."""
    p = json.loads(fo.SPHERES_FILE.read_text())["opensim_parameters"]
    return {
        "stiffness": p["stiffness_E_N_per_m2"],
        "dissipation": p["dissipation_s_per_m"],
        "static_friction": p["static_friction"],
        "dynamic_friction": p["dynamic_friction"],
        "viscous_friction": p["viscous_friction"],
        "transition_velocity": p["transition_velocity_m_per_s"],
    }


def fmu_parameters(p: dict) -> dict:
    return {
        "contact.normal_law": 3,  # opensim_hertz
        "contact.friction_law": 3,  # opensim
        "floor.height": FLOOR,
        "normal.opensim.stiffness": p["stiffness"],
        "normal.opensim.dissipation": p["dissipation"],
        "friction.opensim.static": p["static_friction"],
        "friction.opensim.dynamic": p["dynamic_friction"],
        "friction.opensim.viscous": p["viscous_friction"],
        "friction.opensim.transition_velocity": p["transition_velocity"],
    }


class OpenSimSpheres:
    """calcn and toes as free bodies of a bare OpenSim model, with the Moco spheres and one
    HuntCrossleyForce per sphere against a half-space at the floor height (one parameter set
    naming the sphere and the floor: the same E, c and friction on both surfaces)."""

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
            force = osim.HuntCrossleyForce()
            force.setName(f"contact_{s['name']}")
            force.addGeometry(s["name"])
            force.addGeometry("floor")
            force.setStiffness(p["stiffness"])
            force.setDissipation(p["dissipation"])
            force.setStaticFriction(p["static_friction"])
            force.setDynamicFriction(p["dynamic_friction"])
            force.setViscousFriction(p["viscous_friction"])
            force.setTransitionVelocity(p["transition_velocity"])
            model.addForce(force)
            self.forces.append(force)
            self.sphere_segments.append(segment)
        self.model = model
        self.state = model.initSystem()
        # The record: the sphere's body first (force, then torque about its origin), then ground's.
        labels = self.forces[0].getRecordLabels()
        labels = [labels.get(i) for i in range(labels.size())]
        assert len(labels) == 12 and labels[0].endswith(".calcn_r.force.X"), labels

    def loads(self, pose: dict) -> tuple[np.ndarray, dict]:
        """Per-sphere force on the sphere (ground axes, N) and per-segment torque about the body
        origin for pose[segment] = (p, q, v, w)."""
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


def test_fmu_opensim_law_equals_opensim_hunt_crossley_force(fmu_path, model_description, unzipdir, kinematics):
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
        worst_force = worst_moment = peak = peak_friction = 0.0
        in_contact = 0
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
            peak_friction = max(peak_friction, np.abs(forces[:, [0, 2]]).max())
            in_contact += bool(forces[:, 1].max() > 1.0)
            moments = row[4 * n_spheres:].reshape(2, 3)
            for j, s in enumerate(SEGMENTS):
                e = np.abs(moments[j] - torques[s]).max()
                assert e <= TOLERANCE_NM, (kinematics["time"][k], s, moments[j], torques[s])
                worst_moment = max(worst_moment, e)
        print(f"worst per-sphere force difference {worst_force:.3g} N, segment moment {worst_moment:.3g} N.m, "
              f"peak vertical {peak:.0f} N, peak friction component {peak_friction:.0f} N, {in_contact} samples in contact")
    # The stances are in contact, not only the swing's tails, and the friction is exercised.
    assert peak > 500.0 and peak_friction > 50.0 and in_contact > 2000, (peak, peak_friction, in_contact)
