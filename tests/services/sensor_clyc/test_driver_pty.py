"""Driver ↔ emulator over a real pty: registers, identity, list mode, recording, unplug."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from services.sensor_clyc.driver import DeviceGone, DeviceRejected, EmorphoDriver, EmorphoError
from services.sensor_clyc.recorder import ListModeRecorder, open_capture
from services.sim.emulators.emorpho.device import EmulatedEmorpho
from services.sim.emulators.emorpho.pty_device import PtyEmorpho
from shared.devices.emorpho import protocol as p
from shared.devices.emorpho.listmode import BUFFER_BYTES, decode_buffers


@pytest.fixture
def emu() -> Iterator[PtyEmorpho]:
    with PtyEmorpho(EmulatedEmorpho(serial="EMU-7", seed=11)) as e:
        yield e


def test_identity_and_register_read_write(emu: PtyEmorpho) -> None:
    with EmorphoDriver(emu.path, timeout_s=2.0) as drv:
        info = drv.read_info()
        assert info.serial == "EMU-7"
        assert info.gain_keV_per_bin == pytest.approx(1.25)
        assert info.adc_rate_hz == 40e6
        assert info.firmware_version == 3
        ctrl = list(drv.read_controls())
        assert ctrl[p.CR_FINE_GAIN] == 32768
        ctrl[p.CR_FINE_GAIN] = 30000
        ctrl[p.CR_HOLD_OFF_TIME] = 40
        drv.write_controls(ctrl)
        assert list(drv.read_controls()) == ctrl
        with pytest.raises(ValueError):
            drv.write_controls(ctrl[:3])
        with pytest.raises(DeviceRejected, match="READ_ONLY"):
            drv.write_block(p.Address.MA_RESULTS, 0, [1])


def test_list_mode_readout_and_recording(emu: PtyEmorpho, tmp_path: Path) -> None:
    emu.set_rates(30000.0, 2000.0)
    path = tmp_path / "rec.bin"
    got: list[bytes] = []
    with ListModeRecorder(path) as rec, EmorphoDriver(emu.path, recorder=rec) as drv:
        drv.start_list_mode()
        while len(got) < 20:
            raw = drv.read_buffer(timeout_s=2.0)
            assert raw is not None, "emulator delivered no buffer within 2 s"
            got.append(raw)
        drv.stop_list_mode()
        stats = drv.read_statistics()
    assert path.read_bytes() == b"".join(got)  # raw buffers exactly as read
    ev = decode_buffers(b"".join(got))
    assert ev.counts.errors == 0 and len(ev) >= 19 * 340
    assert stats.events >= len(ev) and stats.real_time_s > 0
    assert open_capture(path).n_buffers == 20


def test_read_buffer_times_out_with_none_when_idle(emu: PtyEmorpho) -> None:
    with EmorphoDriver(emu.path) as drv:
        drv.start_list_mode()
        assert drv.read_buffer(timeout_s=0.1) is None  # rates are 0


def test_device_vanishing_mid_read_is_a_clean_error(emu: PtyEmorpho) -> None:
    emu.set_rates(30000.0, 0.0)
    with EmorphoDriver(emu.path, timeout_s=1.0) as drv:
        drv.start_list_mode()
        assert drv.read_buffer(timeout_s=2.0) is not None
        emu.vanish(after_bytes=1000)  # cut inside the next list-mode reply
        with pytest.raises(DeviceGone, match="payload"):
            for _ in range(50):
                drv.read_buffer(timeout_s=2.0)
        with pytest.raises(EmorphoError):
            drv.read_status()  # stays failed, still no crash


def test_device_gone_before_call(emu: PtyEmorpho) -> None:
    drv = EmorphoDriver(emu.path, timeout_s=0.5)
    drv.open()
    emu.vanish()
    with pytest.raises(DeviceGone):
        drv.read_info()
    drv.close()
    with pytest.raises(DeviceGone, match="cannot open"):
        EmorphoDriver(emu.path).open()


def test_recorder_refuses_wrong_sizes(tmp_path: Path) -> None:
    with ListModeRecorder(tmp_path / "r.bin") as rec:
        with pytest.raises(ValueError, match="2048"):
            rec.write(b"\0" * (BUFFER_BYTES - 2))
        assert rec.buffers == 0


def test_second_opener_is_refused(emu: PtyEmorpho) -> None:
    with EmorphoDriver(emu.path) as drv:
        assert drv.read_info().serial == "EMU-7"
        with pytest.raises(DeviceGone, match="cannot open"):
            EmorphoDriver(emu.path).open()
