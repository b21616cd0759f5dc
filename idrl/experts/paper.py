"""The paper's reported returns (Zhan, Wu et al., Tables 1 and 2), to set our figures beside.

Cited, not measured: every figure here is copied from the paper (via shared/notes), keyed by task
and delay.
"""

from __future__ import annotations

# VDPO expert returns in the delayed environment (Table 1, 1,000 demonstrations).
EXPERT_RETURNS: dict[tuple[str, int], float] = {
    ("InvertedPendulum-v4", 5): 974.29,
    ("InvertedPendulum-v4", 10): 681.11,
    ("Hopper-v4", 5): 3738.91,
    ("Hopper-v4", 10): 3492.25,
    ("Hopper-v4", 25): 2107.44,
    ("HalfCheetah-v4", 5): 5451.92,
    ("HalfCheetah-v4", 10): 4986.07,
    ("HalfCheetah-v4", 25): 4088.53,
    ("Walker2d-v4", 5): 4124.08,
    ("Walker2d-v4", 10): 4491.65,
    ("Walker2d-v4", 25): 1955.69,
    ("Ant-v4", 5): 5281.73,
    ("Ant-v4", 10): 3618.59,
    ("Ant-v4", 25): 3432.42,
}

# IDRL's returns (Table 1, 1,000 demonstrations).
IDRL_RETURNS: dict[tuple[str, int], float] = {
    ("InvertedPendulum-v4", 5): 1000.00,
    ("InvertedPendulum-v4", 10): 867.87,
    ("Hopper-v4", 5): 3569.99,
    ("Hopper-v4", 10): 3321.84,
    ("Hopper-v4", 25): 1814.18,
    ("HalfCheetah-v4", 5): 4561.01,
    ("HalfCheetah-v4", 10): 5061.02,
    ("HalfCheetah-v4", 25): 3256.81,
    ("Walker2d-v4", 5): 4424.19,
    ("Walker2d-v4", 10): 4283.64,
    ("Walker2d-v4", 25): 1437.88,
    ("Ant-v4", 5): 5764.42,
    ("Ant-v4", 10): 3949.62,
    ("Ant-v4", 25): 3024.53,
}
