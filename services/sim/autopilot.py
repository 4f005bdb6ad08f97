"""An ArduPilot-Copter autopilot emulator speaking MAVLink 2 over UDP, with an RTK GPS.

What it implements is what radswarm uses of a real Copter, with the same semantics:
HEARTBEAT (type quadrotor, autopilot ArduPilot, custom modes STABILIZE 0, GUIDED 4, LOITER 5,
RTL 6, LAND 9), COMMAND_LONG ARM_DISARM / NAV_TAKEOFF / DO_SET_MODE / NAV_LAND /
NAV_RETURN_TO_LAUNCH and SET_MODE answered by COMMAND_ACK, SET_POSITION_TARGET_LOCAL_NED in
MAV_FRAME_LOCAL_NED with the position/velocity type-mask bits (GUIDED only, armed only), the
3 s guided timeout (no setpoint for 3 s: velocity feed-forward drops to zero and the vehicle
stops where it is), GPS_RAW_INT with RTK noise and h/v accuracy, GLOBAL_POSITION_INT and
LOCAL_POSITION_NED at 20 Hz, ATTITUDE, SYS_STATUS and BATTERY_STATUS with a battery that drains
with flight time and speed (`BatteryModel`),
SYSTEM_TIME and TIMESYNC answers. Telemetry goes to every `--out` endpoint and to every peer
that sent us a valid message (as MAVProxy/ArduPilot's UDP server ports do). The messages of one
20 Hz tick go out as one datagram (MAVLink frames back to back, as a UART buffer flushed per
scheduler loop sends them): a quarter of the datagrams, so a quarter of the wake-ups in every
receiver; receivers must and do handle one message per datagram as well (MAVProxy, PX4).

Dynamics: a double integrator with speed and acceleration limits, tracked by a critically
damped PD position loop with velocity feed-forward — the same model the fast simulator uses.
The world reads the truth with `true_position_enu(datum)` (noise-free), the GPS sees it noisy.
Fault injection for tests: `set_gps("rtk_fixed" | "rtk_float" | "3d" | "lost")`, `silent`.
Time: `clock` is the GPS/UTC truth (SYSTEM_TIME.time_unix_usec); boot time starts at `start()`.
Bytes in and out go through the fleet's MAVLink codec (`shared.mavlink.codec`), the same one
fusion and the agent read and write with; `start()`/`stop()` or `async with` (a `Component`).
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from shared.clock import Clock, SystemClock
from shared.geo import Datum
from shared.lifecycle import Component
from shared.mavlink.codec import FrameEncoder, FrameParser

MODES = {"STABILIZE": 0, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9}
MODE_NAMES = {v: k for k, v in MODES.items()}
ARMABLE = {0, 4, 5}

GPS_MODELS: dict[str, tuple[int, float, float]] = {
    "rtk_fixed": (6, 0.010, 0.015),
    "rtk_float": (5, 0.25, 0.40),
    "3d": (3, 1.5, 2.5),
    "lost": (1, 0.0, 0.0),
}
"""fix_type, horizontal RMS (m), vertical σ (m): fixed RTK is 10 mm / 15 mm at 20 Hz."""

MASK_POS = 0b000_000_111
MASK_VEL = 0b000_111_000
SETPOINT_TIMEOUT_S = 3.0
RTL_ALT_M = 15.0
MAX_PEERS = 16
"""Telemetry also goes to this many peers that sent us MAVLink (beyond the fixed outs)."""
LAND_SPEED_MPS = 0.5
HANDLED = ("COMMAND_LONG", "SET_MODE", "SET_POSITION_TARGET_LOCAL_NED", "TIMESYNC")
"""What the emulator acts on; any other valid message only makes its sender a peer."""


@dataclass(frozen=True)
class BatteryModel:
    """The flight battery: energy drawn by hover power plus a speed term, from a capacity.

    P(v) = hover_power_w + speed_power_w_per_mps2 · v² (horizontal speed v): a multirotor's
    power is dominated by hovering, and forward flight at survey speeds adds a drag term
    (a few % at 2 m/s). Drawn only while armed. The defaults (100 Wh, 300 W) give 20 min of
    hover, the emulator's endurance before the model existed."""

    capacity_wh: float = 100.0
    hover_power_w: float = 300.0
    speed_power_w_per_mps2: float = 5.0
    initial_fraction: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.capacity_wh <= 1e6:
            raise ValueError(f"battery capacity {self.capacity_wh} Wh must be in (0, 1e6]")
        if self.hover_power_w < 0.0 or self.speed_power_w_per_mps2 < 0.0:
            raise ValueError("battery powers must be >= 0")
        if not 0.0 <= self.initial_fraction <= 1.0:
            raise ValueError(f"initial battery fraction {self.initial_fraction} not in [0, 1]")

    def drain(self, fraction: float, speed_mps: float, dt_s: float) -> float:
        """The remaining fraction after `dt_s` armed at horizontal speed `speed_mps`."""
        power_w = self.hover_power_w + self.speed_power_w_per_mps2 * speed_mps * speed_mps
        return max(0.0, fraction - power_w * dt_s / (self.capacity_wh * 3600.0))


