"""The dashboard in headless Chromium against a running small fleet (`radswarm demo`).

Three drones, a scenario whose `[[plug_events]]` unplug uas1's CZT at 15 s, the dashboard on a
free port; the mission is 120 s long and stopped with Ctrl-C once the checks are done, so that
a loaded machine still has the fleet up for all of them. The page must load, show every drone,
update, show the unplug as an alarm, raise no JavaScript error; `/api/state` must agree with
what the mesh's liveliness tokens say (`radswarm ls --json`). A screenshot goes to
artifacts/dashboard.png.

Debian's chromium with Playwright's Python package (docs/design.md §7); never `playwright install`.
"""

from __future__ import annotations

import json
import subprocess
import sys
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from tests.radswarm_child import REPO, api_state, radswarm_child

CHROMIUM = Path("/usr/bin/chromium")
ARTIFACTS = REPO / "artifacts"
LAUNCH_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
UNPLUG_AT_S = 15.0

pytestmark = [
    pytest.mark.browser,
    pytest.mark.mesh,
    pytest.mark.slow,
    pytest.mark.timeout(300),
    pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian chromium at /usr/bin/chromium"),
]


@dataclass
class Fleet:
    url: str
    out: Path
    process: subprocess.Popen[str]
    lines: list[str] = field(default_factory=list)

    def ground_router(self) -> str:
        for line in (self.out / "logs" / "router-ground.log").read_text().splitlines():
            record = json.loads(line) if line.startswith("{") else {}
            if record.get("msg") == "router up":
                return str(record["listen"][0])
        raise AssertionError("the ground router did not log its endpoint")

    def api_state(self) -> dict:
        return api_state(self.url)


def _scenario(path: Path) -> Path:
    base = (REPO / "services" / "sim" / "scenarios" / "cs137_contour.toml").read_text()
    path.write_text(
        base + f'\n[[plug_events]]\nt_s = {UNPLUG_AT_S}\nuas = 1\nsensor = "czt"\n'
        'action = "unplug"\n'
    )
    return path


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    pytest.importorskip("playwright.sync_api", reason="needs the playwright package (test extra)")
    tmp = tmp_path_factory.mktemp("dashboard")
    out = tmp / "out"
    args = ["demo", "--scenario", str(_scenario(tmp / "s.toml")), "--drones", "3",
            "--duration", "120", "--out", str(out), "--no-live", "--http", "127.0.0.1:0",
            "--insecure"]  # fmt: skip  # plain tcp: `radswarm ls` below reads it
    with radswarm_child(args, timeout_s=180) as demo:
        yield Fleet(demo.dashboard_url(), out, demo.process, demo.lines)


@pytest.fixture(scope="module")
def page(fleet: Fleet) -> Iterator[tuple[object, list[str]]]:
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=LAUNCH_ARGS)
        tab = browser.new_page(viewport={"width": 1600, "height": 1100})
        tab.on("pageerror", lambda error: errors.append(f"page error: {error}"))
        tab.on(
            "console",
            lambda m: errors.append(f"console {m.type}: {m.text}") if m.type == "error" else None,
        )
        assert fleet.process.poll() is None, "radswarm demo ended early:\n" + "".join(fleet.lines)
        tab.goto(fleet.url)
        yield tab, errors
        browser.close()


def test_page_shows_every_drone_and_updates(page: tuple, fleet: Fleet) -> None:
    tab, errors = page
    rows = tab.locator("#drones tbody tr.uas")
    rows.nth(2).wait_for(timeout=60_000)
    assert rows.count() == 3
    assert [rows.nth(k).get_attribute("data-uas") for k in range(3)] == ["uas0", "uas1", "uas2"]
    tab.wait_for_function(
        "[...document.querySelectorAll('#drones tbody tr.uas')]"
        ".every((r) => r.children[1].textContent === 'up' && r.children[3].textContent)",
        timeout=60_000,
    )
    status = tab.locator("#status")
    first = int(status.get_attribute("data-updates") or 0)
    first_state = tab.evaluate("JSON.stringify(state.uas.map((u) => u.position))")
    tab.wait_for_timeout(3000)
    second = int(status.get_attribute("data-updates") or 0)
    assert second > first, "no WebSocket update in 3 s"
    assert tab.evaluate("JSON.stringify(state.uas.map((u) => u.position))") != first_state
    assert tab.locator("#conn").text_content() == "live"
    assert errors == []


def test_an_insecure_fleet_shows_its_banner(page: tuple) -> None:
    tab, _ = page
    banner = tab.locator('[data-testid="insecure-banner"]')
    banner.wait_for(state="visible", timeout=60_000)
    assert "INSECURE" in banner.text_content()


def test_unplug_shows_as_an_alarm(page: tuple, fleet: Fleet) -> None:
    tab, errors = page
    czt_unplugged = tab.locator('#alarms .alarm[data-kind="sensor_unplugged"]', has_text="czt-")
    czt_unplugged.first.wait_for(timeout=90_000)
    assert czt_unplugged.count() == 1 and czt_unplugged.get_attribute("data-uas") == "uas1"
    assert czt_unplugged.text_content() == "uas1: czt-GR1A-0002 unplugged"
    assert tab.locator('#drones tr[data-uas="uas1"]').get_attribute("class") == "uas alarmed"
    unplugged = tab.locator('#drones tr[data-uas="uas1"] .sensor.unplugged[data-sensor^="czt-"]')
    assert unplugged.count() == 1
    assert errors == []


