"""Simulated piezo-actuated cantilever beam: physical models and the plant node."""

import os

# The plant steps small matrices in a latency-bound loop: multi-threaded BLAS only fights
# the other nodes for the cores (a K = 500 build took 23 s instead of 0.8 s on 2 busy cores).
# Set before numpy loads; an explicit setting in the environment wins.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
