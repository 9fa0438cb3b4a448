"""The local frame: geodetic <-> ENU round trips and true distances."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Geod

from sprayplan.geometry.frame import LocalFrame


@settings(max_examples=50, deadline=None)
@given(
    lat=st.floats(-80, 80),
    lon=st.floats(-179, 179),
    east=st.floats(-5000, 5000),
    north=st.floats(-5000, 5000),
)
def test_round_trip(lat: float, lon: float, east: float, north: float) -> None:
    frame = LocalFrame(lat, lon)
    local = np.array([[east, north]])
    back = frame.to_local(frame.to_geodetic(local))
    # PROJ's aeqd snaps points within about 1 mm of its centre onto the centre
    atol_m = 1e-6 if np.hypot(east, north) > 0.01 else 1e-3
    assert np.allclose(back, local, atol=atol_m)


def test_distance_and_bearing_from_origin_are_exact() -> None:
    frame = LocalFrame(21.0381, 105.7822)
    geod = Geod(ellps="WGS84")
    lon, lat, _ = geod.fwd(105.7822, 21.0381, 30.0, 1500.0)
    east, north = frame.to_local([[lon, lat]])[0]
    assert np.hypot(east, north) == np.float64(np.hypot(east, north))
    assert abs(np.hypot(east, north) - 1500.0) < 1e-6
    assert abs(np.degrees(np.arctan2(east, north)) - 30.0) < 1e-6
    assert np.allclose(frame.to_local([[105.7822, 21.0381]]), 0.0, atol=1e-9)
