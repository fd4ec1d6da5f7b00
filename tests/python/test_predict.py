"""footcontact-predict (python/footcontact_opensim/predict.py): the distribution of the total between
the feet (single and double support, continuity), the total external wrench of a forward
simulation with a known applied force, the written ExternalLoads loaded by OpenSim, and bad
input: one clear message, exit status 2, nothing written."""

from __future__ import annotations

import json

import numpy as np
import opensim as osim
import pytest

import footcontact_opensim as fo
from footcontact_opensim import predict
from footcontact_opensim.distribution import (FootPrediction, SolveSettings, distribute, progression_prior, solve_sample,
                                              walking_heading)
from footcontact_opensim.kinematics import CoordinateSplines, disable_muscles, evaluate
from footcontact_opensim.trial import Motion

fo.quiet_opensim()
BW = 836.5
FEET = {"r": ("calcn_r", "toes_r"), "l": ("calcn_l", "toes_l")}


def wrench_about_origin(loads):
    force = sum(l_["force"] for l_ in loads)
    moment = sum(np.cross(l_["cop"], l_["force"]) + np.array([0.0, l_["tau"], 0.0]) for l_ in loads)
    return force, moment


def test_single_support_puts_the_whole_total_on_the_stance_foot():
    true = {"force": np.array([-120.0, 900.0, 35.0]), "cop": np.array([0.31, 0.0, 0.08]), "tau": 2.0}
    force, moment = wrench_about_origin([true])
    # The contact's COP and free moment right, its size (600 N) and shear wrong.
    stance = FootPrediction(np.array([10.0, 600.0, -20.0]), true["cop"].copy(), true["tau"] * 600.0 / 900.0)
    swing = FootPrediction(np.zeros(3), np.array([-0.2, 0.0, -0.1]), 0.0)
    for prior in ("contact", "com"):
        loads = solve_sample(force, moment, [stance, swing], SolveSettings(BW, shear_prior=prior), com=np.array([0.3, 0.95, 0.0]))
        np.testing.assert_allclose(loads[0].force, true["force"], atol=0.05)
        np.testing.assert_allclose(loads[1].force, 0.0, atol=0.05)
        np.testing.assert_allclose(loads[0].cop, true["cop"], atol=1e-4)
        assert loads[0].free_moment == pytest.approx(true["tau"], abs=0.05)


def test_double_support_recovers_the_true_split_from_a_contact_that_splits_right():
    """Predictions with the true split, COPs and free moments but 40 % too small (the sole off the
    floor): the true loads come back."""
    trail = {"force": np.array([90.0, 350.0, -15.0]), "cop": np.array([0.05, 0.0, -0.09]), "tau": -1.0}
    lead = {"force": np.array([-110.0, 480.0, 25.0]), "cop": np.array([0.62, 0.0, 0.10]), "tau": 1.5}
    force, moment = wrench_about_origin([trail, lead])
    preds = [FootPrediction(0.6 * t["force"], t["cop"].copy(), 0.6 * t["tau"]) for t in (trail, lead)]
    loads = solve_sample(force, moment, preds, SolveSettings(BW, shear_prior="contact"))
    for got, t in zip(loads, (trail, lead)):
        np.testing.assert_allclose(got.force, t["force"], atol=0.05)
        np.testing.assert_allclose(got.cop, t["cop"], atol=2e-4)
        assert got.free_moment == pytest.approx(t["tau"], abs=0.05)
    # The centre-of-mass prior: forces that point at the centre of mass come back from the
    # contact's vertical forces alone (its shear here is wrong on purpose).
    com = np.array([0.35, 0.9, 0.01])
    for t in (trail, lead):
        d = com - t["cop"]
        t["force"] = t["force"][1] * np.array([d[0] / d[1], 1.0, d[2] / d[1]])
    force, moment = wrench_about_origin([trail, lead])
    preds = [FootPrediction(np.array([0.0, 0.6 * t["force"][1], 0.0]), t["cop"].copy(), 0.6 * t["tau"]) for t in (trail, lead)]
    loads = solve_sample(force, moment, preds, SolveSettings(BW, shear_prior="com"), com=com)
    for got, t in zip(loads, (trail, lead)):
        np.testing.assert_allclose(got.force, t["force"], atol=0.05)


