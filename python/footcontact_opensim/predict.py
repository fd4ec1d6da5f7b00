"""footcontact-predict: ground reactions and inverse dynamics without force plates, for an OpenSim
trial (model + IK motion), by dynamic consistency.

The body's equations of motion give the total external wrench (inverse dynamics with no external
load); two FootContact FMU instances, driven by the feet's kinematics, say how it is shared
between the feet and where each foot's centre of pressure lies (`distribution.py`: the
formulation). The predicted loads are written as an OpenSim ExternalLoads pair and OpenSim's
InverseDynamicsTool is run with them (and with the measured loads, when given, to compare).

    footcontact-predict [--model M.osim --motion ik.mot] [--loads grf.xml] [--out DIR] ...

Defaults: the bundled walking trial (data/walking-overground/opensim/) with its plates.
Method and file formats: docs/prediction.md.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from . import (IK_FILE, MODEL_FILE, OPENSIM_DIR, ROOT, SIDES, FMUFile, FootContactFMU, outputs_block, output,
               quiet_opensim, run_inverse_dynamics, write_external_loads)
from .distribution import GRAVITY, SolveSettings, distribute, progression_prior, walking_heading
from .kinematics import CoordinateSplines, disable_muscles, evaluate, inverse_dynamics, root_joint
from .spheres import fmu_parameters, place, write_parameter_file
from .trial import InputError, check_bodies, check_motion_covers, load_model, read_external_loads, read_motion

SAGITTAL = ["hip_flexion", "knee_angle", "ankle_angle"]
STANCE_THRESHOLD = 20.0  # N: stance and a defined COP, as the bundled data's README defines them
FLOOR_BRACKET = (-0.04, 0.02)  # m, the auto floor's search range
FOOT_OFFSET = 0.005  # m, how far each foot's floor may move from the common one (marker offsets: mm)


def default_fmu() -> Path:
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    return (target if target.is_absolute() else ROOT / target) / "fmu" / "FootContact.fmu"


def arguments() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="footcontact-predict", description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, default=MODEL_FILE, help="OpenSim model (.osim)")
    ap.add_argument("--motion", type=Path, default=IK_FILE, help="IK motion (.mot or .sto): coordinates over time")
    ap.add_argument("--loads", default=str(OPENSIM_DIR / "grf_walk.xml"),
                    help="measured ExternalLoads .xml to compare with ('none': no comparison)")
    ap.add_argument("--loads-data", type=Path, default=None, help="its data file (default: the one the .xml names)")
    ap.add_argument("--right", default="calcn_r,toes_r", help="the right foot's hindfoot and toes bodies")
    ap.add_argument("--left", default="calcn_l,toes_l", help="the left foot's hindfoot and toes bodies")
    ap.add_argument("--parameters", type=Path, default=None, help="FMU parameter file (JSON, parameters.file)")
    ap.add_argument("--spheres", choices=["fmu", "auto"], default="fmu",
                    help="contact spheres: the FMU's (its default, the Moco set, or the parameter file's), or 'auto': "
                         "placed from the model's feet and the motion (written as spheres_<side>.json)")
    ap.add_argument("--start", type=float, default=None, help="window start (s; default: the motion's)")
    ap.add_argument("--stop", type=float, default=None, help="window end (s; default: the motion's)")
    ap.add_argument("--floor-height", default="auto",
                    help="floor height (m) or 'auto': per foot, the height at which the contact's vertical force follows the body's total")
    ap.add_argument("--belt-velocity", type=float, default=0.0, help="treadmill belt velocity along X (m/s; negative for forward walking)")
    ap.add_argument("--rate", type=float, default=200.0, help="prediction rate (Hz; the kinematics carry nothing above the filter cut-off)")
    ap.add_argument("--cutoff", type=float, default=6.0, help="low-pass cut-off of the coordinates (Hz; 0: none)")
    ap.add_argument("--shear-prior", choices=["com", "contact"], default="com",
                    help="prior of each foot's tangential force: pointing at the centre of mass, or the contact's friction")
    ap.add_argument("--cop-prior", choices=["progression", "contact"], default="progression",
                    help="prior of each foot's COP: the contact's, or (a second pass) a heel-to-toe line in time over each stance")
    ap.add_argument("--leading-shear-weight", type=float, default=0.1,
                    help="γ: weight of the leading foot's shear prior relative to the trailing foot's (1: equal)")
    ap.add_argument("--moment-weight", type=float, default=1.0, help="w_M: the body's moment against the contact's COP")
    ap.add_argument("--fmu", type=Path, default=default_fmu())
    ap.add_argument("--out", type=Path, default=ROOT / "target" / "predict")
    ap.add_argument("--no-plot", action="store_true")
    return ap


def parse_feet(args) -> dict[str, tuple[str, str]]:
    feet = {}
    for side, text in (("r", args.right), ("l", args.left)):
        parts = [p.strip() for p in text.split(",")]
        if len(parts) != 2 or not all(parts):
            raise InputError(f"--{'right' if side == 'r' else 'left'} {text!r}: give the hindfoot and toes bodies, e.g. calcn_r,toes_r")
        feet[side] = (parts[0], parts[1])
    return feet


def check_file_inputs(args):
    if not args.fmu.is_file():
        raise InputError(f"{args.fmu}: FMU not found (build it: cargo run --release -p fmu_build)")
    if args.parameters is not None:
        if not args.parameters.is_file():
            raise InputError(f"{args.parameters}: parameter file not found")
        try:
            json.loads(args.parameters.read_text())["parameters"]
        except (ValueError, KeyError, TypeError) as e:
            raise InputError(f"{args.parameters}: not a parameter file (JSON with a 'parameters' object): {e}") from None
    if args.rate <= 0 or not np.isfinite(args.rate):
        raise InputError(f"--rate {args.rate}: must be a positive number")
    if not 0.0 < args.leading_shear_weight <= 1.0:
        raise InputError(f"--leading-shear-weight {args.leading_shear_weight}: must be in (0, 1]")


# The contact model ------------------------------------------------------------------------------


class Contact:
    """Both feet's FMU instances over the samples, at a floor height per foot."""

    def __init__(self, fmu: FMUFile, args, kin, spheres: dict | None = None):
        self.fmu, self.kin = fmu, kin
        self.parameters = {"floor.belt_velocity.x": args.belt_velocity}
        if args.parameters is not None:
            self.parameters["parameters.file"] = str(args.parameters.resolve())
        # Parameters set one by one win over the file's (the FMU's precedence).
        self.side_parameters = {s: fmu_parameters(spheres[s]["spheres"]) if spheres else {} for s in SIDES}

    def run(self, side: str, floor_height: float, every: int = 1) -> np.ndarray:
        times, inputs = self.kin.time[::every], self.kin.feet[side][::every]
        h = float(times[1] - times[0])
        try:
            slave = FootContactFMU(self.fmu, side, {**self.parameters, **self.side_parameters[side], "floor.height": floor_height},
                                   start_time=float(times[0]))
        except Exception as e:
            raise InputError(f"FMU parameters {self.parameters}: the FMU refused them: {e}") from None
        try:
            return np.array([slave.step(float(t), h, u) for t, u in zip(times, inputs)])
        finally:
            slave.free()

    def fit_floor(self, every: int) -> dict:
        """The floor height at which the feet's summed contact force follows the body's vertical
        total (least squares over the window; no force plate): first one height for both feet
        (the floor is one plane; a 4 mm grid, then a bounded scalar search), then per foot within
        ±FOOT_OFFSET of it (each foot's marker-based sole has its own offset; two passes, each
        foot with the other's force held). The bound keeps a foot in swing from being lowered onto
        the floor to explain the other's shortfall."""
        from scipy.optimize import minimize_scalar

        fy_total = self.kin.total_force[::every, 1]
        runs = [0]

        def fy(side, h):
            runs[0] += 1
            return output(self.run(side, h, every), "grf.force.y")

        def cost_common(h):
            return float(np.mean((sum(fy(s, h) for s in SIDES) - fy_total) ** 2))

        grid = np.arange(FLOOR_BRACKET[0], FLOOR_BRACKET[1] + 1e-12, 0.004)
        k = int(np.argmin([cost_common(h) for h in grid]))
        common = float(minimize_scalar(cost_common, bounds=(grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]), method="bounded",
                                       options={"xatol": 1e-5}).x)
        heights = {s: common for s in SIDES}
        force = {s: fy(s, common) for s in SIDES}
        for _ in range(2):
            for s in SIDES:
                other = sum(force[o] for o in SIDES if o != s)
                best = minimize_scalar(lambda h: float(np.mean((fy(s, h) + other - fy_total) ** 2)),
                                       bounds=(common - FOOT_OFFSET, common + FOOT_OFFSET), method="bounded", options={"xatol": 1e-5})
                heights[s] = float(best.x)
                force[s] = fy(s, heights[s])
        rms_ = float(np.sqrt(np.mean((sum(force.values()) - fy_total) ** 2)))
        return {"method": "auto: least squares of the feet's contact Fy against the body's total Fy (no plates), "
                          f"one height for both feet, then per foot within ±{1000 * FOOT_OFFSET:.0f} mm",
                "common_height_m": common, "height_m": heights, "rms_contact_vs_total_N": rms_, "fmu_runs": runs[0]}


