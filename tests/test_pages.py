"""numpy's huge-page advice is off inside without_huge_pages, for as long as any thread
is inside, and is restored to what it was after (isa_data._pages)."""

from __future__ import annotations

import threading

import pytest

from isa_data import ISAParams
from isa_data._pages import _switch, without_huge_pages
from isa_data.generator.direct3d import pack_direct3d

switch = _switch()
pytestmark = pytest.mark.skipif(switch is None, reason="this numpy has no huge-page switch")


def advice() -> bool:
    before = switch(False)
    switch(before)
    return before


@pytest.mark.parametrize("outside", [True, False])
def test_off_inside_and_restored_after(outside):
    before = switch(outside)
    try:
        with without_huge_pages():
            assert advice() is False
            with without_huge_pages():
                assert advice() is False
            assert advice() is False  # the outer block is still inside
        assert advice() is outside
    finally:
        switch(before)


def test_overlapping_threads_restore_it_once_the_last_leaves():
    before = switch(True)
    inside, leave = threading.Event(), threading.Event()

    def other():
        with without_huge_pages():
            inside.set()
            leave.wait(10)

    try:
        t = threading.Thread(target=other)
        t.start()
        inside.wait(10)
        with without_huge_pages():
            pass
        assert advice() is False  # the other thread is still inside
        leave.set()
        t.join()
        assert advice() is True
    finally:
        leave.set()
        switch(before)


def test_a_packing_runs_without_it_and_leaves_it_as_it_found_it(monkeypatch):
    from isa_data.generator import direct3d

    params = ISAParams(domain="rectangle", width=4, length=4, height=4, target_pvr=0.7,
                       packing="direct3d")
    during = []
    real = direct3d.run_generations

    def run(*args, **kw):
        during.append(advice())
        return real(*args, **kw)

    monkeypatch.setattr(direct3d, "run_generations", run)
    before = switch(True)
    try:
        pack_direct3d(params, 1, threads=2)
        assert during == [False]
        assert advice() is True
        switch(False)
        pack_direct3d(params, 1)
        assert advice() is False
    finally:
        switch(before)
