"""The plant node's ROS parameters, without rclpy (the scenario builder checks against them).
"""
from __future__ import annotations

import json

from graph_common import schema
from graph_common.conventions import TOPIC_APPLIED_EFFORT
from puma_sim_node.model import PumaParams


def parameter_spec() -> dict[str, tuple[object, str]]:
    """The plant node's parameters: name -> (default, description)."""
    return {
        "control_rate_hz": (5000.0, "sample rate of the lock-step loop [Hz]"),
        "duration_s": (60.0, "simulated horizon [s]; samples = round(duration_s * control_rate_hz)"),
        "substeps": (1, "RK4 substeps per control period"),
        "initial_position": ([0.0, 0.0, 0.0], "q(0) [rad]"),
        "initial_velocity": ([0.0, 0.0, 0.0], "qd(0) [rad/s]"),
        "friction": (True, "apply the paper's F(qd) + tau_d (Section 4)"),
        "uncertainty_enabled": (False, "switch to randomly drawn inertial constants (scenario 5)"),
        "uncertainty_time_s": (10.0, "time from which the drawn constants are used [s]"),
        "uncertainty_scale": (1.0, "std of each draw = scale x published tolerance"),
        "uncertainty_seed": (0, "seed of the inertial draw"),
        "uncertainty_gravity": (False, "draw the gravity constants too (not in the paper)"),
        "uncertainty_constants": ("", "the drawn constants as a JSON object (PumaParams fields); "
                                      "if set, used as they are and nothing is drawn"),
        "command_topic": (TOPIC_APPLIED_EFFORT, "topic of the applied effort the plant integrates"),
        "min_state_subscribers": (1, "matched /joint_states subscribers required before sample 0"),
        "min_clock_subscribers": (0, "matched /clock subscribers required before sample 0"),
        "startup_timeout_s": (30.0, "wall-clock limit for the graph to match at start [s]"),
        "watchdog_timeout_s": (5.0, "wall-clock limit for one command to arrive [s]"),
        "max_speed_rad_s": (1000.0, "|qd_i| above this counts as divergence [rad/s]"),
        "real_time_factor": (0.0, "pace the run to this many simulated seconds per wall-clock "
                                  "second (0: as fast as the graph goes); same samples"),
    }


def constants_from_mapping(doc: object, path: str) -> PumaParams:
    """PumaParams from ``doc``, a mapping of every one of its fields, each a finite number;
    ValueError naming ``path`` otherwise (the recorded draw, the ``uncertainty_constants``
    parameter)."""
    if not isinstance(doc, dict):
        raise schema.SchemaError(f"{path}: expected a mapping of PumaParams fields, "
                                 f"got {schema.show(doc)}")
    fields = PumaParams._fields
    if sorted(doc) != sorted(fields):
        raise schema.SchemaError(f"{path}: expected the fields {', '.join(fields)}")
    return PumaParams(**{f: schema.convert(doc[f], float, f"{path}.{f}") for f in fields})


def constants_from_json(text: str) -> PumaParams:
    """PumaParams from ``text``, the JSON object of the ``uncertainty_constants`` parameter."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"uncertainty_constants: not JSON: {err}") from None
    return constants_from_mapping(doc, "uncertainty_constants")