# Comparison -------------------------------------------------------------------------------------


def rms(x) -> float:
    x = np.asarray(x)
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def stances(time: np.ndarray, fy: np.ndarray) -> list[tuple[float, float]]:
    """Intervals with fy > STANCE_THRESHOLD; those cut by the window's ends are kept, flagged."""
    on = np.concatenate([[False], fy > STANCE_THRESHOLD, [False]])
    edges = np.flatnonzero(np.diff(on.astype(int)))
    return [(float(time[a]), float(time[b - 1])) for a, b in zip(edges[::2], edges[1::2]) if b - a > 10]


def plate_covered(time, predicted_fy: dict, measured_fy: dict, min_duration=0.1) -> tuple[float, float]:
    """The part of the window in which every loaded foot is on a plate: a foot the prediction
    loads (> 20 N) for ≥ `min_duration` while its plate reads nothing is off the plates, and
    the window is cut there (the bundled trial's left foot before ~0.4 s and after ~1.98 s)."""
    a, b = float(time[0]), float(time[-1])
    mid = 0.5 * (a + b)
    dt = float(np.median(np.diff(time)))
    for side in predicted_fy:
        off = (predicted_fy[side] > 5 * STANCE_THRESHOLD) & (measured_fy[side] < STANCE_THRESHOLD)
        e = np.flatnonzero(np.diff(np.concatenate([[0], off.astype(int), [0]])))
        for start, stop in zip(e[::2], e[1::2]):
            if (stop - start) * dt < min_duration:
                continue
            if time[start] < mid:
                a = max(a, float(time[min(stop, len(time) - 1)]))
            else:
                b = min(b, float(time[start]))
    return a, b


