"""The mission editor's survey inputs in headless Chromium, against a ground station's console
served in-process on a free loopback port (no fleet: the editor, the console's validation and
the dashboard's survey progress are what is under test).

Debian's chromium with Playwright's Python package; never `playwright install`.
"""

from __future__ import annotations

import asyncio
import re
import threading
from collections.abc import Iterator
from concurrent.futures import Future
from pathlib import Path

import msgspec
import pytest

from services.ground_station.console.control import MissionControl
from services.ground_station.console.operators import OperatorStore
from services.ground_station.dashboard.server import ConsoleOptions, serve_dashboard
from services.ground_station.products import ProductOptions
from services.ground_station.service import GroundStation
from shared import keys
from shared.messages import Message, SwarmState
from tests.dashboard import fixtures as fx
from tests.dashboard.test_browser import ARTIFACTS, CHROMIUM, LAUNCH_ARGS
from tests.dashboard.test_console_api import _MissionServer, _Runtime

PASSWORD = "alice-password"
EXPECTED_REFUSALS = re.compile(r"the server responded with a status of 400")

pytestmark = [
    pytest.mark.browser,
    pytest.mark.timeout(180),
    pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian chromium at /usr/bin/chromium"),
]


def survey_plan():
    """A staged survey plan: 80 × 60 m inside the fixture's fence (-50, -50)..(100, 100)."""
    return msgspec.structs.replace(
        fx.mission(), mode="survey", area_min_m=(0.0, 0.0), area_max_m=(80.0, 60.0),
        line_spacing_m=5.0,
    )  # fmt: skip


class Station:
    """A ground station with its dashboard and console, on its own event loop in a thread."""

    def __init__(self, out: Path) -> None:
        operators = OperatorStore()
        operators.add("alice", "operator", PASSWORD)
        self.control = MissionControl(survey_plan(), staged=True)
        self.station = GroundStation(_Runtime(), self.control.current, out, ProductOptions())  # type: ignore[arg-type]
        self.mission_server = _MissionServer()
        self.station.mission_server = self.mission_server  # type: ignore[assignment]
        self.options = ConsoleOptions(operators, control=self.control)
        self.loop = asyncio.new_event_loop()
        self.url: Future[str] = Future()
        self._stop = asyncio.Event()
        self._thread = threading.Thread(target=self.loop.run_until_complete, args=(self._serve(),))
        self._thread.start()

    async def _serve(self) -> None:
        try:
            async with serve_dashboard(self.station, "127.0.0.1", 0, self.options) as server:
                self.server = server
                server.observe_liveliness(keys.uas_alive(fx.FLEET, "uas0"), True)
                self.url.set_result(server.url)
                await self._stop.wait()
        except BaseException as error:
            if not self.url.done():
                self.url.set_exception(error)
            raise

    def observe(self, key: str, message: Message) -> None:
        """A message as if from the mesh, handed to the station's loop."""
        self.loop.call_soon_threadsafe(self.server.observe_message, key, message)

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(timeout=30)
        self.station.log.close()


@pytest.fixture
def station(tmp_path: Path) -> Iterator[Station]:
    pytest.importorskip("playwright.sync_api", reason="needs the playwright package (test extra)")
    running = Station(tmp_path / "out")
    try:
        running.url.result(timeout=30)
        yield running
    finally:
        running.close()


