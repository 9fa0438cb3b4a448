"""``sprayplan dry-run``: the whole chain against the simulator, scored from its truth."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sprayplan.cli import main
from sprayplan.commands.dryrun import sim_config
from sprayplan.mission import MissionSpec
from sprayplan.vehicle.sim import SimAutopilot, free_udp_port, running, udp_link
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
    assert result["spray_on_over_transit_s"] <= 0.2  # measured 0.0; a few truth samples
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
@pytest.mark.parametrize("flavor", ["ardupilot", "px4"])  # the mission's own, and --flavor
def test_dry_run_in_mission_mode_uploads_verifies_and_flies(tmp_path: Path, flavor: str) -> None:
    """geodetic.yaml names ArduPilot; ``--flavor px4`` flies PX4's items (DO_SET_ACTUATOR
    for the spray) on a PX4 simulator."""
    out = tmp_path / "run"
    args = ["dry-run", str(MISSIONS / "geodetic.yaml"), "--out", str(out), "--mode", "mission"]
    assert main([*args, "--speedup", "8", "--no-plot", "--flavor", flavor]) == 0
    result = json.loads((out / "asflown.json").read_text())
    assert result["asflown_coverage_ratio"] >= 0.995
    assert result["no_spray_intrusion_m2"] == 0.0
    events = [e["event"] for e in json.loads((out / "flight" / "events.json").read_text())]
    assert events.index("upload") < events.index("verified") < events.index("mission_start")
    assert "mission_done" in events and "disarmed" in events


@pytest.mark.timeout(90)
def test_fly_checks_health_shows_the_summary_and_respects_a_no(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from sprayplan.mission import load_mission

    mission = MISSIONS / "nospray.yaml"
    sim, port = loopback_sim(load_mission(mission))
    monkeypatch.setattr("builtins.input", lambda _prompt: "n")
    plan_dir = tmp_path / "reviewed"
    assert main(["plan", str(mission), "--out", str(plan_dir), "--no-plot"]) == 0
    with running(sim, join_s=5):
        out = tmp_path / "flight"
        args = ["fly", str(plan_dir), "--connect", f"udpin://127.0.0.1:{port}", "--out", str(out)]
        assert main(args) == 0
    err = capsys.readouterr().err
    assert "ok  global position" in err and "ok  armable" in err
    assert "to spray" in err and "not flown" in err
    events = [e["event"] for e in json.loads((out / "flight" / "events.json").read_text())]
    assert events == ["cancelled_by_operator"]
    assert not sim.armed
    # the plan flown is the plan reviewed, byte for byte
    assert (out / "plan" / "plan.json").read_bytes() == (plan_dir / "plan.json").read_bytes()


def test_fly_plandir_refuses_a_plan_whose_mission_changed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    mission = tmp_path / "nospray.yaml"
    shutil.copy(MISSIONS / "nospray.yaml", mission)
    plan_dir = tmp_path / "reviewed"
    assert main(["plan", str(mission), "--out", str(plan_dir), "--no-plot"]) == 0
    text = mission.read_text()
    mission.write_text(text.replace("name: ", "name: changed-", 1))
    args = ["fly", str(plan_dir), "--connect", "udpin://127.0.0.1:9", "--out", str(tmp_path / "f")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "plan.json" in err and "gives a different plan" in err


def loopback_sim(
    spec: MissionSpec, flavor: str = "px4", faults: str = ""
) -> tuple[SimAutopilot, int]:
    """A simulator for ``spec`` sending to a free loopback port: (sim, port)."""
    port = free_udp_port()
    sim = SimAutopilot(sim_config(spec, flavor, faults), udp_link(f"udpout:127.0.0.1:{port}"))
    return sim, port


class FaultFlight:
    """A prepared plan flown against the simulator in this process, with faults."""

    def __init__(
        self,
        tmp_path: Path,
        mission: str = "nospray",
        flavor: str = "px4",
        faults: str = "",
        speedup: float = 8.0,
    ) -> None:
        from sprayplan.commands.plan import prepare

        self.out = tmp_path
        self.speedup = speedup
        self.ready = prepare(MISSIONS / f"{mission}.yaml", tmp_path / "plan", plot=False)
        self.sim, self.port = loopback_sim(self.ready.spec, flavor, faults)
        self.config = self.sim.config

    def fly(
        self,
        mode: str = "offboard",
        when_spraying: Callable[[Any], None] | None = None,
        interrupt_after_s: float | None = None,
    ) -> None:
        """Fly (raising what the flight raises). ``when_spraying(sim)`` runs once, in a
        watcher thread, when the true spray first comes on; ``interrupt_after_s`` (vehicle
        seconds after that) cancels the flight as Ctrl-C does under ``asyncio.run``."""
        import asyncio
        import threading

        from sprayplan.commands.dryrun import _fly
        from sprayplan.resume import plan_sha256

        loop_task: list[Any] = []
        if interrupt_after_s is not None:

            def when_spraying(sim: Any) -> None:
                until = sim.t_s + interrupt_after_s
                while sim.t_s < until:
                    stop.wait(0.01)
                loop, task = loop_task
                loop.call_soon_threadsafe(task.cancel)

        stop = threading.Event()  # the watcher's

        def watch() -> None:
            while not stop.is_set():
                if self.sim.spray_fraction(self.sim.t_s) > 0:
                    assert when_spraying is not None
                    when_spraying(self.sim)
                    return
                stop.wait(0.01)

        watcher = threading.Thread(target=watch, daemon=True)
        plan = self.ready.plan
        sha = plan_sha256(self.out / "plan" / "plan.json")

        async def main() -> None:
            task = asyncio.ensure_future(
                _fly(
                    plan,
                    self.ready.schedule,
                    self.sim,
                    self.port,
                    self.out,
                    self.speedup,
                    mode,
                    sha,
                )
            )
            loop_task[:] = [asyncio.get_running_loop(), task]
            await task

        with running(self.sim, self.speedup, join_s=5):
            if when_spraying is not None:
                watcher.start()
            try:
                asyncio.run(main())
            finally:
                stop.set()

    @property
    def events(self) -> list[dict[str, Any]]:
        return list(json.loads((self.out / "flight" / "events.json").read_text()))

    def assert_safe_end(self, cause: str) -> None:
        """Spray off first after ``cause``, then held or landed; the log is complete."""
        events = self.events
        kinds = [e["event"] for e in events if e["event"] != "statustext"]
        at = len(kinds) - 1 - kinds[::-1].index(cause)  # the last one
        after = kinds[at + 1 :] if cause != "aborted" else kinds[at:]
        assert after[0] == "aborted"
        first_command = next(k for k in after[1:] if k not in ("spray_off_retry",))
        assert first_command == "spray"  # spray off before anything else
        off = [e for e in events if e["event"] == "spray"][-1]
        assert off["fraction"] == 0.0
        assert any(k.startswith("end_") for k in after)
        from sprayplan.vehicle.sim.autopilot import PX4_HOLD, PX4_LAND, PX4_RTL

        assert not self.sim.armed or self.sim.mode in (PX4_HOLD, PX4_LAND, PX4_RTL)
        assert self.sim.spray_fraction(self.sim.t_s) == 0.0
        rows = (self.out / "flight" / "telemetry.csv").read_text().splitlines()
        assert len(rows) > 10 and not (self.out / "flight" / "telemetry.csv.part").exists()


@pytest.mark.timeout(180)
def test_a_vehicle_that_cannot_hold_the_track_is_re_flown_then_brought_down(
    tmp_path: Path,
) -> None:
    """It cannot follow the corners at all: each stretch lost is re-flown on the planned
    track (spray off meanwhile), and when the re-flights are used up the flight aborts
    with the spray off first."""
    from sprayplan.errors import VehicleError

    flight = FaultFlight(tmp_path)
    flight.config.dynamics.max_accel_m_s2 = 0.4  # a vehicle that cannot follow the corners
    with pytest.raises(VehicleError, match=r"cross-track error .* after 2 re-flights"):
        flight.fly()
    kinds = [e["event"] for e in flight.events]
    assert kinds.count("refly") == 2 and kinds.count("tracking_lost") == 3
    flight.assert_safe_end("tracking_lost")
    assert "end_land" in kinds
    assert flight.sim.spray_fraction(flight.sim.t_s) == 0.0


@pytest.mark.timeout(180)
def test_a_gust_off_the_track_mid_leg_is_re_flown_to_full_coverage(tmp_path: Path) -> None:
    """A 2 s gust across the strip pushes the vehicle about 1.5 m off track while it
    sprays: the stretch is re-flown on the planned track and the field is still covered
    (scored from the simulator's truth, as the dry run scores it)."""
    import time

    from sprayplan.asflown import score, truth_in_mission_frame

    flight = FaultFlight(tmp_path, mission="geodetic")
    wind = flight.config.dynamics.wind_m_s

    def gust(sim: Any) -> None:
        start = sim.t_s + 1.0
        while sim.t_s < start:
            time.sleep(0.002)
        v = sim.body.velocity_m_s[:2]
        across = np.array([-v[1], v[0]]) / max(float(np.hypot(*v)), 1e-6)
        sim.config.dynamics.wind_m_s = tuple(np.asarray(wind) + 30.0 * across)
        while sim.t_s < start + 2.0:
            time.sleep(0.002)
        sim.config.dynamics.wind_m_s = wind

    flight.fly(when_spraying=gust)
    kinds = [e["event"] for e in flight.events]
    assert kinds.count("refly") == 1 and "refly_done" in kinds and "aborted" not in kinds
    ready = flight.ready
    truth = truth_in_mission_frame(flight.sim.truth_array(), ready.spec.home_m)
    result = score(ready.plan, ready.path, ready.schedule, truth)
    assert result["asflown_coverage_ratio"] >= 0.995
    assert result["no_spray_intrusion_m2"] == 0.0
    assert result["max_cross_track_m"] > ready.spec.vehicle.tracking_tolerance_m  # it was off


@pytest.mark.timeout(120)
def test_a_link_outage_mid_leg_turns_the_spray_off_when_the_link_is_back(tmp_path: Path) -> None:
    """No traffic either way for 4 s while spraying: the driver declares the link lost,
    the autopilot's offboard-loss failsafe holds, and the spray goes off within 1 s (of
    vehicle time) of the link coming back, before the vehicle is brought down."""
    from sprayplan.errors import VehicleError

    flight = FaultFlight(tmp_path, speedup=1.0)
    outage: list[float] = []

    def cut(sim: Any) -> None:
        outage[:] = [sim.t_s + 1.0, sim.t_s + 5.0]
        sim.config.faults.outage_s = tuple(outage)

    with pytest.raises(VehicleError, match="no telemetry for 2 s"):
        flight.fly(when_spraying=cut)
    flight.assert_safe_end("link_lost")
    truth = flight.sim.truth_array()
    # the true spray state: on at the outage, off within 1 s once the link is back
    t, spray = truth[:, 0], truth[:, -1]
    assert spray[np.searchsorted(t, outage[0])] > 0
    back = np.searchsorted(t, outage[1])
    off = back + int(np.argmax(spray[back:] == 0))
    assert spray[off] == 0 and t[off] - outage[1] <= 1.0
    assert "Failsafe: offboard signal lost" in " ".join(flight.sim.statustexts)


@pytest.mark.timeout(120)
def test_ctrl_c_while_spraying_turns_the_spray_off_first_and_lands(tmp_path: Path) -> None:
    import asyncio

    flight = FaultFlight(tmp_path, speedup=4.0)
    with pytest.raises(asyncio.CancelledError):
        flight.fly(interrupt_after_s=0.0)
    flight.assert_safe_end("aborted")
    kinds = [e["event"] for e in flight.events]
    assert "end_land" in kinds and "disarmed" in kinds
    assert next(e for e in flight.events if e["event"] == "aborted")["why"] == "interrupted"


@pytest.mark.timeout(60)
def test_arming_refusal_reports_the_autopilots_reason(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    args = ["dry-run", str(MISSIONS / "nospray.yaml"), "--out", str(out), "--no-plot"]
    code = main([*args, "--speedup", "8", "--faults", "refuse_arming=Preflight Fail: baro"])
    assert code == 1
    err = capsys.readouterr().err
    assert "refused arming: Arming denied: Preflight Fail: baro" in err
    events = json.loads((out / "flight" / "events.json").read_text())
    refused = [e for e in events if e["event"] == "refused"]
    assert refused and refused[0]["statustext"] == "Arming denied: Preflight Fail: baro"
    kinds = [e["event"] for e in events]
    assert kinds.index("aborted") < kinds.index("spray")  # still off first
    assert "offboard_start" not in kinds


@pytest.mark.timeout(240)
def test_twenty_percent_packet_loss_each_way_flies_to_the_end_and_logs_late_spray(
    tmp_path: Path,
) -> None:
    """The stream and the telemetry ride out the loss; lost spray commands are re-sent by
    MAVSDK, late, and the log says by how much (the as-flown report shows the cost)."""
    out = tmp_path / "run"
    args = ["dry-run", str(MISSIONS / "geodetic.yaml"), "--out", str(out), "--no-plot"]
    args += ["--mode", "offboard", "--speedup", "8", "--faults", "loss_rx=0.2,loss_tx=0.2"]
    assert main(args) == 0
    result = json.loads((out / "asflown.json").read_text())
    assert result["flight_time_s"] == pytest.approx(result["planned_flight_time_s"], rel=0.1)
    assert result["max_cross_track_m"] <= 0.3
    events = json.loads((out / "flight" / "events.json").read_text())
    kinds = [e["event"] for e in events]
    assert "stream_done" in kinds and "disarmed" in kinds
    assert all("ack_s" in e for e in events if e["event"] == "spray" and "was_on" not in e)
    truth = (out / "truth.csv").read_text().splitlines()
    assert float(truth[-1].split(",")[-1]) == 0.0  # the spray ended off


@pytest.mark.timeout(180)
def test_mission_mode_survives_lost_upload_items_on_px4(tmp_path: Path) -> None:
    """The vehicle loses items 2 and 5 once: the protocol asks again, the download matches."""
    out = tmp_path / "run"
    args = ["dry-run", str(MISSIONS / "nospray.yaml"), "--out", str(out), "--mode", "mission"]
    assert main([*args, "--speedup", "8", "--no-plot", "--faults", "drop_items=2:5"]) == 0
    result = json.loads((out / "asflown.json").read_text())
    assert result["asflown_coverage_ratio"] >= 0.995
    events = json.loads((out / "flight" / "events.json").read_text())
    kinds = [e["event"] for e in events]
    assert kinds.index("upload") < kinds.index("verified") < kinds.index("mission_start")
    assert "disarmed" in kinds
    rows = (out / "flight" / "telemetry.csv").read_text().splitlines()
    assert len(rows) > 100  # mission flights record telemetry too


@pytest.mark.timeout(240)
def test_resume_flies_the_remaining_legs_only(tmp_path: Path) -> None:
    """Interrupted after a few legs; the resumed dry run (a fresh vehicle at home) transits
    to the first unfinished leg and sprays exactly the legs left."""
    import asyncio

    first = FaultFlight(tmp_path, mission="geodetic", flavor="ardupilot")
    with pytest.raises(asyncio.CancelledError):
        first.fly(interrupt_after_s=40.0)
    done = {e["leg"] for e in first.events if e["event"] == "leg_done"}
    legs = len(first.ready.schedule.spray_intervals_s)
    assert done == set(range(1, len(done) + 1)) and 0 < len(done) < legs - 1
    out = tmp_path / "resumed"
    args = ["dry-run", str(MISSIONS / "geodetic.yaml"), "--out", str(out), "--no-plot"]
    args += ["--mode", "offboard", "--speedup", "8", "--resume", str(tmp_path / "flight")]
    assert main(args) == 0
    events = json.loads((out / "flight" / "events.json").read_text())
    plan = next(e for e in events if e["event"] == "plan")
    assert plan["first_leg"] == len(done) + 1 and plan["legs"] == legs
    again = [e["leg"] for e in events if e["event"] == "leg_done"]
    assert again == list(range(len(done) + 1, legs + 1))
    # the liquid went down for about as long as the remaining legs take, not the whole plan
    intervals = first.ready.schedule.spray_intervals_s
    left_s = float(np.sum(np.diff(intervals[len(done) :], axis=1)))
    truth = np.loadtxt(out / "truth.csv", delimiter=",", skiprows=1)
    sprayed_s = float(np.sum(np.diff(truth[:, 0])[truth[:-1, -1] > 0]))
    assert sprayed_s == pytest.approx(left_s, rel=0.1)
    # resuming the finished flight is refused, naming the log
    code = main([*args[:-1], str(out / "flight")])
    assert code == 2


@pytest.mark.timeout(90)
def test_upload_verifies_the_items_and_leaves_the_vehicle_on_the_ground(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from sprayplan.mission import load_mission

    mission = MISSIONS / "nospray.yaml"
    sim, port = loopback_sim(load_mission(mission), faults="drop_items=1")
    with running(sim, join_s=5):
        out = tmp_path / "up"
        args = ["upload", str(mission), "--connect", f"udpin://127.0.0.1:{port}", "--out", str(out)]
        assert main(args) == 0
    err = capsys.readouterr().err
    assert "items uploaded" in err and "verified item by item" in err
    events = json.loads((out / "flight" / "events.json").read_text())
    kinds = [e["event"] for e in events]
    assert kinds.index("plan") < kinds.index("upload") < kinds.index("verified")
    assert not sim.armed
    assert len(sim.mission.items) == next(e for e in events if e["event"] == "upload")["items"]