def grf_figures(time, predicted, measured, window) -> dict:
    """Per foot and stance (measured Fy > 20 N, inside `window`): vertical RMS in N and % of the
    stance's measured peak, AP and ML RMS in N and % of their peak-to-peak, COP RMS (samples with
    both Fy > 20 N), free moment RMS."""
    out = {}
    for side in predicted:
        p, m = predicted[side], measured[side]
        sel_w = (time >= window[0]) & (time <= window[1])
        for k, (a, b) in enumerate(stances(time, m[:, 1]), start=1):
            sel = sel_w & (time >= a) & (time <= b)
            if sel.sum() < 10:
                continue
            cut = a < window[0] - 1e-9 or b > window[1] + 1e-9
            e = {"window_s": [float(time[sel][0]), float(time[sel][-1])], "partly_off_window": bool(cut)}
            for i, name, ref in ((1, "vertical", "peak"), (0, "ap", "p2p"), (2, "ml", "p2p")):
                err = rms(p["force"][sel, i] - m[sel, i])
                scale = m[sel, i].max() if ref == "peak" else np.ptp(m[sel, i])
                e[f"{name}_rms_N"] = err
                e[f"{name}_rms_pct_{ref}"] = 100 * err / scale
            both = sel & (m[:, 1] > STANCE_THRESHOLD) & (p["force"][:, 1] > STANCE_THRESHOLD)
            d = p["cop"][both][:, [0, 2]] - m[both][:, [3, 5]]
            e["cop_rms_cm"] = 100 * rms(np.linalg.norm(d, axis=1))
            e["cop_rms_ap_cm"], e["cop_rms_ml_cm"] = 100 * rms(d[:, 0]), 100 * rms(d[:, 1])
            e["free_moment_rms_Nm"] = rms(p["free_moment"][sel] - m[sel, 7])
            e["peak_vertical_N"] = {"predicted": float(p["force"][sel, 1].max()), "measured": float(m[sel, 1].max())}
            out[f"{side} stance {k}"] = e
    return out


