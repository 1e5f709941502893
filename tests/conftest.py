"""Shared fixtures for the cross-package and topic-level tests."""
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def ros_env():
    """Environment for child processes: loopback-only DDS, the run's own domain, checked fields."""
    from quad_bringup.process_group import child_ros_env

    return child_ros_env(domain=os.environ.get("ROS_DOMAIN_ID", "42"))


@pytest.fixture
def group(tmp_path, ros_env):
    from quad_bringup.process_group import ProcessGroup

    g = ProcessGroup(tmp_path / "logs", env=ros_env)
    yield g
    g.stop_all()


@pytest.fixture
def probe():
    from quad_bringup.testing import probe as _probe

    with _probe() as p:
        yield p




#: the long closed-loop flights (about a minute or more each on 2 cores, or 20-45 s where a sibling test
#: covers the same path): `./quad test --all` runs them,
#: `./quad test` leaves them out so that the suite stays within its time budget
SLOW = ("tests/test_stack_flight.py::test_arm_mass_rejected_better_with_l1",
        "tests/test_stack_flight.py::test_vicon_hover_figure8_and_observer_loss",
        "tests/test_stack_flight.py::test_gps_profile_with_ekf",
        "tests/test_stack_flight.py::test_goal_outside_volume_refused_ahrs_restart_recovers_and_lost_setpoints_land",
        "tests/test_mavlink_flight.py::test_stack_flies_a_circle_through_mavlink_in_motors_and_rates_modes",
        "tests/test_fly_verdict.py::",
        "tests/test_tf_flight.py::",
        "tests/test_campaign_flights.py::",
        "tests/test_flight_core_agreement.py::",
        # covered in the default run by their siblings: the whole stack composed with the simulator
        # (test_whole_stack_with_the_simulator_in_one_process_flies), the PX4 dialect of the same
        # MAVLink flight, the bridge's own MAVLink tests, the EKF's GPS flights of the estimation bench
        "tests/test_stack_flight.py::test_realtime_clock_hover",
        "tests/test_stack_flight.py::test_composed_stack_hovers_and_steps",
        "tests/test_vehicle_fly.py::test_fly_link_takes_off_circles_lands_and_disarms[ardupilot",
        "tests/test_mavlink_mavproxy.py::test_mavproxy_ground_station",
        "src/quad_estimation/test/test_ekf.py::test_gps_error_states_and_baro_zeroing")


def pytest_collection_modifyitems(config, items):
    for item in items:
        nid = item.nodeid
        if any(nid.startswith(s) for s in SLOW):
            item.add_marker(pytest.mark.slow)
