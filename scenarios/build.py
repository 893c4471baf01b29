"""From a resolved scenario (``config.resolve``) to the cores and to the nodes' parameters."""
from __future__ import annotations

import json
import math

from fault_injector_node.faults import STAGES, FaultConfig, JointFaults
from ppc_controller_node.base import PUMA560_TORQUE_LIMITS_NM
from ppc_controller_node.laws import gain_defaults
from puma_sim_node import plant
from puma_sim_node.model import PumaParams


def fault_config(r: dict) -> FaultConfig:
    """The FaultConfig of resolved scenario ``r``."""
    joints = []
    for j in (1, 2, 3):
        f = r["faults"][f"joint_{j}"]
        joints.append(JointFaults(*(cls(**f[stage], joint=j) if f[stage] else None
                                    for stage, cls in STAGES.items())))
    return FaultConfig(tuple(joints))  # type: ignore[arg-type]


def plant_config(r: dict) -> plant.PlantConfig:
    """The PlantConfig of resolved scenario ``r`` (with its recorded inertial draw)."""
    u = r["inertia_uncertainty"]
    return plant.PlantConfig(
        friction=r["plant"]["friction"], substeps=r["plant"]["substeps"],
        uncertain_params=PumaParams(**u["drawn_constants"]) if u else None,
        uncertainty_time_s=u["time_s"] if u else math.inf)


def samples(r: dict) -> int:
    """Number of samples of a run of ``r``."""
    h_ns = round(1e9 / r["control_rate_hz"])
    return int(round(r["duration_s"] * 1e9 / h_ns))


def _typed(law: str, gains: dict) -> dict:
    """ROS parameters of one law's gains, typed like the node declares them."""
    out = {}
    defaults = gain_defaults(law)
    for name, value in gains.items():
        if name == "torque_limits":
            out[f"{law}.saturate"] = value is not None
            out[f"{law}.torque_limits"] = [float(x) for x in (value or PUMA560_TORQUE_LIMITS_NM)]
        elif isinstance(defaults[name], float):
            out[f"{law}.{name}"] = float(value)
        elif isinstance(defaults[name], tuple):
            out[f"{law}.{name}"] = [float(x) for x in value]
        else:
            out[f"{law}.{name}"] = value
    return out


def node_parameters(r: dict, controller: str, state_subscribers: int = 2,
                    clock_subscribers: int = 2) -> dict[str, dict]:
    """node name -> its ROS parameters for the run of ``controller`` in resolved scenario ``r``.

    The plant starts once /joint_states has ``state_subscribers`` (controller and injector) and
    /clock ``clock_subscribers`` (their sim-time sources; 0 where the plant drives their clocks
    directly, in the composed backend) matched subscriptions."""
    u = r["inertia_uncertainty"]
    sim = {
        "control_rate_hz": float(r["control_rate_hz"]), "duration_s": float(r["duration_s"]),
        "substeps": int(r["plant"]["substeps"]), "friction": bool(r["plant"]["friction"]),
        "initial_position": [float(x) for x in r["initial"]["position"]],
        "initial_velocity": [float(x) for x in r["initial"]["velocity"]],
        "uncertainty_enabled": u is not None,
        "uncertainty_time_s": float(u["time_s"]) if u else 0.0,
        "uncertainty_scale": float(u["scale"]) if u else 0.0,
        "uncertainty_seed": int(u["seed"]) if u else 0,
        # the draw recorded by config.resolve, so the plant never draws it again
        "uncertainty_constants": json.dumps(u["drawn_constants"]) if u else "",
        "min_state_subscribers": state_subscribers,
        "min_clock_subscribers": clock_subscribers,
        "watchdog_timeout_s": float(r["watchdog_timeout_s"]),
        "max_speed_rad_s": float(r["plant"]["max_speed_rad_s"]),
    }
    ctrl = {"controller": controller, "trajectory": r["trajectory"],
            **_typed(controller, r["gains"][controller])}
    inj: dict[str, object] = {}
    for j in (1, 2, 3):
        for stage, sec in r["faults"][f"joint_{j}"].items():
            inj[f"joint_{j}.{stage}.enabled"] = sec is not None
            for k, v in (sec or {}).items():
                inj[f"joint_{j}.{stage}.{k}"] = v if isinstance(v, str) else float(v)
    return {"puma_sim": sim, "ppc_controller": ctrl, "fault_injector": inj}


def params_file_text(node: str, params: dict) -> str:
    """A standard ``--params-file`` YAML document for one node."""
    import yaml
    return yaml.safe_dump({node: {"ros__parameters": params}}, sort_keys=True)


def resolved_for_record(r: dict, controller: str) -> dict:
    """The resolved scenario as recorded with one controller run."""
    return {**r, "controller": controller, "gains": {controller: r["gains"][controller]}}

