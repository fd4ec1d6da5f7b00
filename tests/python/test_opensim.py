"""The OpenSim workflows (footcontact_opensim.inverse_dynamics, .closed_loop) and their helper, with the subject's OpenSim model:
frames against the vendored kinematics, the left foot as the mirror image, workflow 1 (ID
without force plates) and workflow 2 (closed loop) on short windows, and the FMU's segment
wrenches applied in OpenSim against the FMU's total ground reaction."""

from __future__ import annotations

import json

import numpy as np
import opensim as osim
import pytest

import footcontact_opensim as fo
from footcontact_opensim import closed_loop, inverse_dynamics
from footcontact_testlib import KINEMATICS_CSV, ROOT, read_csv_columns

fo.quiet_opensim()
FLOOR = -0.00757  # the main job's stance-1 floor; the workflows' own fit is not under test here


@pytest.fixture(scope="module")
def fmu(fmu_path, tmp_path_factory):
    return fo.FMUFile.open(fmu_path, unzipdir=str(tmp_path_factory.mktemp("fmu-opensim")))


@pytest.fixture(scope="module")
def model_and_trajectory():
    model = osim.Model(str(fo.MODEL_FILE))
    state = model.initSystem()
    return model, state, fo.CoordinateTrajectory(model)


def test_frames_reproduce_the_vendored_foot_kinematics(model_and_trajectory):
    """calcn_r/toes_r read from the model reproduce foot_kinematics_right.csv (same filter and
    spline), so the helper's inputs are the quantities the FMU was built and tested on."""
    model, state, trajectory = model_and_trajectory
    kin = read_csv_columns(KINEMATICS_CSV)
    foot = fo.FootKinematics(model, "r")
    rows = np.linspace(0, len(kin["time"]) - 1, 15).astype(int)
    for i in rows:
        trajectory.set_state(state, float(kin["time"][i]))
        got = foot.inputs(state)
        for j, name in enumerate(fo.INPUT_NAMES):
            seg, qty, comp = name.split(".")
            column = f"{fo.SEGMENT_BODIES[seg]}_{dict(position='p', orientation='q', velocity='v', angular_velocity='w')[qty]}{comp}"
            want = kin[column][i]
            if qty == "orientation":  # q and -q are the same rotation
                sign = np.sign(np.dot(got[j - "wxyz".index(comp):][:4], [kin[f"{column[:-1]}{c}"][i] for c in "wxyz"]))
                assert abs(sign * got[j] - want) < 1e-7, (name, kin["time"][i], got[j], want)
            else:
                tol = 1e-7 if qty == "position" else 1e-6
                assert abs(got[j] - want) < tol, (name, kin["time"][i], got[j], want)


def mirror_inputs(u: np.ndarray) -> np.ndarray:
    """Reflect one foot's inputs through the sagittal plane (z -> -z): positions and velocities
    negate z; a rotation R -> S R S (S = diag(1, 1, -1)) is the quaternion (w, -x, -y, z); an
    angular velocity (pseudo-vector) becomes (-x, -y, z)."""
    u = u.copy()
    for seg in fo.SEGMENT_BODIES:
        k = lambda q, c: fo.INPUT_NAMES.index(f"{seg}.{q}.{c}")
        u[..., k("position", "z")] *= -1
        u[..., k("velocity", "z")] *= -1
        u[..., k("orientation", "x")] *= -1
        u[..., k("orientation", "y")] *= -1
        u[..., k("angular_velocity", "x")] *= -1
        u[..., k("angular_velocity", "y")] *= -1
    return u


def run(fmu, side, inputs, params):
    slave = fo.FootContactFMU(fmu, side, params, start_time=0.0)
    try:
        return np.array([slave.step(k * 5e-4, 5e-4, u) for k, u in enumerate(inputs)])
    finally:
        slave.free()


def custom_sphere_parameters() -> dict:
    params: dict = {"spheres.preset": "custom", "spheres.count": len(fo.moco_spheres_right())}
    for i, s in enumerate(fo.moco_spheres_right(), start=1):
        params[f"sphere[{i}].segment"] = 1 if s["body"].startswith("calcn") else 2
        for a, x in zip("xyz", s["location"]):
            params[f"sphere[{i}].center.{a}"] = x
        params[f"sphere[{i}].radius"] = s["radius"]
    return params


