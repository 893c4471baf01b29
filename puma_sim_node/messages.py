"""The plant's messages as CDR bytes, without rclpy: one sample's /clock and /joint_states, and
the latched /puma_sim/inertial_parameters. The plant node and the in-process backend both
publish these bytes, so the two write identical recordings.
"""
from __future__ import annotations

import json

from graph_common.formats import cdr
from graph_common.conventions import JOINT_NAMES
from puma_sim_node.plant import PlantConfig, PlantState


def parameters_json(config: PlantConfig) -> str:
    """The JSON text of /puma_sim/inertial_parameters for the plant ``config``."""
    u = config.uncertain_params
    return json.dumps({"nominal": config.params.as_dict(),
                       "uncertain": u.as_dict() if u else None,
                       "uncertainty_time_s": config.uncertainty_time_s if u else None})


def parameters_message(config: PlantConfig) -> bytes:
    """CDR of the latched std_msgs/String /puma_sim/inertial_parameters for ``config``."""
    return cdr.encode_string(parameters_json(config))


def sample_messages(t_ns: int, s: PlantState,
                    last_effort: tuple[float, float, float]) -> tuple[bytes, bytes]:
    """CDR of /clock and /joint_states of the sample at ``t_ns`` [ns]: plant state ``s``,
    and as effort the ``last_effort`` applied over the period before it."""
    return cdr.encode_clock(t_ns), _STATE(t_ns, s.q, s.qd, last_effort)


_STATE = cdr.joint_state_encoder(JOINT_NAMES, 3, 3, 3)
