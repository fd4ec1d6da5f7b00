"""footcontact-cohort (python/footcontact_opensim/cohort.py) on a 2-worker Dask LocalCluster: a small
cohort of the bundled trial (short windows; a mirrored walk; a trial without plates) with three
bad trials, a worker killed in the middle of a trial, then the resume (nothing done is redone, a
changed input is) and the manifest's own errors."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import footcontact_opensim as fo
from footcontact_opensim import cohort, cohort_bench, synthetic_cohort

fo.quiet_opensim()

GOOD = ["a_cal", "a_walk", "a_mirrored", "a_no_plates"]
BAD = {"a_missing_motion": "missing.mot: motion file not found",
       "b_cal": "OpenSim cannot load this model",
       "b_walk": "the identification of subject b failed"}


def write_manifest(path: Path, rows: list[dict]):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["trial", "subject", "model", "motion", "loads", "side", "role", "start", "stop"])
        w.writeheader()
        w.writerows(rows)


def manifest_rows(walk_stop="1.3"):
    return [
        # Calibration: the first right stance (0.267-1.024 s) complete in the window.
        {"trial": "a_cal", "subject": "a", "model": "model.osim", "motion": "ik.mot", "loads": "grf.xml", "side": "r", "role": "calibrate",
         "start": "0.15", "stop": "1.15"},
        {"trial": "a_walk", "subject": "a", "model": "model.osim", "motion": "ik.mot", "loads": "grf.xml", "side": "l", "role": "predict",
         "start": "0.8", "stop": walk_stop},
        {"trial": "a_mirrored", "subject": "a", "model": "model.osim", "motion": "ik_mirrored.mot", "loads": "grf_mirrored.xml", "side": "r",
         "role": "predict", "start": "0.4", "stop": "0.9"},
        {"trial": "a_no_plates", "subject": "a", "model": "model.osim", "motion": "ik.mot", "loads": "", "side": "r", "role": "predict",
         "start": "1.4", "stop": "1.9"},
        {"trial": "a_missing_motion", "subject": "a", "model": "model.osim", "motion": "missing.mot", "loads": "", "side": "r",
         "role": "predict", "start": "", "stop": ""},
        {"trial": "b_cal", "subject": "b", "model": "broken.osim", "motion": "ik.mot", "loads": "grf.xml", "side": "r", "role": "calibrate",
         "start": "0.15", "stop": "1.15"},
        {"trial": "b_walk", "subject": "b", "model": "broken.osim", "motion": "ik.mot", "loads": "grf.xml", "side": "r", "role": "predict",
         "start": "0.8", "stop": "1.3"},
    ]


@pytest.fixture(scope="module")
def trials_dir(tmp_path_factory):
    """The bundled trial, its mirror (synthetic_cohort.mirror) and a model file OpenSim cannot load."""
    d = tmp_path_factory.mktemp("cohort_trials")
    shutil.copy(fo.MODEL_FILE, d / "model.osim")
    shutil.copy(fo.IK_FILE, d / "ik.mot")
    shutil.copy(fo.GRF_FILE, d / "grf.mot")
    (d / "grf.xml").write_text((fo.OPENSIM_DIR / "grf_walk.xml").read_text().replace("<datafile>grf_walk.mot</datafile>",
                                                                                     "<datafile>grf.mot</datafile>"))
    synthetic_cohort.mirror(d)
    (d / "broken.osim").write_text("<OpenSimDocument><Model name='x'><BodySet><objects><Body>")
    write_manifest(d / "manifest.csv", manifest_rows())
    return d


@pytest.fixture(scope="module")
def client():
    from dask.distributed import Client

    cluster = cohort.local_cluster(2, ":0")
    with Client(cluster) as c:
        yield c
    cluster.close()


def executing(dask_worker):
    """On a worker: its process id and the keys of the tasks it is running now."""
    return os.getpid(), [str(k) for k, ts in dask_worker.state.tasks.items() if ts.state == "executing"]


def kill_during_a_prediction(client, killed: dict, stop: threading.Event):
    """Waits until a worker has been running a good trial's prediction task for 0.5 s, then
    SIGKILLs its process (the nanny starts a new one; the scheduler gives the task to a worker
    again). A bad trial's task may also run that long on a loaded machine before it fails: it is
    not the one to kill, its error is what the test checks."""
    seen = {}
    while not stop.is_set():
        for addr, (pid, keys) in client.run(executing).items():
            for k in keys:
                if any(k.startswith(f"predict-{t}-") for t in GOOD):
                    if k in seen and time.monotonic() - seen[k] > 0.5:
                        killed.update(pid=pid, key=k, address=addr)
                        os.kill(pid, signal.SIGKILL)
                        return
                    seen.setdefault(k, time.monotonic())
        time.sleep(0.1)


def records(out: Path) -> dict:
    return {p.stem: json.loads(p.read_text()) for p in (out / "records").glob("*.json")}


def test_cohort_on_two_workers_with_a_killed_worker_bad_trials_and_resume(fmu_path, trials_dir, client, tmp_path):
    settings = cohort.Settings(str(Path(fmu_path).resolve()), evaluations=300)
    out = tmp_path / "out"
    plan = cohort.plan(cohort.read_manifest(trials_dir / "manifest.csv"), settings)
    cohort.check_workers(client)

    # Run 1, a worker killed while it runs a prediction.
    killed, stop = {}, threading.Event()
    killer = threading.Thread(target=kill_during_a_prediction, args=(client, killed, stop))
    killer.start()
    try:
        counts = cohort.run_dask(plan, settings, out, client, progress=False)
    finally:
        stop.set()
        killer.join()
    assert killed, "no prediction task ran for 0.5 s: the kill did not happen"
    # 7 trials and 2 identifications.
    assert counts["tasks_run"] == 9 and counts["trials_skipped_done"] == 0
    summary = cohort.summarise(plan, out)
    assert summary["ok"] == len(GOOD)
    failed = {f["trial"]: f["error"] for f in summary["failed"]}
    assert set(failed) == set(BAD)
    for trial, text in BAD.items():
        assert text in failed[trial], failed[trial]
    assert str(trials_dir / "broken.osim") in failed["b_cal"]
    assert summary["subjects"]["b"]["status"] == "failed" and summary["subjects"]["a"]["status"] == "ok"
    assert (out / "cohort_errors.png").is_file() and (out / "cohort_parameters.png").is_file()

    rec = records(out)
    trial_killed = next(t for t in GOOD if killed["key"].startswith(f"predict-{t}-"))
    # The killed trial was run again by another process, and completely.
    assert rec[trial_killed]["status"] == "ok" and rec[trial_killed]["worker"]["pid"] != killed["pid"]
    assert all(rec[t]["key"] == plan.keys[t] for t in GOOD)
    # Figures against the plates where there are plates: the calibration stance complete, errors
    # of the dynamically consistent prediction of the size docs/prediction.md reports.
    cal = rec["a_cal"]["figures"]
    assert cal["complete_stances"] == 1 and cal["mean_over_complete_stances"]["vertical_rms_pct_peak"] < 10
    assert rec["a_no_plates"]["figures"]["stances"] == {} and "moment_rms_diff_Nm_per_kg" not in rec["a_no_plates"]["figures"]
    assert rec["a_walk"]["parameters"] == "subjects/a/identified_parameters.json"

    # The results are the undisturbed ones: the same tasks in a plain loop in this process give
    # every trial's outputs byte for byte, the same figures, errors and parameters.
    ref = tmp_path / "undisturbed"
    assert cohort.run_plain(plan, settings, ref)["tasks_run"] == 9
    same, text = cohort_bench.compare(out, ref)
    assert same, text
    assert (ref / "trials" / trial_killed / "grf_predicted.mot").is_file()

    # Run 2, the same manifest: the done trials are skipped (their records untouched), the
    # failed ones are tried again and fail again.
    stamps = {t: record_path_mtime(out, t) for t in GOOD}
    counts = cohort.run_dask(plan, settings, out, client, progress=False)
    # a_missing_motion, b_cal, b's identification, b_walk.
    assert counts == {"tasks_run": 4, "trials_skipped_done": len(GOOD), "tasks_failed": 4}
    assert {t: record_path_mtime(out, t) for t in GOOD} == stamps

    # Run 3, one prediction's window changed: that trial alone is redone.
    write_manifest(trials_dir / "manifest.csv", manifest_rows(walk_stop="1.25"))
    plan3 = cohort.plan(cohort.read_manifest(trials_dir / "manifest.csv"), settings)
    assert [t for t in GOOD if plan3.keys[t] != plan.keys[t]] == ["a_walk"]
    counts = cohort.run_dask(plan3, settings, out, client, progress=False)
    assert counts["tasks_run"] == 5 and counts["trials_skipped_done"] == len(GOOD) - 1
    assert {t: record_path_mtime(out, t) for t in GOOD if t != "a_walk"} == {t: stamps[t] for t in GOOD if t != "a_walk"}
    assert records(out)["a_walk"]["key"] == plan3.keys["a_walk"] and records(out)["a_walk"]["inputs"]["stop"] == 1.25


def record_path_mtime(out: Path, trial: str) -> int:
    return cohort.record_path(out, trial).stat().st_mtime_ns


def test_a_changed_file_changes_only_its_trials_keys(fmu_path, trials_dir, tmp_path):
    """The key is the files' content, not their names or dates: a touched file keeps it, an edited
    calibration file changes its trial's key, its subject's identification and so every prediction
    of the subject."""
    d = tmp_path / "t"
    shutil.copytree(trials_dir, d)
    write_manifest(d / "manifest.csv", manifest_rows())
    settings = cohort.Settings(str(Path(fmu_path).resolve()))
    before = cohort.plan(cohort.read_manifest(d / "manifest.csv"), settings)
    os.utime(d / "ik_mirrored.mot")
    assert cohort.plan(cohort.read_manifest(d / "manifest.csv"), settings).keys == before.keys
    with open(d / "grf.mot", "a") as f:
        f.write("\n")
    after = cohort.plan(cohort.read_manifest(d / "manifest.csv"), settings)
    changed = sorted(t for t in before.keys if after.keys[t] != before.keys[t])
    assert changed == sorted(["a_cal", "a_walk", "a_mirrored", "a_no_plates", "a_missing_motion", "b_cal", "b_walk"])
    assert after.subject_keys["a"] != before.subject_keys["a"]
    # The mirrored plates (another data file) did not change: its trial changed only through the identification.
    assert cohort.trial_inputs_key(before.trials[2], settings, {}) == cohort.trial_inputs_key(after.trials[2], settings, {})


@pytest.mark.parametrize("row, message", [
    ({"role": "fit"}, "role 'fit': calibrate or predict"),
    ({"side": "x"}, "side 'x': r or l"),
    ({"start": "soon"}, "start 'soon' is not a time in s"),
    ({"loads": ""}, "a calibration trial needs its measured loads"),
    ({"trial": "a b"}, "trial name 'a b': use letters, digits"),
])
def test_manifest_errors_stop_before_anything_runs(fmu_path, trials_dir, tmp_path, capsys, row, message):
    rows = manifest_rows()[:1]
    rows[0].update(row)
    write_manifest(tmp_path / "m.csv", rows)
    assert cohort.main([str(tmp_path / "m.csv"), "--fmu", fmu_path, "--out", str(tmp_path / "out"), "--no-dask"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"footcontact-cohort: error: {tmp_path / 'm.csv'}: row 2: ") and message in err, err
    assert not (tmp_path / "out").exists()


def test_json_manifest_reads_as_the_csv_one(trials_dir, tmp_path):
    rows = manifest_rows()
    for r in rows:  # absolute here; relative ones are relative to the manifest
        for k in ("model", "motion", "loads"):
            if r[k]:
                r[k] = str(trials_dir / r[k])
    write_manifest(tmp_path / "m.csv", rows)
    (tmp_path / "m.json").write_text(json.dumps({"trials": rows}))
    from_csv = cohort.read_manifest(tmp_path / "m.csv")
    assert cohort.read_manifest(tmp_path / "m.json") == from_csv
    assert from_csv[0].start == 0.15 and from_csv[3].loads is None and from_csv[0].model == str(trials_dir / "model.osim")
    (tmp_path / "twice.json").write_text(json.dumps([rows[0], rows[0]]))
    with pytest.raises(cohort.ManifestError, match="trial names used twice: a_cal"):
        cohort.read_manifest(tmp_path / "twice.json")


def test_the_command_on_a_running_scheduler_prints_the_dashboard_and_the_failures(fmu_path, trials_dir, client, tmp_path, capsys):
    """`footcontact-cohort --scheduler ADDRESS` (here the LocalCluster's): exit 0 with failed trials,
    one FAILED line each with its error, the summary table with them."""
    rows = [r for r in manifest_rows() if r["trial"] in ("a_missing_motion", "b_cal", "b_walk")]
    for r in rows:
        for k in ("model", "motion", "loads"):
            r[k] = str(trials_dir / r[k]) if r[k] else ""
    write_manifest(tmp_path / "m.csv", rows)
    code = cohort.main([str(tmp_path / "m.csv"), "--scheduler", client.scheduler.address, "--fmu", fmu_path,
                        "--out", str(tmp_path / "out"), "--quiet"])
    text = capsys.readouterr().out
    assert code == 0
    assert f"Dask: 2 workers, dashboard {client.dashboard_link}" in text
    assert "3 trials: 0 ok, 3 failed" in text
    for trial in ("a_missing_motion", "b_cal", "b_walk"):
        assert f"FAILED {trial}: {BAD[trial]}" in text or (f"FAILED {trial}: " in text and BAD[trial] in text)
    with open(tmp_path / "out" / "cohort_summary.csv") as f:
        table = {r["trial"]: r for r in csv.DictReader(f)}
    assert set(table) == {"a_missing_motion", "b_cal", "b_walk"} and all(r["status"] == "failed" and r["error"] for r in table.values())


def test_the_mirrored_walk_swaps_the_feet_and_reflects_across_the_sagittal_plane(trials_dir, tmp_path):
    ik, ikm = fo.read_sto(trials_dir / "ik.mot"), fo.read_sto(trials_dir / "ik_mirrored.mot")
    np.testing.assert_array_equal(ikm["time"], ik["time"])
    for a, b in (("hip_flexion_l", "hip_flexion_r"), ("knee_angle_r_beta", "knee_angle_l_beta"), ("arm_add_r", "arm_add_l"),
                 ("pelvis_tilt", "pelvis_tilt"), ("pelvis_tx", "pelvis_tx"), ("lumbar_extension", "lumbar_extension")):
        np.testing.assert_array_equal(ikm[a], ik[b], err_msg=a)
    for c in ("pelvis_list", "pelvis_rotation", "pelvis_tz", "lumbar_bending", "lumbar_rotation"):
        np.testing.assert_array_equal(ikm[c], -ik[c], err_msg=c)
    grf, grfm = fo.read_sto(trials_dir / "grf.mot"), fo.read_sto(trials_dir / "grf_mirrored.mot")
    for a, b, sign in (("ground_force_l_vy", "ground_force_r_vy", 1), ("ground_force_l_vz", "ground_force_r_vz", -1),
                       ("ground_force_r_pz", "ground_force_l_pz", -1), ("ground_force_r_px", "ground_force_l_px", 1),
                       ("ground_torque_l_y", "ground_torque_r_y", -1), ("ground_torque_l_x", "ground_torque_r_x", -1),
                       ("ground_torque_l_z", "ground_torque_r_z", 1)):
        np.testing.assert_array_equal(grfm[a], sign * grf[b], err_msg=a)
    # Twice is the original.
    shutil.copy(trials_dir / "ik_mirrored.mot", tmp_path / "ik.mot")
    shutil.copy(trials_dir / "grf_mirrored.mot", tmp_path / "grf.mot")
    shutil.copy(trials_dir / "grf.xml", tmp_path / "grf.xml")
    synthetic_cohort.mirror(tmp_path)
    twice = fo.read_sto(tmp_path / "ik_mirrored.mot")
    for c in ik:
        np.testing.assert_array_equal(twice[c], ik[c], err_msg=c)


def test_the_synthetic_manifest_has_one_calibration_per_subject_and_froude_scaled_windows():
    rows = synthetic_cohort.manifest_rows(synthetic_cohort.SCALES)
    assert len(rows) == 54 and len({r["trial"] for r in rows}) == 54
    cal = [r for r in rows if r["role"] == "calibrate"]
    assert [r["subject"] for r in cal] == [f"s{round(100 * s):03d}" for s in synthetic_cohort.SCALES]
    assert all(r["motion"].endswith("/ik.mot") and r["side"] == "r" and float(r["start"]) < 0.267 * np.sqrt(float(r["subject"][1:]) / 100)
               for r in cal)
    s080 = {r["trial"]: r for r in rows if r["subject"] == "s080"}
    assert float(s080["s080_mirrored_l1"]["stop"]) == pytest.approx(1.70 * np.sqrt(0.8), abs=1e-4)
    assert s080["s080_mirrored_l1"]["side"] == "r" and s080["s080_walk_l1"]["side"] == "l"
