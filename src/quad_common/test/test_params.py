"""Parameter specs: type and range checking, YAML loading, vehicle model."""
import numpy as np
import pytest

from quad_common.params import ParamError, ParamSpec, load_yaml, unknown_keys, validate
from quad_common.vehicle import VEHICLE_PARAMS, VehicleParams, mixing_matrix

PARAMS = [ParamSpec("rate", 500.0, "loop rate (Hz)", 1.0, 2000.0), ParamSpec("mode", "a", "mode", choices=("a", "b")),
         ParamSpec("n", 3, "count", 0, 10), ParamSpec("on", True, "flag"), ParamSpec("v", [1.0, 2.0], "vec", 0.0, 5.0)]


def test_validate_types_ranges_unknown():
    d = validate(PARAMS, {"rate": 100, "mode": "b", "n": 4.0, "v": [0.5, 4.0]})
    assert d == {"rate": 100.0, "mode": "b", "n": 4, "on": True, "v": [0.5, 4.0]}
    for bad in ({"rate": 0.5}, {"rate": "fast"}, {"rate": float("nan")}, {"mode": "c"}, {"n": 2.5},
                {"on": 1}, {"v": [1.0]}, {"v": [1.0, 9.0]}, {"bogus": 1}):
        with pytest.raises(ParamError) as e:
            validate(PARAMS, bad)
        assert "parameter" in str(e.value)
    assert unknown_keys(PARAMS, {"rate": 1, "x": 2}) == ["x"]


def test_load_yaml_merges_sections(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    vehicle: {mass: 0.7}\n    rate: 100.0\n"
                 "node_a:\n  ros__parameters:\n    rate: 200.0\n")
    assert load_yaml(str(f), "node_a") == {"vehicle.mass": 0.7, "rate": 200.0}
    assert load_yaml(str(f), "node_b") == {"vehicle.mass": 0.7, "rate": 100.0}


def test_vehicle_defaults_and_mixing_4_39():
    vp = VehicleParams.from_dict({"vehicle.mass": 0.5})
    B = mixing_matrix(vp)
    R, km = vp.arm_length, vp.k_m
    assert np.allclose(B, [[0, -R, 0, R], [R, 0, -R, 0], [-km, km, -km, km], [1, 1, 1, 1]])
    assert vp.rotor_force(vp.rotor_speed_for_force(1.2)) == pytest.approx(1.2)
    x = vp.replace(rotor_layout="x")
    assert np.allclose(mixing_matrix(x)[3], 1.0) and abs(np.linalg.det(mixing_matrix(x))) > 0
    with pytest.raises(ParamError):
        VehicleParams.from_dict({"vehicle.mass": -1.0})
    with pytest.raises(ValueError):
        VehicleParams.from_dict({"vehicle.thrust_min": 20.0})
    assert {s.name for s in VEHICLE_PARAMS} == set(VehicleParams().__dict__)
