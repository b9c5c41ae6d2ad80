"""Sweeps on Dask distributed (issue 13): one tiny local cluster, results as in-process."""

from __future__ import annotations

import pytest

from gcs.evaluation import tables

pytest.importorskip("distributed", reason="Dask distributed (the 'sweep' extra) is not installed")

from gcs.evaluation.sweep import run_tasks


def test_a_local_cluster_returns_the_in_process_rows_in_task_order() -> None:
    tasks = [(31, 2), (30, 2)]
    seen: list[int] = []
    rows = run_tasks(tables.exact_row, tasks, workers=1,
                     progress=lambda done, total, row: seen.append(done))
    assert [(r["seed"], r["uavs"]) for r in rows] == tasks
    assert seen == [1, 2]
    for row, task in zip(rows, tasks, strict=True):
        local = tables.exact_row(task)
        assert row["optimum"] == local["optimum"]
        assert row["policies"] == local["policies"]
    with pytest.raises(ValueError, match="at least 1"):
        run_tasks(tables.exact_row, tasks, workers=0)
