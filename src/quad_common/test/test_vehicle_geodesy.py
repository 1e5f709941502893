"""quad_common.vehicle's parameter layer refuses a body no physics has; quad_common.geodesy's ISA pressure is
a real, finite number at every finite altitude."""
import math

import pytest

from quad_common.geodesy import altitude_from_pressure, pressure_from_altitude
from quad_common.vehicle import VehicleParams, min_cg_inertia


def test_cg_offset_beyond_the_inertia_is_refused_naming_both():
    vp = VehicleParams()
    assert min_cg_inertia(vp.mass, vp.cg_offset, vp.inertia_matrix) == pytest.approx(min(vp.inertia))
    # 8 cm below R: I_xx about the CG = 3.65e-3 - 0.5 * 0.08^2 = 4.5e-4 > 0; 9 cm: -4.0e-4
    assert VehicleParams.from_dict({"cg_offset": [0.0, 0.0, 0.08]}, prefix="").cg_offset == [0.0, 0.0, 0.08]
    with pytest.raises(ValueError, match=r"cg_offset.*-0\.0004"):
        VehicleParams.from_dict({"cg_offset": [0.0, 0.0, 0.09]}, prefix="")
    # the parallel-axis part along the offset is zero: only the perpendicular axes lose inertia
    m = min_cg_inertia(1.0, (0.05, 0.0, 0.0), [[1e-3, 0, 0], [0, 1e-2, 0], [0, 0, 1e-2]])
    assert m == pytest.approx(1e-3)


@pytest.mark.parametrize("h", [-1e4, 0.0, 1000.0, 11000.0, 44000.0, 44331.0, 45000.0, 1e7, 1e300])
def test_isa_pressure_is_real_and_finite_at_any_altitude(h):
    p = pressure_from_altitude(h)
    assert isinstance(p, float) and math.isfinite(p) and p >= 0.0, p
    a = altitude_from_pressure(p)
    assert isinstance(a, float) and math.isfinite(a), a
    if h <= 44000.0:
        assert a == pytest.approx(h, abs=1e-6 * max(1.0, abs(h)))
    else:
        assert p == 0.0 and a == pytest.approx(1.0 / 2.25577e-5)


def test_a_pressure_at_or_below_zero_reads_as_the_formula_top():
    for p in (0.0, -5.0):
        assert altitude_from_pressure(p) == pytest.approx(1.0 / 2.25577e-5)