def id_figures(id_m: dict, id_p: dict, mass: float, window, root_forces, root_moments) -> dict:
    t = id_m["time"]
    sel = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    out = {"window_s": list(window), "moment_rms_diff_Nm_per_kg": {}, "root_residuals_rms": {}}
    for side in SIDES:
        for j in SAGITTAL:
            col = f"{j}_{side}_moment"
            if col in id_m and col in id_p:
                out["moment_rms_diff_Nm_per_kg"][f"{j}_{side}"] = rms(id_p[col][sel] - id_m[col][sel]) / mass
    for col in root_forces + root_moments:
        out["root_residuals_rms"][col] = {"measured_loads": rms(id_m[col][sel]), "predicted_loads": rms(id_p[col][sel])}
    return out


# Outputs ----------------------------------------------------------------------------------------


def consistent_plates(measured: dict, total_force: np.ndarray) -> dict:
    """The diagnostic of what limits the moments: the plates' loads made dynamically consistent
    (the body's total force minus the plates' sum shared by the plates' vertical forces, at the
    plates' COPs). ID with these against ID with the plates is the moment difference that the
    body's total alone causes, whatever the split and the COPs."""
    fy = np.stack([np.maximum(measured[s][:, 1], 0.0) for s in SIDES], axis=1)
    share = fy / np.where(fy.sum(axis=1, keepdims=True) > 1.0, fy.sum(axis=1, keepdims=True), np.inf)
    gap = total_force - sum(measured[s][:, 0:3] for s in SIDES)
    rows = {}
    for k, s in enumerate(SIDES):
        r = measured[s].copy()
        r[:, 0:3] += share[:, k:k + 1] * gap
        rows[s] = r
    return rows


def write_consistent_plates(tmp: Path, times, rows: dict, feet) -> Path:
    xml = tmp / "grf_plates_consistent.xml"
    write_external_loads(tmp / "grf_plates_consistent.mot", xml, times, rows, name="plates_consistent",
                         bodies={s: feet[s][0] for s in SIDES}, relative_data_file=True)
    return xml


def load_rows(loads: dict) -> np.ndarray:
    """{force, cop, free_moment} -> the nine ExternalLoads columns: force, point, torque (0, τ, 0)."""
    n = len(loads["force"])
    torque = np.zeros((n, 3))
    torque[:, 1] = loads["free_moment"]
    return np.hstack([loads["force"], loads["cop"], torque])


def run_id(model, coordinates: Path, loads_xml: Path | None, t0: float, t1: float, out: Path) -> dict:
    """OpenSim's inverse dynamics of the (loaded) model, its model summary on stdout silenced."""
    with silenced_stdout():
        return run_inverse_dynamics(model, coordinates, loads_xml, t0, t1, out)


def has_ball_joints(model) -> bool:
    joints = model.getJointSet()
    return any(joints.get(i).getConcreteClassName() in ("BallJoint", "FreeJoint") for i in range(joints.getSize()))


def run_id_rows(model, splines, times, rows: dict, feet, coordinates: Path, loads_xml: Path, t0, t1, out: Path) -> dict:
    """Inverse dynamics with the loads `rows` ({side: (N, 9)}, also written as `loads_xml`):
    OpenSim's InverseDynamicsTool, or for a model with ball joints (whose speeds the tool takes as
    the rates of their coordinates) `kinematics.inverse_dynamics` on the same states as the
    prediction, written as the tool would."""
    if not has_ball_joints(model):
        return run_id(model, coordinates, loads_xml, t0, t1, out)
    cols = inverse_dynamics(model, splines, times, rows, {s: feet[s][0] for s in SIDES})
    write_table(out, cols)
    return cols


