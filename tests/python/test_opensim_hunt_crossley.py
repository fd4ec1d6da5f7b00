"""The FMU's OpenSim-compatible law pair (contact.normal_law = opensim_hertz, contact.friction_law
= opensim, the main job's defaults) against OpenSim 4.6's own HuntCrossleyForce: the Moco sphere
set on two free bodies (calcn, toes) put, sample by sample, in the poses and velocities of the
bundled trial's right foot; OpenSim's force on each sphere against the FMU's per-sphere normal and
friction outputs, and the torques OpenSim applies to the bodies against the FMU's segment moments
(which checks the contact point, δ/2 above the sphere's lowest point, where Simbody applies it)."""

from __future__ import annotations

import opensim as osim

import footcontact_opensim as fo
from opensim_spheres import OpenSimSpheres, compare, moco_parameters

fo.quiet_opensim()
FLOOR = -0.00757  # the main job's fitted floor: the trial's stances load the Moco spheres
# Measured over the trial: 2.5e-12 N per sphere force, 8.0e-13 N·m per segment moment (peak
# vertical 1264 N, 2937 samples in contact): rounding only; the tolerances leave room for other
# compilers and OpenSim builds, and sit far below any physics change.
TOLERANCE_N = 1e-10
TOLERANCE_NM = 1e-10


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


def test_fmu_opensim_law_equals_opensim_hunt_crossley_force(fmu_path, model_description, unzipdir, kinematics):
    p = moco_parameters()

    def hunt_crossley(name, sphere, floor):
        force = osim.HuntCrossleyForce()
        force.setName(name)
        force.addGeometry(sphere.getName())
        force.addGeometry(floor.getName())
        force.setStiffness(p["stiffness"])
        force.setDissipation(p["dissipation"])
        force.setStaticFriction(p["static_friction"])
        force.setDynamicFriction(p["dynamic_friction"])
        force.setViscousFriction(p["viscous_friction"])
        force.setTransitionVelocity(p["transition_velocity"])
        return force

    opensim = OpenSimSpheres(FLOOR, hunt_crossley)
    # The record: the sphere's body first (force, then torque about its origin), then ground's.
    labels = opensim.forces[0].getRecordLabels()
    labels = [labels.get(i) for i in range(labels.size())]
    assert len(labels) == 12 and labels[0].endswith(".calcn_r.force.X"), labels
    worst = compare(model_description, unzipdir, kinematics, fmu_parameters(p), opensim, TOLERANCE_N, TOLERANCE_NM)
    # The stances are in contact, not only the swing's tails, and the friction is exercised.
    assert worst["peak"] > 500.0 and worst["peak_friction"] > 50.0 and worst["in_contact"] > 2000, worst
