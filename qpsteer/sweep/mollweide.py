"""The Mollweide (equal-area) map of the sphere of directions, and its inverse, in numpy.

Map coordinates: ``x`` in ``[-2 sqrt 2, 2 sqrt 2]`` (longitude, the azimuth ``atan2(d_y, d_x)``),
``y`` in ``[-sqrt 2, sqrt 2]`` (latitude, the elevation ``asin(d_z)``): the unit sphere's area
``4 pi`` is the ellipse's. The sweep's PNG maps (:mod:`qpsteer.sweep.figures`) and the report's
interactive ones (:mod:`qpsteer.htmlreport.sweeps`) both draw with these functions.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["X_MAX", "Y_MAX", "inverse_mollweide", "mollweide", "mollweide_lonlat"]

#: The half-axes of the map's ellipse.
X_MAX = 2.0 * math.sqrt(2.0)
Y_MAX = math.sqrt(2.0)


def mollweide(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mollweide map coordinates ``(x, y)`` of unit vectors ``d`` (shape (N, 3))."""
    d = np.asarray(d, dtype=float)
    return mollweide_lonlat(np.arctan2(d[:, 1], d[:, 0]), np.arcsin(np.clip(d[:, 2], -1.0, 1.0)))


def mollweide_lonlat(lon: np.ndarray, lat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mollweide map coordinates ``(x, y)`` of longitudes and latitudes (radians, any shape)."""
    lon = np.asarray(lon, dtype=float)
    lat = np.asarray(lat, dtype=float)
    theta = lat.copy()
    target = math.pi * np.sin(lat)
    for _ in range(50):  # Newton on 2 theta + sin 2 theta = pi sin lat
        f = 2 * theta + np.sin(2 * theta) - target
        fp = 2 + 2 * np.cos(2 * theta)
        step = np.where(fp > 1e-12, f / np.maximum(fp, 1e-12), 0.0)
        theta -= step
        if step.size == 0 or np.max(np.abs(step)) < 1e-12:
            break
    return X_MAX / math.pi * lon * np.cos(theta), Y_MAX * np.sin(theta)


def inverse_mollweide(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Longitude, latitude (radians) of map points, and where they are on the map (inside the ellipse).

    Closed form: ``theta = asin(y / sqrt 2)``, ``lat = asin((2 theta + sin 2 theta) / pi)``,
    ``lon = pi x / (2 sqrt 2 cos theta)``. Points outside the ellipse get NaN angles and False.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    inside = (x / X_MAX) ** 2 + (y / Y_MAX) ** 2 <= 1.0
    with np.errstate(invalid="ignore", divide="ignore"):
        theta = np.arcsin(np.clip(y / Y_MAX, -1.0, 1.0))
        lat = np.arcsin(np.clip((2 * theta + np.sin(2 * theta)) / math.pi, -1.0, 1.0))
        cos_t = np.cos(theta)
        lon = np.where(cos_t > 0.0, math.pi * x / (X_MAX * np.where(cos_t > 0.0, cos_t, 1.0)), 0.0)
    lon = np.where(inside, np.clip(lon, -math.pi, math.pi), np.nan)
    lat = np.where(inside, lat, np.nan)
    return lon, lat, inside
