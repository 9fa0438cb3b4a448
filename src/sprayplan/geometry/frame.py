"""The one place where WGS84 longitude/latitude meet sprayplan's local frame.

The planner works in a local east/north frame in metres about the mission's origin
(ENU: x east, y north). Geodetic input is converted once on the way in and once on the
way out. The projection is the azimuthal equidistant one centred on the origin, on the
WGS84 ellipsoid: it is what PX4 uses for its local frame (on a sphere), distances from the
origin are exact, and over a field of a few kilometres the scale error is below 1 ppm.
PROJ snaps points within about a millimetre of the origin onto it (its aeqd centre test),
so round trips are exact to 1 mm there and to micrometres elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt
from pyproj import Transformer

from sprayplan.arrays import FloatArray


@dataclass(frozen=True)
class LocalFrame:
    """The local ENU frame about a ground point (the mission's ``origin``)."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float = 0.0

    @cached_property
    def _forward(self) -> Transformer:
        proj = (
            f"+proj=aeqd +lat_0={self.lat_deg!r} +lon_0={self.lon_deg!r} "
            "+x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        )
        return Transformer.from_crs("EPSG:4326", proj, always_xy=True)

    def to_local(self, lon_lat_deg: npt.ArrayLike) -> FloatArray:
        """(N, 2) [lon_deg, lat_deg] -> (N, 2) [east_m, north_m]."""
        pts = np.asarray(lon_lat_deg, dtype=np.float64).reshape(-1, 2)
        east, north = self._forward.transform(pts[:, 0], pts[:, 1])
        return np.column_stack([east, north]).astype(np.float64)

    def to_geodetic(self, east_north_m: npt.ArrayLike) -> FloatArray:
        """(N, 2) [east_m, north_m] -> (N, 2) [lon_deg, lat_deg]."""
        pts = np.asarray(east_north_m, dtype=np.float64).reshape(-1, 2)
        lon, lat = self._forward.transform(pts[:, 0], pts[:, 1], direction="INVERSE")
        return np.column_stack([lon, lat]).astype(np.float64)