def test_double_support_gives_what_the_priors_miss_to_the_leading_foot():
    """The trailing foot's force points at the centre of mass, the leading foot's (just after heel
    strike) has no shear: with the leading foot's shear prior weighted γ the trailing foot keeps
    its force to within the share γ predicts, with γ = 1 it takes a share of the miss by its load;
    the roles follow the direction of travel, not the order of the feet."""
    com = np.array([0.35, 0.9, 0.0])
    trail_cop, lead_cop = np.array([0.05, 0.0, -0.09]), np.array([0.70, 0.0, 0.10])
    d = com - trail_cop
    trail_f = 600.0 * np.array([d[0] / d[1], 1.0, d[2] / d[1]])
    lead_f = np.array([0.0, 250.0, 0.0])
    force = trail_f + lead_f
    moment = np.cross(trail_cop, trail_f) + np.cross(lead_cop, lead_f)
    preds = [FootPrediction(np.array([0.0, 0.6 * f[1], 0.0]), c.copy(), 0.0) for f, c in ((trail_f, trail_cop), (lead_f, lead_cop))]
    miss = np.linalg.norm(com_prior_of(lead_f, lead_cop, com)[[0, 2]])  # the leading foot's prior error
    errors = {}
    for gamma in (1.0, 0.1):
        for heading, order in ((np.array([1.0, 0.0]), (0, 1)), (np.array([-1.0, 0.0]), (1, 0))):
            if heading[0] < 0:  # the same feet walking the other way: mirror x, swap which one leads
                p = [FootPrediction(q.force * [1, 1, 1], q.cop * [-1, 1, 1], 0.0) for q in preds][::-1]
                f_total, m_total, c = force * [-1, 1, 1], (moment * [1, -1, -1]), com * [-1, 1, 1]
                truth = [trail_f * [-1, 1, 1], lead_f * [-1, 1, 1]][::-1]
            else:
                p, f_total, m_total, c, truth = preds, force, moment, com, [trail_f, lead_f]
            loads = solve_sample(f_total, m_total, p, SolveSettings(BW, shear_prior="com", leading_shear_weight=gamma), com=c,
                                 heading=heading)
            np.testing.assert_allclose(sum(l_.force for l_ in loads), f_total, atol=0.05)
            trailing = order[0]
            errors[gamma, heading[0]] = np.linalg.norm((loads[trailing].force - truth[trailing])[[0, 2]])
    for h in (1.0, -1.0):
        share = {g: 600.0 / (600.0 + 250.0 / g) for g in (1.0, 0.1)}  # the trailing foot's share of the miss
        assert errors[0.1, h] == pytest.approx(share[0.1] * miss, rel=0.05, abs=0.5), errors
        assert errors[1.0, h] == pytest.approx(share[1.0] * miss, rel=0.05), errors
        assert errors[0.1, h] < 0.3 * errors[1.0, h]


def com_prior_of(force, cop, com):
    d = com - cop
    return force[1] * np.array([d[0] / d[1], 1.0, d[2] / d[1]])


def test_progression_prior_is_the_stance_line_through_the_first_pass():
    """Over each stance the COP prior becomes the force-weighted straight line in time through the
    first pass's COP: a line comes back exactly, a slow excursion where the foot is lightly loaded
    moves it little; outside the stances (and in a stance too short) the contact's COP stays."""
    t = np.arange(0.0, 1.5, 0.005)
    fy = np.where((t > 0.1) & (t < 0.8), 800.0 * np.sin(np.pi * (t - 0.1) / 0.7) + 30.0, 0.0)
    fy[(t > 1.2) & (t < 1.25)] = 100.0  # a touch of 50 ms: not a stance
    line = np.stack([0.1 + 0.35 * t, 0 * t, -0.17 + 0.01 * t], axis=1)
    excursion = np.where((t > 0.1) & (t < 0.2), 0.03, 0.0)  # 3 cm ahead at loading response
    loads = {"r": {"force": np.stack([0 * t, fy, 0 * t], axis=1), "cop": line + excursion[:, None] * [1, 0, 0]}}
    contact = {"r": {"force": loads["r"]["force"] * 0.5, "cop": line + [0.05, 0.0, 0.0], "free_moment": 0 * t}}
    out = progression_prior(t, {"r": {**loads["r"], "cop": line}}, contact, 20.0)["r"]["cop"]
    stance = (fy > 20.0) & (t < 1.0)
    np.testing.assert_allclose(out[stance], line[stance], atol=1e-9)
    np.testing.assert_allclose(out[~stance], contact["r"]["cop"][~stance])
    out = progression_prior(t, loads, contact, 20.0)["r"]["cop"]
    assert np.max(np.abs(out[stance, 0] - line[stance, 0])) < 0.01  # a third of the excursion: its load is light
    np.testing.assert_allclose(out[stance, 2], line[stance, 2], atol=1e-9)
    assert contact["r"]["cop"][0, 0] == pytest.approx(0.15)  # the input is not modified


