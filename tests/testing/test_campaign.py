"""The campaign: fixed-seed generated fields through plan and dry-run, every promise held
by the simulator's truth (the slow tier; ``scripts/campaign.py`` runs any seeds)."""

from __future__ import annotations

from pathlib import Path

import pytest

from sprayplan.testing.campaign import (
    COMBINATIONS,
    MIN_COVERAGE,
    campaign_table,
    cases,
    run_campaign,
)

#: The seeds CI flies: the generator's small fields (1-2 ha, up to two tanks), ten with
#: each autopilot in each mode (``scripts/campaign.py`` flies full-size ones).
SEEDS = range(1000, 1040)


@pytest.mark.slow
@pytest.mark.first
@pytest.mark.timeout(900)
@pytest.mark.parametrize(("autopilot", "mode"), COMBINATIONS)
def test_forty_generated_fields_fly_with_every_promise_kept(
    tmp_path: Path, autopilot: str, mode: str
) -> None:
    """Ten of the forty per autopilot and mode (four tests, for the two workers)."""
    every = cases(SEEDS, size="small", in_turn=True)
    assert len(every) == 40 and len({(c.autopilot, c.mode) for c in every}) == 4
    chosen = [c for c in every if (c.autopilot, c.mode) == (autopilot, mode)]
    rows = run_campaign(chosen, tmp_path, jobs=1)
    failed = [
        line for row, line in zip(rows, campaign_table(rows)[1:], strict=True) if not row.passed
    ]
    assert not failed, "\n".join(" | ".join(line) for line in failed)
    for row in rows:
        assert row.exit_code == 0 and row.coverage is not None and row.coverage >= MIN_COVERAGE
        assert row.zone_m2 == 0.0 and not row.fence_breached
        assert row.min_clearance_m is None or row.min_clearance_m >= row.clearance_m
