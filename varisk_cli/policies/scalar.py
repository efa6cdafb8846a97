"""The identity parameterization: θ is handed to the task as it is (synthetic and user tasks)."""

from __future__ import annotations

from varisk_cli.policies.base import Policy
from varisk_cli.policies.registry import register_policy


@register_policy
class Scalar(Policy):
    """θ itself is the policy: any names, any dimension, box bounds only."""

    kind = "scalar"