def test_walking_heading_is_the_travel_over_the_floor():
    t = np.linspace(0.0, 1.0, 101)
    walk = np.stack([1.3 * t, 0.9 + 0 * t, 0.1 * t], axis=1)
    h = walking_heading(t, walk)
    np.testing.assert_allclose(np.linalg.norm(h, axis=1), 1.0, rtol=1e-9)
    assert h[50, 0] == pytest.approx(1.3 / np.hypot(1.3, 0.1))
    # On a treadmill (belt at -1.2 m/s along x) a centre of mass at rest walks forward.
    np.testing.assert_allclose(walking_heading(t, walk * [0, 1, 0], belt_velocity=-1.2)[50], [1.0, 0.0], atol=1e-12)
    # Standing still: no direction, so no foot leads.
    np.testing.assert_allclose(walking_heading(t, walk * [0.01, 1, 0]), 0.0, atol=0.07)


def test_the_split_is_continuous_and_keeps_friction_and_unilateral_contact():
    """A weight transfer: the contact unloads one foot and loads the other over 0.1 s, the body's
    total is constant. The shares follow without jumps; forces stay in the friction pyramid and
    never pull."""
    n = 201
    s = np.linspace(0.0, 1.0, n)
    ramp = np.clip((s - 0.25) / 0.5, 0, 1)
    total_force = np.tile([15.0, 850.0, 5.0], (n, 1))
    cop_a, cop_b = np.array([0.0, 0.0, -0.1]), np.array([0.6, 0.0, 0.1])
    preds = {
        "a": {"force": np.outer(1 - ramp, [80.0, 700.0, 0.0]), "cop": np.tile(cop_a, (n, 1)), "free_moment": np.zeros(n)},
        "b": {"force": np.outer(ramp, [-80.0, 700.0, 0.0]), "cop": np.tile(cop_b, (n, 1)), "free_moment": np.zeros(n)},
    }
    # The moment the body needs if each foot carries its predicted share at its COP.
    share = (1 - ramp)[:, None] * total_force[0] / 1.0
    total_moment = np.cross(cop_a, share) + np.cross(cop_b, total_force - share)
    settings = SolveSettings(BW, mu=0.8, shear_prior="contact")
    loads = distribute(total_force, total_moment, preds, settings)
    fa, fb = loads["a"]["force"], loads["b"]["force"]
    np.testing.assert_allclose(fa + fb, total_force, atol=0.05)
    np.testing.assert_allclose(fa[:, 1], (1 - ramp) * 850.0, atol=0.5)
    assert np.abs(np.diff(fa[:, 1])).max() < 1.1 * 850.0 / (0.5 * (n - 1))  # no jump beyond the ramp's slope
    for f in (fa, fb):
        assert np.all(f[:, 1] >= -1e-9)
        assert np.all(np.abs(f[:, [0, 2]]) <= 0.8 * f[:, [1]] + 1e-6)
    # A total that pulls the body down is not met by a pulling foot.
    down = solve_sample(np.array([0.0, -50.0, 0.0]), np.zeros(3), [FootPrediction(np.array([0, 10.0, 0]), cop_a, 0.0)], settings)
    assert down[0].force[1] >= 0.0


@pytest.fixture(scope="module")
def pushed_simulation():
    """The subject's model (muscles off) in the trial's pose at 0.5 s (right mid-stance, left
    swing), its joints locked (one rigid body, so that the foot stays on the floor), released and
    pushed by a known force on calcn_r (OpenSim PrescribedForce, integrated by OpenSim's Manager for
    80 ms): its coordinates at 1 kHz, the force and where it acts."""
    model = disable_muscles(osim.Model(str(fo.MODEL_FILE)))
    push = osim.PrescribedForce("push", model.getBodySet().get("calcn_r"))
    push.setPointIsInGlobalFrame(False)
    push.setForceIsInGlobalFrame(True)
    applied, point = np.array([60.0, 700.0, -25.0]), np.array([0.1, -0.02, 0.01])
    push.setForceFunctions(*[osim.Constant(float(v)) for v in applied])
    push.setPointFunctions(*[osim.Constant(float(v)) for v in point])
    model.addForce(push)
    state = model.initSystem()
    motion_in = fo.read_sto(fo.IK_FILE)
    coords = model.getCoordinateSet()
    for i in range(coords.getSize()):
        c = coords.get(i)
        v = np.interp(0.5, motion_in["time"], motion_in[c.getName()])
        c.setValue(state, float(v if c.getMotionType() == 2 else np.deg2rad(v)), False)
    model.assemble(state)
    for i in range(coords.getSize()):
        if not coords.get(i).getName().startswith("pelvis"):
            coords.get(i).setLocked(state, True)
    manager = osim.Manager(model)
    manager.setIntegratorAccuracy(1e-9)
    state.setTime(0.0)
    manager.initialize(state)
    times = np.arange(0.0, 0.0801, 0.001)
    values, where = [], []
    for t in times:
        s = manager.integrate(float(t)) if t > 0 else state
        model.realizePosition(s)
        values.append([coords.get(i).getValue(s) for i in range(coords.getSize())])
        where.append(model.getBodySet().get("calcn_r").findStationLocationInGround(s, osim.Vec3(*point)).to_numpy())
    return {"time": times, "values": np.array(values), "where": np.array(where), "applied": applied,
            "names": [coords.get(i).getName() for i in range(coords.getSize())],
            "paths": [coords.get(i).getAbsolutePathString() for i in range(coords.getSize())]}


