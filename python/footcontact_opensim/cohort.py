"""footcontact-cohort: identification and prediction over a cohort of trials, on Dask.

A manifest (CSV or JSON) lists the trials, one row each: `subject`, `model` (.osim), `motion`
(IK .mot/.sto), optionally `loads` (measured ExternalLoads .xml) and `loads_data`, the feet's
bodies `right` and `left` (defaults calcn_r,toes_r and calcn_l,toes_l), `side` (r or l: the foot
whose stances a calibration trial fits), `role` (calibrate or predict), optionally `trial` (a
unique name; default subject_motion_start-stop) and `start`/`stop` (the time window, s). Paths
are relative to the manifest. Per subject:

1. each calibration trial is predicted with the FMU's default contact laws (`footcontact-predict`,
   with its plates; `--spheres auto`: the sphere set placed from the model's feet and the
   motion); its foot trial file (`foot_trial_<side>.csv`) is what the identification fits;
2. the contact parameters are identified on all the subject's calibration stances
   (`footcontact-identify`: one parameter set, both feet by mirroring), with the first
   calibration trial's sphere set fixed; the parameter file holds both;
3. every prediction trial is predicted with that parameter file (and compared with its plates
   where it has them). A subject without calibration trials is predicted with the FMU's defaults.

Tasks are whole trials and one identification per subject; Dask's scheduler runs them on a
`LocalCluster` (one single-threaded worker process per core, by default all of the machine's) or
on an existing cluster (`--scheduler ADDRESS`, e.g. one started with dask-jobqueue on SLURM:
docs/cohort.md). What Dask does, Dask does: dependencies (a subject's predictions wait for its
identification), retries of a task that raised (`--retries`), re-running the tasks of a worker
that died, progress (`as_completed`).

Results (in `--out`, which must be on a filesystem all workers see): `trials/<trial>/` (the
prediction's outputs), `records/<trial>.json` (status, error, figures, wall time, worker, and the
key: a hash of the inputs' contents, the options and the code), `subjects/<subject>/`
(`identified_parameters.json`, `identification.json`), and the cohort summary
`cohort_summary.json`, `cohort_summary.csv`, `cohort_errors.png`, `cohort_parameters.png`. A record
is written last, atomically (temporary file + os.replace): a trial is done when its record is
there with the key of today's inputs. A rerun of the same manifest skips what is done and
redoes what changed or failed; a trial whose input is bad fails alone, its error in the summary.

    footcontact-cohort MANIFEST [--out DIR] [--workers N | --scheduler ADDRESS] [--no-dask]
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import re
import shutil
import socket
import sys
import time
import traceback
import uuid
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from . import ROOT
from .trial import InputError

ROLES = ("calibrate", "predict")
FIELDS = ["trial", "subject", "model", "motion", "loads", "loads_data", "right", "left", "side", "role", "start", "stop"]
REQUIRED = ["subject", "model", "motion", "role"]
SAGITTAL = [f"{j}_{s}" for s in ("r", "l") for j in ("hip_flexion", "knee_angle", "ankle_angle")]
# Environment of the workers: numpy/scipy's BLAS and any Rust thread pool single-threaded, so that
# one worker process is one core (OpenSim and the FMU's stepping run on the calling thread).
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "RAYON_NUM_THREADS": "1"}


class ManifestError(InputError):
    """The manifest itself is wrong: nothing is run."""


@dataclass(frozen=True)
class Trial:
    trial: str
    subject: str
    model: str
    motion: str
    loads: str | None
    loads_data: str | None
    right: str
    left: str
    side: str
    role: str
    start: float | None
    stop: float | None


@dataclass(frozen=True)
class Settings:
    """The options that change results (they enter every key)."""

    fmu: str
    spheres: str = "auto"
    rate: float = 200.0
    cutoff: float = 6.0
    evaluations: int = 1500


# The manifest -----------------------------------------------------------------------------------


def read_manifest(path: Path) -> list[Trial]:
    path = Path(path)
    if not path.is_file():
        raise ManifestError(f"{path}: manifest not found")
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(path.read_text())
            rows = data["trials"] if isinstance(data, dict) else data
            if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
                raise ManifestError(f"{path}: a JSON manifest is a list of trial objects (or {{\"trials\": [...]}})")
        else:
            with open(path, newline="") as f:
                rows = list(csv.DictReader(f))
    except (ValueError, KeyError) as e:
        raise ManifestError(f"{path}: not a readable manifest: {e}") from None
    if not rows:
        raise ManifestError(f"{path}: no trials")
    base = path.resolve().parent
    trials = []
    for k, row in enumerate(rows, start=2 if path.suffix.lower() != ".json" else 1):
        where = f"{path}: {'row' if path.suffix.lower() != '.json' else 'trial'} {k}"
        row = {key.strip(): ("" if v is None else str(v).strip()) for key, v in row.items() if key is not None}
        unknown = [key for key in row if key not in FIELDS]
        if unknown:
            raise ManifestError(f"{where}: unknown column {', '.join(unknown)} (columns: {', '.join(FIELDS)})")
        missing = [key for key in REQUIRED if not row.get(key)]
        if missing:
            raise ManifestError(f"{where}: no {', '.join(missing)}")
        role = row["role"].lower()
        if role not in ROLES:
            raise ManifestError(f"{where}: role {row['role']!r}: calibrate or predict")
        side = (row.get("side") or "r").lower()
        if side not in ("r", "l"):
            raise ManifestError(f"{where}: side {row['side']!r}: r or l")
        window = []
        for key in ("start", "stop"):
            try:
                window.append(float(row[key]) if row.get(key) else None)
            except ValueError:
                raise ManifestError(f"{where}: {key} {row[key]!r} is not a time in s") from None
        if role == "calibrate" and not row.get("loads"):
            raise ManifestError(f"{where}: a calibration trial needs its measured loads (column loads)")

        def resolve(p):
            return str(Path(p) if Path(p).is_absolute() else base / p) if p else None

        name = row.get("trial") or "_".join([row["subject"], Path(row["motion"]).stem] + [f"{t:g}" for t in window if t is not None])
        if not re.fullmatch(r"[A-Za-z0-9._+-]+", name):  # it names the trial's files
            raise ManifestError(f"{where}: trial name {name!r}: use letters, digits and . _ + - (it names the result files)")
        trials.append(Trial(name, row["subject"], resolve(row["model"]), resolve(row["motion"]), resolve(row.get("loads")),
                            resolve(row.get("loads_data")), row.get("right") or "calcn_r,toes_r", row.get("left") or "calcn_l,toes_l",
                            side, role, *window))
    names = [t.trial for t in trials]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ManifestError(f"{path}: trial names used twice: {', '.join(twice)} (give a trial column)")
    return trials


# Keys: hashes of what a result depends on -------------------------------------------------------


def file_digest(path: str | None, cache: dict) -> str:
    """sha256 of a file's content; 'missing' when it is not there (the task then fails and says so)."""
    if path is None:
        return "none"
    if path not in cache:
        p = Path(path)
        if not p.is_file():
            cache[path] = "missing"
        else:
            h = hashlib.sha256()
            with open(p, "rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    h.update(block)
            cache[path] = h.hexdigest()
    return cache[path]


def loads_data_file(trial: Trial) -> str | None:
    """The data file of a trial's ExternalLoads (given, or the one its .xml names), for the key."""
    if trial.loads is None:
        return None
    if trial.loads_data:
        return trial.loads_data
    try:
        m = re.search(r"<datafile>\s*(.*?)\s*</datafile>", Path(trial.loads).read_text())
    except OSError:
        return None
    if not m:
        return None
    return str(Path(m.group(1)) if Path(m.group(1)).is_absolute() else Path(trial.loads).parent / m.group(1))


def code_digest() -> str:
    """The package's modules that compute results (not this driver nor the cohort generator): a
    change in the method redoes the cohort."""
    h = hashlib.sha256()
    for f in sorted(Path(__file__).parent.glob("*.py")):
        if f.name not in ("cohort.py", "cohort_bench.py", "synthetic_cohort.py"):
            h.update(f.name.encode() + f.read_bytes())
    return h.hexdigest()


def digest(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()


def trial_inputs_key(trial: Trial, settings: Settings, cache: dict) -> str:
    files = {k: file_digest(p, cache) for k, p in (("model", trial.model), ("motion", trial.motion), ("loads", trial.loads),
                                                   ("loads_data", loads_data_file(trial)))}
    fields = {k: v for k, v in asdict(trial).items() if k not in ("model", "motion", "loads", "loads_data")}
    return digest("trial", fields, files, asdict(settings), file_digest(settings.fmu, cache), cache.setdefault("code", code_digest()))


@dataclass
class Plan:
    """Keys of every trial and identification; a prediction's key includes its subject's
    identification key (the identification is deterministic: same inputs, same parameters)."""

    trials: list[Trial]
    keys: dict[str, str]
    subject_keys: dict[str, str | None]


def plan(trials: list[Trial], settings: Settings) -> Plan:
    cache: dict = {}
    keys = {t.trial: trial_inputs_key(t, settings, cache) for t in trials}
    subject_keys = {}
    for s in dict.fromkeys(t.subject for t in trials):
        cal = sorted(keys[t.trial] for t in trials if t.subject == s and t.role == "calibrate")
        subject_keys[s] = digest("identification", cal, settings.evaluations) if cal else None
    for t in trials:
        if t.role == "predict":
            keys[t.trial] = digest(keys[t.trial], subject_keys[t.subject])
    return Plan(trials, keys, subject_keys)


# Records ----------------------------------------------------------------------------------------


def write_atomic(path: Path, text: str):
    """A file that appears complete or not at all: written beside, then renamed over."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def record_path(out: Path, trial: str) -> Path:
    return Path(out) / "records" / f"{trial}.json"


def identification_path(out: Path, subject: str) -> Path:
    return Path(out) / "subjects" / subject / "identification.json"


def read_record(path: Path) -> dict | None:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def done(path: Path, key: str) -> dict | None:
    """The record at `path` if it is a success with this key (otherwise the work is to do)."""
    r = read_record(path)
    return r if r is not None and r.get("key") == key and r.get("status") == "ok" else None


def worker_id() -> dict:
    return {"host": socket.gethostname(), "pid": os.getpid()}


def error_text(e: BaseException) -> str:
    text = str(e).strip()
    return f"{type(e).__name__}: {text.splitlines()[0] if text else ''}".rstrip(": ")


# The tasks (they run on the workers) --------------------------------------------------------------


def trial_figures(summary: dict) -> dict:
    """The figures kept in the record: per stance errors against the plates, moment differences,
    floor, wall time; and the means over the trial's complete stances."""
    grf = summary.get("grf", {})
    # Complete: not cut by the trial's window (a stance that begins or ends at its first or last
    # sample). A stance may still be compared over part of it only, where predict's
    # `partly_off_window` says the other foot was off the plates (the bundled walk's left foot
    # before 0.4 s and after 1.98 s): its own plate is right, the body's total is not known there.
    t0, t1 = summary["window_s"]
    edge = 1.5 / summary["rate_Hz"]
    for e in grf.values():
        e["complete"] = e["window_s"][0] > t0 + edge and e["window_s"][1] < t1 - edge
    complete = [e for e in grf.values() if e["complete"]]
    keys = ["vertical_rms_pct_peak", "ap_rms_pct_p2p", "ml_rms_pct_p2p", "cop_rms_cm", "vertical_rms_N", "free_moment_rms_Nm"]
    out = {"stances": grf, "complete_stances": len(complete),
           "mean_over_complete_stances": {k: float(np.mean([e[k] for e in complete])) for k in keys} if complete else {},
           "floor_height_m": summary["floor"]["height_m"], "wall_time_s": summary["wall_time_s"]}
    ident = summary.get("id", {})
    if "moment_rms_diff_Nm_per_kg" in ident:
        out["moment_rms_diff_Nm_per_kg"] = ident["moment_rms_diff_Nm_per_kg"]
    return out


def run_trial(trial: Trial, settings: Settings, out: str, key: str, identification: dict | None) -> dict:
    """One trial predicted into out/trials/<trial>/ and its record written. A calibration trial
    (identification None) uses the FMU's default contact parameters; a prediction trial its
    subject's identified ones. Bad input (InputError) is the trial's failure, recorded; anything
    else raises, for Dask to retry."""
    from . import predict

    out = Path(out)
    t0, c0 = time.perf_counter(), time.process_time()
    record = {"trial": trial.trial, "subject": trial.subject, "role": trial.role, "side": trial.side, "key": key,
              "outputs": f"trials/{trial.trial}", "worker": worker_id(), "inputs": asdict(trial)}
    try:
        # With `auto` spheres, a calibration trial places the subject's sphere set from its motion
        # (spheres_<side>.json); the identified parameter file carries that set, so the
        # subject's other trials use it as it is (`fmu`): one contact model per subject, and
        # a short trial without a flat-foot phase needs no placement of its own.
        spheres = "fmu" if identification is not None else settings.spheres
        argv = ["--fmu", settings.fmu, "--model", trial.model, "--motion", trial.motion, "--loads", trial.loads or "none",
                "--right", trial.right, "--left", trial.left, "--spheres", spheres, "--rate", str(settings.rate),
                "--cutoff", str(settings.cutoff), "--out", str(out / "trials" / trial.trial), "--no-plot"]
        if trial.loads_data:
            argv += ["--loads-data", trial.loads_data]
        if trial.start is not None:
            argv += ["--start", str(trial.start)]
        if trial.stop is not None:
            argv += ["--stop", str(trial.stop)]
        if identification is not None:
            if identification["status"] != "ok":
                raise InputError(f"the identification of subject {trial.subject} failed: {identification['error']}")
            argv += ["--parameters", str(out / identification["parameters"])]
        record["parameters"] = "FMU defaults" if identification is None else identification["parameters"]
        args = predict.arguments().parse_args(argv)
        args.argv = argv
        # A rerun starts from an empty directory: nothing of an earlier, superseded result stays.
        # predict() builds its outputs in a temporary directory beside (.<trial>.*) and moves
        # them in at the end; one left there is an attempt that was killed (its worker died).
        shutil.rmtree(out / "trials" / trial.trial, ignore_errors=True)
        leftovers = sorted((out / "trials").glob(f".{trial.trial}.????????"))  # tempfile's 8 random characters
        for d in leftovers:
            shutil.rmtree(d, ignore_errors=True)
        record["interrupted_attempts_cleaned"] = len(leftovers)
        summary = predict.predict(args)
        record.update(status="ok", error=None, figures=trial_figures(summary))
    except InputError as e:
        record.update(status="failed", error=str(e))
    # CPU time beside wall time: on a shared machine the wall time of a task grows with the load,
    # its CPU time (the worker is one thread) is the cost a projection can use.
    record["wall_time_s"], record["cpu_time_s"] = time.perf_counter() - t0, time.process_time() - c0
    write_atomic(record_path(out, trial.trial), json.dumps(record, indent=1))
    return record


def run_identification(subject: str, calibration: list[dict], settings: Settings, out: str, key: str) -> dict:
    """The subject's contact parameters fitted on the stances of its calibration trials that
    succeeded (their `side` foot), with the sphere set placed for its model (the first one's)."""
    from . import FMUFile
    from . import identify

    out = Path(out)
    t0, c0 = time.perf_counter(), time.process_time()
    directory = out / "subjects" / subject
    record = {"subject": subject, "key": key, "worker": worker_id(), "parameters": f"subjects/{subject}/identified_parameters.json",
              "calibration_trials": [c["trial"] for c in calibration]}
    ok = [c for c in calibration if c["status"] == "ok"]
    try:
        if not ok:
            raise InputError("no calibration trial succeeded: " + "; ".join(f"{c['trial']}: {c['error']}" for c in calibration))
        trials = [identify.read_trial(f"{out / c['outputs'] / ('foot_trial_' + c['side'] + '.csv')}:{c['side']}") for c in ok]
        n = len(identify.find_stances(trials))
        calibrate = list(range(1, n + 1))
        fixed_file = out / ok[0]["outputs"] / f"spheres_{ok[0]['side']}.json" if settings.spheres == "auto" else None
        fixed = {"parameters.file": str(fixed_file)} if fixed_file else {}
        fmu = FMUFile.open(settings.fmu)
        try:
            result = identify.identify(trials, calibrate, fmu, fixed, settings.evaluations)
        finally:
            shutil.rmtree(fmu.unzipdir, ignore_errors=True)  # FMPy's extraction, one per open
        write_atomic(out / record["parameters"], json.dumps(identify.parameter_file(result, trials, calibrate, fixed_file), indent=1))
        record.update(status="ok", error=None, used_trials=[c["trial"] for c in ok], identified=result["identified"],
                      at_bounds=result["at_bounds"], objective=result["objective"], evaluations=result["evaluations"],
                      stances=result["stances"])
    except InputError as e:
        record.update(status="failed", error=str(e))
    # CPU time beside wall time: on a shared machine the wall time of a task grows with the load,
    # its CPU time (the worker is one thread) is the cost a projection can use.
    record["wall_time_s"], record["cpu_time_s"] = time.perf_counter() - t0, time.process_time() - c0
    write_atomic(directory / "identification.json", json.dumps(record, indent=1))
    return record


# Running: Dask, or a plain loop -------------------------------------------------------------------


def subjects_of(trials: list[Trial]) -> dict[str, list[Trial]]:
    out: dict[str, list[Trial]] = {}
    for t in trials:
        out.setdefault(t.subject, []).append(t)
    return out


def run_dask(p: Plan, settings: Settings, out: Path, client, retries: int = 1, progress: bool = True) -> dict:
    """Submits what is not done (with its dependencies) and waits for it; returns counts.

    The client keeps no future once its result is read: every result is on disk, so when a
    worker dies Dask reruns only what it was running and the results that tasks still waiting
    need (the scheduler keeps those for the dependents), not everything that worker ever did."""
    from dask.distributed import as_completed

    out = Path(out).resolve()
    pending, what = as_completed(), {}
    skipped = 0

    def submit(fn, *args, name, label):
        # The task's key names it on the dashboard; pure=False: a rerun after a failure runs again.
        f = client.submit(fn, *args, key=f"{name}-{uuid.uuid4().hex[:8]}", pure=False, retries=retries)
        pending.add(f)
        what[f.key] = label
        return f

    def submit_subject(subject, trials) -> int:
        """The subject's tasks that are not done; returns how many trials are."""
        n_done = 0
        cal = []
        for t in (t for t in trials if t.role == "calibrate"):
            r = done(record_path(out, t.trial), p.keys[t.trial])
            n_done += r is not None
            cal.append(r if r is not None else submit(run_trial, t, settings, str(out), p.keys[t.trial], None,
                                                      name=f"calibrate-{t.trial}", label=("trial", t)))
        predictions = [t for t in trials if t.role == "predict" and done(record_path(out, t.trial), p.keys[t.trial]) is None]
        n_done += sum(1 for t in trials if t.role == "predict") - len(predictions)
        ident = None
        if p.subject_keys[subject] is not None:
            ident = done(identification_path(out, subject), p.subject_keys[subject])
            if ident is None:
                ident = submit(run_identification, subject, cal, settings, str(out), p.subject_keys[subject],
                               name=f"identify-{subject}", label=("subject", subject))
        for t in predictions:
            submit(run_trial, t, settings, str(out), p.keys[t.trial], ident, name=f"predict-{t.trial}", label=("trial", t))
        return n_done

    for subject, trials in subjects_of(p.trials).items():
        skipped += submit_subject(subject, trials)
    total = pending.count()

    bar = None
    if progress and total:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="task", desc="cohort", file=sys.stderr)
    failed = 0
    for f in pending:
        kind, item = what[f.key]
        try:
            r = f.result()
            failed += r["status"] != "ok"
        except Exception as e:  # raised after Dask's retries (or a worker lost too often: KilledWorker)
            failed += 1
            write_failure(out, kind, item, p, e)
        f.release()
        if bar is not None:
            bar.update(1)
            bar.set_postfix(failed=failed)
    if bar is not None:
        bar.close()
    return {"tasks_run": total, "trials_skipped_done": skipped, "tasks_failed": failed}


def write_failure(out: Path, kind: str, item, p: Plan, e: BaseException):
    """The record of a task that raised: its error, so that the summary shows it."""
    text = error_text(e)
    if kind == "trial":
        rec = {"trial": item.trial, "subject": item.subject, "role": item.role, "side": item.side, "key": p.keys[item.trial],
               "status": "failed", "error": text, "inputs": asdict(item), "traceback": traceback.format_exception(e)[-3:]}
        write_atomic(record_path(out, item.trial), json.dumps(rec, indent=1))
    else:
        rec = {"subject": item, "key": p.subject_keys[item], "status": "failed", "error": text}
        write_atomic(identification_path(out, item), json.dumps(rec, indent=1))


def run_plain(p: Plan, settings: Settings, out: Path) -> dict:
    """The same tasks in one process, one after the other (the baseline of Dask's overhead;
    also a way to debug a trial). Same skipping of what is done."""
    out = Path(out).resolve()
    run = skipped = failed = 0
    for subject, trials in subjects_of(p.trials).items():
        cal = []
        for t in (t for t in trials if t.role == "calibrate"):
            r = done(record_path(out, t.trial), p.keys[t.trial])
            skipped += r is not None
            if r is None:
                r = run_trial(t, settings, str(out), p.keys[t.trial], None)
                run += 1
                failed += r["status"] != "ok"
            cal.append(r)
        ident = None
        if p.subject_keys[subject] is not None:
            ident = done(identification_path(out, subject), p.subject_keys[subject])
            if ident is None:
                ident = run_identification(subject, cal, settings, str(out), p.subject_keys[subject])
                run += 1
                failed += ident["status"] != "ok"
        for t in (t for t in trials if t.role == "predict"):
            if done(record_path(out, t.trial), p.keys[t.trial]) is not None:
                skipped += 1
                continue
            r = run_trial(t, settings, str(out), p.keys[t.trial], ident)
            run += 1
            failed += r["status"] != "ok"
    return {"tasks_run": run, "trials_skipped_done": skipped, "tasks_failed": failed}


# The cohort summary -----------------------------------------------------------------------------


PARAMETERS = ["normal.opensim.stiffness", "normal.opensim.dissipation", "friction.opensim.static", "friction.opensim.viscous", "floor.height"]


def summarise(p: Plan, out: Path, plots: bool = True) -> dict:
    """cohort_summary.json / .csv and the two figures, from the records of today's keys."""
    out = Path(out)
    rows = []
    for t in p.trials:
        r = read_record(record_path(out, t.trial))
        if r is None or r.get("key") != p.keys[t.trial]:
            r = {"status": "not run", "error": "no record for today's inputs (interrupted?)"}
        row = {"trial": t.trial, "subject": t.subject, "role": t.role, "side": t.side, "status": r["status"], "error": r.get("error") or "",
               "wall_time_s": r.get("wall_time_s"), "cpu_time_s": r.get("cpu_time_s"), "worker_pid": r.get("worker", {}).get("pid"), "parameters": r.get("parameters", "")}
        fig = r.get("figures", {})
        row["complete_stances"] = fig.get("complete_stances", 0)
        row.update(fig.get("mean_over_complete_stances", {}))
        for j, v in fig.get("moment_rms_diff_Nm_per_kg", {}).items():
            row[f"{j}_moment_rms_Nm_per_kg"] = v
        rows.append(row)
    subjects = {}
    for s, key in p.subject_keys.items():
        r = read_record(identification_path(out, s)) if key else None
        if key is None:
            subjects[s] = {"status": "no calibration trial", "parameters": "FMU defaults"}
        elif r is None or r.get("key") != key:
            subjects[s] = {"status": "not run", "error": "no identification for today's inputs"}
        else:
            subjects[s] = {k: r.get(k) for k in ("status", "error", "identified", "at_bounds", "objective", "evaluations", "used_trials", "wall_time_s")}
    columns = list(dict.fromkeys(k for row in rows for k in row))
    text = []
    with open(out / ".cohort_summary.csv.tmp", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        for row in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    os.replace(out / ".cohort_summary.csv.tmp", out / "cohort_summary.csv")
    held_out = [r for r in rows if r["role"] == "predict" and r["status"] == "ok" and r.get("complete_stances")]
    cohort = {k: {"median": float(np.median([r[k] for r in held_out])), "max": float(np.max([r[k] for r in held_out]))}
              for k in ("vertical_rms_pct_peak", "ap_rms_pct_p2p", "ml_rms_pct_p2p", "cop_rms_cm") if held_out}
    summary = {"trials": len(rows), "ok": sum(r["status"] == "ok" for r in rows),
               "failed": [{"trial": r["trial"], "error": r["error"]} for r in rows if r["status"] != "ok"],
               "held_out_errors_over_complete_stances": cohort, "subjects": subjects, "rows": rows, "figures": []}
    if plots:
        summary["figures"] = summary_plots(out, rows, subjects)
    write_atomic(out / "cohort_summary.json", json.dumps(summary, indent=1))
    return summary


def summary_plots(out: Path, rows: list[dict], subjects: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    names = sorted(subjects)
    metrics = [("vertical_rms_pct_peak", "vertical RMS (% of peak)"), ("ap_rms_pct_p2p", "AP RMS (% of p2p)"),
               ("ml_rms_pct_p2p", "ML RMS (% of p2p)"), ("cop_rms_cm", "COP RMS (cm)")]
    fig, axes = plt.subplots(len(metrics), 1, figsize=(max(6, 0.6 * len(names) + 2), 9), sharex=True)
    for ax, (k, label) in zip(axes, metrics):
        for role, style in (("predict", "C3o"), ("calibrate", "k^")):
            pts = [(names.index(r["subject"]), r[k]) for r in rows if r["role"] == role and r["status"] == "ok" and k in r]
            if pts:
                x, y = np.array(pts).T
                jitter = 0.08 * (np.arange(len(x)) % 5 - 2)
                ax.plot(x + jitter, y, style, ms=4, alpha=0.8,
                        label="predicted trials (identified parameters)" if role == "predict" else "calibration trials (defaults)")
        ax.set_ylabel(label)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=8)
    axes[-1].set_xticks(range(len(names)), names, rotation=45)
    axes[-1].set_xlabel("subject")
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.1, top=0.98, hspace=0.1)
    fig.savefig(out / "cohort_errors.png", dpi=90)
    plt.close(fig)
    files.append("cohort_errors.png")

    ok = {s: v["identified"] for s, v in subjects.items() if v.get("status") == "ok"}
    if ok:
        fig, axes = plt.subplots(1, len(PARAMETERS), figsize=(3 * len(PARAMETERS), 3.6))
        for ax, name in zip(axes, PARAMETERS):
            vals = [ok[s][name] for s in sorted(ok)]
            ax.plot(np.zeros(len(vals)) + 0.05 * (np.arange(len(vals)) % 5 - 2), vals, "C0o", ms=5)
            for s, v in zip(sorted(ok), vals):
                ax.annotate(s, (0.15, v), fontsize=6, va="center")
            if name == "normal.opensim.stiffness":
                ax.set_yscale("log")
            ax.set_xlim(-0.4, 0.8)
            ax.set_xticks([])
            ax.set_title(name.replace("normal.opensim.", "").replace("friction.opensim.", "friction "), fontsize=9)
        fig.subplots_adjust(left=0.06, right=0.99, bottom=0.05, top=0.9, wspace=0.5)
        fig.savefig(out / "cohort_parameters.png", dpi=90)
        plt.close(fig)
        files.append("cohort_parameters.png")
    return files


def report_lines(summary: dict, counts: dict) -> list[str]:
    lines = [f"{summary['trials']} trials: {summary['ok']} ok, {len(summary['failed'])} failed; "
             f"{counts['tasks_run']} tasks run, {counts['trials_skipped_done']} trials already done"]
    for k, v in summary["held_out_errors_over_complete_stances"].items():
        lines.append(f"predicted trials, {k}: median {v['median']:.2f}, max {v['max']:.2f}")
    for f in summary["failed"]:
        lines.append(f"FAILED {f['trial']}: {f['error']}")
    return lines


# The command ------------------------------------------------------------------------------------


def local_cluster(workers: int | None, dashboard: str):
    """One single-threaded worker process per core: a task is a whole trial, OpenSim and the FMU
    run on the worker's one thread, and WORKER_ENV keeps the numerical libraries' pools at one
    thread, so N workers use N cores."""
    from dask.distributed import LocalCluster

    return LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True, env=WORKER_ENV,
                        dashboard_address=dashboard)


