"""Rule-list policies as padded arrays, and the batched decision they make.

``compile_policies`` turns a population into arrays (``[P, R, M]`` predicates with masks);
:class:`PolicyBatch` lays those arrays out for a batch of environments so that one step
of every environment costs a few whole-array NumPy operations, with no loop over
policies. The comparison is the one of :meth:`basil_gp.Policy.act`: the observation value
widened to float64 against the float64 threshold, bit for bit.

How a step is decided, for ``B`` environments and ``K`` predicate slots:

- every predicate ``s[d] < t`` is rewritten ``-s[d] > -t`` (negation is exact), so every
  slot is a ``>`` test of one entry of the *extended* observation ``[s, -s]``;
- for float32 observations the threshold is rounded *down* to float32, which leaves every
  comparison unchanged (no float32 lies strictly between the threshold and its rounding);
- one gather picks each slot's value, one comparison tests all slots, and each false slot
  sets its rule's bit in a ``dead`` mask (an OR-reduction);
- the firing rule is the lowest zero bit of ``dead`` (a table look-up); no zero bit below
  ``R_max`` means the fallback.

Rule indices: ``0 .. R_max - 1`` are rules, and ``R_max`` (the largest rule count of the
compiled population) means the fallback (``else``) fired. It is also the last column of
``Evaluation.rule_counts``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..base.errors import PolicyTaskError
from ..language.policy import Policy

WORD_BITS = 16  # rules per word of the dead-rule bit mask


def _first_zero_table() -> np.ndarray:
    values = np.arange(1 << WORD_BITS, dtype=np.int64)
    table = np.full(values.shape, WORD_BITS, dtype=np.intp)
    for bit in range(WORD_BITS - 1, -1, -1):
        table[(values >> bit) & 1 == 0] = bit
    return table


_FIRST_ZERO = _first_zero_table()  # lowest zero bit of a 16-bit value (16 if none)


def _round_down_f32(x: np.ndarray) -> np.ndarray:
    """The largest float32 <= ``x`` (element-wise; NaN stays NaN)."""
    with np.errstate(over="ignore", invalid="ignore"):
        f = x.astype(np.float32)
        above = f.astype(np.float64) > x
        f[above] = np.nextafter(f[above], np.float32(-np.inf))
    return f


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class CompiledPolicies:
    """A population of rule-list policies as padded, read-only arrays.

    ``P`` policies, ``R`` = the most rules of any policy, ``M`` = the most predicates of
    any rule, ``K`` = the most predicates of any policy.

    Attributes:
        dims: ``[P, R, M]`` state variable of each predicate (0 where padded).
        is_greater: ``[P, R, M]`` True for ``>``, False for ``<``.
        thresholds: ``[P, R, M]`` float64 thresholds (0.0 where padded).
        predicate_mask: ``[P, R, M]`` True where a predicate exists.
        rule_mask: ``[P, R]`` True where a rule exists.
        actions: ``[P, R]`` action of each rule (the fallback where padded).
        fallback: ``[P]`` the ``else`` action.
        n_rules: ``[P]`` rule counts.
        slot_dim, slot_greater, slot_threshold, slot_rule: ``[P, K]`` the same predicates
            flattened rule after rule (``slot_rule`` is -1 where padded).
        n_slots: ``[P]`` predicate counts.

    Example:
        >>> from basil_gp.language.policy import Policy, Predicate, Rule
        >>> p = Policy([Rule((Predicate(2, ">", -0.02), Predicate(3, ">", -0.3)), 1)], 0)
        >>> c = compile_policies([p])
        >>> c.dims.shape, c.max_rules, c.fallback.tolist()
        ((1, 1, 2), 1, [0])
    """

    dims: np.ndarray
    is_greater: np.ndarray
    thresholds: np.ndarray
    predicate_mask: np.ndarray
    rule_mask: np.ndarray
    actions: np.ndarray
    fallback: np.ndarray
    n_rules: np.ndarray
    slot_dim: np.ndarray
    slot_greater: np.ndarray
    slot_threshold: np.ndarray
    slot_rule: np.ndarray
    n_slots: np.ndarray
    _layouts: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_policies(self) -> int:
        """Number of policies ``P``."""
        return int(self.fallback.shape[0])

    @property
    def max_rules(self) -> int:
        """``R``: the most rules of any policy; also the rule index of the fallback."""
        return int(self.rule_mask.shape[1])

    @property
    def max_slots(self) -> int:
        """``K``: the most predicates of any policy."""
        return int(self.slot_dim.shape[1])

    @property
    def min_obs_dim(self) -> int:
        """The smallest observation size every predicate fits in."""
        return int(self.slot_dim.max(initial=-1)) + 1

    def action_table(self) -> np.ndarray:
        """``[P, R + 1]`` the action picked for each rule index (column ``R``: fallback).

        Example:
            >>> from basil_gp.language.policy import Policy, Predicate, Rule
            >>> compile_policies([Policy([Rule((Predicate(0, "<", 1.0),), 2)], 1)]).action_table()
            array([[2, 1]])
        """
        return np.concatenate([self.actions, self.fallback[:, None]], axis=1)

    def act(self, obs, policy_index) -> tuple[np.ndarray, np.ndarray]:
        """Actions and firing rules for a batch of observations.

        Args:
            obs: ``[B, D]`` observations (float32 as Gymnasium returns them; any real
                dtype works and is compared exactly).
            policy_index: ``[B]`` which policy acts on each observation.

        Returns:
            ``(actions [B], rules [B])``; a rule index equal to :attr:`max_rules` means
            the fallback fired.

        Example:
            >>> from basil_gp.language.policy import Policy, Predicate, Rule
            >>> p = Policy([Rule((Predicate(0, ">", 0.0),), 1)], fallback=0)
            >>> actions, rules = compile_policies([p]).act([[0.5], [-0.5]], [0, 0])
            >>> actions.tolist(), rules.tolist()
            ([1, 0], [0, 1])
        """
        obs = np.asarray(obs)
        if obs.ndim != 2:
            raise ValueError(f"obs must be a [B, D] array, got shape {obs.shape}")
        policy_index = np.asarray(policy_index, dtype=np.intp)
        if policy_index.shape != obs.shape[:1]:
            raise ValueError(
                f"policy_index must have shape ({obs.shape[0]},), got {policy_index.shape}"
            )
        if obs.shape[1] < self.min_obs_dim:
            raise PolicyTaskError(
                f"a policy reads s[{self.min_obs_dim - 1}], but the observations have "
                f"{obs.shape[1]} variables"
            )
        dtype = np.float32 if obs.dtype == np.float32 else np.float64
        batch = PolicyBatch(self, policy_index, obs.shape[1], dtype)
        rules = batch.decide(extend_observations(obs.T.astype(dtype)))
        actions = self.action_table().ravel()[batch.rule_base + rules]
        return actions, rules.astype(np.intp)


def compile_policies(policies: Sequence[Policy] | Policy) -> CompiledPolicies:
    """Pad a population of policies into arrays (see :class:`CompiledPolicies`).

    Example:
        >>> from basil_gp.language.policy import Policy, Predicate, Rule
        >>> p = Policy([Rule((Predicate(0, ">", 0.3),), 2), Rule((Predicate(1, "<", 0.0),), 0)], 1)
        >>> c = compile_policies([p, Policy([], fallback=2)])
        >>> c.rule_mask.tolist(), c.n_slots.tolist()
        ([[True, True], [False, False]], [2, 0])
    """
    if isinstance(policies, Policy):
        policies = [policies]
    policies = list(policies)
    n = len(policies)
    # one flat record per predicate: (policy, rule, position in rule, slot); then scatter
    pol, rul, pos, slot, dim, gt, thr, rule_pol, rule_idx, rule_act = ([] for _ in range(10))
    n_slots = []
    for i, policy in enumerate(policies):
        k = 0
        for j, rule in enumerate(policy):
            rule_pol.append(i)
            rule_idx.append(j)
            rule_act.append(rule.action)
            for m, pred in enumerate(rule.predicates):
                pol.append(i)
                rul.append(j)
                pos.append(m)
                slot.append(k)
                dim.append(pred.dim)
                gt.append(pred.op == ">")
                thr.append(pred.threshold)
                k += 1
        n_slots.append(k)
    r_max = max(rule_idx, default=-1) + 1
    m_max = max(pos, default=-1) + 1
    k_max = max(n_slots, default=0)
    index3, index2 = (pol, rul, pos), (pol, slot)
    dims = np.zeros((n, r_max, m_max), dtype=np.intp)
    dims[index3] = dim
    greater = np.zeros((n, r_max, m_max), dtype=bool)
    greater[index3] = gt
    thresholds = np.zeros((n, r_max, m_max), dtype=np.float64)
    thresholds[index3] = thr
    pmask = np.zeros((n, r_max, m_max), dtype=bool)
    pmask[index3] = True
    rmask = np.zeros((n, r_max), dtype=bool)
    rmask[rule_pol, rule_idx] = True
    fallback = np.array([p.fallback for p in policies], dtype=np.intp)
    actions = np.repeat(fallback[:, None], r_max, axis=1)
    actions[rule_pol, rule_idx] = rule_act
    slot_dim = np.zeros((n, k_max), dtype=np.intp)
    slot_dim[index2] = dim
    slot_greater = np.ones((n, k_max), dtype=bool)
    slot_greater[index2] = gt
    slot_threshold = np.zeros((n, k_max), dtype=np.float64)
    slot_threshold[index2] = thr
    slot_rule = np.full((n, k_max), -1, dtype=np.intp)
    slot_rule[index2] = rul
    arrays: tuple[np.ndarray, ...]
    arrays = (dims, greater, thresholds, pmask, rmask, actions, fallback, rmask.sum(axis=1))
    arrays += (slot_dim, slot_greater, slot_threshold, slot_rule, np.array(n_slots, np.intp))
    return CompiledPolicies(*(_frozen(a) for a in arrays))  # type: ignore[arg-type]


def followed_references(references, n_policies: int) -> np.ndarray:
    """Each policy's reference as the engine follows it (``-1``: none): ``references``
    (``None``: none at all) kept only where it names an earlier policy that is not
    itself a follower, since a followed policy must run its whole episode.

    Example:
        >>> followed_references([-1, 0, 0, 1, 5], 5).tolist()
        [-1, -1, 0, 1, -1]
    """
    reference = np.full(n_policies, -1, np.intp)
    if references is None:
        return reference
    given = np.asarray(references, dtype=np.intp).reshape(-1)
    if len(given) != n_policies:
        raise ValueError(f"references must have one entry per policy ({n_policies}), "
                         f"got {len(given)}")
    ok = (given >= 0) & (given < np.arange(n_policies))
    reference[ok] = given[ok]
    reference[np.isin(np.arange(n_policies), reference[ok])] = -1
    return reference


def extend_observations(obs_t: np.ndarray) -> np.ndarray:
    """``[2D, B]`` from ``[D, B]`` observations: the values, then their negations.

    Example:
        >>> extend_observations(np.array([[1.0, -2.0]])).tolist()
        [[1.0, -2.0], [-1.0, 2.0]]
    """
    d = obs_t.shape[0]
    ext = np.empty((2 * d,) + obs_t.shape[1:], dtype=obs_t.dtype)
    ext[:d] = obs_t
    np.negative(obs_t, out=ext[d:])
    return ext


class _Layout:
    """Per-policy ``[K, P]`` arrays of the decision, for one observation size and dtype."""

    def __init__(self, compiled: CompiledPolicies, obs_dim: int, dtype: type):
        greater, rule = compiled.slot_greater, compiled.slot_rule
        signed = np.where(greater, compiled.slot_threshold, -compiled.slot_threshold)
        threshold = _round_down_f32(signed) if dtype == np.float32 else signed
        self.threshold = np.ascontiguousarray(threshold.T)
        self.row = np.ascontiguousarray((compiled.slot_dim + obs_dim * ~greater).T)
        r_max = compiled.max_rules
        self.n_words = -(-r_max // WORD_BITS)
        self.bit_dtype = np.uint8 if r_max <= 8 else np.uint16
        live = np.arange(r_max)[None, :] < compiled.n_rules[:, None]  # [P, R]
        self.bits, self.dead0 = [], []
        for w in range(self.n_words):
            lo = w * WORD_BITS
            in_word = (rule >= lo) & (rule < lo + WORD_BITS)
            bits = np.where(in_word, np.left_shift(1, np.clip(rule - lo, 0, None)), 0)
            self.bits.append(np.ascontiguousarray(bits.T.astype(self.bit_dtype)))
            pad = ~live[:, lo : lo + WORD_BITS]  # the rules a policy lacks are dead
            dead0 = (pad * np.left_shift(1, np.arange(pad.shape[1]))).sum(axis=1)
            self.dead0.append(dead0.astype(self.bit_dtype))


class PolicyBatch:
    """The policies of a batch of environments, laid out to decide one step at a time.

    Built once per batch; :meth:`assign` gives some environments new policies;
    :meth:`decide` is the per-step call. The observations it reads are the *extended*
    ``[2D, B]`` array of :func:`extend_observations`, in the dtype given here (float32 or
    float64). With ``finite=True`` the caller promises observations are never NaN (true
    of running native kernels), which saves an operation per predicate; NaN would then
    satisfy ``<`` and ``>`` predicates, unlike :meth:`Policy.act`.

    Example:
        >>> from basil_gp.language.policy import Policy, Predicate, Rule
        >>> c = compile_policies([Policy([Rule((Predicate(0, "<", 0.0),), 1)], 0)])
        >>> batch = PolicyBatch(c, np.array([0, 0]), obs_dim=1)
        >>> obs = np.array([[-1.0, 1.0]], dtype=np.float32)
        >>> batch.decide(extend_observations(obs)).tolist()
        [0, 1]
    """

    def __init__(
        self,
        compiled: CompiledPolicies,
        policy_index: np.ndarray,
        obs_dim: int,
        dtype: type = np.float32,
        *,
        finite: bool = False,
        min_slots: int = 0,
    ):
        self.compiled = compiled
        self.policy_index = np.array(policy_index, dtype=np.intp)
        self.n = len(self.policy_index)
        self.max_rules = compiled.max_rules
        self.rule_base = self.policy_index * (self.max_rules + 1)
        self.finite = finite  # observations are never NaN: one comparison per slot suffices
        key = (obs_dim, np.dtype(dtype).name)
        layout = compiled._layouts.get(key)
        if layout is None:
            layout = compiled._layouts[key] = _Layout(compiled, obs_dim, dtype)
        self._layout = layout
        self.n_words = layout.n_words
        self._dtype = dtype
        k = int(compiled.n_slots.take(self.policy_index).max(initial=0))
        self._build(min(max(k, min_slots), compiled.max_slots))

    def _build(self, k: int) -> None:
        layout, pidx, n = self._layout, self.policy_index, self.n
        self.k = k
        self.threshold = layout.threshold[:k].take(pidx, axis=1)
        self.index = layout.row[:k].take(pidx, axis=1)  # flat index into the [2D, n] obs
        self.index *= n
        self.index += np.arange(n)
        # per word: [k + 1, n], the last row the rules a policy lacks
        self._kill: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for w in range(self.n_words):
            kill = np.empty((k + 1, n), dtype=layout.bit_dtype)
            kill[k] = layout.dead0[w].take(pidx)
            self._kill.append((layout.bits[w][:k].take(pidx, axis=1), kill, kill[:k]))
        self._values: np.ndarray = np.empty((k, n), dtype=self._dtype)
        self._false = np.empty((k, n), dtype=bool)
        self._false_bytes = self._false.view(np.uint8)  # same-dtype product with the bits
        self._dead = np.empty(n, dtype=layout.bit_dtype)
        self._rules = np.empty(n, dtype=np.intp)
        self._obs: np.ndarray | None = None
        self._obs_flat: np.ndarray = np.empty(0)

    def assign(self, slots: np.ndarray, policy_index: np.ndarray, *, reserve: int = 0) -> None:
        """Give environments ``slots`` new policies (their columns only are rewritten).

        If the new policies have more predicates than the layout holds, it is rebuilt
        with room for at least ``reserve`` predicates (to rebuild less often).

        Example:
            >>> from basil_gp.language.policy import Policy, Predicate, Rule
            >>> p = Policy([Rule((Predicate(0, ">", 0.0),), 1)], 0)
            >>> c = compile_policies([Policy([], 0), p])
            >>> batch = PolicyBatch(c, np.array([0, 0]), obs_dim=1)
            >>> batch.assign(np.array([1]), np.array([1]))
            >>> batch.decide(extend_observations(np.array([[1.0, 1.0]], np.float32))).tolist()
            [1, 0]
        """
        slots = np.asarray(slots, dtype=np.intp)
        pidx = np.asarray(policy_index, dtype=np.intp)
        self.policy_index[slots] = pidx
        self.rule_base[slots] = pidx * (self.max_rules + 1)
        k_new = int(self.compiled.n_slots.take(pidx).max(initial=0))
        if k_new > self.k:
            self._build(min(max(k_new, reserve), self.compiled.max_slots))
            return
        layout, k = self._layout, self.k
        self.threshold[:, slots] = layout.threshold[:k].take(pidx, axis=1)
        index = layout.row[:k].take(pidx, axis=1)
        index *= self.n
        index += slots
        self.index[:, slots] = index
        for w, (bits, kill, _) in enumerate(self._kill):
            bits[:, slots] = layout.bits[w][:k].take(pidx, axis=1)
            kill[k, slots] = layout.dead0[w].take(pidx)

    def decide(self, obs_ext: np.ndarray) -> np.ndarray:
        """The firing rule index ``[n]`` of every environment (``max_rules``: fallback).

        Args:
            obs_ext: ``[2D, n]`` extended observations (C-contiguous).

        Returns:
            An index array, reused by the next call (copy it to keep it).
        """
        if self.n_words == 0:
            self._rules[...] = 0
            return self._rules
        values, false = self._values, self._false
        if obs_ext is not self._obs:
            self._obs, self._obs_flat = obs_ext, obs_ext.reshape(-1)
        self._obs_flat.take(self.index, 0, values, "wrap")
        if self.finite:
            np.less_equal(values, self.threshold, false)
        else:
            np.greater(values, self.threshold, false)
            np.logical_not(false, false)
        if self.n_words == 1:
            return self._first_alive(0)
        rules = np.full(self.n, self.max_rules, dtype=np.intp)
        for w in range(self.n_words - 1, -1, -1):
            first = self._first_alive(w)
            found = first < WORD_BITS
            rules[found] = first[found] + w * WORD_BITS
        return rules

    def _first_alive(self, w: int) -> np.ndarray:
        bits, kill, kill_slots = self._kill[w]
        np.multiply(bits, self._false_bytes, kill_slots)
        np.bitwise_or.reduce(kill, 0, None, self._dead)  # type: ignore[call-overload]
        return _FIRST_ZERO.take(self._dead, 0, self._rules, "wrap")
