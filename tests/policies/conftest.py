"""Test-wide settings."""

import torch

# the networks are small: one thread is faster, and two would fight other test processes
torch.set_num_threads(1)