def test_an_operator_plans_a_survey_in_the_editor(station: Station) -> None:
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=LAUNCH_ARGS)
        tab = browser.new_page(viewport={"width": 1600, "height": 1100})
        tab.on("pageerror", lambda error: errors.append(f"page error: {error}"))
        tab.on("console", lambda m: errors.append(f"console {m.type}: {m.text}")
               if m.type == "error" and not EXPECTED_REFUSALS.search(m.text) else None)  # fmt: skip
        tab.goto(station.url.result())
        tab.fill("#login-name", "alice")
        tab.fill("#login-password", PASSWORD)
        tab.click("#login-button")
        tab.wait_for_selector("#control:not([hidden])")
        tab.click("#plan-editor summary")
        # prefilled from the plan, shown because the plan is a survey
        tab.wait_for_selector("#survey-fields:not([hidden])")
        inputs = ("area-min-e", "area-min-n", "area-max-e", "area-max-n", "line-spacing")
        values = [tab.input_value(f"#{name}") for name in inputs]
        assert [float(v) for v in values] == [0.0, 0.0, 80.0, 60.0, 5.0]

        # north max outside the fence (100): refused, the field named and marked
        tab.fill("#area-max-n", "500")
        tab.click("#plan-save")
        tab.wait_for_selector('#control-msg[data-status="400"]')
        message = tab.text_content("#control-msg")
        assert "area_max_m (80, 500) is outside the geofence" in message, message
        assert tab.get_attribute("#area-max-n", "aria-invalid") == "true"
        assert tab.get_attribute("#area-max-e", "aria-invalid") == "true"  # the same field
        assert tab.get_attribute("#line-spacing", "aria-invalid") is None
        assert station.mission_server.put_missions == []  # nothing reached the mission path

        # a spacing of 0: refused naming line_spacing_m
        tab.fill("#area-max-n", "40")
        tab.fill("#line-spacing", "0")
        tab.click("#plan-save")
        tab.wait_for_function("document.querySelector('#control-msg').textContent"
                              ".includes('line_spacing_m')")  # fmt: skip
        assert tab.get_attribute("#line-spacing", "aria-invalid") == "true"
        assert tab.get_attribute("#area-max-n", "aria-invalid") is None

        # a good one: the plan changes, served in hold (staged)
        tab.fill("#line-spacing", "10")
        tab.click("#plan-save")
        tab.wait_for_selector('#control-msg[data-status="200"]')
        assert tab.get_attribute("#line-spacing", "aria-invalid") is None
        tab.wait_for_function("surveyArea() && surveyArea().line_spacing_m === 10")  # the map's
        tab.wait_for_function("document.querySelector('#legend').textContent"
                              ".includes('survey area, lanes 10 m apart')")  # fmt: skip
        tab.wait_for_function("document.querySelector('#mission').textContent"
                              ".includes('survey E 0…80 m, N 0…40 m')")  # fmt: skip
        put = station.mission_server.put_missions
        assert len(put) == 1 and put[0].mode == "hold"
        assert (put[0].area_max_m, put[0].line_spacing_m) == ((80.0, 40.0), 10.0)
        counters = tab.evaluate("fetch('/api/state').then((r) => r.json())")["console"]["counters"]
        assert counters["refused_field_area_max_m"] == 1
        assert counters["refused_field_line_spacing_m"] == 1

        # another mode hides the survey inputs and sends none of them
        tab.select_option("#plan-form select[name=mode]", "contour")
        assert tab.is_hidden("#survey-fields")
        tab.evaluate("document.querySelector('#area-max-n').value = '-999'")  # refused if sent
        tab.click("#plan-save")
        tab.wait_for_function("state.console.control.plan.mode === 'contour'", timeout=10_000)
        assert tab.get_attribute("#control-msg", "data-status") == "200"
        assert station.control.plan.area_max_m == (80.0, 40.0)
        assert tab.evaluate("surveyArea()") is None  # not drawn for a contour plan
        tab.select_option("#plan-form select[name=mode]", "survey")
        assert tab.is_visible("#survey-fields")

        # survey progress from the brain's state
        assert tab.is_hidden("#survey-progress")
        station.observe(keys.swarm_state(fx.FLEET), SwarmState(
            t_ns=fx.T0_NS, seq=1, brain_id="brain", mode="survey", members=["uas0"],
            t_avg_cps=0.0, grad_east_cps_per_m=0.0, grad_north_cps_per_m=0.0, theta_h_rad=0.0,
            heading_rad=0.0, error_cps=0.0, r_c=0.0, spin_rate_radps=0.0, estimator="survey",
            survey_lanes_done=3, survey_lanes_total=12,
        ))  # fmt: skip
        tab.wait_for_selector("#survey-progress:not([hidden])", timeout=10_000)
        assert tab.text_content("#survey-lanes") == "3 / 12 lanes"
        assert tab.evaluate("document.querySelector('#survey-bar').value") == 3
        assert "swarm survey: 1 members" in tab.text_content("#swarm")
        ARTIFACTS.mkdir(exist_ok=True)
        tab.screenshot(path=str(ARTIFACTS / "survey_editor.png"), full_page=True)
        browser.close()
    assert errors == []
