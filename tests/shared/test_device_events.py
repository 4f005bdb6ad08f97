"""Hot-plug sources: the emulator directory source for real, udev's mapping with fake devices."""

from __future__ import annotations

import asyncio
import os
import sys
import types
from pathlib import Path
from typing import Any

import msgspec
import pytest

from services.sim.emulators.gr1 import EmulatedGR1
from shared.device_events import (
    DeviceDescriptor,
    DeviceEvent,
    DirectorySource,
    DirectoryWatch,
    UdevSource,
    event_from_udev,
    matches,
    remove_descriptor,
    write_descriptor,
)

GR1A = dict(vendor_id=0x04D8, product_id=0x0101)


def _desc(serial: str = "GR1A-1", devnode: str = "/run/x.sock") -> DeviceDescriptor:
    return DeviceDescriptor(devnode=devnode, subsystem="hidraw", serial=serial, **GR1A)


def test_present_devices_are_reported_first_then_add_and_remove(tmp_path: Path) -> None:
    write_descriptor(tmp_path, "czt-A", _desc("A"))
    source = DirectorySource(tmp_path)
    (first,) = source.poll()
    assert (first.action, first.serial, first.key, first.source) == (
        "add",
        "A",
        "czt-A",
        "emulator",
    )
    assert source.poll() == []
    write_descriptor(tmp_path, "czt-B", _desc("B"))
    assert [(e.action, e.serial) for e in source.poll()] == [("add", "B")]
    remove_descriptor(tmp_path, "czt-A")
    (gone,) = source.poll()  # the very next scan sees the unplug
    assert (gone.action, gone.serial, gone.devnode) == ("remove", "A", "/run/x.sock")


def test_rewritten_descriptor_with_new_contents_is_remove_then_add(tmp_path: Path) -> None:
    write_descriptor(tmp_path, "czt-A", _desc("A", "/run/one.sock"))
    source = DirectorySource(tmp_path)
    source.poll()
    write_descriptor(tmp_path, "czt-A", _desc("A", "/run/one.sock"))  # same contents
    assert source.poll() == []
    write_descriptor(tmp_path, "czt-A", _desc("A", "/run/two.sock"))
    events = source.poll()
    assert [(e.action, e.devnode) for e in events] == [
        ("remove", "/run/one.sock"),
        ("add", "/run/two.sock"),
    ]


def test_bad_descriptors_are_counted_and_skipped(tmp_path: Path) -> None:
    (tmp_path / "junk.json").write_text("{not json")
    (tmp_path / "extra.json").write_bytes(
        msgspec.json.encode({**msgspec.structs.asdict(_desc()), "surprise": 1})
    )
    (tmp_path / ".czt-X.123.tmp").write_text("{}")  # a half-written temp file: ignored
    (tmp_path / "notes.txt").write_text("ignored")
    source = DirectorySource(tmp_path)
    assert source.poll() == []
    assert source.rejected == {"junk.json": 1, "extra.json": 1}
    assert source.poll() == []  # unchanged files are not re-read
    assert source.rejected == {"junk.json": 1, "extra.json": 1}


def test_missing_directory_is_empty_until_created(tmp_path: Path) -> None:
    source = DirectorySource(tmp_path / "later")
    assert source.poll() == []
    write_descriptor(tmp_path / "later", "czt-A", _desc("A"))
    assert [e.action for e in source.poll()] == ["add"]


def test_descriptor_names_and_poll_interval_are_validated(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="plain file name"):
        write_descriptor(tmp_path, "../evil", _desc())
    with pytest.raises(ValueError, match="poll interval"):
        DirectorySource(tmp_path, poll_s=0.5)


async def test_emulator_plug_and_unplug_arrive_through_the_async_source(short_dir: Path) -> None:
    emu = EmulatedGR1("GR1A-77", device_dir=short_dir / "devices", socket_dir=short_dir)
    source = DirectorySource(short_dir / "devices", poll_s=0.01)
    events = source.events()
    emu.plug()
    try:
        async with asyncio.timeout(2.0):  # liveness bound only; latency is in bench/gr1.py
            added = await anext(events)
            assert (added.action, added.serial, added.model) == ("add", "GR1A-77", "GR1-A")
            assert added.devnode == str(emu.socket_path)
            assert added.matches(0x04D8, {0x0000, 0x0101}, "GR1A-*")
            emu.unplug()
            removed = await anext(events)
    finally:
        emu.unplug()
        await events.aclose()
    assert (removed.action, removed.serial) == ("remove", "GR1A-77")


class CountingSource(DirectorySource):
    """Counts its directory scans."""

    scans = 0

    def _scan(self) -> dict[str, tuple[int, int, int]]:
        self.scans += 1
        return super()._scan()


