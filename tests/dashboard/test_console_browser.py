"""The console in headless Chromium against a staged small fleet (`radswarm demo --staged`).

Operators `alice` (operator) and `victor` (viewer) from `radswarm operator add`. In the page: a
wrong password is refused; the viewer sees the mission but cannot command (buttons disabled, and
the API answers 403 when the page's script is bypassed); a POST without the CSRF token is
refused; alice starts (refused while uas1 has lost RTK and is no-go, then overridden with a
typed reason), pauses, resumes and aborts, and the revisions reach the mission (`/api/state`)
and the recording. A second ground station bound to 0.0.0.0 without HTTPS refuses every login.

Debian's chromium with Playwright's Python package; never `playwright install`.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import urllib.error
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from tests.dashboard.test_browser import ARTIFACTS, CHROMIUM, LAUNCH_ARGS
from tests.radswarm_child import REPO, api_state, radswarm_child

PASSWORDS = {"alice": "alice-password", "victor": "victor-password"}
EXPECTED_REFUSALS = re.compile(
    r"Failed to load resource: the server responded with a status of (401|403|428)"
)
"""The refusals this test provokes: Chromium logs each refused fetch as a console error."""

pytestmark = [
    pytest.mark.browser,
    pytest.mark.mesh,
    pytest.mark.slow,
    pytest.mark.timeout(420),
    pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian chromium at /usr/bin/chromium"),
]


@dataclass
class Fleet:
    url: str
    out: Path
    tmp: Path
    process: subprocess.Popen[str]
    lines: list[str] = field(default_factory=list)

    def api_state(self) -> dict:
        return api_state(self.url)

    def ground_router(self) -> str:
        for line in (self.out / "logs" / "router-ground.log").read_text().splitlines():
            record = json.loads(line) if line.startswith("{") else {}
            if record.get("msg") == "router up":
                return str(record["listen"][0])
        raise AssertionError("the ground router did not log its endpoint")


OVERRIDE_REASON = "uas1 flies on its 3D fix for this test"


def _inject_faults(out: Path, faults: dict) -> None:
    """Faults in the emulated world (`faults.json`, written atomically)."""
    path = out / "run" / "faults.json"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(faults))
    tmp.replace(path)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    pytest.importorskip("playwright.sync_api", reason="needs the playwright package (test extra)")
    tmp = tmp_path_factory.mktemp("console")
    operators = tmp / "operators.json"
    for name, role in (("alice", "operator"), ("victor", "viewer")):
        subprocess.run(
            [sys.executable, "-m", "services", "operator", "add", name, "--role", role,
             "--password-stdin", "--file", str(operators)],
            cwd=REPO, input=PASSWORDS[name] + "\n", text=True, check=True, timeout=60,
            capture_output=True,
        )  # fmt: skip
    out = tmp / "out"
    args = ["demo", "--staged", "--drones", "3", "--duration", "400", "--out", str(out),
            "--no-live", "--http", "127.0.0.1:0", "--operators", str(operators),
            "--insecure"]  # fmt: skip  # plain tcp: a second station below joins without a PKI
    with radswarm_child(args, marker="log in with") as demo:
        yield Fleet(demo.dashboard_url(), out, tmp, demo.process, demo.lines)


@pytest.fixture(scope="module")
def browser(fleet: Fleet) -> Iterator[object]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=str(CHROMIUM), args=LAUNCH_ARGS)
        yield chromium
        chromium.close()


def _tab(browser: object, url: str) -> tuple[object, list[str]]:
    errors: list[str] = []
    tab = browser.new_context().new_page()  # type: ignore[attr-defined]
    tab.on("pageerror", lambda error: errors.append(f"page error: {error}"))
    tab.on(
        "console",
        lambda m: (
            errors.append(f"console {m.type}: {m.text}")
            if m.type == "error" and not EXPECTED_REFUSALS.search(m.text)
            else None
        ),
    )
    tab.goto(url)
    return tab, errors


def _log_in(tab: object, name: str, password: str) -> None:
    tab.fill("#login-name", name)  # type: ignore[attr-defined]
    tab.fill("#login-password", password)  # type: ignore[attr-defined]
    tab.click("#login-button")  # type: ignore[attr-defined]


def _post(tab: object, path: str, csrf: bool = True) -> int:
    """A POST from the page's own origin, as a script on it would send it."""
    return tab.evaluate(  # type: ignore[attr-defined]
        """async ([path, csrf]) => (await fetch(path, { method: "POST",
            headers: Object.assign({ "Content-Type": "application/json" },
              csrf ? { "X-CSRF-Token": session.csrf_token } : {}),
            body: JSON.stringify({ override_reason: "scripted" }) })).status""",
        [path, csrf],
    )


def test_wrong_password_and_viewer_are_refused(browser: object, fleet: Fleet) -> None:
    tab, errors = _tab(browser, fleet.url)
    tab.wait_for_selector("#login-form:not([hidden])")  # type: ignore[attr-defined]
    _log_in(tab, "alice", "not-her-password")
    tab.wait_for_selector('#login-msg[data-status="401"]')  # type: ignore[attr-defined]
    assert "wrong name or password" in tab.text_content("#login-msg")  # type: ignore[attr-defined]
    _log_in(tab, "victor", PASSWORDS["victor"])
    tab.wait_for_selector("#who:not([hidden])")  # type: ignore[attr-defined]
    assert "viewer" in tab.text_content("#who-text")  # type: ignore[attr-defined]
    tab.wait_for_selector("#control:not([hidden])")  # type: ignore[attr-defined]
    assert tab.get_attribute("#control-state", "data-state") == "staged"  # type: ignore[attr-defined]
    assert tab.is_disabled("#btn-start")  # type: ignore[attr-defined]
    assert _post(tab, "/api/mission/start") == 403  # the script bypassed: the server refuses
    assert fleet.api_state()["console"]["control"]["state"] == "staged"
    assert errors == []


