"""From a resolved scenario (:class:`scenarios.config.Resolved`) to the nodes' ROS parameters.

Each node package declares its parameters in a module without rclpy (``parameter_spec()`` in
:mod:`puma_sim_node.parameters`, :mod:`ppc_controller_node.laws`,
:mod:`fault_injector_node.faults`) together with the conversions from its core dataclasses;
what is built here is checked against those declarations (:func:`schema.check_parameters`)
before any process starts.
"""
from __future__ import annotations

import json

from fault_injector_node import faults, sensors
from ppc_controller_node import laws
from graph_common import conventions as rc
from graph_common import schema
from puma_sim_node import parameters
from scenarios.config import Resolved
import yaml


def node_parameters(r: Resolved, controller: str, state_subscribers: int = 2,
                    clock_subscribers: int = 2, real_time_factor: float = 0.0) -> dict[str, dict]:
    """node name -> its ROS parameters for the run of ``controller`` in resolved scenario ``r``.

    The plant starts once /joint_states has ``state_subscribers`` (controller and injector) and
    /clock ``clock_subscribers`` (their sim-time sources; 0 where the plant sets their clocks
    directly, in the composed backend) matched subscriptions; ``real_time_factor`` > 0 paces
    the plant (``--rtf``). With sensor faults the controller answers the injector's
    /measured_joint_states, so /joint_states has one subscriber fewer."""
    measured = not r.sensors.is_pass_through()
    cfg, u = r.plant, r.inertia_draw
    sim = {
        "control_rate_hz": float(r.control_rate_hz), "duration_s": float(r.duration_s),
        "substeps": cfg.substeps, "friction": cfg.friction,
        "initial_position": [float(x) for x in r.initial.q],
        "initial_velocity": [float(x) for x in r.initial.qd],
        "uncertainty_enabled": u is not None,
        "uncertainty_time_s": float(cfg.uncertainty_time_s) if u else 0.0,
        "uncertainty_scale": float(u.scale) if u else 0.0,
        "uncertainty_seed": int(u.seed) if u else 0,
        "uncertainty_gravity": bool(u.gravity) if u else False,
        # the draw made by config.resolve, so the plant never draws it again
        "uncertainty_constants": (json.dumps(cfg.uncertain_params.as_dict())
                                  if cfg.uncertain_params is not None else ""),
        "min_state_subscribers": state_subscribers - measured,
        "min_clock_subscribers": clock_subscribers,
        "watchdog_timeout_s": float(r.watchdog_timeout_s),
        "max_speed_rad_s": float(r.max_speed_rad_s),
        "real_time_factor": float(real_time_factor),
    }
    ctrl = {"controller": controller, "trajectory": r.trajectory,
            "forward_command_topic": r.forward_command_topic,
            "bound.gamma1": float(r.bound.gamma1),
            "bound.settling_time_s": float(r.bound.settling_time_s),
            "state_topic": rc.TOPIC_MEASURED_STATES if measured else rc.TOPIC_JOINT_STATES,
            **laws.gain_parameters(controller, r.gains[controller])}
    return {"puma_sim": schema.check_parameters("puma_sim", parameters.parameter_spec(), sim),
            "ppc_controller": schema.check_parameters(
                "ppc_controller",
                laws.parameter_spec(() if controller in laws.LAWS else (controller,)), ctrl),
            "fault_injector": schema.check_parameters(
                "fault_injector", sensors.node_parameter_spec(),
                {**faults.fault_parameters(r.faults), **sensors.sensor_parameters(r.sensors)})}


def params_file_text(node: str, params: dict) -> str:
    """A standard ``--params-file`` YAML document for one node."""
    return yaml.safe_dump({node: {"ros__parameters": params}}, sort_keys=True)
