"""A second, honest test case from the bundled trial: the same walk by a geometrically and
dynamically similar subject.

Every segment is scaled by s in all three directions (OpenSim's `Model.scale`, masses to s³ times
the total, so inertias scale by s⁵; joint offsets and the knee's translation functions scale
with their bodies); the motion keeps its angles, its translations scale by s and its time by √s
(Froude similarity: accelerations, hence gravity's share, are unchanged). The equations of motion
are then those of the original scaled exactly: ground reaction forces scale by s³, centres of
pressure by s, free moments by s⁴. So the transformed force plates are the measured loads of the
new trial, and nothing in the tool knows the case was derived. Its foot is not the Moco set's:
its sphere set must come from the model (`footcontact-predict --spheres auto`).

    python -m footcontact_opensim.similar --scale 0.85 --out DIR

writes DIR/model.osim, DIR/ik.mot, DIR/grf.mot, DIR/grf.xml.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from . import GRF_FILE, IK_FILE, MODEL_FILE, OPENSIM_DIR, ROOT, quiet_opensim


def scaled_model(scale: float, path: Path):
    import opensim as osim

    model = osim.Model(str(MODEL_FILE))
    state = model.initSystem()
    mass = model.getTotalMass(state)
    scales = osim.ScaleSet()
    bodies = model.getBodySet()
    for i in range(bodies.getSize()):
        sc = osim.Scale()
        sc.setSegmentName(bodies.get(i).getName())
        sc.setScaleFactors(osim.Vec3(scale, scale, scale))
        sc.setApply(True)
        scales.cloneAndAppend(sc)
    model.scale(state, scales, True, scale ** 3 * mass)
    model.setName(f"{model.getName()}_scaled_{scale:g}")
    model.printToXML(str(path))


def scaled_table(source: Path, path: Path, scale: float, column_scale):
    """`source` with time × √s and each column multiplied by `column_scale(label)`."""
    import opensim as osim

    table = osim.TimeSeriesTable(str(source))
    labels = list(table.getColumnLabels())
    data = table.getMatrix().to_numpy()
    time = np.array(table.getIndependentColumn()) * np.sqrt(scale)
    factors = np.array([column_scale(label) for label in labels])
    out = osim.TimeSeriesTable(osim.StdVectorDouble(time.tolist()), osim.Matrix.createFromMat(np.ascontiguousarray(data * factors)),
                               osim.StdVectorString(labels))
    for key in table.getTableMetaDataKeys():
        if key not in ("nRows", "nColumns"):
            out.addTableMetaDataString(key, table.getTableMetaDataAsString(key))
    osim.STOFileAdapter.write(out, str(path))


def make(scale: float, out: Path) -> dict:
    import opensim as osim

    quiet_opensim()
    out.mkdir(parents=True, exist_ok=True)
    scaled_model(scale, out / "model.osim")
    model = osim.Model(str(MODEL_FILE))
    coords = model.getCoordinateSet()
    translational = {coords.get(i).getName() for i in range(coords.getSize()) if coords.get(i).getMotionType() == 2}
    scaled_table(IK_FILE, out / "ik.mot", scale, lambda c: scale if c in translational else 1.0)

    def grf_scale(label: str) -> float:
        if "_torque_" in label:
            return scale ** 4
        if "_force_" in label and label[-2] == "p":
            return scale
        return scale ** 3

    scaled_table(GRF_FILE, out / "grf.mot", scale, grf_scale)
    xml = (OPENSIM_DIR / "grf_walk.xml").read_text().replace("<datafile>grf_walk.mot</datafile>", "<datafile>grf.mot</datafile>")
    (out / "grf.xml").write_text(xml)
    return {"scale": scale, "files": [str(out / n) for n in ("model.osim", "ik.mot", "grf.mot", "grf.xml")]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scale", type=float, default=0.85)
    ap.add_argument("--out", type=Path, default=ROOT / "target" / "similar")
    args = ap.parse_args(argv)
    if not (0.3 < args.scale < 3.0):
        raise SystemExit(f"--scale {args.scale}: expected a factor between 0.3 and 3")
    for f in make(args.scale, args.out)["files"]:
        print(f)


if __name__ == "__main__":
    main()
