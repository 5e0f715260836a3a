"""The typed run record the report reads (pipeline.graph.RunRecord).

Truths: the times put into the record, and a cache entry's recorded time.
"""

from __future__ import annotations

from types import SimpleNamespace

from wovenscan.pipeline.graph import RunContext, RunRecord


class _Cache:
    def __init__(self, meta):
        self._meta = meta

    def meta(self, node):
        return self._meta.get(node.id, {})


def test_stage_seconds_prefers_this_run_then_the_cached_entry():
    rec = RunRecord(seconds={"a": 1.5}, cache=_Cache({"a": {"seconds": 9.0}, "b": {"seconds": 2.25}}))
    assert rec.stage_seconds(SimpleNamespace(id="a")) == (1.5, False)
    assert rec.stage_seconds(SimpleNamespace(id="b")) == (2.25, True)
    assert rec.stage_seconds(SimpleNamespace(id="c")) == (None, False)
    assert RunRecord().stage_seconds(SimpleNamespace(id="a")) == (None, False)


def test_a_fresh_context_has_an_empty_record():
    ctx = RunContext(folder=".", manifest=None, cache_dir=".", out_dir=".")
    assert ctx.run.computed == [] and ctx.run.warnings == [] and ctx.run.cache is None
