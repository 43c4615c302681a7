"""The node's file inputs take a projected CRS (issue 17): `[node] crs` converts the x/y of
the path file through pyproj, so a surveyor's UTM file drives the same path as its lat/lon."""

from __future__ import annotations

import numpy as np
import pytest

from orchardnav.node.app import Node
from orchardnav.node.config import load_config

pyproj = pytest.importorskip("pyproj", reason="needs the crs extra (pyproj)")

DATUM = (44.5, 11.3, 30.0)
LATLON = [(44.5, 11.3), (44.5002, 11.3001), (44.5004, 11.3003), (44.5006, 11.3006)]


def _node(path, crs: str = "") -> Node:
    over = {"node.path": str(path), "node.datum": list(DATUM), "node.status": "off"}
    if crs:
        over["node.crs"] = crs
    return Node(load_config(None, over))


def test_a_utm_path_file_with_crs_gives_the_path_of_its_lat_lon(tmp_path):
    geo = tmp_path / "geo.csv"
    geo.write_text("lat,lon\n" + "".join(f"{a},{b}\n" for a, b in LATLON))
    tr = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True)
    utm = tmp_path / "utm.csv"
    rows = [tr.transform(b, a) for a, b in LATLON]
    utm.write_text("x,y\n" + "".join(f"{x:.4f},{y:.4f}\n" for x, y in rows))
    a, b = _node(geo).path, _node(utm, "EPSG:32632").path
    assert a is not None and b is not None
    assert abs(a.length - b.length) < 1e-3
    assert np.max(np.hypot(a.x - b.x, a.y - b.y)) < 1e-3
    # without the CRS the same numbers are local metres: a different (far-off) path
    c = _node(utm).path
    assert c is not None and np.max(np.hypot(a.x - c.x, a.y - c.y)) > 1e3
