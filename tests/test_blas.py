"""The search's matrix products run on one BLAS thread, whatever the caller's setting:
the rounding of a product split over threads would make a seed's search depend on the
machine's core count."""

from __future__ import annotations

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from basil_gp import make_toolbox, parse
from basil_gp.engine import branch_values
from basil_gp.search import edits, surrogate


def blas_threads() -> set[int]:
    return {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}


@pytest.mark.skipif(not blas_threads(), reason="no BLAS library that threadpoolctl sees")
def test_the_edits_and_the_insertions_score_on_one_blas_thread(monkeypatch):
    seen = []
    real_masks = surrogate._predicate_masks

    class Scorer(edits._Scorer):
        def __init__(self, *args, **kwargs):
            seen.append(("edits", blas_threads()))
            super().__init__(*args, **kwargs)

    def masks(*args, **kwargs):
        seen.append(("insertions", blas_threads()))
        return real_masks(*args, **kwargs)

    monkeypatch.setattr(edits, "_Scorer", Scorer)
    monkeypatch.setattr(surrogate, "_predicate_masks", masks)
    tb = make_toolbox("CartPole-v1", seed=0)
    policy = parse("if s[2] > 0 then 1 else 0")
    data = branch_values(policy, "CartPole-v1", range(5))
    with threadpool_limits(limits=2, user_api="blas"):
        callers = blas_threads()
        assert edits.propose(policy, data, tb.space, lam=1.0)
        assert surrogate.insertions(policy, surrogate.Surrogate(data, policy, 1.0), tb.space)
        assert blas_threads() == callers  # restored
    assert seen == [("edits", {1}), ("insertions", {1})]
