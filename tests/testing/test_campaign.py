"""The campaign: fixed-seed generated fields through plan and dry-run, every promise held
by the simulator's truth (the slow tier; ``scripts/campaign.py`` runs any seeds)."""

from __future__ import annotations

from pathlib import Path

import pytest

from sprayplan.testing.campaign import MIN_COVERAGE, campaign_table, cases, run_campaign

#: The seeds CI flies: the generator's small fields (1-2 ha, up to two tanks), ten with
#: each autopilot in each mode (``scripts/campaign.py`` flies full-size ones).
SEEDS = range(1000, 1040)


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_forty_generated_fields_fly_with_every_promise_kept(tmp_path: Path) -> None:
    chosen = cases(SEEDS, size="small", in_turn=True)
    assert len({(c.autopilot, c.mode) for c in chosen}) == 4
    rows = run_campaign(chosen, tmp_path, jobs=1)
    failed = [
        line for row, line in zip(rows, campaign_table(rows)[1:], strict=True) if not row.passed
    ]
    assert not failed, "\n".join(" | ".join(line) for line in failed)
    for row in rows:
        assert row.exit_code == 0 and row.coverage is not None and row.coverage >= MIN_COVERAGE
        assert row.zone_m2 == 0.0 and not row.fence_breached
        assert row.min_clearance_m is None or row.min_clearance_m >= row.clearance_m
