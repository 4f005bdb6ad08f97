"""Device hot-plug events from two sources of one type: udev (real hardware) and a directory.

Why one type: a sensor service waits for "a device with this vendor/product/serial appeared at
this devnode" and opens it; whether udev said so or the laptop fleet's world process did must
not matter (docs/design.md §1: real and emulated meet at the same boundary).

* `UdevSource`: pyudev's netlink monitor on the hidraw and tty subsystems; devices already
  present are reported first as `add`; vendor, product and serial come from the USB device
  parent (`idVendor`, `idProduct`, `serial`, `bcdDevice`). A removed device's sysfs is gone, so
  its ids are remembered from its `add` (or taken from the udev properties).
* `DirectorySource`: the world process writes one small JSON descriptor per plugged emulated
  device into a directory (write to a dot-temp file, then rename: readers never see half a
  file) and deletes it on unplug. The source rescans the directory when Linux inotify says it
  changed (a plug or unplug is seen within a loop iteration, and an idle directory costs no
  wake-ups: a 20 ms poll was ~10 % of an idle sensor service's CPU); where inotify is not to
  be had (another OS, the per-user instance limit reached) or the directory does not exist
  yet, it polls every 20 ms instead, so an unplug is still seen well within 100 ms. Bad
  descriptors are counted, logged once, and skipped.

Both: `async for event in source.events(): ...`.
"""

from __future__ import annotations

import asyncio
import ctypes
import errno
import fnmatch
import logging
import os
from collections.abc import AsyncIterator, Collection, Iterable
from pathlib import Path
from typing import Any, Literal, Protocol

import msgspec

log = logging.getLogger(__name__)

Action = Literal["add", "remove"]
DESCRIPTOR_SUFFIX = ".json"
DEFAULT_POLL_S = 0.02


class DeviceEvent(msgspec.Struct, frozen=True, kw_only=True):
    """A device appeared (`add`) or vanished (`remove`)."""

    action: Action
    devnode: str
    subsystem: str
    vendor_id: int
    product_id: int
    serial: str
    bcd_device: int | None = None
    """USB bcdDevice (firmware revision) when known."""
    key: str = ""
    """Stable identity of the device while plugged (udev sys_path or descriptor name)."""
    source: Literal["udev", "emulator"] = "udev"
    model: str = ""

    def matches(
        self, vendor_id: int, product_id: int | Collection[int], serial_glob: str = "*"
    ) -> bool:
        """True if this is the wanted device (see `matches`)."""
        return matches(self, vendor_id, product_id, serial_glob)


def matches(
    event: DeviceEvent,
    vendor_id: int,
    product_id: int | Collection[int],
    serial_glob: str = "*",
) -> bool:
    """Vendor equal, product equal (or in a collection), serial matching a shell-style glob.

    Match the serial as well whenever the vendor id is shared (the GR1 uses Microchip's).
    """
    products = {product_id} if isinstance(product_id, int) else set(product_id)
    return (
        event.vendor_id == vendor_id
        and event.product_id in products
        and fnmatch.fnmatchcase(event.serial, serial_glob)
    )


class HotplugSource(Protocol):
    """Anything that yields device events."""

    def events(self) -> AsyncIterator[DeviceEvent]: ...


# --- emulator directory source ---------------------------------------------------------------


