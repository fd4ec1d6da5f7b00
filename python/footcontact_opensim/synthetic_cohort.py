"""A synthetic cohort built from the bundled trial, for `footcontact-cohort`: several subjects, each
with calibration and prediction trials that have force plates to judge against.

The repository has one measured subject. The cohort is made of transformations that keep the
trial a valid measurement:

- **subjects** are geometrically and dynamically similar copies of it (`similar.py`: every segment
  scaled by s, masses by s³, time by √s; the plates transform exactly: forces × s³, COPs × s, free
  moments × s⁴), one per scale factor;
- **mirrored walks**: the motion reflected across the sagittal plane (each `_r` coordinate takes
  its `_l` partner's values and back, the out-of-plane pelvis and lumbar coordinates and pelvis_tz
  change sign) and the plates with it (the two feet's columns exchanged; z components of forces and
  points negated; torques, being axial vectors, get x and y negated). The left leg's joint axes of
  the Rajagopal model are the right's mirrored, so equal coordinate values are mirror poses. The
  model's two sides are not exactly symmetric (its scale factors differ by side), so the mirrored
  plates match the mirrored motion's equations of motion only as well as the original's do
  (docs/cohort.md gives the body's total force against the plates' sum for both);
- **trials** are time windows of each walk, one per complete stance (right 1, left 1, right 2 of
  the original), with 0.12 s of swing either side so that the stance is complete in the window.

Per subject: the original walk's first right stance is the calibration trial (the project's rule:
calibrate on the first right stance, report on the others), the other five are predicted.

    footcontact-cohort-synthetic [--scales 0.85,0.9,...] [--out DIR]

writes DIR/<subject>/{model.osim, ik.mot, grf.mot, grf.xml, ik_mirrored.mot, grf_mirrored.mot,
grf_mirrored.xml} and DIR/manifest.csv (paths relative to it).
"""

from __future__ import annotations

import argparse
import csv
import re
from pathlib import Path

import numpy as np

from . import ROOT, quiet_opensim

# Stances of the bundled trial (grf_walk.mot, Fy > 20 N): right 0.267-1.0235 s, left 0.836-1.5895 s,
# right 1.4115-2.1675 s; windows with 0.12 s of swing either side (the motion runs 0-2.37 s).
WINDOWS = [("r1", "r", 0.15, 1.15), ("l1", "l", 0.72, 1.70), ("r2", "r", 1.30, 2.28)]
SCALES = [0.80, 0.85, 0.90, 0.95, 1.00, 1.05, 1.10, 1.15, 1.20]
# Coordinates whose sign flips under the reflection z -> -z (rotations about x or y, translation
# along z); every other coordinate keeps its value (bilateral ones move to the other side).
NEGATED = {"pelvis_list", "pelvis_rotation", "pelvis_tz", "lumbar_bending", "lumbar_rotation"}
SIDE = re.compile(r"_([rl])(?=$|_)")


def other_side(label: str) -> str:
    """knee_angle_r_beta -> knee_angle_l_beta, ground_force_l_vx -> ground_force_r_vx."""
    return SIDE.sub(lambda m: "_l" if m.group(1) == "r" else "_r", label)


def mirrored_table(source: Path, path: Path, sign):
    """`source` reflected: column c gets the values of other_side(c) times sign(c)."""
    import opensim as osim

    table = osim.TimeSeriesTable(str(source))
    labels = list(table.getColumnLabels())
    data = table.getMatrix().to_numpy()
    index = {c: j for j, c in enumerate(labels)}
    missing = [c for c in labels if other_side(c) not in index]
    if missing:
        raise ValueError(f"{source}: no mirror partner for {', '.join(missing)}")
    out_data = np.stack([sign(c) * data[:, index[other_side(c)]] for c in labels], axis=1)
    out = osim.TimeSeriesTable(table.getIndependentColumn(), osim.Matrix.createFromMat(np.ascontiguousarray(out_data)),
                               osim.StdVectorString(labels))
    for key in table.getTableMetaDataKeys():
        if key not in ("nRows", "nColumns"):
            out.addTableMetaDataString(key, table.getTableMetaDataAsString(key))
    osim.STOFileAdapter.write(out, str(path))


def coordinate_sign(label: str) -> float:
    return -1.0 if label in NEGATED else 1.0


def load_sign(label: str) -> float:
    """Plates' columns: force and point z negated, torque x and y negated (axial vector)."""
    if "_torque_" in label:
        return -1.0 if label[-1] in "xy" else 1.0
    return -1.0 if label.endswith("z") else 1.0


def mirror(directory: Path):
    """ik_mirrored.mot, grf_mirrored.mot, grf_mirrored.xml next to the walk in `directory`."""
    mirrored_table(directory / "ik.mot", directory / "ik_mirrored.mot", coordinate_sign)
    mirrored_table(directory / "grf.mot", directory / "grf_mirrored.mot", load_sign)
    xml = (directory / "grf.xml").read_text()
    (directory / "grf_mirrored.xml").write_text(xml.replace("<datafile>grf.mot</datafile>", "<datafile>grf_mirrored.mot</datafile>"))


def manifest_rows(scales) -> list[dict]:
    rows = []
    for s in scales:
        subject = f"s{round(100 * s):03d}"
        k = np.sqrt(s)  # Froude time scale
        for walk, motion, loads in (("walk", "ik.mot", "grf.xml"), ("mirrored", "ik_mirrored.mot", "grf_mirrored.xml")):
            for name, side, t0, t1 in WINDOWS:
                if walk == "mirrored":
                    side = "l" if side == "r" else "r"  # the mirror's stance is the other foot's
                role = "calibrate" if (walk, name) == ("walk", "r1") else "predict"
                rows.append({"trial": f"{subject}_{walk}_{name}", "subject": subject, "model": f"{subject}/model.osim",
                             "motion": f"{subject}/{motion}", "loads": f"{subject}/{loads}", "side": side, "role": role,
                             "start": f"{t0 * k:.4f}", "stop": f"{t1 * k:.4f}"})
    return rows


def make(scales, out: Path) -> Path:
    from . import similar

    quiet_opensim()
    out.mkdir(parents=True, exist_ok=True)
    for s in scales:
        d = out / f"s{round(100 * s):03d}"
        similar.make(s, d)
        mirror(d)
    rows = manifest_rows(scales)
    path = out / "manifest.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(prog="footcontact-cohort-synthetic", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scales", default=",".join(f"{s:g}" for s in SCALES), help="one subject per scale factor")
    ap.add_argument("--out", type=Path, default=ROOT / "target" / "cohort-synthetic")
    args = ap.parse_args(argv)
    try:
        scales = [float(x) for x in args.scales.split(",") if x.strip()]
    except ValueError:
        raise SystemExit(f"--scales {args.scales!r}: give factors, e.g. 0.9,1,1.1")
    if not scales or not all(0.3 < s < 3.0 for s in scales):
        raise SystemExit(f"--scales {args.scales}: expected factors between 0.3 and 3")
    path = make(scales, args.out)
    print(f"{len(manifest_rows(scales))} trials of {len(scales)} subjects: {path}")


if __name__ == "__main__":
    main()