def write_table(path: Path, cols: dict):
    import opensim as osim

    names = [c for c in cols if c != "time"]
    table = osim.TimeSeriesTable(osim.StdVectorDouble(list(map(float, cols["time"]))),
                                 osim.Matrix.createFromMat(np.ascontiguousarray(np.stack([cols[c] for c in names], axis=1))),
                                 osim.StdVectorString(names))
    table.addTableMetaDataString("inDegrees", "no")
    osim.STOFileAdapter.write(table, str(path))


@contextlib.contextmanager
def silenced_stdout():
    """File descriptor 1 to /dev/null (OpenSim's C++ writes there directly)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def write_coordinates(path: Path, names, time, q):
    """Filtered coordinates (rad, m) for OpenSim's tools."""
    import opensim as osim

    table = osim.TimeSeriesTable(osim.StdVectorDouble(list(map(float, time))), osim.Matrix.createFromMat(np.ascontiguousarray(q)),
                                 osim.StdVectorString(list(names)))
    table.addTableMetaDataString("inDegrees", "no")
    osim.STOFileAdapter.write(table, str(path))


# The trial CSV's columns: those of data/walking-overground/foot_kinematics_right.csv (the FMU's
# 26 inputs in their order: calcn_px ... calcn_wz, toes_px ... toes_wz) and of its grf_right.csv.
KIN_COLUMNS = [f"{seg}_{q}{c}" for seg in ("calcn", "toes") for q, comps in (("p", "xyz"), ("q", "wxyz"), ("v", "xyz"), ("w", "xyz"))
               for c in comps]
GRF_COLUMNS = ["Fx", "Fy", "Fz", "COPx", "COPy", "COPz", "Mfree"]


def write_kinematics_csv(path: Path, time, inputs: np.ndarray, loads: np.ndarray | None):
    """One foot's segment kinematics (the FMU's 26 inputs) and, when measured, its ground reaction:
    the trial file of footcontact-identify (KIN_COLUMNS, GRF_COLUMNS)."""
    names = ["time"] + KIN_COLUMNS
    cols = [time[:, None], inputs]
    if loads is not None:
        names += GRF_COLUMNS
        cols.append(np.hstack([loads[:, 0:6], loads[:, 7:8]]))
    np.savetxt(path, np.hstack(cols), delimiter=",", header=",".join(names), comments="", fmt="%.9g")


def plots(out: Path, time, predicted, measured, id_m, id_p, mass, window) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    fig, axes = plt.subplots(4, 2, figsize=(11, 10), sharex=True)
    for c, side in enumerate(SIDES):
        for r, (i, name) in enumerate(((1, "vertical"), (0, "anterior-posterior"), (2, "medio-lateral"))):
            ax = axes[r, c]
            if measured is not None:
                ax.plot(time, measured[side][:, i], "k", lw=1, label="force plate")
            ax.plot(time, predicted[side]["force"][:, i], "C3", lw=1, label="predicted")
            ax.set_ylabel(f"{name} GRF {side} (N)")
        ax = axes[3, c]
        ax.plot(time, predicted[side]["free_moment"], "C3", lw=1)
        if measured is not None:
            ax.plot(time, measured[side][:, 7], "k", lw=1)
        ax.set_ylabel(f"free moment {side} (N·m)")
        ax.set_xlabel("time (s)")
        for ax in axes[:, c]:
            ax.axvspan(*window, color="0.93", zorder=-1)
    axes[0, 0].legend(fontsize=8)
    files.append(save(fig, out / "grf.png"))

    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for c, side in enumerate(SIDES):
        on = predicted[side]["force"][:, 1] > STANCE_THRESHOLD
        for r, (i, name) in enumerate(((0, "x (forward)"), (2, "z (right)"))):
            ax = axes[r, c]
            if measured is not None:
                m_on = measured[side][:, 1] > STANCE_THRESHOLD
                ax.plot(time[m_on], measured[side][m_on, 3 + i], "k.", ms=1.5, label="force plate")
            ax.plot(time[on], predicted[side]["cop"][on, i], "C3.", ms=1.5, label="predicted")
            ax.set_ylabel(f"COP {name} {side} (m)")
        axes[1, c].set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=8, markerscale=5)
    files.append(save(fig, out / "cop.png"))

    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for c, side in enumerate(SIDES):
        for r, j in enumerate(SAGITTAL):
            ax = axes[r, c]
            col = f"{j}_{side}_moment"
            if id_m is not None and col in id_m:
                ax.plot(id_m["time"], id_m[col] / mass, "k", lw=1, label="ID, measured loads")
            if col in id_p:
                ax.plot(id_p["time"], id_p[col] / mass, "C3", lw=1, label="ID, predicted loads")
            ax.set_ylabel(f"{j}_{side} (N·m/kg)")
            ax.axvspan(*window, color="0.93", zorder=-1)
        axes[-1, c].set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=8)
    files.append(save(fig, out / "moments.png"))
    return files