def test_operator_starts_pauses_resumes_aborts(browser: object, fleet: Fleet) -> None:
    tab, errors = _tab(browser, fleet.url)
    tab.wait_for_function("[...document.querySelectorAll('#drones tbody tr.uas')].length === 3"  # type: ignore[attr-defined]
                          " && state.uas.every((u) => u.agent)", timeout=120_000)  # fmt: skip
    _log_in(tab, "alice", PASSWORDS["alice"])
    tab.wait_for_selector("#who:not([hidden])")  # type: ignore[attr-defined]
    assert _post(tab, "/api/mission/start", csrf=False) == 403  # no CSRF token: refused
    assert fleet.api_state()["console"]["control"]["state"] == "staged"
    _inject_faults(fleet.out, {"uas1": {"gps": "3d"}})  # RTK lost on uas1: preflight no-go
    tab.wait_for_function("((state.console || {}).preflight || []).some("  # type: ignore[attr-defined]
                          "(v) => v.uas_id === 'uas1' && v.verdict === 'no-go')",
                          timeout=60_000)  # fmt: skip
    tab.click("#btn-start")  # type: ignore[attr-defined]
    tab.wait_for_selector("#override:not([hidden])")  # type: ignore[attr-defined]
    assert "no-go" in tab.text_content("#override-why")  # type: ignore[attr-defined]
    assert tab.get_attribute("#control-msg", "data-status") == "428"  # type: ignore[attr-defined]
    tab.fill("#override-reason", OVERRIDE_REASON)  # type: ignore[attr-defined]
    tab.click("#btn-override")  # type: ignore[attr-defined]
    for button, expected, mode in (
        (None, "running", "contour"),
        ("#btn-pause", "paused", "hold"),
        ("#btn-resume", "running", "contour"),
        ("#btn-abort-land", "aborted", "abort"),
    ):
        if button is None:
            tab.wait_for_selector("#override", state="hidden")  # type: ignore[attr-defined]
        else:
            tab.wait_for_selector(f"{button}:not([disabled])")  # type: ignore[attr-defined]
            tab.click(button)  # type: ignore[attr-defined]
        tab.wait_for_selector(f'#control-state[data-state="{expected}"]', timeout=30_000)  # type: ignore[attr-defined]
        tab.wait_for_function(f"state.mission.mode === '{mode}'", timeout=30_000)  # type: ignore[attr-defined]
        assert fleet.api_state()["mission"]["mode"] == mode
    events = fleet.api_state()["console"]["events"]
    assert [e["action"] for e in events] == ["start", "pause", "resume", "abort"]
    assert {e["operator"] for e in events} == {"alice"}
    assert events[0]["override_reason"] == OVERRIDE_REASON
    assert "alice: abort" in tab.text_content("#events")  # type: ignore[attr-defined]
    ARTIFACTS.mkdir(exist_ok=True)
    tab.screenshot(path=str(ARTIFACTS / "console.png"), full_page=True)  # type: ignore[attr-defined]
    assert errors == []


def test_non_loopback_bind_without_https_refuses_logins(browser: object, fleet: Fleet) -> None:
    mission = fleet.tmp / "other.toml"
    mission.write_text(
        'fleet_id = "other"\nmission_id = "m1"\nmode = "seek"\ndatum_lat_deg = 36.0\n'
        "datum_lon_deg = -115.0\ndatum_alt_m = 700.0\naltitude_m = 10.0\n"
        "[geofence]\nmin_east_m = -50.0\nmin_north_m = -50.0\nmax_east_m = 50.0\n"
        "max_north_m = 50.0\n"
    )
    args = ["ground", "--fleet", "other", "--router", fleet.ground_router(), "--mission",
            str(mission), "--out", str(fleet.tmp / "other"), "--http", "0.0.0.0:0", "--staged",
            "--operators", str(fleet.tmp / "operators.json")]  # fmt: skip
    with radswarm_child(args, marker='"dashboard up"', timeout_s=120) as station:
        lines = station.lines
        record = next(json.loads(x) for x in lines if '"dashboard up"' in x)
        url = record["url"].replace("0.0.0.0", "127.0.0.1")
        assert any("logins are refused" in x for x in lines)
        tab, errors = _tab(browser, url)
        tab.wait_for_selector("#login-form:not([hidden])")  # type: ignore[attr-defined]
        assert tab.is_disabled("#login-button")  # type: ignore[attr-defined]
        assert "without HTTPS" in tab.text_content("#login-msg")  # type: ignore[attr-defined]
        status = tab.evaluate(  # type: ignore[attr-defined]
            """async (password) => (await fetch("/api/login", { method: "POST",
                headers: { "Content-Type": "application/json" },
                body: JSON.stringify({ name: "alice", password }) })).status""",
            PASSWORDS["alice"],
        )
        assert status == 403
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(url + "api/state", timeout=30)
        assert refused.value.code == 401  # not logged in: nothing to see
        assert errors == []
