#!/usr/bin/env python3
"""sprayplan benchmarks: a table on stdout and one JSON record per benchmark.

Usage: scripts/bench.py [--only NAME] [--runs N] [--json FILE]

Each benchmark reports the median, min and max wall time of N runs, the peak resident
memory of the process after it, its target, whether the median meets it, and its ratio to
a baseline measured in the same run (the machine is shared, so ratios travel better than
seconds).
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import Delaunay
from shapely.geometry import Polygon

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))

from sprayplan.decompose import convex_partition, hertel_mehlhorn  # noqa: E402
from sprayplan.regions import cluster_points  # noqa: E402


@dataclass(frozen=True, slots=True)
class Record:
    name: str
    runs: int
    median_s: float
    min_s: float
    max_s: float
    peak_rss_mb: float
    target_s: float | None
    met: bool | None
    baseline: str
    ratio_to_baseline: float | None
    note: str


def timed(fn: Callable[[], object], runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def star(seed: int, n: int) -> Polygon:
    rng = np.random.default_rng(seed)
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    rad = 100 * (1 - 0.6 * rng.uniform(0, 1, n))
    return Polygon(np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))


def bench_cluster_100k(runs: int) -> Record:
    rng = np.random.default_rng(0)
    centres = rng.uniform(0, 1000, (20, 2))
    pts = np.vstack([rng.normal(c, 15.0, (5000, 2)) for c in centres])
    base = statistics.median(timed(lambda: Delaunay(pts), runs))
    t = timed(lambda: cluster_points(pts, 8.0), runs)
    med = statistics.median(t)
    return Record(
        "cluster_100k_points",
        runs,
        med,
        min(t),
        max(t),
        peak_rss_mb(),
        None,
        None,
        "scipy Delaunay of the same points",
        med / base,
        "20 dense clusters of 5000 points, single linkage at 8 m",
    )


def bench_decompose_150(runs: int) -> Record:
    poly = star(5, 150)
    base = statistics.median(timed(lambda: hertel_mehlhorn(poly), runs))
    result = convex_partition(poly, time_limit_s=1.0)
    t = timed(lambda: convex_partition(poly, time_limit_s=1.0), runs)
    med = statistics.median(t)
    return Record(
        "exact_decomposition_150_vertices",
        runs,
        med,
        min(t),
        max(t),
        peak_rss_mb(),
        1.0,
        med <= 1.0 and result.optimal,
        "Hertel-Mehlhorn of the same polygon",
        med / base,
        f"{len(result.pieces)} pieces via {result.method}"
        f"{'' if result.optimal else ' (not proven optimal)'}",
    )


BENCHMARKS: dict[str, Callable[[int], Record]] = {
    "cluster_100k_points": bench_cluster_100k,
    "exact_decomposition_150_vertices": bench_decompose_150,
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=sorted(BENCHMARKS), action="append")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--json", type=Path, default=ROOT / "bench.json")
    args = parser.parse_args()
    names = args.only or list(BENCHMARKS)
    records = [BENCHMARKS[name](args.runs) for name in names]
    print(
        f"{'benchmark':36} {'median_s':>9} {'min_s':>8} {'max_s':>8} {'rss_mb':>7} "
        f"{'target':>7} {'met':>5} {'x base':>7}  note"
    )
    for r in records:
        target = f"{r.target_s:g}" if r.target_s is not None else "-"
        met = "-" if r.met is None else ("yes" if r.met else "NO")
        ratio = f"{r.ratio_to_baseline:.2f}" if r.ratio_to_baseline is not None else "-"
        print(
            f"{r.name:36} {r.median_s:9.4f} {r.min_s:8.4f} {r.max_s:8.4f} "
            f"{r.peak_rss_mb:7.0f} {target:>7} {met:>5} {ratio:>7}  {r.note}"
        )
    args.json.write_text(json.dumps([asdict(r) for r in records], indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