def save(fig, path: Path) -> str:
    import matplotlib.pyplot as plt

    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.06, top=0.98, wspace=0.25, hspace=0.12)  # tight_layout costs 1 s a figure
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path.name


# The command ------------------------------------------------------------------------------------


def predict(args) -> dict:
    """The whole prediction into `args.out` (written to a temporary directory next to it first, then
    moved in: the outputs appear complete or not at all)."""
    import opensim as osim

    wall = time.perf_counter()
    quiet_opensim()
    feet = parse_feet(args)
    check_file_inputs(args)
    model = load_model(args.model)
    check_bodies(model, args.model, feet)
    motion = read_motion(args.motion, model)
    window = (float(motion.time[0]) if args.start is None else args.start, float(motion.time[-1]) if args.stop is None else args.stop)
    check_motion_covers(motion, model, feet, window)
    measured_loads = None
    if str(args.loads).lower() != "none":
        measured_loads = read_external_loads(Path(args.loads), args.loads_data, feet)
    if args.floor_height != "auto":
        try:
            floor_given = float(args.floor_height)
        except ValueError:
            raise InputError(f"--floor-height {args.floor_height!r}: give a height in m or 'auto'") from None

    timings = {}
    t = time.perf_counter()
    model = disable_muscles(model)
    mass = model.getTotalMass(model.initSystem())
    splines = CoordinateSplines(model, motion, args.cutoff)
    n = int(np.floor((window[1] - window[0]) * args.rate + 1e-9)) + 1
    times = window[0] + np.arange(n) / args.rate
    kin = evaluate(model, splines, times, feet)
    timings["kinematics_and_total_wrench"] = time.perf_counter() - t

    t = time.perf_counter()
    fmu = FMUFile.open(args.fmu)
    try:
        spheres = None
        if args.spheres == "auto":
            try:
                spheres = {s: place(model, *feet[s], s, kin.feet[s], 0.0 if args.floor_height == "auto" else floor_given) for s in SIDES}
            except ValueError as e:
                raise InputError(f"{args.motion}: {e}") from None
        contact = Contact(fmu, args, kin, spheres)
        every = max(1, int(round(args.rate / 100.0)))
        if args.floor_height == "auto":
            floor = contact.fit_floor(every)
        else:
            floor = {"method": "given", "height_m": {s: floor_given for s in SIDES}}
        raw = {s: contact.run(s, floor["height_m"][s]) for s in SIDES}
    finally:
        # FMPy extracts the FMU into a new temporary directory per open: a cohort of trials
        # run in one worker process would otherwise leave one behind per trial.
        shutil.rmtree(fmu.unzipdir, ignore_errors=True)
    timings["contact_fmu"] = time.perf_counter() - t

    t = time.perf_counter()
    settings = SolveSettings(body_weight=mass * GRAVITY, shear_prior=args.shear_prior, w_moment=args.moment_weight,
                             leading_shear_weight=args.leading_shear_weight)
    prediction = {s: {"force": outputs_block(raw[s], "grf.force"), "cop": outputs_block(raw[s], "grf.cop"),
                      "free_moment": output(raw[s], "grf.free_moment")} for s in SIDES}
    heading = walking_heading(times, kin.com, args.belt_velocity)
    loads = distribute(kin.total_force, kin.total_moment, prediction, settings, com=kin.com, heading=heading)
    if args.cop_prior == "progression":
        loads = distribute(kin.total_force, kin.total_moment, progression_prior(times, loads, prediction, STANCE_THRESHOLD), settings,
                           com=kin.com, heading=heading)
    timings["distribution"] = time.perf_counter() - t

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        t = time.perf_counter()
        write_external_loads(tmp / "grf_predicted.mot", tmp / "grf_predicted.xml", times, {s: load_rows(loads[s]) for s in SIDES},
                             bodies={s: feet[s][0] for s in SIDES}, relative_data_file=True)
        coordinates = tmp / "coordinates_filtered.sto"
        write_coordinates(coordinates, kin.coordinate_names, times, kin.q)
        id_p = run_id_rows(model, splines, times, {s: load_rows(loads[s]) for s in SIDES}, feet, coordinates, tmp / "grf_predicted.xml",
                           window[0], window[1], tmp / "id_predicted.sto")
        measured, id_m = None, None
        if measured_loads is not None:
            measured = {s: np.stack([np.interp(times, measured_loads.time, measured_loads.feet[s][:, j]) for j in range(9)], axis=1) for s in SIDES}
            ext = osim.ExternalLoads(str(measured_loads.xml), True)
            ext.setDataFileName(str(measured_loads.data.resolve()))
            ext.printToXML(str(tmp / "grf_measured.xml"))
            id_m = run_id_rows(model, splines, times, measured, feet, coordinates, tmp / "grf_measured.xml", window[0], window[1],
                               tmp / "id_measured.sto")
            plates_c = consistent_plates(measured, kin.total_force)
            id_c = run_id_rows(model, splines, times, plates_c, feet, coordinates, write_consistent_plates(tmp, times, plates_c, feet),
                               window[0], window[1],
                               tmp / "id_plates_consistent.sto")
        for s in SIDES if spheres else ():
            write_parameter_file(tmp / f"spheres_{s}.json", spheres[s], {"model": str(args.model), "motion": str(args.motion),
                                                                        "hindfoot": feet[s][0], "toes": feet[s][1], "side": s})
        for s in SIDES:
            write_kinematics_csv(tmp / f"foot_trial_{s}.csv", times, kin.feet[s], None if measured is None else measured[s])
        timings["opensim_id_and_files"] = time.perf_counter() - t

        summary = {
            "command": "footcontact-predict " + " ".join(getattr(args, "argv", [])),
            "model": str(args.model), "motion": str(args.motion), "loads": None if measured_loads is None else str(measured_loads.xml),
            "feet": feet, "window_s": list(window), "rate_Hz": args.rate, "samples": n, "cutoff_Hz": args.cutoff,
            "model_mass_kg": mass, "coordinates_not_in_motion": splines.missing,
            "spheres": "FMU (default or parameter file)" if spheres is None else {s: spheres[s] for s in SIDES},
            "floor": floor, "settings": {**{k: getattr(settings, k) for k in settings.__dataclass_fields__}, "cop_prior": args.cop_prior},
        }
        root_forces, root_moments = root_columns(model)
        summary["total_force_kept_N_rms"] = rms(sum(loads[s]["force"] for s in SIDES) - kin.total_force)
        if measured is not None:
            covered = plate_covered(times, {s: loads[s]["force"][:, 1] for s in SIDES}, {s: measured[s][:, 1] for s in SIDES})
            summary["plate_covered_window_s"] = list(covered)
            summary["grf"] = grf_figures(times, loads, measured, covered)
            summary["id"] = id_figures(id_m, id_p, mass, covered, root_forces, root_moments)
            summary["limit_plates_with_the_body_total"] = id_figures(id_m, id_c, mass, covered, root_forces, root_moments)
            summary["limit_plates_with_the_body_total"]["grf"] = grf_figures(
                times, {s: {"force": plates_c[s][:, 0:3], "cop": plates_c[s][:, 3:6], "free_moment": plates_c[s][:, 7]} for s in SIDES},
                measured, covered)
            summary["total_vs_plates_rms_N"] = {
                a: rms((kin.total_force[:, i] - sum(measured[s][:, i] for s in SIDES))[(times >= covered[0]) & (times <= covered[1])])
                for i, a in enumerate("xyz")}
        else:
            summary["id"] = {"root_residuals_rms": {c: {"predicted_loads": rms(id_p[c])} for c in root_forces + root_moments}}
        files = [] if args.no_plot else plots(tmp, times, loads, measured, id_m, id_p, mass,
                                              summary.get("plate_covered_window_s", window))
        summary["figures"] = files
        timings["total"] = time.perf_counter() - wall
        summary["wall_time_s"] = timings
        (tmp / "summary.json").write_text(json.dumps(summary, indent=1))
        out.mkdir(parents=True, exist_ok=True)
        for f in sorted(tmp.iterdir()):
            os.replace(f, out / f.name)
        summary["files"] = sorted(f.name for f in out.iterdir())
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return summary


