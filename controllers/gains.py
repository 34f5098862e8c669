"""Gain sets as data: Table I exactly as printed, and a calibrated set (docs/gains.md).

Field names follow Table I: index 1, 2, 3 is roll/pitch/yaw for eta and x/y/z for xi.
Units: lambda_* and k_* in 1/s, T_* in s, c1_* and c2_* in 1/s, K_x and K_y dimensionless
(rad of reference per unit of u_b), k_b_floor dimensionless (0.0 = the paper, no floor).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass


@dataclass(frozen=True)
class Gains:
    """The control parameters of Table I (plus K_x, K_y from Sec. IV-A, and an optional floor)."""

    lambda_eta1: float
    lambda_eta2: float
    lambda_eta3: float
    lambda_xi1: float
    lambda_xi2: float
    lambda_xi3: float
    T_eta1: float
    T_eta2: float
    T_eta3: float
    T_xi1: float
    T_xi2: float
    T_xi3: float
    k_eta1: float
    k_eta2: float
    k_eta3: float
    k_xi1: float
    k_xi2: float
    k_xi3: float
    c1_xi1: float
    c1_xi2: float
    c2_xi1: float
    c2_xi2: float
    K_x: float
    K_y: float
    k_b_floor: float = 0.0  # latch-up remedy (findings sec 7); 0.0 is the paper as written

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        """Raise ValueError naming the first field that is not a finite positive number."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"{f.name} must be a number, got {v!r}")
            if not math.isfinite(v):
                raise ValueError(f"{f.name} must be finite, got {v}")
            if f.name == "k_b_floor":
                if not 0.0 <= v < 1.0:
                    raise ValueError(f"k_b_floor must be in [0, 1), got {v}")
            elif not v > 0.0:
                raise ValueError(f"{f.name} must be > 0, got {v}")


# Table I exactly as printed; K_x = K_y = 1 from Sec. IV-A.
TABLE1 = Gains(
    lambda_eta1=0.01,
    lambda_eta2=0.01,
    lambda_eta3=0.01,
    lambda_xi1=0.01,
    lambda_xi2=0.01,
    lambda_xi3=0.01,
    T_eta1=0.01,
    T_eta2=0.01,
    T_eta3=0.02,
    T_xi1=0.01,
    T_xi2=0.01,
    T_xi3=0.02,
    k_eta1=0.22,
    k_eta2=0.22,
    k_eta3=0.22,
    k_xi1=0.02,
    k_xi2=0.02,
    k_xi3=0.02,
    c1_xi1=100.0,
    c1_xi2=100.0,
    c2_xi1=50.0,
    c2_xi2=50.0,
    K_x=1.0,
    K_y=1.0,
)

# Calibrated (not the paper's numbers): derivation in docs/gains.md.
CALIBRATED = Gains(
    lambda_eta1=10.0,
    lambda_eta2=10.0,
    lambda_eta3=10.0,
    lambda_xi1=1.0,
    lambda_xi2=1.0,
    lambda_xi3=2.0,
    T_eta1=0.05,
    T_eta2=0.05,
    T_eta3=0.1,
    T_xi1=0.25,
    T_xi2=0.25,
    T_xi3=0.25,
    k_eta1=20.0,
    k_eta2=20.0,
    k_eta3=20.0,
    k_xi1=1.0,
    k_xi2=1.0,
    k_xi3=2.0,
    c1_xi1=100.0,
    c1_xi2=100.0,
    c2_xi1=50.0,
    c2_xi2=50.0,
    K_x=1.0,
    K_y=1.0,
)

# A hypothesis, not a calibration: every printed number read as a per-sample quantity of the
# paper's 200 Hz loop (Ts = 5 ms): lambda = printed / Ts, k = printed / Ts, T = Ts / printed
# (printed T read as the filter coefficient Ts / T); c1, c2, K as printed.  docs/gains.md
# shows what it does: bounded_ude flies well, ude flips after the 1 m step, saturated_ude
# winds up and drifts away.
PER_SAMPLE = Gains(
    lambda_eta1=2.0,
    lambda_eta2=2.0,
    lambda_eta3=2.0,
    lambda_xi1=2.0,
    lambda_xi2=2.0,
    lambda_xi3=2.0,
    T_eta1=0.5,
    T_eta2=0.5,
    T_eta3=0.25,
    T_xi1=0.5,
    T_xi2=0.5,
    T_xi3=0.25,
    k_eta1=44.0,
    k_eta2=44.0,
    k_eta3=44.0,
    k_xi1=4.0,
    k_xi2=4.0,
    k_xi3=4.0,
    c1_xi1=100.0,
    c1_xi2=100.0,
    c2_xi1=50.0,
    c2_xi2=50.0,
    K_x=1.0,
    K_y=1.0,
)

PRESETS: dict[str, Gains] = {"table1": TABLE1, "calibrated": CALIBRATED, "per_sample": PER_SAMPLE}


def _did_you_mean(name: str, options: list[str]) -> str:
    close = difflib.get_close_matches(name, options, n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def gains_with(preset: str, overrides: Mapping[str, float]) -> Gains:
    """The preset with some fields replaced; KeyError names an unknown preset or field."""
    try:
        base = PRESETS[preset]
    except KeyError:
        names = sorted(PRESETS)
        raise KeyError(
            f"unknown gain preset {preset!r} (known: {', '.join(names)})"
            + _did_you_mean(preset, names)
        ) from None
    fields = [f.name for f in dataclasses.fields(Gains)]
    for key in overrides:
        if key not in fields:
            raise KeyError(f"unknown gain {key!r}" + _did_you_mean(key, fields))
    values = {
        k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v
        for k, v in overrides.items()
    }
    return dataclasses.replace(base, **values)
