"""The PC's closed loop in continuous time: the same plant, law and fault kernels as the sampled
loop (``_loop.py``), composed into one ODE and integrated by an error-controlled solver
(scipy's ``solve_ivp``), so that a failure of the sampled law can be told from one of the law.

The state is y = (q, q̇, ξ, κ̂) (8,). Its rate is :func:`closed_loop_rate`: the law's kernel
(``ppc.ppc_kernel``) evaluated at the instant with a zero step (dt = 0: ξ and κ̂ are read from y,
not advanced, and the sampled gain limit of ``ppc_limited``, which scales by h, is off), so
ξ̇ = e2ᵀα2 (20) and κ̂̇ = ½|e2|²φ² − σκ̂ (16) are the kernel's own expressions; the faults
(``faults.fault_kernel``, memoryless in every stage but backlash) act on the command; the plant
(``plant.acceleration``, with the inertia switch ``params_in_force``) gives q̈. The law reads the
exact state (no sensor path). Backlash (a Duhem hysteresis stepped on the sampled command)
has no continuous-time form here: a scenario with it is refused.

The solver integrates piecewise between the instants where the rate is not smooth (every
fault's ``start_s``, the uncertainty time, Ts, where Φ̈ jumps) and stops at the first instant
the state leaves :func:`~puma_sim_node.plant.healthy` (an event). The solution is read on a
grid of the scenario's rate, where the sampled runs are scored.
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import NamedTuple

import numpy as np
from scipy.integrate import solve_ivp

from fault_injector_node.faults import Backlash, FaultInjector, fault_kernel
from graph_common.compiling import Direct, floats3, jit
from ppc_controller_node.ppc import Ppc, PpcMemory, ppc_kernel
from ppc_controller_node.trajectory import trajectory_at
from puma_sim_node.plant import PlantConfig, acceleration, healthy, params_in_force

#: the solver's default method: LSODA switches to a stiff (BDF) method where the loop is stiff
METHOD = "LSODA"


class ContinuousResult(NamedTuple):
    """A continuous-time run read on the grid ``t`` [s] (the scenario's rate): the state, the
    reference x_d and the law's command u on it, ξ and κ̂, the first unhealthy instant
    (None: the run stayed healthy; a solver that could not go on counts as unhealthy there,
    with its ``message``), and the solver's work."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    x_d: np.ndarray
    u: np.ndarray
    xi: np.ndarray
    kappa_hat: np.ndarray
    diverged_at_s: float | None
    evaluations: int
    wall_s: float
    method: str
    rtol: float
    atol: float
    message: str | None         # why the solver stopped short of the horizon (None: it did not)


@jit
def closed_loop_rate(t: float, y: np.ndarray, k, sign0: float, offset, fk, fmem, p_nom, p_unc,
                     t_unc: float, friction: bool, w: float, out: np.ndarray):
    """ẏ of the closed loop at time ``t`` [s] and state ``y`` = (q, q̇, ξ, κ̂) into ``out``
    (see the module docstring); returns the law's command u [N m] (3,)."""
    q = (y[0], y[1], y[2])
    qd = (y[3], y[4], y[5])
    mem = PpcMemory(y[6], y[7], True, 0.0, 0.0, 0.0, 0.0, sign0, offset)
    u, m, _ = ppc_kernel(k, mem, t, 0.0, q, qd, trajectory_at(w, t))
    ua, _, _, _, _ = fault_kernel(fk, fmem, t, q, qd, u)
    a = acceleration(params_in_force(p_nom, p_unc, t_unc, t), friction, q, qd, ua)
    for j in range(3):
        out[j] = qd[j]
        out[3 + j] = a[j]
    out[6] = m.xi_dot
    out[7] = m.kappa_in - k.sigma * y[7]
    return u


def _stages(config) -> list:
    """Every fault stage of a fault configuration (its joints' non-empty stages)."""
    return [getattr(joint, f.name) for joint in config.joints for f in dataclasses.fields(joint)
            if getattr(joint, f.name) is not None]


def simulate_continuous(law: Ppc, plant_config: PlantConfig, q0, qd0, rate_hz: float,
                        duration_s: float, faults, max_speed_rad_s: float = 1000.0,
                        rtol: float = 1e-8, atol: float = 1e-10,
                        method: str = METHOD) -> ContinuousResult:
    """The closed loop of the PC ``law`` (any law of the ``ppc_kernel``) from (q0, qd0) over
    ``duration_s`` [s] in continuous time, read on the grid of ``rate_hz`` [Hz]; ``faults`` a
    ``FaultConfig`` without backlash (ValueError naming it otherwise); ``rtol``, ``atol`` the
    solver's tolerances (on every state)."""
    stages = _stages(faults)
    if any(isinstance(stage, Backlash) for stage in stages):
        raise ValueError("faults: backlash has no continuous-time form here (a Duhem "
                         "hysteresis stepped on the sampled command)")
    law.reset()
    k = law.kernel_constants()
    g = law.gains
    x0 = trajectory_at(float(law.trajectory.w), 0.0)[0]
    offset = floats3([a - b for a, b in zip(q0, x0)])
    sign0 = math.copysign(1.0, float(law.initial_memory().sign))
    fk = FaultInjector(faults)
    cfg = plant_config
    unc = cfg.uncertain_params
    p_unc = unc if unc is not None else cfg.params
    t_unc = float(cfg.uncertainty_time_s if unc is not None else math.inf)
    w = float(law.trajectory.w)
    args = (k, sign0, offset, fk.constants, fk.memory, cfg.params, p_unc, t_unc,
            bool(cfg.friction), w)
    rate = np.empty(8)
    closed_loop = Direct(closed_loop_rate)       # called per evaluation: no dispatch

    def f(t, y):
        closed_loop(t, y, *args, rate)
        return rate.copy()

    def unhealthy(t, y):                         # the one divergence test, as a sign
        return 1.0 if healthy((y[0], y[1], y[2]), (y[3], y[4], y[5]), max_speed_rad_s) else -1.0
    unhealthy.terminal = True

    n = int(round(duration_s * rate_hz))
    grid = np.arange(n) / rate_hz
    cuts = sorted({0.0, float(duration_s), *(x for x in [getattr(stage, "start_s", 0.0) for stage in stages]
                                               + [t_unc, float(g.settling_time_s)]
                                               if 0.0 < x < duration_s)})
    y = np.array([*q0, *qd0, float(g.xi0), float(g.kappa_hat0)], dtype=float)
    parts, evaluations, diverged, message = [], 0, None, None
    t0 = time.monotonic()
    for a, b in zip(cuts, cuts[1:]):
        inside = grid[(grid >= a) & (grid < b)]
        sol = solve_ivp(f, (a, b), y, method=method, t_eval=np.append(inside, b),
                        events=unhealthy, rtol=rtol, atol=atol)
        evaluations += int(sol.nfev)
        kept = sol.t < b                              # the grid's points; b starts the next piece
        parts.append((sol.t[kept], sol.y.T[kept]))
        if sol.status == 1:                           # an unhealthy state
            diverged = float(sol.t_events[0][0])
            break
        if not sol.success:                           # the solver could not go on
            diverged, message = float(sol.t[-1] if sol.t.size else a), str(sol.message)
            break
        y = sol.y[:, -1]
    t = np.concatenate([p[0] for p in parts])
    ys = np.ascontiguousarray(np.concatenate([p[1] for p in parts]))
    x_d = np.array([trajectory_at(w, float(s))[0] for s in t]).reshape(-1, 3)
    u = np.array([closed_loop(float(s), row, *args, rate) for s, row in zip(t, ys)]
                 ).reshape(-1, 3)
    return ContinuousResult(t, ys[:, :3], ys[:, 3:6], x_d, u, ys[:, 6], ys[:, 7], diverged,
                            evaluations, time.monotonic() - t0, method, rtol, atol, message)
