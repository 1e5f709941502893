"""Geodesy and atmosphere helpers (one place): WGS84 local tangent plane and ISA pressure altitude.

The thesis's sim uses WGS84 (thesis §4.1) and linearises GPS to the local world
frame (§4.3.6). Over the few km a quadrotor flies, the local-tangent-plane approximation
below is accurate to centimetres.
"""
from __future__ import annotations

import math

A_WGS84 = 6378137.0
E2_WGS84 = 6.69437999014e-3
P0_ISA = 101325.0  # Pa


def _radii(lat0: float):
    s = math.sin(lat0)
    d = 1.0 - E2_WGS84 * s * s
    rn = A_WGS84 / math.sqrt(d)                        # prime vertical
    rm = A_WGS84 * (1.0 - E2_WGS84) / (d * math.sqrt(d))  # meridian
    return rm, rn


def geodetic_to_ned(lat_deg: float, lon_deg: float, alt_m: float, origin) -> tuple:
    """(lat, lon in deg, alt in m above the ellipsoid) -> local NED (m) about origin=(lat0, lon0, alt0)."""
    lat0, lon0, alt0 = math.radians(origin[0]), math.radians(origin[1]), origin[2]
    rm, rn = _radii(lat0)
    n = (math.radians(lat_deg) - lat0) * (rm + alt0)
    dlon = (math.radians(lon_deg) - lon0 + math.pi) % (2.0 * math.pi) - math.pi
    e = dlon * (rn + alt0) * math.cos(lat0)
    return n, e, -(alt_m - alt0)


def ned_to_geodetic(n: float, e: float, d: float, origin) -> tuple:
    """Inverse of :func:`geodetic_to_ned`."""
    lat0, lon0, alt0 = math.radians(origin[0]), math.radians(origin[1]), origin[2]
    rm, rn = _radii(lat0)
    lat = lat0 + n / (rm + alt0)
    lon = lon0 + e / ((rn + alt0) * math.cos(lat0))
    return math.degrees(lat), math.degrees(lon), alt0 - d


def pressure_from_altitude(h_m: float) -> float:
    """ISA static pressure (Pa) at geopotential altitude h (m), troposphere; 0 where the troposphere's
    formula reaches zero (44 331 m) and above (a negative base would give a complex power)."""
    base = 1.0 - 2.25577e-5 * h_m
    return P0_ISA * base ** 5.25588 if base > 0.0 else 0.0


def altitude_from_pressure(p_pa: float) -> float:
    """Inverse of :func:`pressure_from_altitude` (a pressure at or below 0 reads as the formula's top)."""
    return (1.0 - (p_pa / P0_ISA) ** (1.0 / 5.25588) if p_pa > 0.0 else 1.0) / 2.25577e-5
