"""The live ground-station dashboard: one page in the browser, served by the ground station.

- `state.py` (pure): `DashboardState`, fed by messages and liveliness changes, snapshot → JSON;
- `estimate.py` (pure): the live contour estimate from the followed rate's measurements;
- `address.py` (pure): `--http HOST:PORT` parsing;
- `server.py`: aiohttp in the ground station's event loop: the page, `/ws` (the snapshot at
  5 Hz), `GET /api/state`, the mission products read-only under `/products/`, and the
  console's routes (logins, mission control: `services/ground_station/console/`);
- `static/`: the page (plain JavaScript and canvas, nothing vendored, nothing from the internet).

See docs/dashboard.md.
"""
