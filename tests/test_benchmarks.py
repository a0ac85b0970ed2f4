"""The benchmarks keep up with the code they measure: a smoke run of the kernel section on
the tracker's own calls (``make bench`` is not part of the tests; this catches a kernel whose
signature changed under the benchmark's argument adapters)."""

from __future__ import annotations

import sys
from pathlib import Path

from clitools import ok

ROOT = Path(__file__).resolve().parents[1]


def test_kernel_section_replays_the_trackers_calls(tmp_path):
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from benchmarks import kernels

    path = tmp_path / "s.h5"
    ok("simulate", "--motion", "circling", "--seconds", 3, "--seed", 4, "-o", path, "--quiet")
    res = kernels.measure(path, 40, 0, window=(5, 8), log=lambda *a: None)
    rows = {r["kernel"]: r for r in res["rows"]}
    for name in ("_span_score_threads", "_span_score", "_accel_loglik_limbs"):
        if name in rows:
            assert rows[name]["oracle_s"] > 0 and rows[name]["ratio"] > 0, rows[name]
    assert any(n.startswith("_span_score") for n in rows)
    assert res["bare_s"] > 0 and res["step_s"] > 0