async def test_an_idle_watched_directory_is_not_rescanned(tmp_path: Path) -> None:
    source = CountingSource(tmp_path, poll_s=0.005)
    events = source.events()
    write_descriptor(tmp_path, "czt-A", _desc("A"))
    try:
        async with asyncio.timeout(2.0):
            assert (await anext(events)).action == "add"
        following = asyncio.ensure_future(anext(events))
        await asyncio.sleep(0.2)  # 40 polls' worth
        assert source.scans == 1  # inotify: nothing changed, nothing scanned
        remove_descriptor(tmp_path, "czt-A")
        async with asyncio.timeout(2.0):
            removed = await following
    finally:
        await events.aclose()
    assert (removed.action, removed.serial) == ("remove", "A")
    assert source.scans == 2


async def test_a_directory_created_later_then_replaced_is_followed(tmp_path: Path) -> None:
    directory = tmp_path / "later"
    source = CountingSource(directory, poll_s=0.005)
    events = source.events()
    try:
        async with asyncio.timeout(2.0):
            pending = asyncio.ensure_future(anext(events))
            await asyncio.sleep(0.05)
            assert source.scans > 2  # no directory, no watch: polled
            write_descriptor(directory, "czt-A", _desc("A"))
            assert (await pending).action == "add"
            following = asyncio.ensure_future(anext(events))
            scans = source.scans
            await asyncio.sleep(0.1)
            assert source.scans == scans  # watched from its creation on
            for path in directory.iterdir():
                path.unlink()
            directory.rmdir()
            assert (await following).action == "remove"
            write_descriptor(directory, "czt-B", _desc("B"))
            added = await anext(events)
    finally:
        await events.aclose()
    assert (added.action, added.serial) == ("add", "B")


