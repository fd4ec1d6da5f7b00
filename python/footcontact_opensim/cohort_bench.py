"""The measurements of docs/cohort.md: tasks' time from a cohort's records, two cohorts' results
compared, Dask's own cost on this machine.

    python -m footcontact_opensim.cohort_bench times OUT ...      # Σ wall and CPU of the tasks, per run
    python -m footcontact_opensim.cohort_bench compare OUT_A OUT_B  # byte for byte, figures, parameters
    python -m footcontact_opensim.cohort_bench overhead            # LocalCluster start, per-task cost
"""

from __future__ import annotations

import argparse
import filecmp
import json
import statistics
import sys
import time
from pathlib import Path

# The outputs of a trial that carry its result (the rest are their inputs or derived from them).
RESULT_FILES = ("grf_predicted.mot", "id_predicted.sto", "foot_trial_r.csv", "foot_trial_l.csv")


def load(out: Path):
    trials = {p.stem: json.loads(p.read_text()) for p in (out / "records").glob("*.json")}
    subjects = {p.parent.name: json.loads(p.read_text()) for p in (out / "subjects").glob("*/identification.json")}
    return trials, subjects


def times(out: Path) -> str:
    trials, subjects = load(out)
    tasks = list(trials.values()) + list(subjects.values())
    wall = [r["wall_time_s"] for r in tasks]
    cpu = [r.get("cpu_time_s", float("nan")) for r in tasks]
    trial_cpu = [r.get("cpu_time_s", float("nan")) for r in trials.values()]
    ident_cpu = [r.get("cpu_time_s", float("nan")) for r in subjects.values()]
    pids = sorted({r["worker"]["pid"] for r in tasks if "worker" in r})
    return (f"{out}: {len(trials)} trials, {len(subjects)} identifications; tasks' wall {sum(wall):.1f} s, CPU {sum(cpu):.1f} s "
            f"(CPU per trial mean {statistics.mean(trial_cpu):.2f} s, median {statistics.median(trial_cpu):.2f}, max {max(trial_cpu):.2f}; "
            f"per identification mean {statistics.mean(ident_cpu):.2f} s); largest CPU/wall of a task "
            f"{max(c / w for c, w in zip(cpu, wall)):.3f}; worker processes {pids}; interrupted attempts cleaned "
            f"{sum(r.get('interrupted_attempts_cleaned', 0) for r in trials.values())}")


def compare(a: Path, b: Path) -> tuple[bool, str]:
    ta, sa = load(a)
    tb, sb = load(b)
    problems = []
    if set(ta) != set(tb) or set(sa) != set(sb):
        problems.append(f"different trials or subjects: {sorted(set(ta) ^ set(tb))} {sorted(set(sa) ^ set(sb))}")
    for t in sorted(set(ta) & set(tb)):
        for f in RESULT_FILES:
            fa, fb = a / "trials" / t / f, b / "trials" / t / f
            if fa.is_file() != fb.is_file() or (fa.is_file() and not filecmp.cmp(fa, fb, shallow=False)):
                problems.append(f"{t}/{f} differs")
        fig = [dict(x.get("figures", {}), wall_time_s=None) for x in (ta[t], tb[t])]
        if fig[0] != fig[1] or ta[t]["status"] != tb[t]["status"]:
            problems.append(f"{t}: figures or status differ")
    for s in sorted(set(sa) & set(sb)):
        if sa[s].get("identified") != sb[s].get("identified"):
            problems.append(f"{s}: identified parameters differ")
    n = sum(1 for t in ta if t in tb)
    text = (f"{n} trials ({', '.join(RESULT_FILES)} byte for byte, figures, status) and {len(set(sa) & set(sb))} identifications: "
            + ("identical" if not problems else f"{len(problems)} differences: " + "; ".join(problems[:10])))
    return not problems, text


def overhead() -> str:
    from dask.distributed import Client

    from . import cohort

    lines = []
    t = time.perf_counter()
    cluster = cohort.local_cluster(1, ":0")
    client = Client(cluster)
    client.submit(time.sleep, 0, pure=False).result()
    lines.append(f"LocalCluster of 1 worker started and a first task done: {time.perf_counter() - t:.2f} s")
    t = time.perf_counter()
    client.gather([client.submit(time.sleep, 0, pure=False) for _ in range(1000)])
    lines.append(f"1000 no-op tasks submitted at once: {(time.perf_counter() - t):.2f} ms per task")
    t = time.perf_counter()
    for _ in range(200):
        client.submit(time.sleep, 0, pure=False).result()
    lines.append(f"200 no-op tasks one after the other (round trip): {5 * (time.perf_counter() - t):.2f} ms per task")
    client.close()
    cluster.close()
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m footcontact_opensim.cohort_bench", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    sub.add_parser("times").add_argument("out", type=Path, nargs="+")
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    sub.add_parser("overhead")
    args = ap.parse_args(argv)
    if args.what == "times":
        for out in args.out:
            print(times(out))
        return 0
    if args.what == "compare":
        same, text = compare(args.a, args.b)
        print(text)
        return 0 if same else 1
    print(overhead())
    return 0


if __name__ == "__main__":  # the LocalCluster's worker processes import this module: no work at import
    sys.exit(main())
