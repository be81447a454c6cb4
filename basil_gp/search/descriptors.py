"""Archive descriptors: where a policy sits in the MAP-Elites grid."""

from __future__ import annotations

from dataclasses import dataclass

from ..language.policy import Policy


@dataclass(frozen=True)
class StructureDescriptor:
    """The paper's descriptor: (number of rules, mean |threshold| over all predicates).

    Example:
        >>> from basil_gp import parse
        >>> StructureDescriptor()(parse("if s[0] > -0.5 and s[1] < 1.5 then 1 else 0"))
        (1.0, 1.0)
    """

    labels: tuple[str, str] = ("rules", "mean |threshold|")
    needs_behaviour: bool = False

    def __call__(self, policy: Policy) -> tuple[float, float]:
        thresholds = [abs(p.threshold) for rule in policy for p in rule.predicates]
        mean = sum(thresholds) / len(thresholds) if thresholds else 0.0
        return (float(len(policy)), mean)


@dataclass(frozen=True)
class BehaviourDescriptor:
    """Mean of chosen state variables over the states a policy visits in its episodes
    (a task's are its profile's, :attr:`basil_gp.base.tasks.TaskProfile.behaviour_dims`).

    Example:
        >>> from basil_gp import parse
        >>> p = parse("if s[0] > 0 then 1 else 0")
        >>> p.behaviour = (0.1, 0.2, 0.3, 0.4)
        >>> BehaviourDescriptor(dims=(2, 0), labels=("pole_angle", "cart_position"))(p)
        (0.3, 0.1)
    """

    dims: tuple[int, ...]
    labels: tuple[str, ...]
    needs_behaviour: bool = True

    def __call__(self, policy: Policy) -> tuple[float, ...]:
        if policy.behaviour is None:
            raise ValueError(
                "a behavioural descriptor needs rollout statistics: evaluate the policy "
                "with behaviour=True (make_toolbox(..., descriptor='behaviour') does)"
            )
        return tuple(float(policy.behaviour[d]) for d in self.dims)
