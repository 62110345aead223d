"""``optim.threads.one_blas_thread``: the design steps run with one BLAS thread whatever the caller set."""
from __future__ import annotations

import inspect
import os

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from analysis.control.design import design_tiso, residue_tiso
from optim.refine import refine_controller
from optim.threads import one_blas_thread


def _blas_threads():
    return sorted({p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"})


def test_inside_one_thread_outside_restored():
    seen = []

    @one_blas_thread
    def probe(x, *, y=1):
        """probe"""
        seen.append(_blas_threads())
        return x + y

    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        if (os.cpu_count() or 1) >= 2:
            assert 2 in before          # the limit below is what makes it 1
        assert probe(1, y=2) == 3
        assert _blas_threads() == before
    assert seen == [[1]]
    assert probe.__doc__ == "probe" and list(inspect.signature(probe).parameters) == ["x", "y"]


def test_restored_after_an_exception():
    @one_blas_thread
    def fails():
        raise ValueError("inside")

    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        with pytest.raises(ValueError, match="inside"):
            fails()
        assert _blas_threads() == before


@pytest.mark.parametrize("func", [design_tiso, residue_tiso, refine_controller])
def test_the_nonconvex_design_steps_are_pinned(func):
    # functools.wraps leaves the undecorated function at __wrapped__: the decorator is on
    assert getattr(func, "__wrapped__", None) is not None
    assert "case" in inspect.signature(func).parameters or "plants" in inspect.signature(func).parameters


def test_a_command_runs_with_one_blas_thread_unless_the_user_chose(monkeypatch):
    from analysis.cli import main as cli
    from analysis.cli.common import THREAD_VARIABLES, one_blas_thread_unless_set
    seen = []
    def record(args):
        seen.append((_blas_threads(), {v: os.environ.get(v) for v in THREAD_VARIABLES}))
        return 0

    monkeypatch.setattr(cli, "run_command", record)
    for v in THREAD_VARIABLES:
        monkeypatch.delenv(v, raising=False)
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        assert cli.main(["pf", "ieee14"]) == 0
        assert _blas_threads() == before                      # restored after the command
    assert seen[0][0] == [1] and set(seen[0][1].values()) == {"1"}   # workers started inside inherit "1"
    assert not any(v in os.environ for v in THREAD_VARIABLES)         # environment restored
    # the user's choice is kept: nothing limited, nothing set
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        with one_blas_thread_unless_set() as applied:
            assert applied is False and _blas_threads() == before
    assert os.environ.get("OMP_NUM_THREADS") is None
