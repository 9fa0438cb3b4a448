"""A ground station that dies mid-flight: its journal is resumed from, and nothing is
sprayed twice but the stretch an interruption cannot know about.

``sprayplan dry-run`` is killed with SIGKILL while spraying (simulator and all: the
vehicle stops with its ground station), at instants drawn from a fixed seed, in both
modes; ``dry-run --resume`` of its flight folder then flies the rest. Scored from both
runs' truth (:mod:`sprayplan.testing.interrupted`): together they cover the field, and the
strip length sprayed twice per kill is at most what the spray covers in its latency (the
liquid already on its way when a journal's last ``sprayed`` event was written, and the
interval to it)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sprayplan.flight.resume import SPRAYED_EVERY_S
from sprayplan.mission import load_mission
from sprayplan.pipeline import plan_mission
from sprayplan.testing.interrupted import kill_and_resume
from sprayplan.vehicle.log import read_progress
from tests.conftest import REPO

SMALL = REPO / "tests" / "data" / "small.yaml"
KILLS = 10


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize(("mode", "autopilot"), [("offboard", "px4"), ("mission", "ardupilot")])
def test_a_dry_run_killed_while_spraying_resumes_to_cover_all_spraying_nothing_twice(
    tmp_path: Path, mode: str, autopilot: str
) -> None:
    spec = load_mission(SMALL)
    v = spec.vehicle
    latency_stretch_m2 = spec.spray.latency_s * v.spray_speed_m_s * 2 * spec.sweep_half_width_m
    # the instants: a random count of the journal's "sprayed" events (one every
    # SPRAYED_EVERY_S of spraying), short of the whole flight's: the mission's own
    # path's spraying in mission mode, the trajectory's offboard
    plan = plan_mission(spec, autopilot=autopilot, mode=mode)  # type: ignore[arg-type]
    if plan.mission_check is not None:
        path = plan.mission_check.path
        spraying_s = float(np.sum(np.diff(path.t_s, append=path.t_s[-1])[path.wet]))
    else:
        spraying_s = plan.schedule.spray_time_s
    rng = np.random.default_rng(24)
    counts = sorted(rng.integers(1, int(0.8 * spraying_s / SPRAYED_EVERY_S), KILLS))
    cut_short = 0
    for k, count in enumerate(counts):
        out = tmp_path / f"kill-{k}"
        run = kill_and_resume(SMALL, out, autopilot, mode, int(count), 20.0)
        assert run.killed_exit == -9, run  # it was still flying when killed
        assert run.resumed_exit == 0, run
        assert run.figures is not None
        assert run.figures.coverage_ratio >= 0.995, run
        assert run.figures.double_m2 <= latency_stretch_m2, run
        cut_short += read_progress(out / "flight").stopped is not None
    assert cut_short >= KILLS // 2, cut_short  # most kills cut a leg short