def test_api_state_matches_the_mesh(page: tuple, fleet: Fleet) -> None:
    """Sensors plugged per drone, services and agents: /api/state against liveliness."""
    tab, _ = page
    tab.locator('#alarms .alarm[data-kind="sensor_unplugged"]', has_text="czt-").wait_for(
        timeout=90_000
    )
    for _ in range(3):  # two reads, not one atomic one: retry if a token changed in between
        ls = subprocess.run(
            [sys.executable, "-m", "services", "ls", "--router", fleet.ground_router(),
             "--fleet", "demo", "--json"],
            cwd=REPO, capture_output=True, text=True, timeout=60, check=True,
        )  # fmt: skip
        mesh = json.loads(ls.stdout)["fleets"]["demo"]["uas"]
        api = {u["id"]: u for u in fleet.api_state()["uas"]}
        if all(
            [s["id"] for s in api.get(u, {}).get("sensors", [])] == e["sensors"]
            for u, e in mesh.items()
        ):
            break
    assert sorted(api) == sorted(mesh) == ["uas0", "uas1", "uas2"]
    for uas_id, entry in mesh.items():
        assert [s["id"] for s in api[uas_id]["sensors"]] == entry["sensors"], uas_id
        assert all(s["plugged"] for s in api[uas_id]["sensors"])
        assert api[uas_id]["services"] == entry["services"], uas_id
        assert api[uas_id]["agent"] == entry["alive"], uas_id
        assert api[uas_id]["link"] == "up" and api[uas_id]["fix"] == "rtk_fixed"
        assert api[uas_id]["position"] is not None and api[uas_id]["battery"] is not None
    assert not any(s.startswith("czt-") for s in mesh["uas1"]["sensors"])
    assert [s["kind"] for s in api["uas1"]["unplugged_sensors"]] == ["czt"]
    assert "czt" in api["uas0"]["rates"] and "czt" not in api["uas1"]["rates"]


def test_spectra_products_and_screenshot(page: tuple, fleet: Fleet) -> None:
    tab, errors = page
    tab.wait_for_function(
        "document.querySelectorAll('#spectra .spectrum').length >= 5"
        " && state.contour.lines_m.length > 0",
        timeout=90_000,
    )
    assert "mission.mcap" in (tab.locator("#products").text_content() or "")
    assert not tab.locator("#units option[value=dose]").is_disabled()  # the CZTs report H*(10)
    with urllib.request.urlopen(fleet.url + "products/", timeout=30) as response:
        names = [p["name"] for p in json.loads(response.read())]
    assert "mission.mcap" in names and not any(n.startswith(("logs", "run")) for n in names)
    ARTIFACTS.mkdir(exist_ok=True)
    tab.screenshot(path=str(ARTIFACTS / "dashboard.png"), full_page=True)
    assert (ARTIFACTS / "dashboard.png").stat().st_size > 10_000
    tab.select_option("#units", "dose")  # the table and the heat map in µSv/h
    tab.wait_for_function(
        "document.querySelector('#legend').textContent.includes('µSv/h')", timeout=10_000
    )
    assert "µSv/h" in (tab.locator("#drones").text_content() or "")
    tab.screenshot(path=str(ARTIFACTS / "dashboard-dose.png"), full_page=True)
    tab.select_option("#units", "cps")
    tab.wait_for_function(
        "!document.querySelector('#legend').textContent.includes('µSv/h')", timeout=10_000
    )
    assert errors == []


def test_sources_are_drawn_with_their_ellipses(page: tuple) -> None:
    """The live estimate reaches the page: a table row per reported source, and the map's
    pixels at the source's centre and on its ellipse are the sources' colour; the estimate
    comes within 2 m of the true source while the fleet flies."""
    tab, errors = page
    row = tab.locator("#sources tbody tr.source")
    row.first.wait_for(timeout=120_000)
    assert row.first.get_attribute("data-channel") in ("gross", "Cs137")
    # the live estimate converges on the true source (25, 25) while the fleet flies
    tab.wait_for_function(
        "state.sources.sources.some((s) => s.reported && s.ellipse_95.major_m !== null"
        " && Math.hypot(s.east_m - 25, s.north_m - 25) < 2)",
        timeout=150_000,
    )
    # sample the canvas where drawSources drew: the × at the centre, the ellipse on its axis
    colours = tab.evaluate(
        """() => {
          const s = state.sources.sources.find((x) => x.reported
            && x.ellipse_95.major_m !== null && Math.hypot(x.east_m - 25, x.north_m - 25) < 2);
          // centre the map on the source (the view may follow the fleet elsewhere), then draw
          document.getElementById("follow").checked = false;
          Object.assign(view, { cx: s.east_m, cy: s.north_m, scale: 40, fitted: true });
          drawMap();
          const dpr = window.devicePixelRatio || 1;
          const c = ctx.getImageData(0, 0, canvas.width, canvas.height);
          const [x, y] = toScreen(s.east_m, s.north_m);
          const a = Math.max(2, s.ellipse_95.major_m * view.scale);
          const t = -s.ellipse_95.angle_deg * Math.PI / 180;
          const near = (px, py) => {  // the closest pixel of the sources' colour within 2 px
            let best = 1e9;
            for (let dx = -2; dx <= 2; dx++) for (let dy = -2; dy <= 2; dy++) {
              const i = (Math.round((py + dy) * dpr) * c.width + Math.round((px + dx) * dpr)) * 4;
              const d = Math.abs(c.data[i] - 0xff) + Math.abs(c.data[i + 1] - 0xd2)
                + Math.abs(c.data[i + 2] - 0x4d);
              best = Math.min(best, d);
            }
            return best;
          };
          return [near(x, y), near(x + a * Math.cos(t), y + a * Math.sin(t))];
        }"""
    )
    assert colours[0] < 60 and colours[1] < 60, colours
    assert errors == []


def test_no_javascript_errors_over_the_session(page: tuple) -> None:
    _, errors = page
    assert errors == []
