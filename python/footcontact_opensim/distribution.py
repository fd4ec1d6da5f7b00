"""Dynamic consistency: share the body's total external wrench between the feet, sample by sample.

The whole body's equations of motion (inverse dynamics with no external load) fix the total
external force F and moment M (about the ground origin) that the motion needs. The contact
model of each foot k (one FootContact FMU instance per foot) predicts a force f̂_k, a centre of
pressure ĉ_k on the floor and a free moment τ̂_k; from marker-based kinematics these are off in
size (the sole millimetres off the floor) but they tell which foot is loaded, how the load moves
from one foot to the other and where under each foot it acts. The solve keeps the total and
takes the rest from the contact.

Unknowns per foot: its force f_k (ground axes) and its moment m_k about ĉ_k. The COP and the
free moment follow from them: with the COP at ĉ_k + (dx, 0, dz) (Y up),
m_k = (−dz f_y, τ_k + dz f_x − dx f_z, dx f_y), so dx = m_z / f_y, dz = −m_x / f_y,
τ_k = m_y − dz f_x + dx f_z.

Minimised, per sample (all rows made dimensionless by body weight W and a length L):

    w_F  |Σ f_k − F|² / W²                       total force (the equations of motion)
  + w_M  |Σ (m_k + ĉ_k × f_k) − M|² / (W L)²     total moment about the ground origin
  + Σ_k  |f_k − s f̂_k|² / (W (f̂_k,y + ε W))      each foot's force against its contact prediction
  + Σ_k  |m_k − (0, s τ̂_k, 0)|² / (W L² (f̂_k,y + ε W))   each foot's COP and free moment against it

s = F_y / Σ f̂_k,y rescales the contact's prediction to the body's vertical total, so that the
prior carries the contact's split, not its absolute (kinematics-limited) size. Dividing each
foot's prior by its predicted load makes the correction of the total proportional to each
foot's predicted share: a foot the contact sees unloaded (f̂_y = 0) keeps (almost) nothing, a
foot that carries everything takes the whole total (single support), and in double support the
total is split as the contact splits it. The weights change only with f̂, which is continuous in
time, so the split is continuous too (no switching, no events). w_F is large (10⁸): the total
force is kept (to well below a newton where the constraints below allow it), also where the
contact sees neither foot loaded (w_F ε ≫ 1: the total wins over the priors' pull to zero; it is
then split evenly, the contact having missed the stance). w_M weighs the body's moment
against the contact's COP: in single support with w_M = 1 a COP the contact puts d away from
the one the moment needs lands halfway (both terms cost (d/L)²); w_M → ∞ takes the moment's.

Constrained: unilateral contact and friction as a cone of the force itself. f_k is a
non-negative combination of the four edges (±μ, 1, ±μ) of the friction pyramid, f_k = E λ_k,
λ_k ≥ 0, hence f_y ≥ 0 and |f_x|, |f_z| ≤ μ f_y exactly. A total that pulls the body down
(F_y < 0, the equations of motion's noise in flight) therefore stays unmet rather than giving a
pulling foot. The problem is a bounded linear least-squares problem (scipy.optimize.lsq_linear).

`shear_prior` = "com" replaces the contact's tangential force in the prior by the one that points
the foot's force at the body's centre of mass (f_xz = f_y (COM − COP)_xz / (COM − COP)_y):
marker-based sole kinematics slip backwards while the foot brakes, so the friction law's shear
is unreliable, while the resultant of walking's ground reactions passes close to the centre of
mass (the inverted-pendulum picture); in single support the total fixes the shear either way.

`progression_prior` (the COP prior of a second pass): walking's COP rolls from the heel to the
toes at a nearly constant speed over each stance, while both of its estimates above (the contact's
COP from marker-based sole kinematics, the body's moment from accelerations) err by 2–3 cm in
slow excursions of their own (the contact's COP runs ahead at loading response when the midfoot
spheres touch early). The second pass replaces the contact's COP ĉ_k in the prior by the
straight line in time (least squares, weighted by the vertical force) through the first pass's
COP over each stance of the foot; the body's moment and the total weigh in again as before.

`leading_shear_weight` γ < 1 trusts that prior less on the leading foot than on the trailing one
(their tangential prior rows weighted γ and 1; the foot's COP ahead of or behind the centre of
mass along the direction of travel, linear over ±`ramp` in between, so the weights stay
continuous). Measured with the plates, the trailing foot's force does point close to the centre
of mass throughout double support (shear/normal 0.17 → 0.27 while the COM prior gives 0.18 →
0.29 on the bundled trial), while the leading foot's starts near zero (even slightly propulsive)
at heel strike and only turns to the COM's braking direction as it loads. With γ small the
part of the horizontal total that the priors do not explain goes to the leading foot. The
direction of travel is the centre of mass's horizontal velocity over the floor (the belt's
subtracted on a treadmill); standing still it has length 0 and no foot leads.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAVITY = 9.80665


@dataclass
class SolveSettings:
    body_weight: float  # N
    mu: float = 0.8  # friction pyramid's coefficient (bounds |f_x|, |f_z| by mu f_y)
    length: float = 0.1  # m, moment scale L
    eps: float = 1e-5  # ε, in body weights: the floor of a foot's prior weight
    w_force: float = 1e8  # w_F
    w_moment: float = 1.0  # w_M
    shear_prior: str = "contact"  # "contact" or "com"
    leading_shear_weight: float = 1.0  # γ: the tangential prior's weight on the leading foot (1: as the trailing one)
    ramp: float = 0.05  # m: over ±ramp about the centre of mass a foot goes from trailing to leading


def edges(mu: float) -> np.ndarray:
    """The friction pyramid's four edge directions, as the columns of a 3x4 matrix."""
    return np.array([[mu, mu, -mu, -mu], [1.0, 1.0, 1.0, 1.0], [mu, -mu, mu, -mu]])