class DeviceDescriptor(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The JSON file the world process writes per plugged emulated device."""

    devnode: str
    subsystem: str
    vendor_id: int
    product_id: int
    serial: str
    bcd_device: int | None = None
    model: str = ""


def _check_name(name: str) -> str:
    if not name or name.startswith(".") or "/" in name or len(name) > 128:
        raise ValueError(f"descriptor name {name!r} must be a plain file name (no '/', no '.')")
    return name


def write_descriptor(device_dir: str | Path, name: str, descriptor: DeviceDescriptor) -> Path:
    """Atomically publish `descriptor` as `<device_dir>/<name>.json` (write temp, rename)."""
    directory = Path(device_dir)
    directory.mkdir(parents=True, exist_ok=True)
    final = directory / f"{_check_name(name)}{DESCRIPTOR_SUFFIX}"
    tmp = directory / f".{name}.{os.getpid()}.tmp"
    tmp.write_bytes(msgspec.json.encode(descriptor))
    os.replace(tmp, final)
    return final


def remove_descriptor(device_dir: str | Path, name: str) -> None:
    """Withdraw a descriptor (the device was unplugged); a missing one is not an error."""
    (Path(device_dir) / f"{_check_name(name)}{DESCRIPTOR_SUFFIX}").unlink(missing_ok=True)


_IN_MODIFY = 0x2
_IN_ATTRIB = 0x4
_IN_CLOSE_WRITE = 0x8
_IN_MOVED_FROM = 0x40
_IN_MOVED_TO = 0x80
_IN_CREATE = 0x100
_IN_DELETE = 0x200
_IN_DELETE_SELF = 0x400
_IN_MOVE_SELF = 0x800
_IN_IGNORED = 0x8000
_IN_ONLYDIR = 0x01000000
_WATCH_MASK = (
    _IN_MODIFY
    | _IN_ATTRIB
    | _IN_CLOSE_WRITE
    | _IN_MOVED_FROM
    | _IN_MOVED_TO
    | _IN_CREATE
    | _IN_DELETE
    | _IN_DELETE_SELF
    | _IN_MOVE_SELF
    | _IN_ONLYDIR
)
_WATCH_GONE = _IN_DELETE_SELF | _IN_MOVE_SELF | _IN_IGNORED
_EVENT_HEADER = 16
"""struct inotify_event: int wd; uint32_t mask, cookie, len; then `len` bytes of name."""
_READ_BYTES = 65536


def _libc() -> ctypes.CDLL | None:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError:
        return None
    if not (hasattr(libc, "inotify_init1") and hasattr(libc, "inotify_add_watch")):
        return None  # not Linux
    return libc


class DirectoryWatch:
    """A Linux inotify watch on one directory (libc through ctypes): readable when it changed.

    Only says *that* something changed; the caller rescans. The watch reports itself `gone`
    once the directory was deleted or moved away.
    """

    _libc = _libc()

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.gone = False

    @classmethod
    def open(cls, directory: Path) -> DirectoryWatch | None:
        """A watch on `directory`; None if it does not exist (yet).

        Raises `OSError` where inotify cannot be had (not Linux, the per-user instance or
        watch limit reached, no permission).
        """
        libc = cls._libc
        if libc is None:
            raise OSError(errno.ENOSYS, "inotify is Linux only")
        fd = libc.inotify_init1(os.O_NONBLOCK | os.O_CLOEXEC)
        if fd < 0:
            err = ctypes.get_errno()
            raise OSError(err, f"inotify_init1: {os.strerror(err)}")
        if libc.inotify_add_watch(fd, os.fsencode(directory), _WATCH_MASK) < 0:
            err = ctypes.get_errno()
            os.close(fd)
            if err in (errno.ENOENT, errno.ENOTDIR):
                return None
            raise OSError(err, f"inotify_add_watch {directory}: {os.strerror(err)}")
        return cls(fd)

    def drain(self) -> None:
        """Read every pending event; notes whether the directory itself went away."""
        while True:
            try:
                data = os.read(self.fd, _READ_BYTES)
            except BlockingIOError:
                return
            offset = 0
            while offset + _EVENT_HEADER <= len(data):
                mask = int.from_bytes(data[offset + 4 : offset + 8], "little")
                name_len = int.from_bytes(data[offset + 12 : offset + 16], "little")
                if mask & _WATCH_GONE:
                    self.gone = True
                offset += _EVENT_HEADER + name_len

    async def changed(self) -> None:
        """Wait until the directory changed, then consume the events."""
        loop = asyncio.get_running_loop()
        ready = loop.create_future()
        loop.add_reader(self.fd, lambda: ready.done() or ready.set_result(None))
        try:
            await ready
        finally:
            loop.remove_reader(self.fd)
        self.drain()

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


class DirectorySource:
    """Device events from descriptor files appearing in and vanishing from a directory."""

    def __init__(self, device_dir: str | Path, poll_s: float = DEFAULT_POLL_S) -> None:
        if not 0.0 < poll_s <= 0.02:
            raise ValueError(f"poll interval {poll_s} s must be in (0, 0.02]")
        self.device_dir = Path(device_dir)
        self.poll_s = poll_s
        self.rejected: dict[str, int] = {}
        """Descriptor file name → times it was found invalid."""
        self._known: dict[str, tuple[tuple[int, int, int], DeviceEvent | None]] = {}
        self._watchable = DirectoryWatch._libc is not None
        """False once inotify failed for a reason other than a missing directory: poll."""

    def _scan(self) -> dict[str, tuple[int, int, int]]:
        found: dict[str, tuple[int, int, int]] = {}
        try:
            entries = list(os.scandir(self.device_dir))
        except FileNotFoundError:
            return found
        for entry in entries:
            if entry.name.startswith(".") or not entry.name.endswith(DESCRIPTOR_SUFFIX):
                continue
            try:
                st = entry.stat()
            except FileNotFoundError:
                continue
            found[entry.name] = (st.st_ino, st.st_mtime_ns, st.st_size)
        return found

    def _load(self, filename: str) -> DeviceEvent | None:
        path = self.device_dir / filename
        try:
            desc = msgspec.json.decode(path.read_bytes(), type=DeviceDescriptor)
        except FileNotFoundError:
            return None
        except (msgspec.ValidationError, msgspec.DecodeError, OSError) as exc:
            self.rejected[filename] = self.rejected.get(filename, 0) + 1
            log.warning("device descriptor %s rejected: %s", path, exc)
            return None
        return DeviceEvent(
            action="add",
            devnode=desc.devnode,
            subsystem=desc.subsystem,
            vendor_id=desc.vendor_id,
            product_id=desc.product_id,
            serial=desc.serial,
            bcd_device=desc.bcd_device,
            key=filename.removesuffix(DESCRIPTOR_SUFFIX),
            source="emulator",
            model=desc.model,
        )

    def poll(self) -> list[DeviceEvent]:
        """One scan: the events since the previous scan (the first reports what is present)."""
        out: list[DeviceEvent] = []
        found = self._scan()
        for name in [n for n in self._known if n not in found]:
            _, event = self._known.pop(name)
            if event is not None:
                out.append(msgspec.structs.replace(event, action="remove"))
        for name, sig in found.items():
            old = self._known.get(name)
            if old is not None and old[0] == sig:
                continue
            event = self._load(name)
            if old is not None and old[1] is not None:
                if event == old[1]:
                    self._known[name] = (sig, event)
                    continue
                out.append(msgspec.structs.replace(old[1], action="remove"))
            self._known[name] = (sig, event)
            if event is not None:
                out.append(event)
        return out

    async def events(self) -> AsyncIterator[DeviceEvent]:
        """Scan, then wait for a change (inotify) or `poll_s` (no watch), and so on.

        The watch is set up before each scan, so a change during the scan or while the
        consumer handles its events is still pending when the wait starts: nothing is missed.
        """
        watch: DirectoryWatch | None = None
        try:
            while True:
                if watch is not None and watch.gone:
                    watch.close()
                    watch = None
                if watch is None and self._watchable:
                    try:
                        watch = DirectoryWatch.open(self.device_dir)
                    except OSError as exc:
                        self._watchable = False
                        log.warning(
                            "no inotify watch on %s (%s): polling it every %s s",
                            self.device_dir,
                            exc,
                            self.poll_s,
                        )
                for event in self.poll():
                    yield event
                if watch is None:
                    await asyncio.sleep(self.poll_s)
                else:
                    await watch.changed()
        finally:
            if watch is not None:
                watch.close()


# --- udev source -----------------------------------------------------------------------------


def _text(value: Any) -> str | None:
    if value is None:
        return None
    if isinstance(value, bytes):
        value = value.decode("utf-8", errors="replace")
    return str(value).strip()


def _hex(value: str | None) -> int | None:
    if not value:
        return None
    try:
        return int(value, 16)
    except ValueError:
        return None


def event_from_udev(
    device: Any, action: str, remembered: dict[str, DeviceEvent] | None = None
) -> DeviceEvent | None:
    """Map a pyudev `Device` (or a look-alike) to a `DeviceEvent`; None if not a device node.

    Only `add` and `remove` matter (`change`, `bind`, `unbind` are ignored), and only USB
    devices (a USB parent, or udev's `ID_VENDOR_ID` on a remove).
    """
    if action not in ("add", "remove"):
        return None
    devnode = device.device_node
    if not devnode:
        return None
    key = str(device.sys_path)
    if action == "remove" and remembered is not None and key in remembered:
        return msgspec.structs.replace(remembered.pop(key), action="remove")
    props = device.properties
    parent = device.find_parent("usb", "usb_device")
    if parent is None and not props.get("ID_VENDOR_ID"):
        return None  # not a USB device (serial ports, consoles, ptys): never a sensor here
    vendor = product = bcd = None
    serial = None
    if parent is not None and action == "add":
        attrs = parent.attributes
        vendor = _hex(_text(attrs.get("idVendor")))
        product = _hex(_text(attrs.get("idProduct")))
        bcd = _hex(_text(attrs.get("bcdDevice")))
        serial = _text(attrs.get("serial"))
    vendor = vendor if vendor is not None else _hex(_text(props.get("ID_VENDOR_ID")))
    product = product if product is not None else _hex(_text(props.get("ID_MODEL_ID")))
    bcd = bcd if bcd is not None else _hex(_text(props.get("ID_REVISION")))
    serial = serial if serial is not None else _text(props.get("ID_SERIAL_SHORT"))
    event = DeviceEvent(
        action="add" if action == "add" else "remove",
        devnode=str(devnode),
        subsystem=str(device.subsystem),
        vendor_id=vendor if vendor is not None else 0,
        product_id=product if product is not None else 0,
        serial=serial or "",
        bcd_device=bcd,
        key=key,
        source="udev",
    )
    if action == "add" and remembered is not None:
        remembered[key] = event
    return event


class UdevSource:
    """Device events from udev (pyudev): present devices first, then adds and removes."""

    def __init__(self, subsystems: Iterable[str] = ("hidraw", "tty")) -> None:
        self.subsystems = tuple(subsystems)
        self._remembered: dict[str, DeviceEvent] = {}

    async def events(self) -> AsyncIterator[DeviceEvent]:
        import pyudev

        context = pyudev.Context()
        monitor = pyudev.Monitor.from_netlink(context)
        for subsystem in self.subsystems:
            monitor.filter_by(subsystem)
        monitor.start()  # before enumerating, so nothing plugged in between is missed
        queue: asyncio.Queue[tuple[Any, str]] = asyncio.Queue()

        def readable() -> None:
            while (device := monitor.poll(timeout=0)) is not None:
                queue.put_nowait((device, device.action))

        loop = asyncio.get_running_loop()
        loop.add_reader(monitor.fileno(), readable)
        try:
            for subsystem in self.subsystems:
                for device in context.list_devices(subsystem=subsystem):
                    event = event_from_udev(device, "add", self._remembered)
                    if event is not None:
                        yield event
            while True:
                device, action = await queue.get()
                event = event_from_udev(device, action, self._remembered)
                if event is not None:
                    yield event
        finally:
            loop.remove_reader(monitor.fileno())