def hip_variants(tmp_path, joint="hip_r", ball="BallJoint"):
    """The bundled model with one CustomJoint's rotations made about X, Y, Z in turn, and the same
    joint as a BallJoint (or, for the root, a FreeJoint; OpenSim's ball coordinates are body-fixed
    X-Y-Z angles): the two models have the same poses and motions for the same coordinates, but
    the ball joint's speeds are its angular velocity, not the angles' rates."""
    text = fo.MODEL_FILE.read_text()
    a = text.index(f'<CustomJoint name="{joint}">')
    b = text.index("</CustomJoint>", a) + len("</CustomJoint>")
    block = text[a:b]
    st, se = block.index("<SpatialTransform>"), block.index("</SpatialTransform>") + len("</SpatialTransform>")
    axes = block[st:se]
    for k, axis in ((1, "1 0 0"), (2, "0 1 0"), (3, "0 0 1")):
        i = axes.index(f'<TransformAxis name="rotation{k}">')
        j, e = axes.index("<axis>", i), axes.index("</axis>", i)
        axes = axes[:j] + f"<axis>{axis}</axis>" + axes[e + len("</axis>"):]
    paths = {}
    for kind, xml in (("custom", block[:st] + axes + block[se:]),
                        ("ball", block[:st].replace("<CustomJoint", f"<{ball}") + block[se:].replace("</CustomJoint>", f"</{ball}>"))):
        paths[kind] = tmp_path / f"{joint}_{kind}.osim"
        paths[kind].write_text(text[:a] + xml + text[b:])
    return paths


@pytest.mark.parametrize("joint, kind", [("hip_r", "BallJoint"), ("ground_pelvis", "FreeJoint")])
def test_a_ball_joint_gives_the_kinematics_and_total_of_the_same_rotations_as_a_custom_joint(tmp_path, joint, kind):
    """Also a free joint at the root: its rotations as a ball joint's, its translations plain."""
    from footcontact_opensim.trial import load_model, read_motion

    out = {}
    for kind, path in hip_variants(tmp_path, joint, kind).items():
        model = disable_muscles(load_model(path))
        motion = read_motion(fo.IK_FILE, model)
        out[kind] = evaluate(model, CoordinateSplines(model, motion, 6.0), np.arange(0.5, 1.0, 0.01), FEET)
    assert model.getWorkingState().getNQ() == model.getWorkingState().getNU() + 1  # the ball's unused quaternion slot
    for side in FEET:  # the right foot hangs from the ball joint: positions, orientations, velocities
        np.testing.assert_allclose(out["ball"].feet[side], out["custom"].feet[side], atol=1e-9)
    assert np.ptp(out["ball"].feet["r"][:, 20:26], axis=0).min() > 0.1  # the toes' velocities move
    np.testing.assert_allclose(out["ball"].total_force, out["custom"].total_force, atol=1e-6)
    np.testing.assert_allclose(out["ball"].total_moment, out["custom"].total_moment, atol=1e-6)


def test_prediction_with_a_ball_joint_gives_the_loads_and_moments_of_the_custom_joint(fmu_path, tmp_path):
    """End to end: the same loads, and the same knee and ankle moments (for a ball joint the ID is
    the package's own, OpenSim's tool taking the ball's speeds as its angles' rates)."""
    out = {}
    for kind, path in hip_variants(tmp_path).items():
        assert predict.main(["--fmu", fmu_path, "--model", str(path), "--start", "0.45", "--stop", "1.0", "--out",
                             str(tmp_path / kind), "--no-plot"]) == 0
        out[kind] = {f: fo.read_sto(tmp_path / kind / f) for f in ("grf_predicted.mot", "id_predicted.sto", "id_measured.sto")}
    for f, cols in (("grf_predicted.mot", ["ground_force_r_vy", "ground_force_r_px", "ground_force_l_vx"]),
                    ("id_predicted.sto", ["knee_angle_r_moment", "ankle_angle_r_moment", "knee_angle_l_moment", "pelvis_tilt_moment"]),
                    ("id_measured.sto", ["knee_angle_r_moment", "ankle_angle_r_moment"])):
        a, b = out["ball"][f], out["custom"][f]
        for c in cols:
            assert np.ptp(b[c]) > 1.0, (f, c)
            np.testing.assert_allclose(a[c], np.interp(a["time"], b["time"], b[c]), atol=0.02 * np.ptp(b[c]), err_msg=f"{f} {c}")


