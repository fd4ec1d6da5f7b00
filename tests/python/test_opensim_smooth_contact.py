"""The FMU's smooth contact law pair (contact.normal_law = smooth, contact.friction_law = smooth)
against OpenSim 4.6's own SmoothSphereHalfSpaceForce: the Moco sphere set on two free bodies
(calcn, toes) put, sample by sample, in the poses and velocities of the bundled trial's right
foot; OpenSim's force on each sphere against the FMU's per-sphere normal and friction outputs,
and the torques OpenSim applies to the bodies against the FMU's segment moments (which checks
the contact point OpenSim applies the force at)."""

from __future__ import annotations

import opensim as osim
import pytest

import footcontact_opensim as fo
from footcontact_testlib import Slave
from opensim_spheres import OpenSimSpheres, compare, moco_parameters

fo.quiet_opensim()
FLOOR = -0.00757  # a floor height at which the trial's stances load the Moco spheres
TOLERANCE_N = 1e-2  # OpenSim's force per sphere, N (the requirement)


def smooth_parameters() -> dict:
    """The bundled Moco contact parameters, under OpenSim's property names (smoothing at OpenSim's defaults)."""
    return {**moco_parameters(), "constant_contact_force": 1e-5, "hertz_smoothing": 300.0, "hunt_crossley_smoothing": 50.0}


def fmu_parameters(p: dict) -> dict:
    normal = ("stiffness", "dissipation", "constant_contact_force", "hertz_smoothing", "hunt_crossley_smoothing")
    friction = ("static_friction", "dynamic_friction", "viscous_friction", "transition_velocity")
    out = {"contact.normal_law": 4, "contact.friction_law": 5, "floor.height": FLOOR}
    out.update({f"normal.smooth.{k}": p[k] for k in normal})
    out.update({f"friction.smooth.{k}": p[k] for k in friction})
    return out


def test_fmu_smooth_law_equals_opensim_smooth_sphere_half_space_force(fmu_path, model_description, unzipdir, kinematics):
    p = smooth_parameters()

    def smooth(name, sphere, floor):
        force = osim.SmoothSphereHalfSpaceForce(name, sphere, floor)
        for key, value in p.items():
            getattr(force, f"set_{key}")(value)
        return force

    worst = compare(model_description, unzipdir, kinematics, fmu_parameters(p), OpenSimSpheres(FLOOR, smooth), TOLERANCE_N, TOLERANCE_N * 0.1)
    assert worst["peak"] > 500.0  # the stances are in contact, not only the swing's tails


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
