"""``sprayplan dry-run``: the whole chain against the simulator, scored from its truth."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sprayplan.cli import main
from tests.conftest import MISSIONS

ASFLOWN_KEYS = {
    "asflown_coverage_ratio",
    "overspray_area_m2",
    "no_spray_intrusion_m2",
    "max_cross_track_m",
    "flight_time_s",
    "planned_flight_time_s",
    "spray_on_over_transit_s",
}


@pytest.mark.timeout(180)
@pytest.mark.parametrize("name", ["nospray", "geodetic"])  # px4 and ardupilot
def test_dry_run_covers_the_target_and_keeps_out_of_no_spray(name: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = ["dry-run", str(MISSIONS / f"{name}.yaml"), "--out", str(out), "--mode", "offboard"]
    assert main([*args, "--speedup", "8", "--no-plot"]) == 0
    result = json.loads((out / "asflown.json").read_text())
    assert result.keys() >= ASFLOWN_KEYS
    assert result["asflown_coverage_ratio"] >= 0.999
    assert result["no_spray_intrusion_m2"] == 0.0
    assert result["spray_on_over_transit_s"] <= 1.0
    assert result["max_cross_track_m"] <= 0.3  # the tracking tolerance
    assert result["flight_time_s"] == pytest.approx(result["planned_flight_time_s"], rel=0.1)
    for name_ in (
        "plan.json",
        "setpoints.csv",
        "truth.csv",
        "flight/telemetry.csv",
        "flight/events.json",
    ):
        assert (out / name_).stat().st_size > 0
    events = [e["event"] for e in json.loads((out / "flight" / "events.json").read_text())]
    assert events.index("arm") < events.index("offboard_start") < events.index("stream_done")
    assert "disarmed" in events
    rows = (out / "flight" / "telemetry.csv").read_text().splitlines()
    assert rows[0].endswith("armed,mode,battery")
    assert any(r.split(",")[7:9] == ["1", "OFFBOARD"] for r in rows[1:])


@pytest.mark.timeout(120)
def test_dry_run_in_mission_mode_uploads_verifies_and_flies(tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = ["dry-run", str(MISSIONS / "geodetic.yaml"), "--out", str(out), "--mode", "mission"]
    assert main([*args, "--speedup", "8", "--no-plot"]) == 0
    result = json.loads((out / "asflown.json").read_text())
    # an autopilot's own waypoint navigation cuts corners: looser than offboard, still covered
    assert result["asflown_coverage_ratio"] >= 0.99
    events = [e["event"] for e in json.loads((out / "flight" / "events.json").read_text())]
    assert events.index("upload") < events.index("verified") < events.index("mission_start")
    assert "mission_done" in events and "disarmed" in events


@pytest.mark.timeout(90)
def test_fly_checks_health_shows_the_summary_and_respects_a_no(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import threading

    from sprayplan.commands.dryrun import sim_config
    from sprayplan.mission import load_mission
    from sprayplan.vehicle.sim import SimAutopilot, free_udp_port, udp_link

    mission = MISSIONS / "nospray.yaml"
    spec = load_mission(mission)
    port = free_udp_port()
    sim = SimAutopilot(sim_config(spec, "px4", ""), udp_link(f"udpout:127.0.0.1:{port}"))
    stop = threading.Event()
    thread = threading.Thread(target=sim.run, kwargs={"stop": stop}, daemon=True)
    thread.start()
    monkeypatch.setattr("builtins.input", lambda _prompt: "n")
    try:
        out = tmp_path / "flight"
        args = ["fly", str(mission), "--connect", f"udpin://127.0.0.1:{port}", "--out", str(out)]
        assert main(args) == 0
    finally:
        stop.set()
        thread.join(5)
    err = capsys.readouterr().err
    assert "ok  global position" in err and "ok  armable" in err
    assert "to spray" in err and "not flown" in err
    events = [e["event"] for e in json.loads((out / "flight" / "events.json").read_text())]
    assert events == ["cancelled_by_operator"]
    assert not sim.armed and (out / "plan" / "plan.json").exists()


@pytest.mark.timeout(120)
def test_losing_the_track_while_spraying_aborts_with_the_spray_off_first(tmp_path: Path) -> None:
    import asyncio
    import threading

    from sprayplan.commands.dryrun import _fly, sim_config
    from sprayplan.commands.plan import prepare
    from sprayplan.errors import VehicleError
    from sprayplan.vehicle.sim import SimAutopilot, free_udp_port, udp_link

    ready = prepare(MISSIONS / "nospray.yaml", tmp_path / "plan", plot=False)
    config = sim_config(ready.spec, "px4", "")
    config.dynamics.max_accel_m_s2 = 0.4  # a vehicle that cannot follow the corners
    port = free_udp_port()
    sim = SimAutopilot(config, udp_link(f"udpout:127.0.0.1:{port}"))
    stop = threading.Event()
    thread = threading.Thread(target=sim.run, kwargs={"speedup": 8.0, "stop": stop}, daemon=True)
    thread.start()
    try:
        with pytest.raises(VehicleError, match="cross-track error"):
            asyncio.run(_fly(ready.plan, ready.schedule, sim, port, tmp_path, 8.0, "offboard"))
    finally:
        stop.set()
        thread.join(5)
    events = json.loads((tmp_path / "flight" / "events.json").read_text())
    kinds = [e["event"] for e in events]
    lost = kinds.index("tracking_lost")
    after = kinds[lost + 1 :]
    assert after[0] == "aborted" and after[1] == "spray"  # spray off before anything else
    assert events[lost + 2]["fraction"] == 0.0
    assert "end_land" in after
    assert sim.spray_fraction(sim.t_s) == 0.0