def test_left_foot_is_the_mirror_of_the_right(fmu):
    """The left-foot configuration (side_parameters('l')) driven by the mirrored right-foot
    kinematics gives the mirrored ground reaction, sample by sample; and the JSON spheres that
    the closed loop gives OpenSim's own contact are the FMU's default preset."""
    kin = read_csv_columns(KINEMATICS_CSV)
    sel = slice(400, 1700, 5)  # right stance 1 at 400 Hz
    cols = [f"{fo.SEGMENT_BODIES[n.split('.')[0]]}_{dict(position='p', orientation='q', velocity='v', angular_velocity='w')[n.split('.')[1]]}{n[-1]}" for n in fo.INPUT_NAMES]
    right_in = np.stack([kin[c][sel] for c in cols], axis=1)
    params = {"floor.height": FLOOR}
    right = run(fmu, "r", right_in, params)
    left = run(fmu, "l", mirror_inputs(right_in), params)
    assert np.array_equal(run(fmu, "r", right_in, {**custom_sphere_parameters(), **params}), right)
    assert fo.output(right, "grf.force.y").max() > 500  # the stance is in contact
    flip = {"grf.force.z", "grf.cop.z", "grf.moment.x", "grf.moment.y", "grf.free_moment"}
    flip |= {f"{s}.force.z" for s in fo.SEGMENT_BODIES} | {f"{s}.moment.{a}" for s in fo.SEGMENT_BODIES for a in "xy"}
    for name in fo.OUTPUT_NAMES:
        sign = -1.0 if name in flip else 1.0
        r, l_ = fo.output(right, name), fo.output(left, name)
        np.testing.assert_allclose(sign * l_, r, rtol=1e-9, atol=1e-9, err_msg=name)


