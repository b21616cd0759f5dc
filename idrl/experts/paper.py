"""The paper's reported returns (Zhan, Wu et al., Tables 1 and 2), to set our figures beside.

Cited, not measured: every figure here is copied from the paper (via shared/notes), keyed by task
and delay.
"""

from __future__ import annotations

from idrl.errors import IdrlError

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

# Every algorithm's row, (algorithm, task, delay, demonstrations) -> (mean, std) over the paper's 5 seeds:
# Table 1 (1,000 demonstrations, delays 5, 10, 25) and Table 2 (delay 10; 10, 100, 1,000 demonstrations).
_TABLE1 = {  # task, delay: BC, AIRL, DAC, IDRL
    ("InvertedPendulum-v4", 5): ((15.27, 2.11), (28.93, 5.28), (27.80, 20.28), (1000.00, 0.00)),
    ("InvertedPendulum-v4", 10): ((21.06, 6.16), (28.53, 1.59), (23.00, 7.72), (867.87, 186.87)),
    ("Hopper-v4", 5): ((176.67, 43.35), (203.26, 113.29), (516.88, 364.13), (3569.99, 44.33)),
    ("Hopper-v4", 10): ((14.15, 4.46), (182.52, 50.31), (120.28, 60.35), (3321.84, 50.74)),
    ("Hopper-v4", 25): ((101.32, 50.67), (182.64, 11.02), (96.96, 15.06), (1814.18, 756.36)),
    ("HalfCheetah-v4", 5): ((2384.60, 563.00), (0.05, 0.11), (-220.04, 285.61), (4561.01, 313.91)),
    ("HalfCheetah-v4", 10): ((793.87, 973.06), (0.05, 0.12), (-234.68, 85.08), (5061.02, 154.63)),
    ("HalfCheetah-v4", 25): ((1087.04, 319.38), (0.05, 0.13), (-225.55, 146.12), (3256.81, 693.51)),
    ("Walker2d-v4", 5): ((1039.87, 389.39), (146.64, 45.33), (812.51, 176.26), (4424.19, 138.03)),
    ("Walker2d-v4", 10): ((763.85, 767.61), (136.87, 99.16), (315.09, 436.99), (4283.64, 105.36)),
    ("Walker2d-v4", 25): ((604.07, 277.71), (115.31, 27.66), (60.91, 72.40), (1437.88, 506.97)),
    ("Ant-v4", 5): ((761.11, 107.30), (1003.40, 2.09), (-52.27, 12.55), (5764.42, 71.72)),
    ("Ant-v4", 10): ((799.43, 138.88), (1004.32, 1.10), (-62.64, 6.27), (3949.62, 31.93)),
    ("Ant-v4", 25): ((698.95, 20.66), (1003.21, 3.04), (-40.43, 27.07), (3024.53, 150.83)),
}
_TABLE2 = {  # task, demonstrations (delay 10): BC, AIRL, DAC, IDRL
    ("InvertedPendulum-v4", 10): ((25.77, 3.39), (29.13, 2.88), (21.47, 4.22), (934.07, 93.24)),
    ("InvertedPendulum-v4", 100): ((23.38, 4.51), (28.73, 4.07), (27.07, 5.01), (802.13, 161.59)),
    ("Hopper-v4", 10): ((149.31, 21.43), (198.56, 59.59), (114.83, 89.47), (1008.50, 12.30)),
    ("Hopper-v4", 100): ((125.04, 48.81), (188.51, 64.77), (99.21, 36.76), (1715.82, 1006.63)),
}
_ALGOS = ("bc", "airl", "dac", "idrl")
PAPER_TABLE: dict[tuple[str, str, int, int], tuple[float, float]] = {
    **{
        (a, task, delay, 1000): row[i] for (task, delay), row in _TABLE1.items() for i, a in enumerate(_ALGOS)
    },
    **{(a, task, 10, n): row[i] for (task, n), row in _TABLE2.items() for i, a in enumerate(_ALGOS)},
}


def paper_row(
    algo: str, env_id: str, delay: int, n_traj: int | None
) -> tuple[tuple[float, float], int] | None:
    """The paper's (mean, std) for this algorithm and setting, and its number of demonstrations:
    the same number where the paper reports it, else its 1,000-demonstration figure; None if absent."""
    for n in (n_traj, 1000):
        if (algo, env_id, delay, n) in PAPER_TABLE:
            return PAPER_TABLE[algo, env_id, delay, n], n
    return None


def stop_at_target(value: str | None, env_id: str, delay: int) -> float | None:
    """`--stop-at`'s return: a number, or ``paper`` for the paper's VDPO expert at (task, delay)."""
    if value is None:
        return None
    if value == "paper":
        if (env_id, delay) not in EXPERT_RETURNS:
            raise IdrlError(f"the paper has no expert for {env_id} at delay {delay}; give --stop-at a return")
        return EXPERT_RETURNS[env_id, delay]
    try:
        return float(value)
    except ValueError:
        raise IdrlError(f"--stop-at must be a return or 'paper', got {value!r}") from None
