"""A small triplet builder for the global sparse matrices (mass, damping, stiffness)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


class Triplets:
    """Collects (row, col, value) entries; duplicates add up when converted."""

    def __init__(self, n_dofs: int):
        self.n_dofs = n_dofs
        self._rows: list[np.ndarray] = []
        self._cols: list[np.ndarray] = []
        self._vals: list[np.ndarray] = []

    def add_block(self, dofs, block: np.ndarray) -> None:
        dofs = np.asarray(dofs)
        self._rows.append(np.repeat(dofs, dofs.size))
        self._cols.append(np.tile(dofs, dofs.size))
        self._vals.append(np.asarray(block, dtype=float).ravel())

    def add_link(self, a: int, b: int, value: float) -> None:
        """A two-node spring or damper between DOFs a and b (b < 0: to the fixed ground)."""
        if b < 0:
            self.add_block([a], [[value]])
        else:
            self.add_block([a, b], [[value, -value], [-value, value]])

    def add_diagonal(self, dof: int, value: float) -> None:
        self.add_block([dof], [[value]])

    def to_csr(self) -> sp.csr_matrix:
        if not self._rows:
            return sp.csr_matrix((self.n_dofs, self.n_dofs))
        m = sp.coo_matrix((np.concatenate(self._vals), (np.concatenate(self._rows), np.concatenate(self._cols))),
                          shape=(self.n_dofs, self.n_dofs)).tocsr()
        m.sum_duplicates()
        m.eliminate_zeros()
        return m