@dataclass
class VehicleLimits:
    """Speed and acceleration limits (ArduPilot WPNAV_SPEED/ACCEL, PILOT_SPEED_UP/DN)."""

    max_speed_mps: float = 5.0
    max_accel_mps2: float = 3.0
    max_climb_mps: float = 2.5
    max_descent_mps: float = 1.5
    omega_radps: float = 1.5
    """Natural frequency of the position loop (critically damped)."""


class AutopilotEmulator(Component):
    """One simulated Copter. `await start()`, then it streams until `await stop()`."""

    def __init__(
        self,
        sysid: int,
        home: tuple[float, float, float],
        outs: list[tuple[str, int]] | None = None,
        *,
        bind: tuple[str, int] = ("127.0.0.1", 0),
        clock: Clock | None = None,
        seed: int = 0,
        rate_hz: float = 20.0,
        limits: VehicleLimits | None = None,
        geoid_undulation_m: float = 0.0,
        battery: BatteryModel | None = None,
    ) -> None:
        super().__init__()
        if not 1 <= sysid <= 255:
            raise ValueError(f"autopilot sysid {sysid} must be 1..255")
        self.sysid = sysid
        self.home = Datum(*home)
        self.outs = list(outs or [])
        self.bind = bind
        self.clock = clock or SystemClock()
        self.rng = np.random.default_rng(seed)
        self.rate_hz = rate_hz
        self.limits = limits or VehicleLimits()
        self.geoid_undulation_m = geoid_undulation_m
        self.battery_model = battery or BatteryModel()
        self.encoder = FrameEncoder(sysid, 1)
        self.mav = self.encoder.mav
        """pymavlink's codec with our ids, for its `*_encode` message constructors."""
        self._rx_counters: dict[str, int] = {}
        self.parser = FrameParser(HANDLED, counters=self._rx_counters)
        # truth, local NED about home (= EKF origin)
        self.pos_ned = np.zeros(3)
        self.vel_ned = np.zeros(3)
        self.yaw_rad = 0.0
        self.mode = MODES["STABILIZE"]
        self.armed = False
        self.battery = self.battery_model.initial_fraction
        self.gps = "rtk_fixed"
        self.silent = False
        self.pos_target: np.ndarray | None = None
        self.vel_ff = np.zeros(3)
        self.last_setpoint_s: float | None = None
        self._rtl_phase = ""
        self._land_xy: np.ndarray | None = None
        self._boot_ns = self.clock.time_ns()
        self._t_s = 0.0
        self._to_datum: dict[Datum, tuple[tuple[float, float, float], ...]] = {}
        self._transport: asyncio.DatagramTransport | None = None
        self.peers: set[tuple[str, int]] = set()
        self._tick_frames: list[bytes] | None = None
        """While a telemetry tick is being built: its packed frames, sent as one datagram."""
        self.counters = {
            "rx_messages": 0,
            "rx_bad_data": 0,
            "commands": 0,
            "setpoints": 0,
            "setpoints_ignored": 0,
            "setpoint_timeouts": 0,
            "timesync_answers": 0,
            "tx_messages": 0,
            "tx_datagrams": 0,
        }

    # --- the world's view -------------------------------------------------------------------

    def true_position_geodetic(self) -> tuple[float, float, float]:
        n, e, d = self.pos_ned
        lat, lon, alt = self.home.from_enu([e, n, -d])
        return float(lat), float(lon), float(alt)

    def true_position_enu(
        self, datum: Datum | None = None, ahead_s: float = 0.0
    ) -> tuple[float, float, float]:
        """True antenna position in ENU about `datum` (default: home), `ahead_s` seconds on at
        the current velocity (the world sets the detectors for the middle of its next tick)."""
        n, e, d = (
            (self.pos_ned + self.vel_ned * ahead_s).tolist() if ahead_s else self.pos_ned.tolist()
        )
        if datum is None or datum == self.home:
            return e, n, -d
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2), (o0, o1, o2) = self._home_to(datum)
        u = -d
        return (
            a0 * e + a1 * n + a2 * u + o0,
            b0 * e + b1 * n + b2 * u + o1,
            c0 * e + c1 * n + c2 * u + o2,
        )

    def _home_to(self, datum: Datum) -> tuple[tuple[float, float, float], ...]:
        """Rows of the rigid map home-ENU → `datum`-ENU, and its offset (cached per datum).

        Why: both frames are Cartesian and tied to ECEF, so the map is exactly affine; the world
        asks 10 times a second per drone, and the geodetic round trip costs ~60 µs a call.
        """
        cached = self._to_datum.get(datum)
        if cached is None:
            unit = np.vstack([np.zeros(3), np.eye(3)])
            out = datum.ecef_to_enu(self.home.enu_to_ecef(unit))
            columns = out[1:] - out[0]
            cached = (*(tuple(row) for row in columns.T.tolist()), tuple(out[0].tolist()))
            self._to_datum[datum] = cached
        return cached

    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.mode, str(self.mode))

    @property
    def landed(self) -> bool:
        return self.pos_ned[2] >= -0.05 and abs(self.vel_ned[2]) < 0.3

    def set_gps(self, state: str) -> None:
        """Fault injection: 'rtk_fixed', 'rtk_float', '3d' or 'lost'."""
        if state not in GPS_MODELS:
            raise ValueError(f"gps state {state!r}: use one of {sorted(GPS_MODELS)}")
        self.gps = state

    # --- time -------------------------------------------------------------------------------

    def boot_ns(self) -> int:
        return self.clock.time_ns() - self._boot_ns

    # --- dynamics (pure given dt) -------------------------------------------------------------

    def step(self, dt_s: float) -> None:
        """Advance the vehicle by `dt_s` seconds (sub-stepped at ≤ 10 ms)."""
        n = max(1, math.ceil(dt_s / 0.01))
        for _ in range(n):
            self._substep(dt_s / n)

    def _substep(self, dt: float) -> None:
        self._t_s += dt
        lim = self.limits
        if self.armed:
            speed = math.hypot(self.vel_ned[0], self.vel_ned[1])
            self.battery = self.battery_model.drain(self.battery, speed, dt)
        if not self.armed:
            self.vel_ned[:] = 0.0
            return
        self._mode_logic()
        if (
            self.mode == MODES["GUIDED"]
            and self.last_setpoint_s is not None
            and self._t_s - self.last_setpoint_s > SETPOINT_TIMEOUT_S
        ):
            self.counters["setpoint_timeouts"] += 1
            self.last_setpoint_s = None
            self.vel_ff = np.zeros(3)
            if self.pos_target is None:
                self.pos_target = self.pos_ned.copy()
        # Scalar floats, not 3-vectors: numpy's per-call overhead on 3 elements made this loop
        # (5 sub-steps per 20 Hz tick per drone) the costliest part of the autopilot.
        w = lim.omega_radps
        a_max = lim.max_accel_mps2
        pn, pe, pd = self.pos_ned.tolist()
        vn, ve, vd = self.vel_ned.tolist()
        fn, fe, fd = self.vel_ff.tolist()
        an, ae, ad = 2.0 * w * (fn - vn), 2.0 * w * (fe - ve), 2.0 * w * (fd - vd)
        if self.pos_target is not None:
            tn, te, td = self.pos_target.tolist()
            an, ae, ad = an + w * w * (tn - pn), ae + w * w * (te - pe), ad + w * w * (td - pd)
        h = math.hypot(an, ae)
        if h > a_max:
            an, ae = an * (a_max / h), ae * (a_max / h)
        ad = min(max(ad, -a_max), a_max)
        vn, ve, vd = vn + an * dt, ve + ae * dt, vd + ad * dt
        hv = math.hypot(vn, ve)
        if hv > lim.max_speed_mps:
            vn, ve = vn * (lim.max_speed_mps / hv), ve * (lim.max_speed_mps / hv)
        vd = min(max(vd, -lim.max_climb_mps), lim.max_descent_mps)
        pn, pe, pd = pn + vn * dt, pe + ve * dt, pd + vd * dt
        if pd > 0.0:  # the ground
            pd = 0.0
            vd = min(vd, 0.0)
        self.pos_ned[:] = (pn, pe, pd)
        self.vel_ned[:] = (vn, ve, vd)
        if hv > 0.2:
            self.yaw_rad = math.atan2(ve, vn)

    def _mode_logic(self) -> None:
        if self.mode == MODES["LAND"]:
            self._descend()
        elif self.mode == MODES["RTL"]:
            self._rtl()
        if self.mode in (MODES["LAND"], MODES["RTL"]) and self._touched_down():
            self.armed = False  # ArduPilot disarms after touchdown in LAND/RTL
            self.vel_ned[:] = 0.0
            self.pos_ned[2] = 0.0

    def _descend(self) -> None:
        """Descend at LAND_SPEED, holding the horizontal position where the landing began."""
        if self._land_xy is None:
            self._land_xy = self.pos_ned[:2].copy()
        self.pos_target = None
        err = self._land_xy - self.pos_ned[:2]
        self.vel_ff = np.array([*(self.limits.omega_radps * err), LAND_SPEED_MPS])

    def _touched_down(self) -> bool:
        return self.pos_ned[2] >= -0.01 and self.vel_ff[2] > 0.0

    def _rtl(self) -> None:
        alt = max(RTL_ALT_M, -self.pos_ned[2])
        if self._rtl_phase == "climb":
            self.pos_target = np.array([self.pos_ned[0], self.pos_ned[1], -alt])
            self.vel_ff = np.zeros(3)
            if abs(self.pos_ned[2] + alt) < 0.3:
                self._rtl_phase = "return"
        if self._rtl_phase == "return":
            self.pos_target = np.array([0.0, 0.0, self.pos_target[2]])
            if np.hypot(self.pos_ned[0], self.pos_ned[1]) < 0.3:
                self._rtl_phase = "land"
                self.pos_target = np.array([0.0, 0.0, self.pos_ned[2]])
        if self._rtl_phase == "land":
            self._descend()

    # --- MAVLink in ---------------------------------------------------------------------------

    def on_bytes(self, data: bytes, addr: tuple[str, int]) -> None:
        """Parse one datagram from `addr` and act on every valid message in it (a partial
        frame at its end is garbage, as MAVLink never splits a frame across datagrams)."""
        rx = self._rx_counters
        bad, truncated = rx["bad_data"], rx["truncated_bytes"]
        msgs = self.parser.parse(data, packet=True)
        self.counters["rx_bad_data"] += rx["bad_data"] - bad + (rx["truncated_bytes"] > truncated)
        for msg in msgs:
            self.counters["rx_messages"] += 1
            if addr not in self.peers and len(self.peers) < MAX_PEERS:
                self.peers.add(addr)
            self.handle(msg)

    def handle(self, msg) -> None:
        """Act on one decoded message (codec `Fields` or a pymavlink message object)."""
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            if msg.target_system in (0, self.sysid):
                self.counters["commands"] += 1
                self._ack(msg.command, self._command(msg))
        elif kind == "SET_MODE":
            if msg.target_system == self.sysid:
                self._ack(mav2.MAVLINK_MSG_ID_SET_MODE, self._set_mode(msg.custom_mode))
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            if msg.target_system == self.sysid:
                self._setpoint(msg)
        elif kind == "TIMESYNC" and msg.tc1 == 0:
            self.counters["timesync_answers"] += 1
            self.send(self.mav.timesync_encode(self.boot_ns(), msg.ts1))

    def _command(self, msg) -> int:
        r = mav2
        if msg.command == r.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 == 1.0:
                if self.mode not in ARMABLE or GPS_MODELS[self.gps][0] < 3:
                    return r.MAV_RESULT_FAILED  # pre-arm check failed
                self.armed = True
                return r.MAV_RESULT_ACCEPTED
            if not self.landed and int(msg.param2) != 21196:
                return r.MAV_RESULT_FAILED
            self.armed = False
            return r.MAV_RESULT_ACCEPTED
        if msg.command == r.MAV_CMD_DO_SET_MODE:
            return self._set_mode(int(msg.param2))
        if msg.command == r.MAV_CMD_NAV_TAKEOFF:
            if self.mode != MODES["GUIDED"] or not self.armed or not self.landed:
                return r.MAV_RESULT_FAILED
            if not 0.0 < msg.param7 <= 1000.0:
                return r.MAV_RESULT_DENIED
            self.pos_target = np.array([self.pos_ned[0], self.pos_ned[1], -msg.param7])
            self.vel_ff = np.zeros(3)
            return r.MAV_RESULT_ACCEPTED
        if msg.command == r.MAV_CMD_NAV_LAND:
            return self._set_mode(MODES["LAND"])
        if msg.command == r.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._set_mode(MODES["RTL"])
        return r.MAV_RESULT_UNSUPPORTED

    def _set_mode(self, custom_mode: int) -> int:
        if custom_mode not in MODE_NAMES:
            return mav2.MAV_RESULT_FAILED
        if custom_mode == MODES["GUIDED"] and GPS_MODELS[self.gps][0] < 3:
            return mav2.MAV_RESULT_FAILED
        self.mode = custom_mode
        self.last_setpoint_s = None
        self.vel_ff = np.zeros(3)
        self.pos_target = self.pos_ned.copy()  # every mode starts by holding where it is
        self._land_xy = None
        self._rtl_phase = "climb" if custom_mode == MODES["RTL"] else ""
        return mav2.MAV_RESULT_ACCEPTED

    def _setpoint(self, msg) -> None:
        use_pos = not msg.type_mask & MASK_POS
        use_vel = not msg.type_mask & MASK_VEL
        values = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
        if (
            self.mode != MODES["GUIDED"]
            or not self.armed
            or msg.coordinate_frame != mav2.MAV_FRAME_LOCAL_NED
            or not (use_pos or use_vel)
            or not all(math.isfinite(v) for v in values)
        ):
            self.counters["setpoints_ignored"] += 1
            return
        self.counters["setpoints"] += 1
        self.pos_target = np.array([msg.x, msg.y, msg.z]) if use_pos else None
        self.vel_ff = np.array([msg.vx, msg.vy, msg.vz]) if use_vel else np.zeros(3)
        self.last_setpoint_s = self._t_s

    def _ack(self, command: int, result: int) -> None:
        self.send(self.mav.command_ack_encode(command, result))

    # --- MAVLink out --------------------------------------------------------------------------

    def send(self, msg: mav2.MAVLink_message) -> None:
        """Pack one message and send it (or add it to the tick's datagram while one is built)."""
        if self.silent or self._transport is None:
            return
        data = self.encoder.encode(msg)
        self.counters["tx_messages"] += 1
        if self._tick_frames is not None:
            self._tick_frames.append(data)
        else:
            self._sendto_all(data)

    def _sendto_all(self, data: bytes) -> None:
        assert self._transport is not None
        self.counters["tx_datagrams"] += 1
        for peer in set(self.outs) | self.peers:
            self._transport.sendto(data, peer)

    def telemetry(self, tick: int) -> None:
        """One tick of the stream as one datagram: the 20 Hz messages, and the 1 Hz ones every
        `rate_hz` ticks."""
        self._tick_frames = []
        try:
            self._telemetry(tick)
        finally:
            frames, self._tick_frames = self._tick_frames, None
            if frames and self._transport is not None:
                self._sendto_all(b"".join(frames))

    def _telemetry(self, tick: int) -> None:
        boot_ms = self.boot_ns() // 1_000_000
        n, e, d = self.pos_ned.tolist()
        vn, ve, vd = self.vel_ned.tolist()
        points = [[e, n, -d]]
        if self.gps != "lost":
            _, h_rms, v_sigma = GPS_MODELS[self.gps]
            sigma = [h_rms / math.sqrt(2), h_rms / math.sqrt(2), v_sigma]
            noise = (self.rng.normal(0.0, 1.0, 3) * sigma).tolist()
            points.append([e + noise[0], n + noise[1], -d + noise[2]])
        # truth and the noisy GPS fix in one conversion: it is the costliest call of the tick
        lats, lons, alts = (values.tolist() for values in self.home.from_enu(points))
        lat, lon, alt = lats[0], lons[0], alts[0]
        msl_mm = round((alt - self.geoid_undulation_m) * 1000)
        hdg = round(math.degrees(self.yaw_rad) % 360 * 100)
        self._gps_raw(boot_ms, (lats[-1], lons[-1], alts[-1]))
        self.send(
            self.mav.global_position_int_encode(
                boot_ms,
                round(lat * 1e7),
                round(lon * 1e7),
                msl_mm,
                round(-d * 1000),
                round(vn * 100),
                round(ve * 100),
                round(vd * 100),
                hdg,
            )
        )
        self.send(self.mav.local_position_ned_encode(boot_ms, n, e, d, vn, ve, vd))
        self.send(self.mav.attitude_encode(boot_ms, 0.0, 0.0, self.yaw_rad, 0.0, 0.0, 0.0))
        if tick % max(1, round(self.rate_hz)) == 0:
            self._slow(boot_ms)

    def _gps_raw(self, boot_ms: int, noisy: tuple[float, float, float]) -> None:
        """GPS_RAW_INT at the `noisy` geodetic position (the truth plus the fix's noise)."""
        fix_type, h_rms, v_sigma = GPS_MODELS[self.gps]
        if self.gps == "lost":
            self.send(
                self.mav.gps_raw_int_encode(
                    boot_ms * 1000, 1, 0, 0, 0, 0xFFFF, 0xFFFF, 0xFFFF, 0xFFFF, 0
                )
            )
            return
        lat, lon, alt = noisy
        vn, ve, _ = self.vel_ned.tolist()
        speed = math.hypot(vn, ve)
        cog = math.degrees(math.atan2(ve, vn)) % 360
        sats = {6: 24, 5: 20, 3: 12}[fix_type]
        self.send(
            self.mav.gps_raw_int_encode(
                boot_ms * 1000,
                fix_type,
                round(float(lat) * 1e7),
                round(float(lon) * 1e7),
                round((float(alt) - self.geoid_undulation_m) * 1000),
                60 if fix_type == 6 else 120,
                90 if fix_type == 6 else 180,
                round(speed * 100),
                round(cog * 100),
                sats,
                alt_ellipsoid=round(float(alt) * 1000),
                h_acc=round(h_rms * 1000),
                v_acc=round(v_sigma * 1000),
                vel_acc=30,
                hdg_acc=0,
            )
        )

    def _slow(self, boot_ms: int) -> None:
        base = mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav2.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode == MODES["GUIDED"]:
            base |= mav2.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= mav2.MAV_MODE_FLAG_SAFETY_ARMED
        status = mav2.MAV_STATE_ACTIVE if self.armed else mav2.MAV_STATE_STANDBY
        self.send(
            self.mav.heartbeat_encode(
                mav2.MAV_TYPE_QUADROTOR, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.mode, status
            )
        )
        volts = 14.0 + 2.8 * self.battery
        pct = round(self.battery * 100)
        self.send(
            self.mav.sys_status_encode(
                0, 0, 0, 200, round(volts * 1000), 1500, pct, 0, 0, 0, 0, 0, 0
            )
        )
        cells = [round(volts * 250)] * 4 + [0xFFFF] * 6
        self.send(self.mav.battery_status_encode(0, 0, 0, 2500, cells, 1500, -1, -1, pct))
        unix_us = self.clock.time_ns() // 1000
        self.send(self.mav.system_time_encode(unix_us, self.boot_ns() // 1_000_000))

    # --- lifecycle (`Component`: start/stop, async with) --------------------------------------

    @property
    def component_name(self) -> str:
        return f"autopilot-emulator {self.sysid}"

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        emu = self

        class _Proto(asyncio.DatagramProtocol):
            def datagram_received(self, data: bytes, addr: tuple) -> None:
                emu.on_bytes(data, addr)

        self._transport, _ = await loop.create_datagram_endpoint(_Proto, local_addr=self.bind)
        self._boot_ns = self.clock.time_ns()

    def run(self, group: asyncio.TaskGroup) -> None:
        group.create_task(self._run(), name=f"autopilot-emulator {self.sysid}")

    async def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
            self._transport = None

    @property
    def local_address(self) -> tuple[str, int]:
        assert self._transport is not None
        return self._transport.get_extra_info("sockname")

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        period = 1.0 / self.rate_hz
        t_last = loop.time()
        due = t_last
        tick = 0
        while True:
            now = loop.time()
            self.step(now - t_last)
            t_last = now
            self.telemetry(tick)
            tick += 1
            # Absolute deadlines: sleeping `period` after each tick lost the tick's own time and
            # the loop's wake-up latency every time (17.4 Hz measured in the 3-drone demo).
            # A tick late by more than a period is not made up in a burst: the stream resumes.
            due += period
            if due < now:
                due = now + period
            await asyncio.sleep(max(0.0, due - loop.time()))
