"""Field models, the scenario loader, contour metrics and short simulated missions."""

import json
import math

import numpy as np
import pytest

from services.cli import main
from shared.mapping.contours import contour_lines, distance_to_polylines, equivalent_radius_m
from shared.radiation_field import BoxObstacle, Field, FieldError, GridField, PointSource
from shared.scenario import ScenarioError, build_field, load_scenario

BASE = """
seed = 1
duration_s = 20.0
[field]
background_cps = 2.0
[[field.sources]]
position_m = [25.0, 25.0]
strength_cps_at_1m = 2.0e5
[swarm]
n_uas = 3
radius_m = 2.0
start_center_m = [5.0, 5.0]
[mission]
mode = "contour"
contour_cps = 500.0
"""


def test_point_source_inverse_square_air_and_background():
    f = Field(sources=(PointSource((0.0, 0.0), 1e4),), background_cps=3.0, air_mu_per_m=0.01)
    r = f.rate_cps(np.array([10.0, 20.0]), np.array([0.0, 0.0]))
    assert r == pytest.approx([1e4 * math.exp(-0.1) / 100 + 3, 1e4 * math.exp(-0.2) / 400 + 3])
    grid = f.rate_cps(*np.meshgrid(np.arange(3.0), np.arange(4.0)))
    assert grid.shape == (4, 3)


def test_moving_source():
    f = Field(sources=(PointSource((10.0, 40.0), 1e4, (0.0495, -0.0495)),), air_mu_per_m=0.0)
    assert f.source_positions(100.0)[0] == pytest.approx([14.95, 35.05])
    assert not f.static
    assert f.rate_cps(14.95, 45.05, 100.0) == pytest.approx(100.0)


def test_box_attenuation_uses_path_length():
    box = BoxObstacle((4.0, -1.0), (6.0, 1.0), mu_per_m=1.0)
    length = box.path_length_m(
        0.0, 0.0, np.array([10.0, 10.0, 3.0, 5.0]), np.array([0.0, 10.0, 0.0, 0.0])
    )
    assert length == pytest.approx([2.0, 0.0, 0.0, 1.0])
    f = Field(sources=(PointSource((0.0, 0.0), 100.0),), obstacles=(box,), air_mu_per_m=0.0)
    assert f.rate_cps(10.0, 0.0) == pytest.approx(100.0 * math.exp(-2.0) / 100.0)
    vertical = BoxObstacle((-1.0, 4.0), (1.0, 6.0), 1.0)  # ray along a slab boundary axis
    assert vertical.path_length_m(0.0, 0.0, np.array([0.0]), np.array([10.0])) == pytest.approx(
        [2.0]
    )


def test_grid_bilinear_and_validation(tmp_path):
    x = np.array([0.0, 1.0, 2.0])
    y = np.array([0.0, 2.0])
    z = np.array([[0.0, 10.0, 20.0], [100.0, 110.0, 120.0]])
    g = GridField.from_arrays(x, y, z)
    assert g.rate(np.array([0.5, 2.0, 5.0]), np.array([1.0, 2.0, -3.0])) == pytest.approx(
        [55.0, 120.0, 20.0]
    )
    path = tmp_path / "f.npz"
    np.savez(path, x_m=x, y_m=y, rate_cps=z)
    assert GridField.load(path).rate(np.array(1.0), np.array(0.0)) == pytest.approx(10.0)
    np.savez(path, x_m=x[::-1], y_m=y, rate_cps=z)
    with pytest.raises(FieldError, match=r"x_m.*ascending"):
        GridField.load(path)
    np.savez(path, x_m=x, y_m=y, rate_cps=z.T)
    with pytest.raises(FieldError, match=r"rate_cps.*shape"):
        GridField.load(path)
    np.savez(path, x_m=x, y_m=y)
    with pytest.raises(FieldError, match="lacks the array `rate_cps`"):
        GridField.load(path)
    with pytest.raises(FieldError, match="cannot read"):
        GridField.load(tmp_path / "missing.npz")


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_scenario_loads_with_defaults(tmp_path):
    s, base = load_scenario(_write(tmp_path, BASE))
    assert s.dt_s == 0.05 and s.sensor.model == "poisson" and s.sensor.window_s == 0.5
    assert s.field.air_mu_per_m == 0.0093 and s.swarm.max_speed_mps == 2.0
    assert base == tmp_path


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (BASE.replace("seed = 1", "seed = 1\nseeed = 2"), "unknown field `seeed`"),
        (BASE.replace("n_uas = 3", "n_uas = 3\nradius = 1"), r"unknown field `radius`.*\$\.swarm"),
        (BASE.replace("contour_cps = 500.0", ""), "contour_cps"),
        (BASE.replace('mode = "contour"', 'mode = "orbit"'), r"mission\.mode"),
        (BASE + "[sensor]\nmodel = 'geiger'\n", r"sensor\.model"),
        (BASE + "[controller]\nkp_typo = 1.0\n", "kp_typo"),
        (BASE + "[controller]\nradius_m = 1.0\n", "must not repeat"),
        (BASE.replace("duration_s = 20.0", "duration_s = -1.0"), "duration_s"),
        ("seed = [", "not valid TOML"),
    ],
)
def test_scenario_errors_name_key_and_file(tmp_path, text, match):
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError, match=match) as err:
        load_scenario(path)
    assert str(path) in str(err.value)


