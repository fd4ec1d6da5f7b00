"""footcontact-inverse-dynamics: workflow 1, inverse dynamics of the bundled walking trial without
force plates.

The IK motion is played through the subject's OpenSim model; at every force-plate sample the
calcn/toes kinematics of both feet drive two FootContact FMU instances (FMPy FMU2Slave); their
ground reactions are written as an OpenSim ExternalLoads pair (grf_predicted.mot/.xml, the
columns and conventions of grf_walk.mot); OpenSim's InverseDynamicsTool then runs twice, with
the measured and with the predicted loads, on the same filtered coordinates.

Floor height: the force plates' surface is y = 0, but the marker-based foot kinematics put the
sole 5-9 mm above it in mid-stance (data README). One floor offset is fitted on the right foot's
stance 1 only (vertical GRF RMS, as `footcontact walk` does); right stance 2 and the left stance
are held out and reported separately. `--floor-height H` uses a given value instead.

    footcontact-inverse-dynamics [--out DIR] [--start T0 --stop T1] [--floor-height H]
        [--no-plot] [--fmu FILE]

Writes DIR (default target/opensim/inverse_dynamics/): grf_predicted.mot/.xml, grf_measured.xml,
coordinates_filtered.sto, id_measured.sto, id_predicted.sto, summary.json, id.png and
pelvis_residuals.png (not with --no-plot).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import footcontact_opensim as fo
from .predict import SAGITTAL, STANCE_THRESHOLD, default_fmu, rms

PROG = "footcontact-inverse-dynamics"
PELVIS_FORCES = ["pelvis_tx_force", "pelvis_ty_force", "pelvis_tz_force"]
PELVIS_MOMENTS = ["pelvis_tilt_moment", "pelvis_list_moment", "pelvis_rotation_moment"]
FIT_BRACKET = (-0.03, 0.01)  # m


def stances(time: np.ndarray, fy: np.ndarray) -> list[tuple[float, float]]:
    """Contiguous intervals with fy > STANCE_THRESHOLD, complete within the time base."""
    on = fy > STANCE_THRESHOLD
    edges = np.flatnonzero(np.diff(on.astype(int)))
    out = []
    for k in range(len(edges) - 1):
        a, b = edges[k] + 1, edges[k + 1]
        if on[a]:
            out.append((float(time[a]), float(time[b])))
    return out


def plate_covered_window(times, predicted, measured, min_duration=0.1) -> tuple[float, float]:
    """The part of the window in which every foot contact is on a force plate. The trial's left
    foot is on the floor but off the plates before ~0.4 s and after ~1.98 s: there the measured
    loads miss a foot, and ID with them is not a reference. Off-plate = predicted Fy > 20 N while
    the plates read < 20 N for at least `min_duration` (shorter runs are model error)."""
    a, b = float(times[0]), float(times[-1])
    mid = 0.5 * (a + b)
    dt = float(np.median(np.diff(times)))
    for side in fo.SIDES:
        off = (fo.output(predicted[side], "grf.force.y") > STANCE_THRESHOLD) & (measured[f"ground_force_{side}_vy"] < STANCE_THRESHOLD)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], off.astype(int), [0]])))
        for start, stop in zip(edges[::2], edges[1::2]):
            if (stop - start) * dt < min_duration:
                continue
            if start == 0 or (stop < len(times) and times[stop - 1] < mid):
                a = max(a, float(times[min(stop, len(times) - 1)]))
            else:
                b = min(b, float(times[start]))
    return a, b


def play_kinematics(model, trajectory, times) -> dict[str, np.ndarray]:
    """FMU inputs of both feet at each time: {side: (N, 26)}."""
    state = model.initSystem()
    feet = {side: fo.FootKinematics(model, side) for side in fo.SIDES}
    out = {side: np.empty((len(times), len(fo.INPUT_NAMES))) for side in fo.SIDES}
    for i, t in enumerate(times):
        trajectory.set_state(state, float(t))
        for side, foot in feet.items():
            out[side][i] = foot.inputs(state)
    return out


def run_fmu(fmu, side, times, inputs, floor_height, parameters=None) -> np.ndarray:
    """One foot through one FMU instance: (N, len(OUTPUT_NAMES))."""
    h = float(np.median(np.diff(times)))
    slave = fo.FootContactFMU(fmu, side, {"floor.height": floor_height, **(parameters or {})}, start_time=float(times[0]))
    try:
        return np.array([slave.step(float(t), h, u) for t, u in zip(times, inputs)])
    finally:
        slave.free()


def fit_floor_height(fmu, times, inputs_r, fy_measured, stance) -> dict:
    """Floor height minimising the right foot's vertical GRF RMS over `stance` (calibration)."""
    from scipy.optimize import minimize_scalar

    sel = (times >= stance[0]) & (times <= stance[1])
    calls = []

    def rms(h):
        fy = fo.output(run_fmu(fmu, "r", times[sel], inputs_r[sel], h), "grf.force.y")
        calls.append(h)
        return float(np.sqrt(np.mean((fy - fy_measured[sel]) ** 2)))

    grid = np.arange(FIT_BRACKET[0], FIT_BRACKET[1] + 1e-12, 0.002)
    values = [rms(h) for h in grid]
    k = int(np.argmin(values))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    best = minimize_scalar(rms, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6})
    return {
        "objective": f"RMS of predicted - measured right Fy over right stance 1 ({stance[0]}..{stance[1]} s)",
        "floor_height": float(best.x),
        "rms_N": float(best.fun),
        "fmu_runs": len(calls),
    }


