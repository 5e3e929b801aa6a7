"""Shared test settings."""

import pytest
import torch


@pytest.fixture(autouse=True, scope="session")
def one_torch_thread():
    """The tests' networks and batches are small: one torch thread is faster, and far faster
    on a busy shared CPU, where a second OpenMP thread waits on a descheduled peer."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
