"""Against an autopilot that is not ours: MAVSDK's server plugins (PX4 semantics, C++ codec).

MAVSDK's `ActionServer` answers arming and mode changes, its `TelemetryServer` publishes
GPS_RAW_INT, LOCAL_POSITION_NED, BATTERY_STATUS and SYSTEM_TIME, and `MavlinkDirectServer`
shows us the SET_POSITION_TARGET_LOCAL_NED the agent streams, decoded by MAVSDK's own parser.
Quirks of this peer that the tests pin: no TIMESYNC answers and SYSTEM_TIME with
time_boot_ms = 0 (so the source falls back to the arrival-time offset estimate).
"""

from __future__ import annotations

import asyncio
import json
import threading
import time

import msgspec
import pytest

mavsdk = pytest.importorskip("mavsdk")

from mavsdk.plugins.action_server import ActionServer, AllowableFlightModes, FlightMode  # noqa: E402
from mavsdk.plugins.mavlink_direct_server import MavlinkDirectServer  # noqa: E402
from mavsdk.plugins.telemetry_server import (  # noqa: E402
    Battery,
    FixType,
    GpsInfo,
    PositionNed,
    PositionVelocityNed,
    RawGps,
    TelemetryServer,
    VelocityNed,
)

from services.swarm_ctrl.autopilot_link import AutopilotLink  # noqa: E402
from services.swarm_ctrl.setpoints import SetpointPlanner  # noqa: E402
from shared.clock import SystemClock  # noqa: E402
from shared.mavlink.source import MavlinkSource  # noqa: E402
from shared.messages import Geofence, Slot, SwarmCommand  # noqa: E402
from tests.nav_helpers import DATUM, UAS  # noqa: E402

ANTENNA_ENU = (2.0, 3.0, 1.5)