def cross_matrix(v: np.ndarray) -> np.ndarray:
    """[v]x with [v]x w = v x w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@dataclass
class FootPrediction:
    """One foot's contact prediction at one sample (ground axes, Y up)."""

    force: np.ndarray  # f̂ (3)
    cop: np.ndarray  # ĉ (3), on the floor
    free_moment: float  # τ̂ about the vertical through ĉ


@dataclass
class FootLoad:
    force: np.ndarray  # (3)
    cop: np.ndarray  # (3)
    free_moment: float


def com_shear(prediction: FootPrediction, com: np.ndarray) -> np.ndarray:
    """The prior force of `shear_prior` = "com": the contact's vertical force, its tangential part
    along the line from the COP to the centre of mass."""
    d = com - prediction.cop
    fy = prediction.force[1]
    return np.array([fy * d[0] / d[1], fy, fy * d[2] / d[1]])


def tangential_weights(prediction: FootPrediction, com, heading, settings: SolveSettings) -> np.ndarray:
    """The multipliers of a foot's prior rows (x, y, z): 1 for the vertical, and for the tangential
    rows 1 on a trailing foot (its COP behind the centre of mass along the heading), γ on a leading
    one, linear in between over ±ramp (continuous: no switching)."""
    g = np.ones(3)
    if heading is None or com is None or settings.leading_shear_weight == 1.0:
        return g
    ahead = float((prediction.cop - com)[[0, 2]] @ np.asarray(heading))
    trailing = float(np.clip(0.5 - ahead / (2 * settings.ramp), 0.0, 1.0))
    g[[0, 2]] = settings.leading_shear_weight + (1.0 - settings.leading_shear_weight) * trailing
    return g


def walking_heading(time, com, belt_velocity: float = 0.0, speed_scale: float = 0.2) -> np.ndarray:
    """The direction of travel over the floor (N, 2: x, z), from the centre of mass's horizontal
    velocity relative to the floor's surface (minus the treadmill belt's, along x). Its length is
    1 when walking (speed ≥ speed_scale, m/s) and falls to 0 with the speed, so that standing
    still has no leading foot."""
    v = np.gradient(np.asarray(com), np.asarray(time), axis=0)[:, [0, 2]]
    v[:, 0] -= belt_velocity
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), speed_scale)