def test_scenario_grid_is_relative_to_the_file(tmp_path):
    np.savez(tmp_path / "g.npz", x_m=np.arange(3.0), y_m=np.arange(2.0), rate_cps=np.ones((2, 3)))
    s, base = load_scenario(
        _write(tmp_path, BASE.replace("[[field.sources]]", 'grid = "g.npz"\n[[field.sources]]'))
    )
    f = build_field(s, base)
    assert f.grid is not None
    s, base = load_scenario(
        _write(tmp_path, BASE.replace("[[field.sources]]", 'grid = "nope.npz"\n[[field.sources]]'))
    )
    with pytest.raises(ScenarioError, match=r"nope\.npz"):
        build_field(s, base)


def test_contour_distance_and_equivalent_radius():
    x = np.linspace(-20, 20, 401)
    gx, gy = np.meshgrid(x, x)
    z = 1e4 / np.maximum(gx**2 + gy**2, 1e-6)  # level 100 ↔ circle of radius 10
    lines = contour_lines(x, x, z, 100.0)
    assert equivalent_radius_m(x, x, z, 100.0) == pytest.approx(10.0, rel=0.01)
    pts = np.array([[0.0, 0.0], [13.0, 0.0], [0.0, -10.0], [5.0, 5.0]])
    d = distance_to_polylines(pts, lines)
    assert d == pytest.approx([10.0, 3.0, 0.0, 10 - math.sqrt(50)], abs=2e-3)
    assert np.all(np.isinf(distance_to_polylines(pts, [])))


def test_short_contour_run_meets_the_error_bound(tmp_path):
    scen = _write(tmp_path, BASE.replace("duration_s = 20.0", "duration_s = 100.0"))
    out = tmp_path / "out"
    assert main(["sim", "run", str(scen), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["time_to_contour_s"] < 40
    assert m["contour_rel_rmse"] <= 0.03
    header = (out / "track.csv").read_text().splitlines()[0]
    assert (
        header == "t_s,center_x_m,center_y_m,uas0_x_m,uas0_y_m,uas1_x_m,uas1_y_m,uas2_x_m,uas2_y_m"
    )
    track = np.loadtxt(out / "track.csv", delimiter=",", skiprows=1)
    assert track.shape == (2001, 9)
    assert np.allclose(track[:, 1], track[:, 3::2].mean(axis=1), atol=1e-3)
    assert (out / "plot.png").stat().st_size > 10_000
    # the estimated sources as WGS-84 products, at the fleet's default datum
    from shared.geo import Datum

    geo = json.loads((out / "sources.geojson").read_text())
    points = [f for f in geo["features"] if f["properties"]["kind"] == "source"]
    assert len(points) == len(m["sources_estimated"]) >= 1
    lon, lat = points[0]["geometry"]["coordinates"]
    east, north, _ = Datum(36.0, -115.0, 700.0).to_enu_xyz(lat, lon, 700.0)
    entry = m["sources_estimated"][0]
    assert (east, north) == pytest.approx((entry["east_m"], entry["north_m"]), abs=0.01)
    assert b"<Placemark" in (out / "sources.kml").read_bytes()


def test_cli_refuses_a_bad_datum(tmp_path, capsys):
    args = ["sim", "run", str(_write(tmp_path, BASE)), "--out", str(tmp_path / "o")]
    assert main([*args, "--datum", "95,0,0"]) == 2
    assert "--datum" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_short_seek_run_ends_within_a_metre(tmp_path):
    text = BASE.replace('mode = "contour"\ncontour_cps = 500.0', 'mode = "seek"').replace(
        "duration_s = 20.0", "duration_s = 60.0"
    )
    out = tmp_path / "seek"
    assert main(["sim", "run", str(_write(tmp_path, text)), "--out", str(out), "--no-plot"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["source_error_m"] < 1.0
    assert m["source_estimate_error_m"] < 1.0


def test_cli_reports_bad_scenario(tmp_path, capsys):
    path = _write(tmp_path, BASE + "bogus = 1\n")
    assert main(["sim", "run", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "bogus" in capsys.readouterr().err


def test_shipped_scenarios_load():
    from pathlib import Path

    import services.sim

    shipped = sorted((Path(services.sim.__file__).parent / "scenarios").glob("*.toml"))
    names = {p.stem for p in shipped}
    assert {
        "cs137_contour",
        "cs137_seek",
        "three_sources",
        "moving_source",
        "building_grid",
    } <= names
    for p in shipped:
        s, base = load_scenario(p)
        build_field(s, base)


def test_lost_member_in_a_run_and_geofence(tmp_path):
    text = BASE.replace("duration_s = 20.0", "duration_s = 40.0").replace(
        "n_uas = 3",
        "n_uas = 4\nlose_uas_at_s = 10.0\ngeofence_min_m = [0.0, 0.0]\n"
        "geofence_max_m = [30.0, 30.0]",
    )
    out = tmp_path / "lost"
    assert main(["sim", "run", str(_write(tmp_path, text)), "--out", str(out), "--no-plot"]) == 0
    track = np.genfromtxt(out / "track.csv", delimiter=",", skip_header=1)
    lost = track[:, 9:11]
    assert np.all(np.isfinite(lost[:150])) and np.all(np.isnan(lost[250:]))
    assert np.all(np.isfinite(track[:, 1:3]))
    members = track[:, 3:9]
    assert np.nanmin(members) > -0.5 and np.nanmax(members) < 30.5  # vehicles lag slots a little
