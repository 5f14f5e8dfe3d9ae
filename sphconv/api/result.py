"""``GradientResult``: what one evaluation returns, on either engine."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sphconv.statuses import FLAG_NAMES

__all__ = ["GradientResult"]


@dataclass(frozen=True)
class GradientResult:
    """Per-particle gradient and diagnostics of one evaluation.

    Attributes
    ----------
    grad : ndarray of float64, shape (n,), (n, m), (n, d) or (n, m, d)
        The gradient at every particle (shapes: ``sphconv.api.evaluate.gradient``); NaN
        where ``flag != 0`` (unless a singular policy of a study filled it in, which that
        study counts).
    cond : ndarray of float64, shape (n,)
        Scaled condition number of the particle's correction (NaN for methods that
        invert nothing).
    flag : ndarray of int8, shape (n,)
        0 ok, else a code of ``sphconv.statuses.FLAG_NAMES`` (too few neighbours,
        singular, ill-conditioned).
    n_neighbours : ndarray of int64, shape (n,)
        Neighbours of each particle, the particle itself included (read-only; computed
        on first access from ``neighbours`` and shared by every result on them).
    neighbours : Windows or CellList
        The neighbour structure the evaluation used (``CellList`` on the cells engine).
    """

    grad: np.ndarray
    cond: np.ndarray
    flag: np.ndarray
    neighbours: object
    #: Internal: the cells engine's buffers ``(grad3, f_cells)`` (None on the line engine).
    work: tuple | None = None

    @property
    def n_neighbours(self) -> np.ndarray:
        return self.neighbours.n_neighbours

    @property
    def n_singular(self) -> int:
        """Number of flagged particles (any nonzero flag)."""
        return int(np.count_nonzero(self.flag))

    def flag_counts(self) -> dict[str, int]:
        """Particles per flag name, for every nonzero flag (a flag no particle has counts 0)."""
        return {name: int(np.count_nonzero(self.flag == code))
                for code, name in FLAG_NAMES.items() if code}
