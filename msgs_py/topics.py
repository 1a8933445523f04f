"""Default topic names. Relative (no leading slash) so that a node namespace or remap moves the whole
graph (``--ros-args -r __ns:=/robot1``); only /clock is absolute, as ROS requires for sim time."""

STATE = "state"
ACTION = "action"
SKILL = "skill"
POLICY_WEIGHTS = "policy_weights"  # namespace of the per-policy topics, see policy_weights()
METRICS = "metrics"
RESET = "reset"
STEP_PERMIT = "step_permit"
STEP_REQUEST = "step_request"
ENV_SPEC = "env_spec"
CLOCK = "/clock"


def policy_weights(policy: str) -> str:
    """Topic of one policy's weights: ``policy_weights/hl`` or ``policy_weights/ll``."""
    if policy not in ("hl", "ll"):
        raise ValueError(f"policy must be 'hl' or 'll', got {policy!r}")
    return f"{POLICY_WEIGHTS}/{policy}"