def root_columns(model) -> tuple[list[str], list[str]]:
    """The ID output's columns of the root joint's coordinates: translational ones (`<c>_force`),
    rotational ones (`<c>_moment`)."""
    joint, _ = root_joint(model)
    coords = [joint.get_coordinates(k) for k in range(6)]
    return ([f"{c.getName()}_force" for c in coords if c.getMotionType() == 2],
            [f"{c.getName()}_moment" for c in coords if c.getMotionType() != 2])


def report_lines(summary: dict) -> list[str]:
    lines = []
    for label, e in summary.get("grf", {}).items():
        lines.append(
            f"{label} ({e['window_s'][0]:.3f}-{e['window_s'][1]:.3f} s{', cut by the window' if e['partly_off_window'] else ''}): "
            f"vertical RMS {e['vertical_rms_N']:.1f} N ({e['vertical_rms_pct_peak']:.1f} % of peak), "
            f"AP {e['ap_rms_N']:.1f} N ({e['ap_rms_pct_p2p']:.1f} % p2p), ML {e['ml_rms_N']:.1f} N ({e['ml_rms_pct_p2p']:.1f} % p2p), "
            f"COP {e['cop_rms_cm']:.2f} cm, free moment {e['free_moment_rms_Nm']:.2f} N·m")
    ident = summary.get("id", {})
    if "moment_rms_diff_Nm_per_kg" in ident:
        d = ident["moment_rms_diff_Nm_per_kg"]
        lines.append("sagittal moment RMS difference vs ID with measured loads (N·m/kg): "
                     + ", ".join(f"{k} {v:.3f}" for k, v in d.items()))
    res = ident.get("root_residuals_rms", {})
    if res:
        lines.append("root residual RMS, predicted loads (measured loads): "
                     + ", ".join(f"{k} {v['predicted_loads']:.1f}" + (f" ({v['measured_loads']:.1f})" if "measured_loads" in v else "")
                                 for k, v in res.items()))
    lim = summary.get("limit_plates_with_the_body_total", {})
    if lim:
        lines.append("limit, the plates' split and COPs with the body's total force: moment RMS difference (N·m/kg) "
                     + ", ".join(f"{k} {v:.3f}" for k, v in lim["moment_rms_diff_Nm_per_kg"].items()) + "; force RMS "
                     + ", ".join(f"{k} vertical {e['vertical_rms_pct_peak']:.1f} %, AP {e['ap_rms_pct_p2p']:.1f} %, ML {e['ml_rms_pct_p2p']:.1f} %"
                                 for k, e in lim["grf"].items()))
    if "total_vs_plates_rms_N" in summary:
        lines.append("body's total force vs the plates' sum, RMS (N): " + ", ".join(f"{k} {v:.1f}" for k, v in summary["total_vs_plates_rms_N"].items()))
    fl = summary["floor"]["height_m"]
    lines.append(f"floor ({summary['floor']['method'].split(':')[0]}): right {1000 * fl['r']:.2f} mm, left {1000 * fl['l']:.2f} mm")
    w = summary["wall_time_s"]
    lines.append("wall time (s): " + ", ".join(f"{k} {v:.2f}" for k, v in w.items()))
    for f in summary.get("figures", []):
        lines.append(f"figure: {f}")
    return lines


def main(argv=None) -> int:
    args = arguments().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    try:
        summary = predict(args)
    except InputError as e:
        print(f"footcontact-predict: error: {e}", file=sys.stderr)
        return 2
    for line in report_lines(summary):
        print(line)
    print(f"outputs: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