def test_total_wrench_of_a_forward_simulation_with_a_known_force(pushed_simulation):
    """The total external wrench the tool computes from the simulated motion is the applied
    force and its moment."""
    sim = pushed_simulation
    motion = Motion(fo.IK_FILE, sim["time"], dict(zip(sim["names"], sim["values"].T)))
    check = disable_muscles(osim.Model(str(fo.MODEL_FILE)))
    inner = sim["time"][10:-10]
    kin = evaluate(check, CoordinateSplines(check, motion, 0.0), inner, FEET)
    np.testing.assert_allclose(kin.total_force, np.tile(sim["applied"], (len(inner), 1)), atol=0.5)
    np.testing.assert_allclose(kin.total_moment, np.cross(sim["where"][10:-10], sim["applied"]), atol=0.5)


def test_prediction_gets_the_known_force_of_a_forward_simulation_back(fmu_path, pushed_simulation, tmp_path):
    """End to end on the simulated trial (a .sto with state-path labels in radians, as Moco writes
    them): the right foot, the only one on the floor, gets the applied force; the left, in swing,
    nothing; ID with the predicted loads needs no residual force."""
    sim = pushed_simulation
    sto = tmp_path / "pushed.sto"
    table = osim.TimeSeriesTable(osim.StdVectorDouble(sim["time"].tolist()), osim.Matrix.createFromMat(np.ascontiguousarray(sim["values"])),
                                 osim.StdVectorString([p + "/value" for p in sim["paths"]]))
    table.addTableMetaDataString("inDegrees", "no")
    osim.STOFileAdapter.write(table, str(sto))
    out = tmp_path / "out"
    code = predict.main(["--fmu", fmu_path, "--motion", str(sto), "--loads", "none", "--cutoff", "0", "--rate", "1000",
                         "--start", "0.01", "--stop", "0.07", "--out", str(out), "--no-plot"])
    assert code == 0
    mot = fo.read_sto(out / "grf_predicted.mot")
    right = np.stack([mot[f"ground_force_r_v{a}"] for a in "xyz"], axis=1)
    left = np.stack([mot[f"ground_force_l_v{a}"] for a in "xyz"], axis=1)
    np.testing.assert_allclose(right, np.tile(sim["applied"], (len(right), 1)), atol=1.0)
    np.testing.assert_allclose(left, 0.0, atol=1.0)
    residuals = json.loads((out / "summary.json").read_text())["id"]["root_residuals_rms"]
    for c in ("pelvis_tx_force", "pelvis_ty_force", "pelvis_tz_force"):
        assert residuals[c]["predicted_loads"] < 1.0, (c, residuals[c])


@pytest.fixture(scope="module")
def short_run(fmu_path, tmp_path_factory):
    """The bundled trial, 0.45-1.0 s: right single support into double support."""
    out = tmp_path_factory.mktemp("predict") / "out"
    code = predict.main(["--fmu", fmu_path, "--start", "0.45", "--stop", "1.0", "--out", str(out), "--no-plot"])
    assert code == 0
    return out, json.loads((out / "summary.json").read_text())


def test_prediction_on_the_bundled_trial_keeps_the_total_and_beats_the_plates_residuals(short_run):
    out, summary = short_run
    for name in ("grf_predicted.mot", "grf_predicted.xml", "id_predicted.sto", "id_measured.sto", "coordinates_filtered.sto",
                 "summary.json", "foot_trial_r.csv", "foot_trial_l.csv"):
        assert (out / name).is_file(), name
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".out.")]  # no temporary directory left
    assert summary["total_force_kept_N_rms"] < 1.0
    res = summary["id"]["root_residuals_rms"]
    for c in ("pelvis_tx_force", "pelvis_ty_force", "pelvis_tz_force"):
        assert res[c]["predicted_loads"] < 0.1 * res[c]["measured_loads"], c
    e = summary["grf"]["r stance 1"]
    assert e["vertical_rms_pct_peak"] < 8.0 and e["cop_rms_cm"] < 3.0, e
    # The leading foot's weaker shear prior: 8.9 % here, 10.6 % with it weighted as the trailing one's.
    assert e["ap_rms_pct_p2p"] < 10.0, e


