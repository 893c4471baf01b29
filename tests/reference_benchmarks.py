"""The four benchmark laws transcribed with numpy from their textbook forms (see each module's
docstring), on the nominal model's matrices M0(q), C0(q, qd) qd, G0(q) of ``model``'s numpy
API. One instant each; the integral of the error is given (its sampled rule is checked
separately)."""
from __future__ import annotations

import math

import numpy as np

from puma_sim_node import model


def _nominal(q, qd, a):
    """M0(q) a + C0(q, qd) qd + G0(q) with the published constants."""
    return model.mass_matrix(q) @ a + model.coriolis(q, qd) + model.gravity(q)


def pid(g, trajectory, t, q, qd, integral):
    """u = K_P e + K_I int e + K_D e_dot with e = x_d - q."""
    x_d, xd_d, _ = (np.asarray(v) for v in trajectory(t))
    e, ed = x_d - q, xd_d - qd
    return np.asarray(g.kp) * e + np.asarray(g.ki) * integral + np.asarray(g.kd) * ed


def smpid(g, trajectory, t, q, qd, integral):
    """s = e_dot + l1 e + l2 int e (e = q - x_d);
    u = M0 (xdd_d - l1 e_dot - l2 e) + C0 qd + G0 - K_D s - K sat(s / phi_b)."""
    x_d, xd_d, xdd_d = (np.asarray(v) for v in trajectory(t))
    e, ed = q - x_d, qd - xd_d
    l1, l2 = np.asarray(g.lambda1), np.asarray(g.lambda2)
    s = ed + l1 * e + l2 * integral
    a = xdd_d - l1 * ed - l2 * e
    sat = np.clip(s / g.boundary_layer, -1.0, 1.0)
    return _nominal(q, qd, a) - np.asarray(g.kd) * s - np.asarray(g.k_switch) * sat


def blf(g, trajectory, t, q, qd, barrier: str):
    """alpha1 = xd_d - k1 e1, e2 = qd - alpha1, alpha1_dot = xdd_d - k1 e1_dot;
    u = M0 (alpha1_dot - k2 e2 - beta e1) + C0 qd + G0, beta = 2 dV1/d|e1|^2:
    1 / (kb^2 - |e1|^2) for the log barrier, sec^2(pi |e1|^2 / (2 kb^2)) for the tan one."""
    x_d, xd_d, xdd_d = (np.asarray(v) for v in trajectory(t))
    e1, e1d = q - x_d, qd - xd_d
    alpha1 = xd_d - g.k1 * e1
    e2 = qd - alpha1
    alpha1d = xdd_d - g.k1 * e1d
    n2 = e1 @ e1
    beta = (1.0 / (g.kb ** 2 - n2) if barrier == "log"
            else 1.0 / math.cos(math.pi * n2 / (2.0 * g.kb ** 2)) ** 2)
    return _nominal(q, qd, alpha1d - g.k2 * e2 - beta * e1)
