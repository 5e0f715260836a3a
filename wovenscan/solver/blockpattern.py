"""Sparse global assembly with a precomputed node-block pattern.

The pattern is built once per model from the element connectivities: every pair of
nodes that share an element is a 3×3 block of the global matrix. Each element's
(a, b) node pair is mapped to its block once; every later assembly is a handful of
``np.bincount`` calls (no sorting, no Python loop per element), a BSR→CSR conversion
(compiled) and, for the free-DOF matrix, one gather with a precomputed index.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


class BlockPattern:
    """Node-pair block pattern of a set of element families.

    Parameters
    ----------
    n_nodes : int
    families : list of (m_f, p_f) int arrays
        Node connectivity of each element family.
    """

    def __init__(self, n_nodes: int, families: list[np.ndarray]):
        self.n_nodes = int(n_nodes)
        n = self.n_nodes
        from . import _kernels as kn

        fams = [np.ascontiguousarray(f, dtype=np.int64) for f in families]
        if any(f.ndim != 2 for f in fams):
            raise ValueError("families: every connectivity must be a (m, p) array")
        psizes = np.array([f.shape[1] for f in fams], np.int64)
        offsets = np.concatenate([[0], np.cumsum([f.size for f in fams])]).astype(np.int64)
        flat = np.concatenate([f.reshape(-1) for f in fams]) if fams else np.zeros(0, np.int64)
        if flat.size and (flat.min() < 0 or flat.max() >= n):
            raise ValueError(f"element nodes out of range (n_nodes = {n})")
        indptr, block_col, block_of = kn.block_pattern(n, flat, offsets, np.maximum(psizes, 1))
        self.block_row = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
        self.block_col = block_col.astype(np.int32)
        self.n_blocks = len(block_col)
        self.indptr = indptr.astype(np.int32)
        sizes = [n] + [f.shape[0] * f.shape[1] ** 2 for f in fams]
        parts = np.split(block_of.astype(np.int32), np.cumsum(sizes)[:-1])
        self.diag_map = parts[0]
        self.maps = [p.reshape(f.shape[0], f.shape[1] ** 2) for p, f in zip(parts[1:], fams)]
        self._csr_perm = None
        self._reductions: dict = {}

    # ------------------------------------------------------------------------------
    def assemble_blocks(self, contributions) -> np.ndarray:
        """Sum element matrices into blocks.

        Parameters
        ----------
        contributions : iterable of (family index, element rows (r,), hess (r, 3p, 3p))

        Returns
        -------
        blocks : (n_blocks, 3, 3) float
        """
        nb = self.n_blocks
        out = np.zeros((9, nb))
        for fam, rows, H in contributions:
            r, d, _ = H.shape
            p = d // 3
            Hb = H.reshape(r, p, 3, p, 3).transpose(0, 1, 3, 2, 4).reshape(r * p * p, 9)
            mp = self.maps[fam][rows].reshape(-1) if rows is not None else self.maps[fam].reshape(-1)
            for c in range(9):
                out[c] += np.bincount(mp, weights=Hb[:, c], minlength=nb)
        return out.T.reshape(nb, 3, 3)

    def to_csr(self, blocks: np.ndarray, extra_diag: np.ndarray | None = None) -> sp.csr_matrix:
        """Full (3n × 3n) CSR matrix from blocks; ``extra_diag`` (3n,) is added."""
        if extra_diag is not None:
            blocks = blocks.copy()
            d = extra_diag.reshape(-1, 3)
            blocks[self.diag_map, 0, 0] += d[:, 0]
            blocks[self.diag_map, 1, 1] += d[:, 1]
            blocks[self.diag_map, 2, 2] += d[:, 2]
        n3 = 3 * self.n_nodes
        bsr = sp.bsr_matrix((blocks, self.block_col, self.indptr), shape=(n3, n3))
        return bsr.tocsr()

    def reduction(self, free: np.ndarray):
        """Index data to extract ``K[free][:, free]`` from the full CSR by one gather."""
        key = free.tobytes()
        red = self._reductions.get(key)
        if red is None:
            from . import _kernels as kn

            f = np.asarray(free, np.int64)
            if f.size and (f.min() < 0 or f.max() >= 3 * self.n_nodes or np.unique(f).size != f.size):
                raise ValueError(f"free: DOF indices must be distinct and in [0, {3 * self.n_nodes})")
            sel, ind, ptr = kn.block_reduction(self.indptr.astype(np.int64), self.block_col.astype(np.int64),
                                               f, 3 * self.n_nodes)
            red = (sel, ind.astype(np.int32), ptr.astype(np.int32), len(f))
            self._reductions = {key: red}
        return red

    def reduce(self, K: sp.csr_matrix, free: np.ndarray) -> sp.csr_matrix:
        sel, ind, ptr, nf = self.reduction(free)
        return sp.csr_matrix((K.data[sel], ind, ptr), shape=(nf, nf))
