"""Named test cells shared by several test files (data only; fixtures are in conftest.py)."""

import numpy as np

#: Example 1's R1: its start position [m] and the IK seed that picks its branch [rad].
R1_START = np.array([-0.403946, 0.0760782, 1.27503])
R1_SEED_Q = np.radians([180.4, 85.5, -70.1, -127.5, -84.9, -91.5])