def test_written_external_loads_load_in_opensim_and_move_with_their_data(short_run, tmp_path):
    """OpenSim reads the written pair (the xml names its data file relative to itself), applies it
    to the feet's bodies, and its InverseDynamicsTool gives the tool's own result from a copy of
    the pair moved elsewhere."""
    out, _ = short_run
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    for name in ("grf_predicted.mot", "grf_predicted.xml", "coordinates_filtered.sto"):
        (moved / name).write_bytes((out / name).read_bytes())
    loads = osim.ExternalLoads(str(moved / "grf_predicted.xml"), True)
    assert loads.getSize() == 2
    assert {loads.get(i).getAppliedToBodyName() for i in range(2)} == {"calcn_r", "calcn_l"}
    model = osim.Model(str(fo.MODEL_FILE))
    again = predict.run_id(model, moved / "coordinates_filtered.sto", moved / "grf_predicted.xml", 0.45, 1.0, tmp_path / "id.sto")
    reference = fo.read_sto(out / "id_predicted.sto")
    for col in ("hip_flexion_r_moment", "ankle_angle_l_moment", "pelvis_ty_force"):
        np.testing.assert_allclose(again[col], reference[col], atol=1e-6, err_msg=col)
    mot = fo.read_sto(moved / "grf_predicted.mot")
    # Right mid-stance (0.45-0.70 s) carries the body: 729.1 N measured (the subject weighs ~706 N).
    assert abs(mot["ground_force_r_vy"][:50].mean() - 729.1) < 0.03 * 729.1


# Bad input --------------------------------------------------------------------------------------


def write_motion(path, drop=(), nan_at=None):
    table = osim.TimeSeriesTable(str(fo.IK_FILE))
    for c in drop:
        table.removeColumn(c)
    if nan_at is not None:
        row = table.getRowAtIndex(nan_at)
        row[3] = float("nan")
        table.setRowAtIndex(nan_at, row)
    osim.STOFileAdapter.write(table, str(path))
    return path


def bad_cases(tmp_path):
    broken = tmp_path / "broken.osim"
    broken.write_text("<OpenSimDocument><Model name='x'><BodySet><objects><Body name='b'><mass>oops")
    xml = tmp_path / "loads.xml"
    xml.write_text((fo.OPENSIM_DIR / "grf_walk.xml").read_text().replace("ground_force_l_v<", "ground_force_left_v<")
                   .replace("<datafile>grf_walk.mot", f"<datafile>{fo.GRF_FILE}"))
    return [
        (["--model", str(broken)], "broken.osim: OpenSim cannot load this model"),
        (["--model", str(tmp_path / "missing.osim")], "missing.osim: model file not found"),
        (["--motion", str(write_motion(tmp_path / "no_ankle.mot", drop=["ankle_angle_r"]))], "no_ankle.mot: no column for ankle_angle_r"),
        (["--motion", str(write_motion(tmp_path / "nan.mot", nan_at=40))], "nan.mot: column"),
        (["--start", "1.0", "--stop", "3.0"], "ik_walk.mot: time window 1.0..3.0 s is outside the motion"),
        (["--right", "calcn_r,toe_r"], "subject_walk_scaled.osim: no body 'toe_r' (foot r)"),
        (["--loads", str(xml)], "grf_walk.mot: no column 'ground_force_left_vx'"),
        (["--floor-height", "low"], "--floor-height 'low'"),
        (["--leading-shear-weight", "0"], "--leading-shear-weight 0.0: must be in (0, 1]"),
    ]


def test_bad_input_gives_one_message_naming_the_file_and_writes_nothing(fmu_path, tmp_path, capsys):
    for extra, message in bad_cases(tmp_path):
        out = tmp_path / "out"
        code = predict.main(["--fmu", fmu_path, "--out", str(out), "--no-plot", *extra])
        err = capsys.readouterr().err
        assert code == 2, (extra, err)
        assert message in err, (extra, err)
        assert err.count("\n") == 1 and err.startswith("footcontact-predict: error: "), err
        assert not out.exists(), extra
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_a_failure_while_writing_leaves_no_output(fmu_path, tmp_path, monkeypatch):
    """Outputs appear complete or not at all: a failure after the temporary directory has
    files in it (here OpenSim's ID, made to fail) leaves neither the output nor the temporary."""
    def failing(*_args, **_kw):
        raise RuntimeError("InverseDynamicsTool failed (test)")

    monkeypatch.setattr(predict, "run_id", failing)
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="test"):
        predict.main(["--fmu", fmu_path, "--start", "0.5", "--stop", "0.6", "--out", str(out), "--no-plot"])
    assert list(tmp_path.iterdir()) == []


# Sphere placement and the second (similar) trial ------------------------------------------------


@pytest.fixture(scope="module")
def similar_trial(tmp_path_factory):
    from footcontact_opensim import similar

    out = tmp_path_factory.mktemp("similar")
    similar.make(0.85, out)
    return out


def foot_kinematics(model_file, motion_file, t0, t1, rate=100.0):
    from footcontact_opensim.trial import load_model, read_motion

    model = load_model(model_file)
    motion = read_motion(motion_file, model)
    model = disable_muscles(model)
    times = np.arange(t0, t1, 1.0 / rate)
    return model, evaluate(model, CoordinateSplines(model, motion, 6.0), times, FEET)