def check_workers(client):
    """Each worker must be one thread: predict() redirects the process's stdout around OpenSim's
    calls, and OpenSim's objects are not shared between threads."""
    many = {w: n for w, n in client.nthreads().items() if n > 1}
    if many:
        raise InputError(f"workers with more than one thread ({', '.join(f'{w}: {n}' for w, n in many.items())}): "
                         "start them with one thread each (dask worker --nthreads 1; dask-jobqueue: processes = cores)")


def arguments() -> argparse.ArgumentParser:
    from .predict import default_fmu

    ap = argparse.ArgumentParser(prog="footcontact-cohort", description=__doc__.split("\n\n")[0])
    ap.add_argument("manifest", type=Path, help="the trials (CSV or JSON; columns: " + ", ".join(FIELDS) + ")")
    ap.add_argument("--out", type=Path, default=ROOT / "target" / "cohort", help="results (on a filesystem every worker sees)")
    ap.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default: the machine's cores)")
    ap.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (tcp://host:8786) instead of a LocalCluster")
    ap.add_argument("--dashboard", default=":8787", help="the LocalCluster's dashboard address (':0': any free port)")
    ap.add_argument("--no-dask", action="store_true", help="run the tasks in a plain loop in this process")
    ap.add_argument("--retries", type=int, default=1, help="Dask retries of a task that raised (bad input is not retried)")
    ap.add_argument("--spheres", choices=["auto", "fmu"], default="auto", help="contact spheres: placed from each model's feet, or the FMU's")
    ap.add_argument("--rate", type=float, default=200.0, help="prediction rate (Hz)")
    ap.add_argument("--cutoff", type=float, default=6.0, help="low-pass cut-off of the coordinates (Hz)")
    ap.add_argument("--evaluations", type=int, default=1500, help="largest number of objective evaluations per identification")
    ap.add_argument("--fmu", type=Path, default=default_fmu())
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    return ap


def main(argv=None) -> int:
    args = arguments().parse_args(argv)
    t0 = time.perf_counter()
    try:
        if not args.fmu.is_file():
            raise InputError(f"{args.fmu}: FMU not found (build it: cargo run --release -p fmu_build)")
        trials = read_manifest(args.manifest)
        settings = Settings(str(args.fmu.resolve()), args.spheres, args.rate, args.cutoff, args.evaluations)
        p = plan(trials, settings)
        # Absolute: the workers (another directory, another machine) and the FMU (which resolves
        # a relative parameters.file against its resources) read the paths in the records.
        args.out = args.out.resolve()
        args.out.mkdir(parents=True, exist_ok=True)
        if args.no_dask:
            counts = run_plain(p, settings, args.out)
        else:
            from dask.distributed import Client

            cluster = None if args.scheduler else local_cluster(args.workers, args.dashboard)
            try:
                with Client(args.scheduler or cluster) as client:
                    check_workers(client)
                    print(f"Dask: {len(client.nthreads())} workers, dashboard {client.dashboard_link}", flush=True)
                    counts = run_dask(p, settings, args.out, client, args.retries, not args.quiet)
            finally:
                if cluster is not None:
                    cluster.close()
    except InputError as e:
        print(f"footcontact-cohort: error: {e}", file=sys.stderr)
        return 2
    summary = summarise(p, args.out, plots=not args.no_plot)
    for line in report_lines(summary, counts):
        print(line)
    print(f"wall time {time.perf_counter() - t0:.1f} s; summary: {args.out / 'cohort_summary.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
