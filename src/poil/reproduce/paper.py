"""The paper's own numbers, as data: (experiment, task, slice, method) -> (mean, std).

Transcribed from ``../shared/paper/poil-paper.md`` (ACML 2025 version), Tables 1-4. Where the
paper gives a single number (BC on Adroit, inherited from MCNN) the std is None. Returns are raw
(not normalised), as in the paper.
"""

from __future__ import annotations

_T1 = {
    # task: {method: [(traj1), (traj2), (traj3)]}
    "halfcheetah": {
        "BC": [(2775.39, 296.23), (3031.12, 727.32), (2927.38, 967.15)],
        "IQ-Learn": [(3416.38, 285.19), (3938.39, 352.01), (3405.82, 681.51)],
        "MCNN": [(4435.17, 310.87), (4186.35, 121.60), (3590.01, 537.49)],
        "O-DICE": [(1532.63, 716.74), (1801.12, 697.67), (1032.74, 1104.10)],
        "POIL λ=1": [(3843.75, 379.47), (2228.04, 797.59), (2645.44, 876.50)],
        "POIL λ=0": [(4628.88, 183.47), (4833.13, 30.95), (4309.46, 247.95)],
    },
    "hopper": {
        "BC": [(1548.32, 108.74), (1687.93, 70.75), (1850.54, 870.87)],
        "IQ-Learn": [(3497.65, 80.21), (3332.26, 186.25), (2860.63, 498.47)],
        "MCNN": [(1327.03, 230.00), (2783.80, 228.24), (1553.76, 409.65)],
        "O-DICE": [(1672.45, 441.29), (1748.63, 204.60), (1797.43, 145.06)],
        "POIL λ=1": [(2426.22, 622.98), (2534.35, 398.42), (3372.09, 52.41)],
        "POIL λ=0": [(3501.67, 469.42), (3066.00, 158.89), (3499.08, 58.08)],
    },
    "walker2d": {
        "BC": [(881.23, 68.44), (1023.85, 124.71), (935.63, 76.50)],
        "IQ-Learn": [(618.00, 255.96), (873.80, 64.50), (924.57, 230.85)],
        "MCNN": [(1288.02, 887.30), (2198.08, 741.59), (1127.44, 405.91)],
        "O-DICE": [(1543.67, 445.67), (1392.54, 1106.87), (1483.52, 716.27)],
        "POIL λ=1": [(2645.29, 840.42), (1826.08, 490.14), (2493.53, 729.79)],
        "POIL λ=0": [(4722.79, 521.90), (5233.93, 234.21), (3745.50, 445.90)],
    },
}

_T2 = {
    "pen": {
        "BC": (2633, None),
        "IQ-Learn": (662.81, 881.71),
        "O-DICE": (2712.92, 200.53),
        "MCNN": (3405, 328),
        "POIL λ=1": (3036.04, 180.60),
        "POIL λ=0": (4077.04, 66.77),
    },
    "hammer": {
        "BC": (16140, None),
        "IQ-Learn": (18.97, 96.21),
        "O-DICE": (10921.48, 829.98),
        "MCNN": (16387, 682),
        "POIL λ=1": (15904.91, 173.60),
        "POIL λ=0": (16295.94, 49.67),
    },
    "door": {
        "BC": (969, None),
        "IQ-Learn": (1950.80, 730.36),
        "O-DICE": (3003.24, 61.04),
        "MCNN": (3035, 7),
        "POIL λ=1": (2438.69, 576.73),
        "POIL λ=0": (3040.88, 12.33),
    },
    "relocate": {
        "BC": (4289, None),
        "IQ-Learn": (32.86, 49.95),
        "O-DICE": (4429.50, 29.50),
        "MCNN": (4566, 47),
        "POIL λ=1": (4090.77, 157.97),
        "POIL λ=0": (4606.51, 45.64),
    },
}

_T3 = {
    "pen": {
        "BC": (2633, None),
        "POIL": (4077.04, 66.77),
        "POIL w/o sigmoid": (3149.52, 32.37),
        "POIL w/o stochastic": (3091.31, 44.35),
        "POIL w/o both": (253.26, 2.30),
    },
    "hammer": {
        "BC": (16140, None),
        "POIL": (16295.94, 49.67),
        "POIL w/o sigmoid": (15402.48, 455.17),
        "POIL w/o stochastic": (15486.26, 199.52),
        "POIL w/o both": (-238.37, 20.21),
    },
    "door": {
        "BC": (969, None),
        "POIL": (3040.88, 12.33),
        "POIL w/o sigmoid": (2265.42, 435.28),
        "POIL w/o stochastic": (1653.31, 476.53),
        "POIL w/o both": (-52.73, 3.04),
    },
    "relocate": {
        "BC": (4299, None),
        "POIL": (4606.51, 45.64),
        "POIL w/o sigmoid": (4377.92, 15.88),
        "POIL w/o stochastic": (4374.64, 21.17),
        "POIL w/o both": (-4.78, 1.86),
    },
}

_T4 = {
    "door": {
        100: ((2725, 139), (3015, 3)),
        500: ((2931, 32), (3025, 1)),
        1000: ((2992, 18), (3027, 7)),
        2000: ((3017, 10), (3028, 22)),
        4000: ((3025, 3), (3033, 3)),
        5000: ((3035, 7), (3041, 12)),
    },
    "pen": {
        100: (None, (4146, 104)),
        500: ((3712, 32), (4127, 8)),
        1000: ((3808, 6), (4141, 38)),
        2000: ((3858, 29), (4197, 136)),
        4000: ((3934, 42), (4172, 113)),
        5000: ((4051, 195), (4078, 66)),
    },
}


def paper_numbers() -> list[dict]:
    """Tidy rows: experiment, table, task, selection, method, mean, std."""
    rows = []
    for task, methods in _T1.items():
        for method, values in methods.items():
            for traj, (m, s) in enumerate(values, start=1):
                rows.append(("table1", "Table 1", task, f"traj{traj}", method, m, s))
    for task, methods in _T2.items():
        for method, (m, s) in methods.items():
            rows.append(("table2", "Table 2", task, "demos5000", method, m, s))
    for task, methods in _T3.items():
        for method, (m, s) in methods.items():
            rows.append(("table3", "Table 3", task, "demos5000", method, m, s))
    for task, by_n in _T4.items():
        for n, (mcnn, poil) in by_n.items():
            for method, value in (("MCNN+MLP", mcnn), ("POIL", poil)):
                if value is not None:
                    rows.append(("table4", "Table 4", task, f"demos{n}", method, *value))
    keys = ("experiment", "table", "task", "selection", "method", "mean", "std")
    return [dict(zip(keys, r, strict=True)) for r in rows]


def paper_lookup(
    experiments: str | tuple[str, ...],
) -> dict[tuple[str, str, str], tuple[float, float | None]]:
    """(task, selection, method) -> the paper's (mean, std) in ``experiments``; where several
    have a number for one key, the first named wins."""
    names = (experiments,) if isinstance(experiments, str) else experiments
    out: dict[tuple[str, str, str], tuple[float, float | None]] = {}
    for name in names:
        for r in paper_numbers():
            if r["experiment"] == name:
                out.setdefault((r["task"], r["selection"], r["method"]), (r["mean"], r["std"]))
    return out


def paper_task(task: str) -> str:
    """The paper's name of a task: our ``hopper-v4`` (another version of the model files) is the
    paper's ``hopper``."""
    return task.split("-v")[0] if task.split("-v")[-1].isdigit() else task