def sphere_penetrations(fmu_path, side, parameters, inputs):
    """The FMU's sphere[i].penetration over the samples (m), through parameters.file."""
    fmu = fo.FMUFile.open(fmu_path)
    slave = fo.FootContactFMU(fmu, side, {"parameters.file": str(parameters), "floor.height": 0.0})
    try:
        vrs = [slave.vars[f"sphere[{i}].penetration"].valueReference for i in range(1, 7)]
        out = []
        for u in inputs:
            slave.evaluate(u)
            out.append(slave.fmu.getReal(vrs))
        return np.array(out)
    finally:
        slave.free()


def test_spheres_placed_on_the_bundled_feet_are_the_moco_set_touching_the_floor_when_flat(fmu_path, tmp_path):
    from footcontact_opensim import spheres

    model, kin = foot_kinematics(fo.MODEL_FILE, fo.IK_FILE, 0.2, 2.3)
    for side in fo.SIDES:
        placed = spheres.place(model, *FEET[side], side, kin.feet[side], floor_height=0.0)
        assert placed["scale"] == pytest.approx(1.0, abs=1e-9)
        for got, moco in zip(placed["spheres"], fo.moco_spheres_right()):
            assert got["radius"] == pytest.approx(moco["radius"], abs=1e-12)
            np.testing.assert_allclose(np.array(got["location"])[[0, 2]], np.array(moco["location"])[[0, 2]], atol=1e-12)
        path = tmp_path / f"spheres_{side}.json"
        spheres.write_parameter_file(path, placed, {"test": True})
        # Through the FMU (its own geometry): in flat foot the spheres just touch the floor.
        flat = spheres.flat_foot_samples(kin.feet[side][:, 0:13])
        depth = sphere_penetrations(fmu_path, side, path, kin.feet[side][flat])
        np.testing.assert_allclose(np.median(depth, axis=0), 0.0, atol=1e-6)
        # and the flat phase is flat: every sphere within 1.5 cm of the floor (the marker-based sole
        # moves by several mm in foot-flat, data README; the toes by up to 1 cm here)
        assert np.abs(depth).max() < 0.015
        # The same set for OpenSim's own contact spheres.
        listed = spheres.spheres_from_parameter_file(path, FEET[side])
        assert [s["body"] for s in listed] == [FEET[side][1 if m["body"].startswith("toes") else 0] for m in fo.moco_spheres_right()]
        assert [s["location"] for s in listed] == [s["location"] for s in placed["spheres"]]


def test_spheres_on_a_scaled_model_scale_with_its_foot(similar_trial):
    from footcontact_opensim import spheres

    model, kin = foot_kinematics(similar_trial / "model.osim", similar_trial / "ik.mot", 0.2, 2.1)
    placed = spheres.place(model, *FEET["r"], "r", kin.feet["r"])
    assert placed["scale"] == pytest.approx(0.85, abs=1e-9)
    for got, moco in zip(placed["spheres"], fo.moco_spheres_right()):
        assert got["radius"] == pytest.approx(0.85 * moco["radius"], abs=1e-12)
        np.testing.assert_allclose(np.array(got["location"])[[0, 2]], 0.85 * np.array(moco["location"])[[0, 2]], atol=1e-12)


def test_the_similar_trial_is_dynamically_similar(similar_trial, tmp_path):
    """The scaled model on the scaled motion needs the scaled plates: the body's total force
    equals the original's times s³ at the matching times (to the filter's different cut-off in
    the scaled time base: a few newtons)."""
    s = 0.85
    _, orig = foot_kinematics(fo.MODEL_FILE, fo.IK_FILE, 0.5, 1.5)
    _, scaled = foot_kinematics(similar_trial / "model.osim", similar_trial / "ik.mot", 0.5 * np.sqrt(s), 1.5 * np.sqrt(s),
                                rate=100.0 / np.sqrt(s))
    n = min(len(orig.time), len(scaled.time))
    diff = scaled.total_force[:n] - s ** 3 * orig.total_force[:n]
    assert np.sqrt(np.mean(diff ** 2)) < 0.02 * s ** 3 * 836.5
    grf = fo.read_sto(similar_trial / "grf.mot")
    ref = fo.read_sto(fo.GRF_FILE)
    k = 1000
    assert grf["time"][k] == pytest.approx(np.sqrt(s) * ref["time"][k])
    assert grf["ground_force_r_vy"][k] == pytest.approx(s ** 3 * ref["ground_force_r_vy"][k])
    assert grf["ground_force_r_px"][k] == pytest.approx(s * ref["ground_force_r_px"][k])