@pytest.fixture(scope="module")
def workflow1(fmu_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("inverse_dynamics")
    summary = inverse_dynamics.workflow(
        ["--fmu", fmu_path, "--start", "0.45", "--stop", "0.55", "--floor-height", str(FLOOR), "--out", str(out), "--no-plot"]
    )
    return out, summary


def test_workflow1_inverse_dynamics_short_window(workflow1):
    out, summary = workflow1
    for name in ("grf_predicted.mot", "grf_predicted.xml", "id_measured.sto", "id_predicted.sto", "summary.json"):
        assert (out / name).is_file(), name
    assert json.loads((out / "summary.json").read_text())["floor"]["floor_height"] == FLOOR
    # The predicted loads load in OpenSim's ExternalLoads and apply to the model.
    model = osim.Model(str(fo.MODEL_FILE))
    loads = osim.ExternalLoads(str(out / "grf_predicted.xml"), True)
    assert loads.getSize() == 2
    assert {loads.get(i).getAppliedToBodyName() for i in range(2)} == {"calcn_r", "calcn_l"}
    model.addModelComponent(loads)
    model.initSystem()
    predicted, measured = fo.read_sto(out / "id_predicted.sto"), fo.read_sto(out / "id_measured.sto")
    for side in fo.SIDES:
        for j in inverse_dynamics.SAGITTAL:
            col = f"{j}_{side}_moment"
            assert np.all(np.isfinite(predicted[col])) and np.all(np.isfinite(measured[col])), col
    # Mid right stance: the predicted right load is the plate's, within twice the model's error
    # measured here (798 N against the plate's 867 N over 0.45-0.55 s, -8 %).
    mot = fo.read_sto(out / "grf_predicted.mot")
    grf = fo.read_sto(fo.GRF_FILE)
    plate = grf["ground_force_r_vy"][(grf["time"] >= 0.45 - 1e-9) & (grf["time"] <= 0.55 + 1e-9)].mean()
    assert abs(mot["ground_force_r_vy"].mean() - plate) < 0.16 * plate, (mot["ground_force_r_vy"].mean(), plate)
    d = summary["id"]["plate-covered window"]["moments_rms_diff_Nm_per_kg"]
    assert all(np.isfinite(v) for v in d.values())


def docs_section(heading: str) -> str:
    """docs/validation.md from `heading` to the next paragraph heading, whitespace collapsed."""
    text = (ROOT / "docs" / "validation.md").read_text()
    start = text.index(heading)
    end = text.find("\n\n**", start + len(heading))
    return " ".join(text[start : end if end > 0 else None].split())


def test_workflow1_figures_in_the_docs_are_the_command(tmp_path):
    """docs/validation.md's workflow-1 paragraph quotes the default run of
    footcontact-inverse-dynamics (the floor fitted on right stance 1, the whole trial) at the
    precision it prints them: each figure is checked against that run's summary."""
    s = inverse_dynamics.workflow(["--out", str(tmp_path), "--no-plot"])
    doc = docs_section("**Workflow 1 (inverse dynamics without force plates):**")
    mm = f"{1000 * s['floor']['floor_height']:.2f}".replace("-", "\u2212")
    covered = s["id"]["plate-covered window"]
    moments = covered["moments_rms_diff_Nm_per_kg"]
    held = s["id"]["right stance 2 (held out)"]["moments_rms_diff_Nm_per_kg"]
    pelvis = covered["pelvis_residuals"]
    grf = s["grf"]["plate-covered window"]["r"]
    a, b = s["plate_covered_window_s"]
    both = lambda j: f"{moments[j + '_r']:.2f} / {moments[j + '_l']:.2f}"  # noqa: E731
    residuals = lambda key: " / ".join(f"{pelvis[f'pelvis_t{c}_force'][key]:.0f}" for c in "xyz")  # noqa: E731
    quoted = [
        f"the floor fitted on right stance 1 is {mm} mm ({s['floor']['rms_N']:.0f} N vertical RMS there",
        f"Over the plate-covered window ({a:.4f}\u2013{b:.4f} s)",
        f"hip {both('hip_flexion')}, knee {both('knee_angle')}, ankle {both('ankle_angle')} (right / left)",
        f"on the held-out right stance 2 hip {held['hip_flexion_r']:.2f}, knee {held['knee_angle_r']:.2f}, ankle {held['ankle_angle_r']:.2f} (right)",
        f"the pelvis residual forces grow from {residuals('rms_measured_loads')} N RMS (x / y / z, measured loads) to {residuals('rms_predicted_loads')} N",
        f"AP RMS {grf['Fx_rms_N']:.0f} N, ML {grf['Fz_rms_N']:.0f} N on the right foot",
        f"the vertical error ({grf['Fy_rms_N']:.0f} N RMS)",
    ]
    for q in quoted:
        assert q in doc, f"docs/validation.md workflow 1 should say {q!r}; it says:\n{doc}"


def test_external_loads_writer_reproduces_the_measured_loads_file(workflow1, tmp_path):
    """The measured plates written through write_external_loads give the same inverse dynamics
    as grf_walk.xml/grf_walk.mot: columns, identifiers, frames and bodies are right."""
    out, _ = workflow1
    grf = fo.read_sto(fo.GRF_FILE)
    sel = (grf["time"] >= 0.44) & (grf["time"] <= 0.56)
    loads = {s: np.stack([grf[c][sel] for c in fo.grf_columns(s)], axis=1) for s in fo.SIDES}
    fo.write_external_loads(tmp_path / "rewritten.mot", tmp_path / "rewritten.xml", grf["time"][sel], loads)
    again = fo.run_inverse_dynamics(fo.MODEL_FILE, out / "coordinates_filtered.sto", tmp_path / "rewritten.xml", 0.45, 0.55, tmp_path / "id.sto")
    reference = fo.read_sto(out / "id_measured.sto")
    for col in reference:
        np.testing.assert_allclose(again[col], reference[col], rtol=1e-6, atol=1e-6, err_msg=col)


def test_segment_wrenches_in_opensim_reproduce_the_fmu_grf_and_cop(fmu, model_and_trajectory, tmp_path):
    """The FMU's hindfoot/toes wrenches (about each segment origin) applied to calcn/toes by
    SegmentWrenchActuators load the model exactly as the FMU's total GRF applied at its COP with
    its free moment (an ExternalLoads file, OpenSim's force-plate convention): OpenSim's inverse
    dynamics (no gravity, at rest) gives the same generalised forces for every coordinate but
    the mtp joints (loaded by the toes' share only in the first case)."""
    model0, state0, trajectory = model_and_trajectory
    times = np.array([0.45, 0.5, 0.9, 0.95])  # right mid-stance; left stance at 0.9-0.95
    feet = {s: fo.FootKinematics(model0, s) for s in fo.SIDES}
    inputs = {s: [] for s in fo.SIDES}
    for t in times:
        trajectory.set_state(state0, float(t))
        for s in fo.SIDES:
            inputs[s].append(feet[s].inputs(state0))
    outputs = {s: run(fmu, s, np.array(inputs[s]), {"floor.height": FLOOR}) for s in fo.SIDES}
    assert fo.output(outputs["r"], "grf.force.y")[:2].min() > 300 and fo.output(outputs["l"], "grf.force.y")[2:].min() > 100

    # The wrenches sum to the FMU's GRF, and their moment puts the COP where the FMU says.
    for s in fo.SIDES:
        for k in range(len(times)):
            if fo.output(outputs[s][k], "grf.force.y") < 50:
                continue
            force, moment = fo.total_wrench(outputs[s][k], inputs[s][k])
            np.testing.assert_allclose(force, fo.outputs_block(outputs[s][k], "grf.force"), rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(moment, fo.outputs_block(outputs[s][k], "grf.moment"), rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(fo.centre_of_pressure(force, moment, FLOOR), fo.outputs_block(outputs[s][k], "grf.cop"), atol=1e-9)

    mot, xml = tmp_path / "loads.mot", tmp_path / "loads.xml"
    fo.write_external_loads(mot, xml, times, {s: fo.external_load_rows(outputs[s]) for s in fo.SIDES})

    def bare_model():
        m = osim.Model(str(fo.MODEL_FILE))
        forces = m.getForceSet()
        for i in reversed(range(forces.getSize())):
            forces.remove(i)
        m.setGravity(osim.Vec3(0, 0, 0))
        return m

    with_wrenches = bare_model()
    actuators = fo.SegmentWrenchActuators(with_wrenches)
    s_a = with_wrenches.initSystem()
    actuators.enable(s_a)
    with_loads = bare_model()
    with_loads.addModelComponent(osim.ExternalLoads(str(xml), True))
    s_b = with_loads.initSystem()
    traj_a, traj_b = fo.CoordinateTrajectory(with_wrenches), fo.CoordinateTrajectory(with_loads)
    coords = [with_wrenches.getCoordinateSet().get(i).getName() for i in range(with_wrenches.getNumCoordinates())]
    index = dict(zip(coords, fo.mobility_indices(with_wrenches, s_a, coords)))
    solver_a, solver_b = osim.InverseDynamicsSolver(with_wrenches), osim.InverseDynamicsSolver(with_loads)
    zero = osim.Vector(s_a.getNU(), 0.0)
    for k, t in enumerate(times):
        for traj, s in ((traj_a, s_a), (traj_b, s_b)):
            traj.set_state(s, float(t))
            s.setU(osim.Vector(s.getNU(), 0.0))
        for side in fo.SIDES:
            actuators.apply(s_a, side, outputs[side][k])
        tau_a = solver_a.solve(s_a, zero).to_numpy()
        tau_b = solver_b.solve(s_b, zero).to_numpy()
        assert np.abs(tau_a).max() > 100  # the loads are there
        for name, i in index.items():
            if name.startswith("mtp_angle"):
                continue
            assert abs(tau_a[i] - tau_b[i]) <= 1e-6 * max(1.0, abs(tau_b[i])), (t, name, tau_a[i], tau_b[i])


def test_segment_mobility_predicts_the_response_to_a_held_wrench(model_and_trajectory):
    """J M^-1 J^T (the implicit coupling's model of the body) predicts how the feet's spatial
    velocities change over 1 ms under a held wrench on calcn_r, against OpenSim integrating it."""
    model, actuators, wrenches = closed_loop.build_model("fmu", FLOOR)
    state = model.initSystem()
    for a in actuators.values():
        a.overrideActuation(state, True)
    wrenches.enable(state)
    fo.CoordinateTrajectory(model).set_state(state, 0.5)
    manager = osim.Manager(model)
    manager.setIntegratorAccuracy(1e-9)
    probe = fo.StateProbe(model, state)

    def end_velocities(spatial):
        s = osim.State(state)
        wrenches.apply(s, "r", fo.wrench_from_spatial(spatial))
        s.setTime(0.5)
        manager.initialize(s)
        end = probe.observe(manager.integrate(0.501))
        return np.concatenate([fo.segment_spatial_velocities(model, end, side) for side in fo.SIDES])

    free = end_velocities(np.zeros(12))
    model.realizeVelocity(state)
    mobility = fo.segment_mobility(model, state)
    for k, value in ((4, 20.0), (1, 2.0), (10, 20.0)):  # calcn Fy, calcn My, toes Fy
        w = np.zeros(12)
        w[k] = value
        response = end_velocities(w) - free
        predicted = 1e-3 * mobility[:, :12] @ w
        assert np.abs(response).max() > 1e-3
        np.testing.assert_allclose(response, predicted, atol=0.02 * np.abs(response).max())


@pytest.mark.parametrize("side,t", [("r", 0.55), ("l", 0.95)])
def test_wrench_jacobian_from_directional_derivatives(fmu, model_and_trajectory, side, t):
    """The masters' wrench derivatives (fmi2GetDirectionalDerivative, seeds mapped to the spatial
    velocities and to small rotations about the ground axes) equal central differences of the
    FMU's wrench through its inputs, in stance (right mid-stance, left loading)."""
    model, state, trajectory = model_and_trajectory
    trajectory.set_state(state, t)
    model.realizeVelocity(state)
    u = fo.FootKinematics(model, side).inputs(state)
    slave = fo.FootContactFMU(fmu, side, {"floor.height": FLOOR}, start_time=t)
    try:
        assert fo.output(slave.evaluate(u), "grf.force.y") > 300
        damping, stiffness = slave.wrench_jacobian(u)

        def wrench(x):
            return fo.spatial_wrench(slave.evaluate(x))

        eps = 1e-7
        for b, seg in enumerate(fo.SEGMENT_BODIES):
            q = fo.INPUT_NAMES.index(f"{seg}.orientation.w")
            for a, axis in enumerate(np.eye(3)):
                for kind, quantity in ((0, "angular_velocity"), (1, "velocity")):
                    plus, minus = u.copy(), u.copy()
                    plus[fo.INPUT_NAMES.index(f"{seg}.{quantity}.{'xyz'[a]}")] += eps
                    minus[fo.INPUT_NAMES.index(f"{seg}.{quantity}.{'xyz'[a]}")] -= eps
                    column = (wrench(plus) - wrench(minus)) / (2 * eps)
                    np.testing.assert_allclose(damping[:, 6 * b + 3 * kind + a], column, atol=1e-4 * np.abs(damping).max())
                plus, minus = u.copy(), u.copy()
                plus[q:q + 4] = fo.quaternion_product(np.concatenate([[1.0], 0.5 * eps * axis]), u[q:q + 4])
                minus[q:q + 4] = fo.quaternion_product(np.concatenate([[1.0], -0.5 * eps * axis]), u[q:q + 4])
                column = (wrench(plus) - wrench(minus)) / (2 * eps)
                np.testing.assert_allclose(stiffness[:, 6 * b + a], column, atol=1e-4 * np.abs(stiffness).max())
                plus, minus = u.copy(), u.copy()
                plus[fo.INPUT_NAMES.index(f"{seg}.position.{'xyz'[a]}")] += eps
                minus[fo.INPUT_NAMES.index(f"{seg}.position.{'xyz'[a]}")] -= eps
                column = (wrench(plus) - wrench(minus)) / (2 * eps)
                np.testing.assert_allclose(stiffness[:, 6 * b + 3 + a], column, atol=1e-4 * np.abs(stiffness).max())
        assert np.abs(stiffness).max() > 1e4 and np.abs(damping).max() > 100  # the contact is loaded
    finally:
        slave.free()


def test_workflow2_closed_loop_short_window(fmu_path, tmp_path):
    """30 ms of right mid-stance closed loop at a 1 ms communication step (implicit coupling),
    and the same with OpenSim's own contact: finite states, GRF within physical bounds, the
    model on its track."""
    summary = closed_loop.workflow(
        ["--fmu", fmu_path, "--start", "0.50", "--stop", "0.53", "--steps", "1", "--coupling", "implicit",
         "--out", str(tmp_path), "--no-plot"]
    )
    body_weight = 85.27 * 9.80665
    assert [r["contact"] for r in summary["runs"]] == ["fmu", "opensim"]
    for run in summary["runs"]:
        assert run["status"] == "stable", run
        assert run["simulated_s"] == pytest.approx(0.03, abs=1e-9)
        assert run["pelvis_track_error_max_m"] < 1e-3  # measured 0.30 mm (FMU), 0.28 mm (OpenSim's contact)
    for name in ("closed_loop_implicit_1ms.csv", "opensim_contact.csv"):
        rows = np.genfromtxt(tmp_path / name, delimiter=",", skip_header=1)
        assert len(rows) == 30 and np.all(np.isfinite(rows)), name
        fy = rows[:, 2]
        # Measured: 667-844 N (FMU), 638-880 N (OpenSim's contact), means 728 / 737 N.
        assert np.all(fy >= 0) and np.all(fy < 1.5 * body_weight), name
        assert fy.mean() > 0.5 * body_weight, name  # the right foot carries load in mid-stance
        shear = np.hypot(rows[:, 1], rows[:, 3])
        assert np.all(shear <= 0.8 * fy + 0.5 * 2.0 * fy + 1.0), name  # Coulomb + viscous (< 2 m/s slip)


def test_workflow2_plain_master_with_the_mobility_coupling(fmu_path, tmp_path):
    """100 ms of right stance closed loop with the plain master (set, doStep, get: one OpenSim
    integration per step) and the FMU's mobility coupling at 2 and 5 ms: stable, on track, and
    the right foot's vertical force (means over the steps) within 5 % of body weight (RMS) of the
    implicit 1 ms reference; the linearly implicit master at 2 and 5 ms too."""
    summary = closed_loop.workflow(
        ["--fmu", fmu_path, "--start", "0.50", "--stop", "0.60", "--steps", "1,2,5", "--coupling", "implicit,mobility,linear",
         "--out", str(tmp_path), "--no-plot", "--no-opensim-contact"]
    )
    body_weight = 85.27 * 9.80665
    runs = {(r["coupling"], round(r["comm_step_s"] * 1e3)): r for r in summary["runs"]}
    reference = np.genfromtxt(tmp_path / "closed_loop_implicit_1ms.csv", delimiter=",", skip_header=1)
    for coupling, ms in [("mobility", 2), ("mobility", 5), ("linear", 2), ("linear", 5)]:
        run = runs[(coupling, ms)]
        assert run["status"] == "stable", run
        assert run["pelvis_track_error_max_m"] < 1e-3  # measured 0.37-0.41 mm
        rows = np.genfromtxt(tmp_path / f"closed_loop_{coupling}_{ms}ms.csv", delimiter=",", skip_header=1)
        assert rows.shape == reference.shape and np.all(np.isfinite(rows))
        # Both as means over the coarse steps (the held force is constant over each).
        mean = lambda fy: fy.reshape(-1, ms).mean(axis=1)  # noqa: E731
        rms = np.sqrt(np.mean((mean(rows[:, 2]) - mean(reference[:, 2])) ** 2))
        assert rms < 0.05 * body_weight, f"{coupling} {ms} ms: {rms:.1f} N RMS from the implicit 1 ms run"


def test_workflow2_linear_master_through_double_support(fmu, tmp_path):
    """The linearly implicit master (the mobility master's step and one solve with the FMU's
    directional derivatives) at 5 and 10 ms over right push-off and left heel strike
    (0.80-0.95 s, double support: where the solve couples the feet): stable, on track, the right
    foot below two body weights (the earlier linearised implicit Euler master ran to 5.8 kN here
    at 10 ms) and the left foot, landing in the window, within 5 % of body weight (RMS of the
    means over the steps) of the implicit 1 ms reference. (The right foot starts loaded from the
    IK pose: at 10 ms its start transient rings for ~50 ms, which the full window's statistics skip.)"""
    t0, t1 = 0.80, 0.95
    model = osim.Model(str(fo.MODEL_FILE))
    model.initSystem()
    ff = closed_loop.feedforward(fo.CoordinateTrajectory(model), t0 - 0.05, t1 + 0.05, tmp_path)
    body_weight = 85.27 * 9.80665

    def run(coupling, h):
        return closed_loop.simulate("fmu", fmu, t0, t1, h, FLOOR, ff, coupling=coupling)

    reference = run("implicit", 0.001)
    assert reference["status"] == "stable", reference["status"]
    for ms in (5, 10):
        result = run("linear", ms * 1e-3)
        assert result["status"] == "stable", (ms, result["status"])
        rows = result["rows"]
        assert rows.shape == reference["rows"].shape and np.all(np.isfinite(rows))
        assert np.abs(rows[:, 13:16]).max() < 0.01
        assert rows[:, 2].max() < 2 * body_weight, f"{ms} ms: right foot {rows[:, 2].max():.0f} N"
        mean = lambda fy: fy.reshape(-1, ms).mean(axis=1)  # noqa: E731
        rms = np.sqrt(np.mean((mean(rows[:, 5]) - mean(reference["rows"][:, 5])) ** 2))
        assert rms < 0.05 * body_weight, f"{ms} ms, left foot: {rms:.1f} N RMS from the implicit 1 ms run"