async def test_without_inotify_the_directory_is_polled(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    def refuse(directory: Path) -> None:
        raise OSError(24, "inotify_init1: Too many open files")

    monkeypatch.setattr(DirectoryWatch, "open", staticmethod(refuse))
    source = CountingSource(tmp_path, poll_s=0.005)
    events = source.events()
    try:
        async with asyncio.timeout(2.0):
            pending = asyncio.ensure_future(anext(events))
            await asyncio.sleep(0.05)
            write_descriptor(tmp_path, "czt-A", _desc("A"))
            assert (await pending).action == "add"
            following = asyncio.ensure_future(anext(events))
            await asyncio.sleep(0.05)
            remove_descriptor(tmp_path, "czt-A")
            assert (await following).action == "remove"
    finally:
        await events.aclose()
    assert source.scans > 4
    warnings = [r for r in caplog.records if "no inotify watch" in r.getMessage()]
    assert len(warnings) == 1


# --- udev mapping ----------------------------------------------------------------------------


class FakeAttributes:
    def __init__(self, values: dict[str, bytes]) -> None:
        self._values = values

    def get(self, key: str, default: Any = None) -> Any:
        return self._values.get(key, default)


class FakeUsbDevice:
    def __init__(self, attrs: dict[str, bytes]) -> None:
        self.attributes = FakeAttributes(attrs)


class FakeDevice:
    """The parts of a pyudev.Device that the mapping reads."""

    def __init__(
        self,
        devnode: str | None,
        subsystem: str = "hidraw",
        sys_path: str = "/sys/devices/pci0/usb1/1-1/1-1:1.0/0003:04D8:0101.0001/hidraw/hidraw0",
        parent: FakeUsbDevice | None = None,
        properties: dict[str, str] | None = None,
    ) -> None:
        self.device_node = devnode
        self.subsystem = subsystem
        self.sys_path = sys_path
        self.properties = properties or {}
        self._parent = parent

    def find_parent(self, subsystem: str, device_type: str | None = None) -> FakeUsbDevice | None:
        assert (subsystem, device_type) == ("usb", "usb_device")
        return self._parent


GR1_PARENT = FakeUsbDevice(
    {"idVendor": b"04d8", "idProduct": b"0101", "serial": b"GR1A-00123\n", "bcdDevice": b"0102"}
)


def test_udev_add_reads_ids_from_the_usb_parent() -> None:
    event = event_from_udev(FakeDevice("/dev/hidraw0", parent=GR1_PARENT), "add")
    assert event == DeviceEvent(
        action="add",
        devnode="/dev/hidraw0",
        subsystem="hidraw",
        vendor_id=0x04D8,
        product_id=0x0101,
        serial="GR1A-00123",
        bcd_device=0x0102,
        key=FakeDevice(None).sys_path,
        source="udev",
    )


def test_udev_remove_uses_what_was_remembered_at_add() -> None:
    remembered: dict[str, DeviceEvent] = {}
    added = event_from_udev(FakeDevice("/dev/hidraw0", parent=GR1_PARENT), "add", remembered)
    assert added is not None
    gone = event_from_udev(FakeDevice("/dev/hidraw0", parent=None), "remove", remembered)
    assert gone == msgspec.structs.replace(added, action="remove")
    assert remembered == {}


def test_udev_remove_of_an_unknown_device_falls_back_to_properties() -> None:
    props = {"ID_VENDOR_ID": "1fa4", "ID_MODEL_ID": "6001", "ID_SERIAL_SHORT": "EM-9"}
    event = event_from_udev(
        FakeDevice("/dev/ttyUSB0", subsystem="tty", sys_path="/sys/x/ttyUSB0", properties=props),
        "remove",
        {},
    )
    assert event is not None
    assert (event.action, event.vendor_id, event.product_id, event.serial) == (
        "remove",
        0x1FA4,
        0x6001,
        "EM-9",
    )


def test_udev_events_without_node_or_with_other_actions_are_ignored() -> None:
    assert event_from_udev(FakeDevice(None, parent=GR1_PARENT), "add") is None
    assert event_from_udev(FakeDevice("/dev/ttyS0", subsystem="tty"), "add") is None  # not USB
    assert event_from_udev(FakeDevice("/dev/ttyS0", subsystem="tty"), "remove", {}) is None
    assert event_from_udev(FakeDevice("/dev/hidraw0", parent=GR1_PARENT), "change") is None
    assert event_from_udev(FakeDevice("/dev/hidraw0", parent=GR1_PARENT), "bind") is None


def test_udev_device_without_usb_parent_or_with_garbage_ids() -> None:
    junk = FakeUsbDevice({"idVendor": b"zz", "idProduct": b"", "serial": None})  # type: ignore[dict-item]
    event = event_from_udev(FakeDevice("/dev/hidraw3", parent=junk), "add")
    assert event is not None and (event.vendor_id, event.product_id, event.serial) == (0, 0, "")


def test_matches_needs_vendor_product_and_serial() -> None:
    event = DeviceEvent(
        action="add", devnode="/dev/hidraw0", subsystem="hidraw", serial="GR1A-5", **GR1A
    )
    assert matches(event, 0x04D8, 0x0101)
    assert matches(event, 0x04D8, (0x0000, 0x0101), "GR1A-?")
    assert not matches(event, 0x04D8, 0x0000)
    assert not matches(event, 0x1FA4, 0x0101)
    assert not matches(event, 0x04D8, 0x0101, "K102-*")


class FakeMonitor:
    """pyudev.Monitor look-alike: a pipe makes its fd readable when a device is queued."""

    def __init__(self) -> None:
        self._r, self._w = os.pipe()
        self._queue: list[FakeDevice] = []
        self.filters: list[str] = []
        self.started = False

    def filter_by(self, subsystem: str) -> None:
        self.filters.append(subsystem)

    def start(self) -> None:
        self.started = True

    def fileno(self) -> int:
        return self._r

    def poll(self, timeout: float = 0) -> FakeDevice | None:
        if not self._queue:
            return None
        os.read(self._r, 1)
        return self._queue.pop(0)

    def push(self, device: FakeDevice, action: str) -> None:
        device.action = action  # type: ignore[attr-defined]
        self._queue.append(device)
        os.write(self._w, b"x")

    def close(self) -> None:
        os.close(self._r)
        os.close(self._w)


async def test_udev_source_enumerates_then_follows_the_monitor(monkeypatch) -> None:
    monitor = FakeMonitor()
    present = FakeDevice("/dev/hidraw0", parent=GR1_PARENT)
    console = FakeDevice("/dev/ttyS0", subsystem="tty", sys_path="/sys/x/ttyS0")

    class FakeContext:
        def list_devices(self, subsystem: str) -> list[FakeDevice]:
            assert monitor.started, "monitor must start before enumerating (no missed plugs)"
            return {"hidraw": [present], "tty": [console]}[subsystem]

    fake = types.SimpleNamespace(
        Context=FakeContext,
        Monitor=types.SimpleNamespace(from_netlink=lambda context: monitor),
    )
    monkeypatch.setitem(sys.modules, "pyudev", fake)
    events = UdevSource().events()
    try:
        async with asyncio.timeout(2.0):
            first = await anext(events)
            assert (first.action, first.devnode, first.serial) == (
                "add",
                "/dev/hidraw0",
                "GR1A-00123",
            )
            plugged = FakeDevice(
                "/dev/hidraw1",
                sys_path="/sys/y/hidraw1",
                parent=FakeUsbDevice(
                    {"idVendor": b"04d8", "idProduct": b"0000", "serial": b"GR1-7"}
                ),
            )
            monitor.push(plugged, "add")
            second = await anext(events)
            monitor.push(FakeDevice("/dev/hidraw1", sys_path="/sys/y/hidraw1"), "remove")
            third = await anext(events)
    finally:
        await events.aclose()
        monitor.close()
    assert monitor.filters == ["hidraw", "tty"]
    assert (second.action, second.product_id, second.serial) == ("add", 0x0000, "GR1-7")
    assert (third.action, third.serial, third.devnode) == ("remove", "GR1-7", "/dev/hidraw1")
