"""The relative parameter uncertainty the robust estimator is designed for, eqs. (11)-(14)."""

from __future__ import annotations

from dataclasses import dataclass
import itertools
import math
from typing import Iterator

import numpy as np

__all__ = ['UncertaintyBox']


@dataclass(frozen=True)
class UncertaintyBox:
    """
    Relative parameter uncertainty the robust estimator is designed for (eqs. (11)-(14)).

    Fractions, e.g. ``R_s=0.5`` is +-50 %. ``L_m`` varies with the leakage inductances held
    (``L_s = L_sigma_s + L_m``, ``L_r = L_sigma_r + L_m``, eqs. (13)-(14)). The paper's box is
    R_s, R_r +-50 %, L_m +-30 %.
    """

    R_s: float = 0.5
    R_r: float = 0.5
    L_m: float = 0.3

    def __post_init__(self) -> None:
        for name in ('R_s', 'R_r', 'L_m'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)
                    and 0.0 <= value < 1.0):
                raise ValueError(f'UncertaintyBox.{name} must be a fraction in [0, 1), got '
                                 f'{value!r}')

    def corners(self) -> Iterator[dict[str, float]]:
        """Yield the 8 corners of the box as relative deviations."""
        for signs in itertools.product((-1.0, 1.0), repeat=3):
            yield {'R_s': signs[0] * self.R_s, 'R_r': signs[1] * self.R_r,
                   'L_m': signs[2] * self.L_m}

    def one_at_a_time(self) -> Iterator[dict[str, float]]:
        """Yield the 6 deviations that move one parameter to either bound."""
        for name in ('R_s', 'R_r', 'L_m'):
            for sign in (-1.0, 1.0):
                dev = {'R_s': 0.0, 'R_r': 0.0, 'L_m': 0.0}
                dev[name] = sign * getattr(self, name)
                yield dev

    def random_draws(self, rng: np.random.Generator, n: int) -> list[dict[str, float]]:
        """Draw ``n`` deviations uniformly inside the box."""
        u = rng.uniform(-1.0, 1.0, size=(n, 3))
        return [{'R_s': r[0] * self.R_s, 'R_r': r[1] * self.R_r, 'L_m': r[2] * self.L_m}
                for r in u]
