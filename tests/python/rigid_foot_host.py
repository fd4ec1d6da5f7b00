"""A small rigid-foot host for co-simulation tests: hindfoot and toes of the bundled subject
(OpenSim calcn_r / toes_r masses, centres of mass and inertias) as planar rigid bodies in the
sagittal plane of the ground frame (X forward, Y up), joined by an MTP hinge with a
spring-damper; the rest of the body as a point mass on the ankle (its weight the load through
the ankle; the body does not turn), the ankle muscles as a rotational spring-damper that holds
the hindfoot at a target angle, gravity; integrated by RK4 with the contact wrenches held over
each communication step.

Coordinates q = (x, y, theta, phi): hindfoot origin, hindfoot rotation about +Z, MTP angle. The
FMU sees the segments as OpenSim would give them (positions, unit quaternions, velocities,
angular velocities in ground) and, for the mobility coupling, the interface mobility
W = J M^-1 J^T at the segment origins (12 x 12, rank 4: the host moves in the plane only).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from footcontact_testlib import DATA_DIR

GRAVITY = 9.81
BODY_MASS = 70.0  # kg: the subject; all but the foot sits on the ankle


def _geometry():
    return json.loads((DATA_DIR / "foot_geometry_right.json").read_text())


def _rotation(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def _perp(v: np.ndarray) -> np.ndarray:
    """z x v for a vector v in the plane."""
    return np.array([-v[1], v[0]])


@dataclass
class RigidFoot:
    ankle_in_hindfoot: np.ndarray  # the load's point on the hindfoot (x, y), m
    mtp_stiffness: float = 25.0  # N.m/rad
    mtp_damping: float = 0.1  # N.m.s/rad
    # Ankle quasi-stiffness in stance is of the order of 5-10 N.m/deg.
    ankle_stiffness: float = 400.0  # N.m/rad
    ankle_damping: float = 4.0  # N.m.s/rad
    internal_step: float = 2.5e-4  # s: longest RK4 step of the host
    ankle_target: callable = field(default=lambda t: 0.0)  # rad: hindfoot angle the muscles hold

    def __post_init__(self):
        g = _geometry()
        self.m_h, self.m_t = g["calcn_r"]["mass"], g["toes_r"]["mass"]
        self.c_h = np.array(g["calcn_r"]["com"][:2])
        self.c_t = np.array(g["toes_r"]["com"][:2])
        self.i_h, self.i_t = g["calcn_r"]["inertia_moments"][2], g["toes_r"]["inertia_moments"][2]
        self.r_mtp = np.array(g["mtp_joint"]["parent_offset_in_calcn"]["translation"][:2])
        self.r_ankle = np.asarray(self.ankle_in_hindfoot, dtype=float)[:2]
        self.m_body = BODY_MASS - self.m_h - self.m_t

    # --- kinematics -----------------------------------------------------------------------
    def _points(self, q):
        x, y, th, ph = q
        p = np.array([x, y])
        rh, rt = _rotation(th), _rotation(th + ph)
        mtp = rh @ self.r_mtp
        return p, rh, rt, mtp

    def jacobian(self, q) -> np.ndarray:
        """12 x 4: the interface twists (hindfoot v, w; toes v, w; ground axes) per q-dot."""
        p, rh, rt, mtp = self._points(q)
        j = np.zeros((12, 4))
        j[0, 0] = j[1, 1] = 1.0
        j[5, 2] = 1.0
        j[6, 0] = j[7, 1] = 1.0
        j[6:8, 2] = _perp(mtp)
        j[11, 2] = j[11, 3] = 1.0
        return j

    def _point_masses(self, q):
        """(mass, Jacobian 2 x 4, position relative to the hindfoot origin, velocity-product
        acceleration per q-dot squared terms) of the three translating masses."""
        p, rh, rt, mtp = self._points(q)
        ch, ct, ca = rh @ self.c_h, rt @ self.c_t, rh @ self.r_ankle
        jh = np.zeros((2, 4))
        jh[:, 0:2] = np.eye(2)
        jh[:, 2] = _perp(ch)
        jt = np.zeros((2, 4))
        jt[:, 0:2] = np.eye(2)
        jt[:, 2] = _perp(mtp + ct)
        jt[:, 3] = _perp(ct)
        ja = np.zeros((2, 4))
        ja[:, 0:2] = np.eye(2)
        ja[:, 2] = _perp(ca)
        return [(self.m_h, jh, [ch]), (self.m_t, jt, [mtp, ct]), (self.m_body, ja, [ca])]

    def mass_matrix(self, q) -> np.ndarray:
        m = self.i_h * np.outer([0, 0, 1.0, 0], [0, 0, 1.0, 0]) + self.i_t * np.outer([0, 0, 1.0, 1.0], [0, 0, 1.0, 1.0])
        for mass, j, _ in self._point_masses(q):
            m += mass * j.T @ j
        return m

    def mobility(self, q) -> np.ndarray:
        j = self.jacobian(q)
        return j @ np.linalg.solve(self.mass_matrix(q), j.T)

    def accelerations(self, t, q, u, wrench) -> np.ndarray:
        """q-ddot under gravity, the ankle muscles, the MTP spring-damper and the contact wrench
        (12: hindfoot force, moment about its origin; toes force, moment)."""
        rates = [u[2], u[2] + u[3]]  # angular speeds of the hindfoot and the toes
        force = np.zeros(4)
        for mass, j, arms in self._point_masses(q):
            # Velocity-product acceleration (J-dot u): each arm turning at its body's rate.
            kappa = -sum(rates[i] ** 2 * r for i, r in enumerate(arms))
            force += j.T @ (mass * (np.array([0.0, -GRAVITY]) - kappa))
        force[2] += -self.ankle_stiffness * (q[2] - self.ankle_target(t)) - self.ankle_damping * u[2]
        force[3] += -self.mtp_stiffness * q[3] - self.mtp_damping * u[3]
        force += self.jacobian(q).T @ wrench
        return np.linalg.solve(self.mass_matrix(q), force)

    def integrate(self, t, q, u, wrench, duration):
        n = max(1, int(round(duration / self.internal_step)))
        h = duration / n

        def f(t, y):
            return np.concatenate([y[4:], self.accelerations(t, y[:4], y[4:], wrench)])

        y = np.concatenate([q, u])
        for i in range(n):
            ti = t + i * h
            k1 = f(ti, y)
            k2 = f(ti + h / 2, y + h / 2 * k1)
            k3 = f(ti + h / 2, y + h / 2 * k2)
            k4 = f(ti + h, y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return y[:4], y[4:]

    # --- what the FMU sees ------------------------------------------------------------------
    def fmu_inputs(self, q, u) -> dict[str, float]:
        p, rh, rt, mtp = self._points(q)
        twist = self.jacobian(q) @ u
        out = {}
        for s, (origin, angle, v) in enumerate([(p, q[2], twist[0:6]), (p + mtp, q[2] + q[3], twist[6:12])]):
            name = ("hindfoot", "toes")[s]
            for i, a in enumerate("xyz"):
                out[f"{name}.position.{a}"] = float(origin[i]) if i < 2 else 0.0
                out[f"{name}.velocity.{a}"] = float(v[i])
                out[f"{name}.angular_velocity.{a}"] = float(v[3 + i])
            for c, val in zip("wxyz", (np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2))):
                out[f"{name}.orientation.{c}"] = float(val)
        return out

    @property
    def load(self) -> float:
        """The body weight through the ankle, N."""
        return self.m_body * GRAVITY

    @property
    def weight(self) -> float:
        """What the floor must carry in equilibrium: the body's weight, foot included."""
        return BODY_MASS * GRAVITY


def mobility_values(w: np.ndarray) -> dict[str, float]:
    """The FMU's coupling.mobility[i,j] parameters (upper triangle) of a 12 x 12 mobility."""
    return {f"coupling.mobility[{i + 1},{j + 1}]": float(w[i, j]) for i in range(12) for j in range(i, 12)}


WRENCH_OUTPUTS = [f"{s}.mean_{k}.{a}" for s in ("hindfoot", "toes") for k in ("force", "moment") for a in "xyz"]
