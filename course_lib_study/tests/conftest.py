"""Shared test settings of the study's tests (as in the core's tests/conftest.py)."""

import pytest
import torch


@pytest.fixture(autouse=True, scope="session")
def one_torch_thread():
    """Small networks and batches run faster on one torch thread, and far faster on a busy
    shared CPU, where a second OpenMP thread waits on a descheduled peer."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def car_drive():
    """Held random actions of the Car on Goal1 (`lidar_helpers.drive`)."""
    from course_lib_study.tests.lidar_helpers import drive

    return drive("Car")


@pytest.fixture(scope="session")
def point_drive():
    """Held random actions of the Point on Goal1 (`lidar_helpers.drive`)."""
    from course_lib_study.tests.lidar_helpers import drive

    return drive("Point")