def solve_sample(total_force, total_moment, feet: list[FootPrediction], settings: SolveSettings, com=None, heading=None) -> list[FootLoad]:
    """The loads of the feet at one sample (module docstring: what is minimised and constrained).

    `total_moment` is about the ground origin; `com` is needed for `shear_prior` = "com"."""
    from scipy.optimize import lsq_linear

    W, L, n = settings.body_weight, settings.length, len(feet)
    E = edges(settings.mu)
    fy_hat = np.array([max(p.force[1], 0.0) for p in feet])
    scale = total_force[1] / fy_hat.sum() if fy_hat.sum() > 1e-9 * W else 0.0
    scale = max(scale, 0.0)
    # Variables: [λ_1 (4), m_1 (3), λ_2 (4), m_2 (3), ...].
    nv = 7 * n
    rows, rhs = [], []
    # Total force.
    a = np.zeros((3, nv))
    for k in range(n):
        a[:, 7 * k:7 * k + 4] = E
    rows.append(np.sqrt(settings.w_force) * a / W)
    rhs.append(np.sqrt(settings.w_force) * np.asarray(total_force) / W)
    # Total moment about the origin.
    a = np.zeros((3, nv))
    for k, p in enumerate(feet):
        a[:, 7 * k:7 * k + 4] = cross_matrix(p.cop) @ E
        a[:, 7 * k + 4:7 * k + 7] = np.eye(3)
    rows.append(np.sqrt(settings.w_moment) * a / (W * L))
    rhs.append(np.sqrt(settings.w_moment) * np.asarray(total_moment) / (W * L))
    # Priors.
    for k, p in enumerate(feet):
        weight = 1.0 / np.sqrt(fy_hat[k] + settings.eps * W)
        prior = p.force if settings.shear_prior == "contact" or com is None else com_shear(p, com)
        g = np.sqrt(tangential_weights(p, com, heading, settings))
        a = np.zeros((3, nv))
        a[:, 7 * k:7 * k + 4] = E
        rows.append(weight * g[:, None] * a / np.sqrt(W))
        rhs.append(weight * g * scale * prior / np.sqrt(W))
        a = np.zeros((3, nv))
        a[:, 7 * k + 4:7 * k + 7] = np.eye(3)
        rows.append(weight * a / (L * np.sqrt(W)))
        rhs.append(weight * np.array([0.0, scale * p.free_moment, 0.0]) / (L * np.sqrt(W)))
    A, b = np.vstack(rows), np.concatenate(rhs)
    lower = np.tile(np.r_[np.zeros(4), np.full(3, -np.inf)], n)
    upper = np.full(nv, np.inf)
    x = lsq_linear(A, b, bounds=(lower, upper), method="bvls").x
    out = []
    for k, p in enumerate(feet):
        f = E @ x[7 * k:7 * k + 4]
        m = x[7 * k + 4:7 * k + 7]
        if f[1] > 1e-6 * W:
            dx, dz = m[2] / f[1], -m[0] / f[1]
            tau = m[1] - dz * f[0] + dx * f[2]
        else:
            dx = dz = tau = 0.0
        out.append(FootLoad(f, p.cop + np.array([dx, 0.0, dz]), float(tau)))
    return out


def distribute(total_force, total_moment, predictions, settings: SolveSettings, com=None, heading=None) -> dict:
    """`solve_sample` over a trial. `total_force`, `total_moment`: (N, 3); `predictions`:
    {side: {"force": (N, 3), "cop": (N, 3), "free_moment": (N,)}}; `com`: (N, 3) or None.
    Returns {side: {"force", "cop", "free_moment"}} arrays."""
    sides = list(predictions)
    n = len(total_force)
    out = {s: {"force": np.zeros((n, 3)), "cop": np.zeros((n, 3)), "free_moment": np.zeros(n)} for s in sides}
    for i in range(n):
        feet = [FootPrediction(predictions[s]["force"][i], predictions[s]["cop"][i], float(predictions[s]["free_moment"][i])) for s in sides]
        loads = solve_sample(total_force[i], total_moment[i], feet, settings, None if com is None else com[i],
                             None if heading is None else heading[i])
        for s, load in zip(sides, loads):
            out[s]["force"][i] = load.force
            out[s]["cop"][i] = load.cop
            out[s]["free_moment"][i] = load.free_moment
    return out


def progression_prior(time, loads: dict, predictions: dict, threshold: float, min_duration: float = 0.1) -> dict:
    """`predictions` with each foot's COP replaced, over each stance of `loads` (f_y > `threshold`
    for at least `min_duration`), by the straight line in time through the loads' COP (x and z,
    least squares weighted by f_y): the heel-to-toe progression prior of a second pass (module
    docstring). Outside the stances the contact's COP stays."""
    time = np.asarray(time)
    out = {s: {k: np.array(v, copy=True) for k, v in p.items()} for s, p in predictions.items()}
    for s in predictions:
        fy = loads[s]["force"][:, 1]
        on = np.concatenate([[False], fy > threshold, [False]])
        e = np.flatnonzero(np.diff(on.astype(int)))
        for a, b in zip(e[::2], e[1::2]):
            if time[b - 1] - time[a] < min_duration:
                continue
            t = time[a:b] - time[a]
            w = np.sqrt(fy[a:b])
            basis = np.stack([np.ones_like(t), t], axis=1)
            for axis in (0, 2):
                coef = np.linalg.lstsq(basis * w[:, None], loads[s]["cop"][a:b, axis] * w, rcond=None)[0]
                out[s]["cop"][a:b, axis] = basis @ coef
    return out