def save_figure(fig, path: Path):
    """Writes a figure of the workflows (tight layout, 110 dpi) and closes it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_summary(out: Path, summary: dict, shown: dict | None = None) -> dict:
    """Writes a workflow's summary.json to `out`, prints `shown` (default: all of it) and returns
    the summary."""
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary if shown is None else shown, indent=1))
    return summary


def workflow_arguments(prog: str, doc: str, out: str, start: float, stop: float) -> argparse.ArgumentParser:
    """The options both OpenSim workflows take: --fmu, --out (under target/opensim/), --start,
    --stop (s), --no-plot."""
    ap = argparse.ArgumentParser(prog=prog, description=doc.split("\n\n")[0])
    ap.add_argument("--fmu", type=Path, default=default_fmu(), help="the FootContact FMU (default: %(default)s)")
    ap.add_argument("--out", type=Path, default=fo.ROOT / "target" / "opensim" / out, help="output directory (default: %(default)s)")
    ap.add_argument("--start", type=float, default=start, help="window start (s; default: %(default)s)")
    ap.add_argument("--stop", type=float, default=stop, help="window end (s; default: %(default)s)")
    ap.add_argument("--no-plot", action="store_true", help="write no figures")
    return ap


def compare_id(measured: dict, predicted: dict, mass: float, windows: dict) -> dict:
    """RMS differences of the sagittal moments (N.m/kg) and the pelvis residuals per window."""
    t = measured["time"]
    out = {}
    for label, (a, b) in windows.items():
        sel = (t >= a) & (t <= b)
        entry = {"window_s": [a, b], "moments_rms_diff_Nm_per_kg": {}, "pelvis_residuals": {}}
        for side in fo.SIDES:
            for j in SAGITTAL:
                col = f"{j}_{side}_moment"
                entry["moments_rms_diff_Nm_per_kg"][f"{j}_{side}"] = rms(predicted[col][sel] - measured[col][sel]) / mass
        for col in PELVIS_FORCES + PELVIS_MOMENTS:
            entry["pelvis_residuals"][col] = {
                "rms_measured_loads": rms(measured[col][sel]),
                "rms_predicted_loads": rms(predicted[col][sel]),
                "peak_abs_measured_loads": float(np.max(np.abs(measured[col][sel]))),
                "peak_abs_predicted_loads": float(np.max(np.abs(predicted[col][sel]))),
            }
        out[label] = entry
    return out


def grf_errors(times, predicted: dict, measured: dict, windows: dict) -> dict:
    out = {}
    for label, (a, b) in windows.items():
        sel = (times >= a) & (times <= b)
        e = {}
        for side in fo.SIDES:
            p = fo.outputs_block(predicted[side], "grf.force")[sel]
            m = np.stack([measured[f"ground_force_{side}_v{c}"] for c in "xyz"], axis=1)[sel]
            e[side] = {f"F{c}_rms_N": rms(p[:, i] - m[:, i]) for i, c in enumerate("xyz")}
            e[side]["Fy_peak_predicted_N"] = float(p[:, 1].max())
            e[side]["Fy_peak_measured_N"] = float(m[:, 1].max())
        out[label] = e
    return out


def plot(path: Path, times, predicted, measured_grf, id_m, id_p, mass, fit_window):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 2, figsize=(11, 12), sharex=True)
    for col, side in enumerate(fo.SIDES):
        ax = axes[0, col]
        ax.plot(times, measured_grf[f"ground_force_{side}_vy"], "k", label="force plate")
        ax.plot(times, fo.output(predicted[side], "grf.force.y"), "C3", label="FootContact FMU")
        ax.set_ylabel(f"vertical GRF {side} (N)")
        for j, name in enumerate(SAGITTAL, start=1):
            ax = axes[j, col]
            c = f"{name}_{side}_moment"
            ax.plot(id_m["time"], id_m[c] / mass, "k", label="ID, measured loads")
            ax.plot(id_p["time"], id_p[c] / mass, "C3", label="ID, predicted loads")
            ax.set_ylabel(f"{name}_{side} (N·m/kg)")
        for ax in axes[:, col]:
            ax.axvspan(*fit_window, color="0.9", zorder=-1)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[1, 0].legend(loc="upper right", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)  (grey: right stance 1, floor calibration)")
    save_figure(fig, path)


def plot_residuals(path: Path, id_m, id_p):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2), sharex=True)
    for ax, c in zip(axes, PELVIS_FORCES):
        ax.plot(id_m["time"], id_m[c], "k", label="measured loads")
        ax.plot(id_p["time"], id_p[c], "C3", label="predicted loads")
        ax.set_title(f"pelvis residual {c.split('_')[1]} (N)")
        ax.set_xlabel("time (s)")
    axes[0].legend(fontsize=8)
    save_figure(fig, path)


def workflow(argv=None) -> dict:
    """The workflow with the command's options `argv`; returns what it writes to summary.json."""
    ap = workflow_arguments(PROG, __doc__, "inverse_dynamics", 0.2, 2.25)
    ap.add_argument("--floor-height", default="fit", help="'fit' (on right stance 1) or a height in m")
    args = ap.parse_args(argv)

    import opensim as osim

    fo.quiet_opensim()
    wall = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    model = osim.Model(str(fo.MODEL_FILE))
    mass = model.getTotalMass(model.initSystem())
    trajectory = fo.CoordinateTrajectory(model)

    plates = fo.read_sto(fo.GRF_FILE)
    right_stances = stances(plates["time"], plates["ground_force_r_vy"])
    left_stances = stances(plates["time"], plates["ground_force_l_vy"])
    sel = (plates["time"] >= args.start - 1e-9) & (plates["time"] <= args.stop + 1e-9)
    measured = {k: v[sel] for k, v in plates.items()}
    times = measured["time"]

    t_play = time.perf_counter()
    inputs = play_kinematics(model, trajectory, times)
    t_play = time.perf_counter() - t_play
    fmu = fo.FMUFile.open(args.fmu)

    if args.floor_height == "fit":
        s1 = right_stances[0]
        if not (times[0] <= s1[0] and s1[1] <= times[-1]):
            raise SystemExit(f"--floor-height fit needs right stance 1 {s1} inside the window; give a height")
        fit = fit_floor_height(fmu, times, inputs["r"], measured["ground_force_r_vy"], s1)
    else:
        fit = {"objective": "given on the command line", "floor_height": float(args.floor_height)}
    h_floor = fit["floor_height"]

    t_fmu = time.perf_counter()
    predicted = {side: run_fmu(fmu, side, times, inputs[side], h_floor) for side in fo.SIDES}
    t_fmu = time.perf_counter() - t_fmu

    mot, xml = args.out / "grf_predicted.mot", args.out / "grf_predicted.xml"
    fo.write_external_loads(mot, xml, times, {s: fo.external_load_rows(predicted[s]) for s in fo.SIDES})
    measured_xml = args.out / "grf_measured.xml"
    ext = osim.ExternalLoads(str(fo.OPENSIM_DIR / "grf_walk.xml"), True)
    ext.setDataFileName(str(fo.GRF_FILE))
    ext.printToXML(str(measured_xml))

    coordinates = args.out / "coordinates_filtered.sto"
    trajectory.write_coordinates(coordinates, args.start, args.stop)
    id_m = fo.run_inverse_dynamics(fo.MODEL_FILE, coordinates, measured_xml, args.start, args.stop, args.out / "id_measured.sto")
    id_p = fo.run_inverse_dynamics(fo.MODEL_FILE, coordinates, xml, args.start, args.stop, args.out / "id_predicted.sto")

    covered = plate_covered_window(times, predicted, measured)
    windows = {"plate-covered window": covered} if covered[1] - covered[0] > 0.02 else {}
    for label, found in (("right", right_stances), ("left", left_stances)):
        for k, s in enumerate(found, start=1):
            clipped = (max(s[0], covered[0]), min(s[1], covered[1]))
            if clipped[1] - clipped[0] > 0.05:
                held = " (calibration)" if label == "right" and k == 1 and args.floor_height == "fit" else " (held out)"
                windows[f"{label} stance {k}{held}"] = clipped

    summary = {
        "command": f"{PROG} " + " ".join(argv if argv is not None else sys.argv[1:]),
        "window_s": [float(times[0]), float(times[-1])],
        "plate_covered_window_s": list(covered),
        "samples": len(times),
        "model_mass_kg": mass,
        "floor": fit,
        "id": compare_id(id_m, id_p, mass, windows),
        "grf": grf_errors(times, predicted, measured, windows),
        "wall_time_s": {"kinematics_playback": t_play, "fmu_both_feet": t_fmu, "total": time.perf_counter() - wall},
        "files": sorted(p.name for p in args.out.iterdir()),
    }
    if not args.no_plot:
        fit_window = right_stances[0] if args.floor_height == "fit" else (times[0], times[0])
        plot(args.out / "id.png", times, predicted, measured, id_m, id_p, mass, fit_window)
        plot_residuals(args.out / "pelvis_residuals.png", id_m, id_p)
        summary["files"] = sorted(p.name for p in args.out.iterdir())
    return write_summary(args.out, summary, {k: summary[k] for k in ("floor", "id", "wall_time_s")})



def main(argv=None) -> int:
    workflow(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