def test_prediction_on_the_similar_trial_with_placed_spheres(fmu_path, similar_trial, tmp_path):
    out = tmp_path / "out"
    code = predict.main(["--fmu", fmu_path, "--model", str(similar_trial / "model.osim"), "--motion", str(similar_trial / "ik.mot"),
                         "--loads", str(similar_trial / "grf.xml"), "--spheres", "auto", "--start", "0.4", "--stop", "0.95",
                         "--out", str(out), "--no-plot"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (out / "spheres_r.json").is_file() and (out / "spheres_l.json").is_file()
    e = summary["grf"]["r stance 1"]
    assert e["vertical_rms_pct_peak"] < 8.0 and e["cop_rms_cm"] < 3.0, e


# Identification on trial files ------------------------------------------------------------------


def vendored_trial_csv(path, mirror=False, every=10):
    """The bundled right-foot kinematics and plate as one trial file of the prediction tool's
    format (200 Hz); `mirror`: the same foot mirrored across the sagittal plane, a left foot."""
    from footcontact_opensim.identify import GRF_COLUMNS, KIN_COLUMNS

    kin = np.genfromtxt(fo.DATA_DIR / "foot_kinematics_right.csv", delimiter=",", names=True)[::every]
    grf = np.genfromtxt(fo.DATA_DIR / "grf_right.csv", delimiter=",", names=True)[::every]
    cols = {c: kin[c].copy() for c in kin.dtype.names}
    plate = {c: np.nan_to_num(grf[c].copy()) for c in GRF_COLUMNS}
    if mirror:
        for seg in ("calcn", "toes"):
            for c in ("pz", "qx", "qy", "vz", "wx", "wy"):
                cols[f"{seg}_{c}"] *= -1
        for c in ("Fz", "COPz", "Mfree"):
            plate[c] *= -1
    names = ["time"] + KIN_COLUMNS + GRF_COLUMNS
    data = np.stack([cols["time"]] + [cols[c] for c in KIN_COLUMNS] + [plate[c] for c in GRF_COLUMNS], axis=1)
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.10g")
    return path


def test_identification_on_trial_files_both_feet_one_mirrored_set(fmu_path, tmp_path, capsys):
    from footcontact_opensim import identify

    right = vendored_trial_csv(tmp_path / "walk_r.csv")
    left = vendored_trial_csv(tmp_path / "walk_l.csv", mirror=True)
    out = tmp_path / "id"
    code = identify.main([str(right), str(left), "--calibrate", "1", "--evaluations", "300", "--fmu", fmu_path, "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / "identify_summary.json").read_text())
    st = summary["stances"]
    assert [(s["role"], s["side"]) for s in st] == [("calibration", "r"), ("held out", "r"), ("held out", "l"), ("held out", "l")]
    assert summary["objective"] < 0.6 * summary["start_objective"]
    # One parameter set, mirrored for the left foot: the mirrored stances give the right's errors.
    for a, b in ((st[0], st[2]), (st[1], st[3])):
        for label in ("default", "identified"):
            for k in ("vertical_rms_N", "ap_rms_N", "ml_rms_N", "cop_rms_cm"):
                assert b[label][k] == pytest.approx(a[label][k], rel=1e-6, abs=1e-6), (label, k)
    # The held-out stance: the identified set beats the FMU's defaults by a wide margin.
    assert st[1]["identified"]["vertical_rms_N"] < 0.5 * st[1]["default"]["vertical_rms_N"]
    # The written file is a parameter file the FMU takes.
    pfile = json.loads((out / "identified_parameters.json").read_text())
    slave = fo.FootContactFMU(fo.FMUFile.open(fmu_path), "l", {"parameters.file": str(out / "identified_parameters.json")})
    slave.free()
    assert set(pfile["parameters"]) >= {"floor.height", "normal.opensim.stiffness"}


def test_identification_refuses_a_trial_file_without_its_columns(fmu_path, tmp_path, capsys):
    from footcontact_opensim import identify

    bad = tmp_path / "walk_r.csv"
    bad.write_text("time,calcn_px\n0,0\n")
    assert identify.main([str(bad), "--fmu", fmu_path, "--out", str(tmp_path / "id")]) == 2
    err = capsys.readouterr().err
    assert "walk_r.csv: no column calcn_py" in err and not (tmp_path / "id").exists()


def test_the_installed_command_exits_2_with_one_line_for_a_bad_window(fmu_path, tmp_path):
    """The console script of the README (`.venv/bin/footcontact-predict`) as a user runs it."""
    import subprocess
    import sys
    from pathlib import Path

    command = Path(sys.executable).parent / "footcontact-predict"
    assert command.is_file(), "install the package: pip install -e python/ (tests/run_all.sh does)"
    run = subprocess.run([str(command), "--fmu", fmu_path, "--start", "-1", "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    assert run.stderr.strip().startswith("footcontact-predict: error: ") and "is outside the motion" in run.stderr
    assert run.stdout == "" and not (tmp_path / "out").exists()