class MavsdkAutopilot:
    """A MAVSDK server component acting as the autopilot, publishing at 20 Hz from a thread."""

    def __init__(self, port: int) -> None:
        cfg = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.AUTOPILOT)
        self.mavsdk = mavsdk.Mavsdk(cfg)
        result = self.mavsdk.add_any_connection(f"udpout://127.0.0.1:{port}")
        assert int(result) == 0, f"mavsdk connection failed: {result}"
        sc = self.mavsdk.server_component()
        self.action = ActionServer(sc)
        self.telemetry = TelemetryServer(sc)
        self.direct = MavlinkDirectServer(sc)
        self.events: list = []
        self.setpoints: list[dict] = []
        self.action.subscribe_arm_disarm(lambda r, d, u: self.events.append(("arm", r.name, d.arm)))
        self.action.subscribe_flight_mode_change(
            lambda r, d, u: self.events.append(("mode", r.name, FlightMode(d).name))
        )
        self.action.subscribe_land(lambda r, d, u: self.events.append(("land", r.name)))
        self.direct.subscribe_message(
            "SET_POSITION_TARGET_LOCAL_NED",
            lambda msg, u=None: self.setpoints.append(json.loads(msg.fields_json)),
        )
        self.action.set_armable(True, False)
        self.action.set_allowable_flight_modes(AllowableFlightModes(*([True] * 7)))
        self.fix_type = FixType.RTK_FIXED
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._publish, daemon=True)
        self._thread.start()

    def _publish(self) -> None:
        lat, lon, alt = (float(v) for v in DATUM.from_enu(ANTENNA_ENU))
        while not self._stop.is_set():
            t_us = time.time_ns() // 1000
            rtk = self.fix_type == FixType.RTK_FIXED
            self.telemetry.publish_raw_gps(
                RawGps(
                    timestamp_us=t_us,
                    latitude_deg=lat,
                    longitude_deg=lon,
                    absolute_altitude_m=alt - 47.0,
                    altitude_ellipsoid_m=alt,
                    horizontal_uncertainty_m=0.01 if rtk else 0.3,
                    vertical_uncertainty_m=0.015 if rtk else 0.5,
                ),
                GpsInfo(num_satellites=21, fix_type=self.fix_type),
            )
            self.telemetry.publish_position_velocity_ned(
                PositionVelocityNed(PositionNed(0.0, 0.0, 0.0), VelocityNed(0.0, 0.0, 0.0))
            )
            self.telemetry.publish_battery(Battery(voltage_v=15.5, remaining_percent=80.0))
            self.telemetry.publish_unix_epoch_time(t_us)
            time.sleep(0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.mavsdk.destroy()


@pytest.fixture
async def peer():
    src = MavlinkSource("udpin:127.0.0.1:0", UAS, DATUM, SystemClock(), timesync_period_s=0.2)
    await src.start()
    ap = MavsdkAutopilot(src.local_address[1])
    yield src, ap
    ap.close()
    await src.stop()


async def fixes(src: MavlinkSource, n: int) -> list:
    out = []

    async def run() -> None:
        async for f in src.fixes():
            out.append(f)
            if len(out) >= n:
                return

    await asyncio.wait_for(run(), 10.0)
    return out


async def test_source_reads_mavsdk_telemetry(peer) -> None:
    src, ap = peer
    got = await fixes(src, 20)
    f = got[-1]
    assert f.fix == "rtk_fixed" and f.satellites == 21
    assert (f.east_m, f.north_m, f.up_m) == pytest.approx(ANTENNA_ENU, abs=0.01)
    assert abs(f.h_acc_m - 0.01) <= 0.002 and abs(f.v_acc_m - 0.015) <= 0.002
    assert f.battery_v == 15.5 and 0.0 < f.battery_fraction <= 1.0
    assert abs(f.t_ns - time.time_ns()) < 1_000_000_000  # UNIX time_usec taken as fleet time
    # no TIMESYNC from this peer: the offset comes from SYSTEM_TIME arrivals (same host clock)
    assert src.counters["timesync_replies"] == 0 and src.counters["systime_no_boot"] > 0
    assert f.clock_offset_unc_ns > 0 and abs(f.clock_offset_ns) <= f.clock_offset_unc_ns + 5_000_000
    ap.fix_type = FixType.RTK_FLOAT
    await asyncio.sleep(0.2)
    assert (await fixes(src, 3))[-1].fix == "rtk_float"


async def test_agent_arms_sets_offboard_streams_and_lands(peer) -> None:
    src, ap = peer
    clock = SystemClock()
    fence = Geofence(min_east_m=-50, min_north_m=-50, max_east_m=50, max_north_m=50)
    link = AutopilotLink(src, SetpointPlanner(UAS, fence, max_speed_mps=5.0), DATUM, clock)
    assert await link.connect(5.0) == "px4"
    await link.establish_frame(samples=5)
    await link.start_flight(altitude_m=6.0)
    assert ("mode", "SUCCESS", "OFFBOARD") in ap.events
    assert ("arm", "SUCCESS", True) in ap.events
    assert ap.events.index(("mode", "SUCCESS", "OFFBOARD")) < ap.events.index(
        ("arm", "SUCCESS", True)
    )
    n_before = len(ap.setpoints)
    assert n_before >= 10  # the pre-OFFBOARD stream PX4 requires
    stream = asyncio.create_task(link.stream())
    cmd = SwarmCommand(
        t_ns=link.fleet_now_ns(),
        seq=1,
        brain_id="brain",
        mode="seek",
        center_east_m=4.0,
        center_north_m=3.0,
        altitude_m=6.0,
        vel_east_mps=0.0,
        vel_north_mps=0.0,
        heading_rad=0.0,
        radius_m=1.0,
        spin_phase_rad=0.0,
        spin_rate_radps=0.0,
        slots=[Slot(uas_id=UAS, index=0, east_m=5.0, north_m=3.0)],
    )
    assert link.offer(cmd) is None
    await asyncio.sleep(0.5)
    sp = ap.setpoints[-1]
    assert sp["type_mask"] == 3520 and sp["coordinate_frame"] == 1
    # slot (5, 3, 6) fleet ENU; EKF origin = antenna at rest (2, 3, 1.5) → NED (0, 3, -4.5)
    assert (sp["x"], sp["y"], sp["z"]) == pytest.approx((0.0, 3.0, -4.5), abs=0.02)
    assert len(ap.setpoints) - n_before >= 5
    abort = msgspec.structs.replace(cmd, seq=2, mode="abort", t_ns=link.fleet_now_ns())
    assert link.offer(abort) is None
    assert await asyncio.wait_for(stream, 3.0) == "land"
    assert ap.events[-1] == ("mode", "SUCCESS", "LAND")
