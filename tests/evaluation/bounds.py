"""Shared check of the exact optimum's bound (gcs.evaluation.exact._Bound) along played runs."""

from __future__ import annotations

import pytest

from gcs.evaluation.exact import _Bound, solve
from gcs.evaluation.model import LOST, PENDING, ModelScenario, ModelState, play


def assert_bound_below_runs(s: ModelScenario) -> None:
    """Along the chapter's run and the optimum's, at every decision the bound (given the final
    uninspected count) is at most the final max fuel (it is a lower bound), and the per-label
    form the search uses gives the same number."""
    bound, opt = _Bound(s), solve(s)
    for script in (list(play(s, "chapter").assignments), list(opt.outcome.assignments)):
        final = play(s, script)
        assert final.key >= opt.outcome.key
        st, k = ModelState(s), 0
        while st.advance() is not None:
            lost, fuel_lb = bound.lower_bound(st, final.uninspected)
            assert lost <= final.uninspected
            assert fuel_lb <= final.max_fuel_kg * (1 + 1e-12)
            fuel = tuple(st.fuel_at(u, st.t) for u in st.uavs)
            assert bound.for_config(st, final.uninspected)(fuel)[1] == pytest.approx(
                fuel_lb, rel=1e-12)
            st.choose(script[k])
            k += 1
        assert sum(x in (LOST, PENDING) for x in st.states) <= final.uninspected
