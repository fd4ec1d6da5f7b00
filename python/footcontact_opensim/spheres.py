"""A contact sphere set for a user's model, placed from its foot segments and sized to them.

The pattern is the one of OpenSim Moco's `example3DWalking` set (4 spheres on calcn: heel,
lateral rearfoot, lateral midfoot, medial midfoot; 2 on the toes: lateral, medial; radius
35 mm), which is defined on the Rajagopal subject's foot with its MTP joint 0.1788 m in front of
the calcn origin. For another foot:

- along the foot (x) and across it (z) the pattern is scaled by the ratio of the model's MTP
  distance (the toes frame's origin in the hindfoot frame, at the default pose) to the
  reference's: the hindfoot spheres keep their place relative to heel and MTP, the toes spheres
  theirs relative to the MTP (a foot's breadth grows with its length; the MTP distance is the one
  length every OpenSim foot model defines);
- the radius is scaled by the same ratio;
- the height (y in each segment frame) comes from the motion, not from the model: in flat-foot
  phases (the 20 % of the samples with the sole slowest, below 0.15 m/s: `flat_foot_samples`) each
  sphere centre is put one radius above the floor (median over those samples), so that the
  spheres touch the floor when the foot is flat, whatever the markers did to the foot's height.

Spheres are given in the right foot's frames (x anterior, y up, z lateral) as the FMU takes them;
`foot.side = 2` mirrors them for the left foot. The result is a parameter file (JSON,
`parameters.file` of the FMU, `spheres.preset = custom`) and the list format of
`moco_spheres_right()` for a forward co-simulation with OpenSim's own contact.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import moco_spheres_right

REFERENCE_MTP = np.array([0.1788, -0.002, 0.00108])  # the Moco set's foot: toes origin in calcn_r
FLAT_SPEED = 0.15  # m/s


def rotation_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) (w, x, y, z) -> rotation matrix (body to ground), shape (..., 3, 3)."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def mtp_in_hindfoot(model, hindfoot: str, toes: str) -> np.ndarray:
    """The toes frame's origin in the hindfoot frame at the model's default pose."""
    import opensim as osim

    state = model.initSystem()
    model.realizePosition(state)
    bodies = model.getBodySet()
    return bodies.get(toes).findStationLocationInAnotherFrame(state, osim.Vec3(0, 0, 0), bodies.get(hindfoot)).to_numpy()


def flat_foot_samples(hindfoot_inputs: np.ndarray, length: float = 0.2) -> np.ndarray:
    """Indices of the flat-foot samples: the 20 % with the slowest sole (the hindfoot origin's
    speed plus its angular speed times `length`, so that heel and toe rockers, which turn the foot
    about a slow point, are not taken), if that speed is below FLAT_SPEED."""
    speed = np.linalg.norm(hindfoot_inputs[:, 7:10], axis=1) + length * np.linalg.norm(hindfoot_inputs[:, 10:13], axis=1)
    k = max(1, int(0.2 * len(speed)))
    slow = np.argsort(speed)[:k]
    slow = slow[speed[slow] < FLAT_SPEED]
    if len(slow) < 5:
        raise ValueError(f"the motion has {len(slow)} flat-foot samples (sole slower than {FLAT_SPEED} m/s): "
                         "spheres cannot be placed from it")
    return np.sort(slow)


def place(model, hindfoot: str, toes: str, side: str, foot_inputs: np.ndarray, floor_height: float = 0.0) -> dict:
    """A sphere set for the foot of `hindfoot`/`toes` ({"spheres": [...], "scale", "mtp"}), in the
    right foot's frames. `foot_inputs`: (N, 26) FMU inputs of that foot over the motion."""
    mtp = mtp_in_hindfoot(model, hindfoot, toes)
    scale = float(np.linalg.norm(mtp[[0, 2]]) / np.linalg.norm(REFERENCE_MTP[[0, 2]]))
    mirror = np.array([1.0, 1.0, -1.0 if side == "l" else 1.0])  # to the right foot's frames and back
    flat = flat_foot_samples(foot_inputs[:, 0:13], length=0.2 * scale)
    out = []
    for s in moco_spheres_right():
        on_toes = s["body"].startswith("toes")
        radius = float(s["radius"]) * scale
        centre = np.array(s["location"], dtype=float) * np.array([scale, 0.0, scale])
        # Height: one radius above the floor in flat foot, in this segment's frame.
        seg = foot_inputs[flat, 13:26] if on_toes else foot_inputs[flat, 0:13]
        r = rotation_matrix(seg[:, 3:7])
        local = centre * mirror  # the point in this foot's own segment frame
        ground_y = seg[:, 1] + np.einsum("nj,j->n", r[:, 1, :], local)
        centre[1] = float(np.median((floor_height + radius - ground_y) / r[:, 1, 1]))
        out.append({"name": s["name"].replace("_r", ""), "body": "toes" if on_toes else "hindfoot",
                    "location": centre.tolist(), "radius": radius})
    return {"spheres": out, "scale": scale, "mtp_in_hindfoot": mtp.tolist(), "flat_foot_samples": int(len(flat))}


def fmu_parameters(spheres: list[dict]) -> dict:
    """The FMU's parameters of a sphere set (right foot's frames)."""
    p = {"spheres.preset": "custom", "spheres.count": len(spheres)}
    for i, s in enumerate(spheres, start=1):
        p[f"sphere[{i}].segment"] = 2 if s["body"] == "toes" else 1
        for a, v in zip("xyz", s["location"]):
            p[f"sphere[{i}].center.{a}"] = float(v)
        p[f"sphere[{i}].radius"] = float(s["radius"])
    return p


def write_parameter_file(path: Path, placed: dict, provenance: dict):
    path.write_text(json.dumps({
        "description": "contact spheres placed from the model's foot segments and the motion (footcontact_opensim.spheres)",
        "provenance": {**provenance, "scale": placed["scale"], "mtp_in_hindfoot": placed["mtp_in_hindfoot"],
                       "flat_foot_samples": placed["flat_foot_samples"]},
        "parameters": fmu_parameters(placed["spheres"]),
    }, indent=1))


def spheres_from_parameter_file(path: Path, bodies: tuple[str, str]) -> list[dict]:
    """A parameter file's sphere set in the list format of `moco_spheres_right()` (body names
    `bodies` = (hindfoot, toes)), for OpenSim's own contact in a forward co-simulation."""
    p = json.loads(Path(path).read_text())["parameters"]
    out = []
    for i in range(1, int(p["spheres.count"]) + 1):
        out.append({"name": f"sphere{i}", "body": bodies[int(p[f"sphere[{i}].segment"]) - 1],
                    "location": [p[f"sphere[{i}].center.{a}"] for a in "xyz"], "radius": p[f"sphere[{i}].radius"]})
    return out
