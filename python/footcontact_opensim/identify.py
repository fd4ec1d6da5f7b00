"""footcontact-identify: contact parameters fitted to a user's trials given as files, several
trials and both feet at once (one parameter set; the left foot's instance mirrors it with
`foot.side = 2`), through the FMU.

A trial file is the CSV that `footcontact-predict` writes per foot (`foot_trial_r.csv`,
`foot_trial_l.csv`: time, the FMU's 26 inputs as calcn_px ... toes_wz, and the measured
ground reaction Fx, Fy, Fz, COPx, COPy, COPz, Mfree; docs/prediction.md). Stances are the
complete intervals with measured Fy > 20 N, numbered over all the given files in order. The
calibration stances (`--calibrate`, default the first) are fitted; every other stance is held
out and reported beside the calibration ones.

Objective (the one of `footcontact identify`): J = RMS(Fy)/peak(Fy) + RMS(Fx)/p2p(Fx)
+ RMS(Fz)/p2p(Fz) + RMS(COP)/1 cm over the calibration stances (peak and peak-to-peak of the
measured forces there; COP where both COPs are defined). Free parameters, with the FMU's
OpenSim-compatible laws: floor.height, normal.opensim.stiffness (log), .dissipation,
friction.opensim.static = .dynamic, friction.opensim.viscous. Bounded Nelder-Mead (scipy) in
normalised coordinates from the FMU's defaults: deterministic. The contact laws are stateless,
so each sample is one evaluation of a kept instance at its communication point (tunable
parameters are set between evaluations).

    footcontact-identify TRIAL.csv[:r|l] ... [--calibrate 1,3] [--parameters FILE] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from . import ROOT, FMUFile, FootContactFMU, output, outputs_block
from .predict import GRF_COLUMNS, KIN_COLUMNS, STANCE_THRESHOLD, default_fmu, rms
from .trial import InputError

FREE = [  # name, lower, upper, log
    ("floor.height", -0.04, 0.03, False),
    ("normal.opensim.stiffness", 1e5, 1e8, True),
    ("normal.opensim.dissipation", 0.1, 10.0, True),
    ("friction.opensim.static", 0.2, 1.5, False),
    ("friction.opensim.viscous", 0.0, 5.0, False),
]
START = {"floor.height": 0.0, "normal.opensim.stiffness": 1e6, "normal.opensim.dissipation": 2.0,
         "friction.opensim.static": 0.8, "friction.opensim.dynamic": 0.8, "friction.opensim.viscous": 0.5}


def read_trial(spec: str) -> dict:
    """`PATH[:side]` -> {"path", "side", "time", "inputs" (N, 26), "grf" (N, 7)}."""
    path, side = spec, None
    if spec[-2:] in (":r", ":l"):
        path, side = spec[:-2], spec[-1]
    path = Path(path)
    if side is None:
        side = "l" if path.stem.endswith("_l") else "r" if path.stem.endswith("_r") else None
    if side is None:
        raise InputError(f"{path}: which foot? name it *_r.csv / *_l.csv or give PATH:r / PATH:l")
    if not path.is_file():
        raise InputError(f"{path}: trial file not found")
    with open(path) as f:
        header = f.readline().strip().split(",")
    missing = [c for c in ["time"] + KIN_COLUMNS + GRF_COLUMNS if c not in header]
    if missing:
        raise InputError(f"{path}: no column {', '.join(missing)} (the format of footcontact-predict's foot_trial_<side>.csv)")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as e:
        raise InputError(f"{path}: {e}") from None
    cols = {c: data[:, header.index(c)] for c in header}
    inputs = np.stack([cols[c] for c in KIN_COLUMNS], axis=1)
    if not np.all(np.isfinite(inputs)):
        k = int(np.flatnonzero(~np.all(np.isfinite(inputs), axis=1))[0])
        raise InputError(f"{path}: row {k + 2} of the kinematics is not finite")
    return {"path": path, "side": side, "time": cols["time"], "inputs": inputs, "grf": np.stack([cols[c] for c in GRF_COLUMNS], axis=1)}


def find_stances(trials: list[dict]) -> list[dict]:
    out = []
    for j, tr in enumerate(trials):
        on = np.concatenate([[False], tr["grf"][:, 1] > STANCE_THRESHOLD, [False]])
        e = np.flatnonzero(np.diff(on.astype(int)))
        for a, b in zip(e[::2], e[1::2]):
            if a == 0 or b == len(tr["time"]) or b - a < 10:
                continue  # cut by the file's ends: not a complete stance
            out.append({"trial": j, "side": tr["side"], "samples": np.arange(a, b),
                        "window_s": [float(tr["time"][a]), float(tr["time"][b - 1])], "file": str(tr["path"])})
    return out


class Evaluator:
    """One kept FMU instance per trial file; parameters set, samples evaluated."""

    def __init__(self, fmu: FMUFile, trials: list[dict], fixed: dict):
        self.trials = trials
        self.slaves = [FootContactFMU(fmu, tr["side"], fixed, start_time=float(tr["time"][0])) for tr in trials]

    def outputs(self, j: int, samples: np.ndarray, values: dict) -> np.ndarray:
        slave = self.slaves[j]
        # One fmi2SetReal for all: the FMU checks the batch as a whole (mu_s >= mu_d holds for
        # the pair, not for each value set alone).
        slave.fmu.setReal([slave.vars[n].valueReference for n in values], [float(v) for v in values.values()])
        return np.array([slave.evaluate(self.trials[j]["inputs"][k]) for k in samples])

    def free(self):
        for s in self.slaves:
            s.free()


def stance_errors(out: np.ndarray, grf: np.ndarray) -> dict:
    f, m = outputs_block(out, "grf.force"), grf[:, 0:3]
    both = (m[:, 1] > STANCE_THRESHOLD) & (f[:, 1] > STANCE_THRESHOLD)
    d = outputs_block(out, "grf.cop")[both][:, [0, 2]] - grf[both][:, [3, 5]]
    e = {f"{n}_rms_N": rms(f[:, i] - m[:, i]) for i, n in ((1, "vertical"), (0, "ap"), (2, "ml"))}
    e["vertical_rms_pct_peak"] = 100 * e["vertical_rms_N"] / m[:, 1].max()
    e["ap_rms_pct_p2p"] = 100 * e["ap_rms_N"] / np.ptp(m[:, 0])
    e["ml_rms_pct_p2p"] = 100 * e["ml_rms_N"] / np.ptp(m[:, 2])
    e["cop_rms_cm"] = 100 * rms(np.linalg.norm(d, axis=1)) if both.any() else float("nan")
    e["peak_vertical_N"] = {"predicted": float(f[:, 1].max()), "measured": float(m[:, 1].max())}
    return e


def objective_terms(evaluator: Evaluator, stances: list[dict], values: dict) -> float:
    """J over `stances` (the module docstring)."""
    f_all, m_all, cop = [], [], []
    for st in stances:
        out = evaluator.outputs(st["trial"], st["samples"], values)
        grf = evaluator.trials[st["trial"]]["grf"][st["samples"]]
        f_all.append(outputs_block(out, "grf.force"))
        m_all.append(grf[:, 0:3])
        both = (grf[:, 1] > STANCE_THRESHOLD) & (output(out, "grf.force.y") > STANCE_THRESHOLD)
        cop.append(outputs_block(out, "grf.cop")[both][:, [0, 2]] - grf[both][:, [3, 5]])
    f, m, d = np.vstack(f_all), np.vstack(m_all), np.vstack(cop)
    j = rms(f[:, 1] - m[:, 1]) / m[:, 1].max() + rms(f[:, 0] - m[:, 0]) / np.ptp(m[:, 0]) + rms(f[:, 2] - m[:, 2]) / np.ptp(m[:, 2])
    return j + (rms(np.linalg.norm(d, axis=1)) / 0.01 if len(d) else 100.0)


def to_values(u: np.ndarray) -> dict:
    v = {}
    for x, (name, lo, hi, log) in zip(np.clip(u, 0, 1), FREE):
        v[name] = float(np.exp(np.log(lo) + x * (np.log(hi) - np.log(lo)))) if log else float(lo + x * (hi - lo))
    v["friction.opensim.dynamic"] = v["friction.opensim.static"]
    return v


def to_unit(values: dict) -> np.ndarray:
    return np.array([(np.log(values[n]) - np.log(lo)) / (np.log(hi) - np.log(lo)) if log else (values[n] - lo) / (hi - lo)
                     for n, lo, hi, log in FREE])


def identify(trials: list[dict], calibrate: list[int], fmu: FMUFile, fixed: dict, max_evaluations: int) -> dict:
    from scipy.optimize import minimize

    stances = find_stances(trials)
    if not stances:
        raise InputError("no complete stance (measured Fy > 20 N) in the given trials")
    bad = [k for k in calibrate if not 1 <= k <= len(stances)]
    if bad:
        raise InputError(f"--calibrate {bad}: the trials have stances 1..{len(stances)}")
    cal = [stances[k - 1] for k in calibrate]
    evaluator = Evaluator(fmu, trials, fixed)
    try:
        t = time.perf_counter()
        start = to_unit(START)
        res = minimize(lambda u: objective_terms(evaluator, cal, to_values(u)), start, method="Nelder-Mead",
                       bounds=[(0.0, 1.0)] * len(FREE), options={"maxfev": max_evaluations, "xatol": 1e-4, "fatol": 1e-5})
        wall = time.perf_counter() - t
        identified = to_values(res.x)
        report = []
        for k, st in enumerate(stances, start=1):
            grf = trials[st["trial"]]["grf"][st["samples"]]
            entry = {"stance": k, "role": "calibration" if k in calibrate else "held out", "file": st["file"], "side": st["side"],
                     "window_s": st["window_s"]}
            for label, values in (("default", START), ("identified", identified)):
                entry[label] = stance_errors(evaluator.outputs(st["trial"], st["samples"], values), grf)
            report.append(entry)
    finally:
        evaluator.free()
    at_bounds = [n for (n, *_), x in zip(FREE, res.x) if not 0.001 <= x <= 0.999]
    return {"identified": identified, "at_bounds": at_bounds, "objective": float(res.fun), "start_objective": float(objective_terms_start(fmu, trials, cal, fixed)),
            "evaluations": int(res.nfev), "wall_time_s": wall, "calibration_stances": calibrate, "stances": report,
            "free": [{"name": n, "min": lo, "max": hi, "log": log} for n, lo, hi, log in FREE]}


def objective_terms_start(fmu, trials, cal, fixed) -> float:
    ev = Evaluator(fmu, trials, fixed)
    try:
        return objective_terms(ev, cal, START)
    finally:
        ev.free()


def parameter_file(result: dict, trials: list[dict], calibrate: list[int], fixed_file: Path | None) -> dict:
    """The FMU parameter file of an identification: the fixed file's parameters (e.g. a placed
    sphere set) with the identified ones over them, and where they come from."""
    fixed = {} if fixed_file is None else json.loads(Path(fixed_file).read_text())["parameters"]
    return {"description": "contact parameters identified by footcontact-identify", "provenance": {
        "trials": [str(t["path"]) + ":" + t["side"] for t in trials], "calibration_stances": calibrate,
        "objective": result["objective"], "evaluations": result["evaluations"]},
        "parameters": {**fixed, **result["identified"]}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="footcontact-identify", description=__doc__.split("\n\n")[0])
    ap.add_argument("trials", nargs="+", help="trial CSV files (PATH or PATH:r / PATH:l)")
    ap.add_argument("--calibrate", default="1", help="stances to fit, numbered over the files in order (e.g. 1,3)")
    ap.add_argument("--parameters", type=Path, default=None, help="FMU parameter file with the fixed parts (e.g. a placed sphere set)")
    ap.add_argument("--evaluations", type=int, default=1500, help="largest number of objective evaluations")
    ap.add_argument("--fmu", type=Path, default=default_fmu())
    ap.add_argument("--out", type=Path, default=ROOT / "target" / "identify-trials")
    args = ap.parse_args(argv)
    try:
        calibrate = [int(x) for x in args.calibrate.split(",") if x.strip()]
    except ValueError:
        print(f"footcontact-identify: error: --calibrate {args.calibrate!r}: give stance numbers, e.g. 1,3", file=sys.stderr)
        return 2
    try:
        if not args.fmu.is_file():
            raise InputError(f"{args.fmu}: FMU not found (build it: cargo run --release -p fmu_build)")
        trials = [read_trial(s) for s in args.trials]
        fixed = {"parameters.file": str(args.parameters.resolve())} if args.parameters else {}
        result = identify(trials, calibrate, FMUFile.open(args.fmu), fixed, args.evaluations)
    except InputError as e:
        print(f"footcontact-identify: error: {e}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    pfile = parameter_file(result, trials, calibrate, args.parameters)
    (args.out / "identified_parameters.json").write_text(json.dumps(pfile, indent=1))
    (args.out / "identify_summary.json").write_text(json.dumps(result, indent=1))
    print(f"identified {len(FREE)} parameters on stance(s) {calibrate} in {result['wall_time_s']:.1f} s "
          f"({result['evaluations']} evaluations): objective {result['objective']:.4f} (start {result['start_objective']:.4f})")
    for name, value in result["identified"].items():
        print(f"  {name:<32} {value:.6g}{'   [AT A BOUND]' if name in result['at_bounds'] else ''}")
    for st in result["stances"]:
        for label in ("default", "identified"):
            e = st[label]
            print(f"stance {st['stance']} ({st['role']}, {st['side']}, {Path(st['file']).name} {st['window_s'][0]:.3f}-{st['window_s'][1]:.3f} s), "
                  f"{label}: vertical RMS {e['vertical_rms_N']:.1f} N ({e['vertical_rms_pct_peak']:.1f} % of peak), "
                  f"AP {e['ap_rms_N']:.1f} N ({e['ap_rms_pct_p2p']:.1f} % p2p), ML {e['ml_rms_N']:.1f} N ({e['ml_rms_pct_p2p']:.1f} % p2p), "
                  f"COP {e['cop_rms_cm']:.2f} cm")
    print(f"wrote {args.out / 'identified_parameters.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
