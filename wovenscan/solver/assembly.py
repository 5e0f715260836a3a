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
        keys = [np.arange(n, dtype=np.int64) * (n + 1)]  # diagonal blocks always present
        for nodes in families:
            nodes = np.asarray(nodes, dtype=np.int64)
            keys.append((nodes[:, :, None] * n + nodes[:, None, :]).reshape(-1))
        allkeys = np.concatenate(keys)
        uniq, inv = np.unique(allkeys, return_inverse=True)
        self.block_row = (uniq // n).astype(np.int64)
        self.block_col = (uniq % n).astype(np.int32)
        self.n_blocks = len(uniq)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(self.block_row, minlength=n))]).astype(np.int32)
        sizes = [n] + [np.asarray(f).shape[0] * np.asarray(f).shape[1] ** 2 for f in families]
        parts = np.split(inv.astype(np.int32), np.cumsum(sizes)[:-1])
        self.diag_map = parts[0]
        self.maps = [p.reshape(np.asarray(f).shape[0], -1) for p, f in zip(parts[1:], families)]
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
            tmpl = self.to_csr(np.ones((self.n_blocks, 3, 3)))
            tmpl.data = np.arange(1, tmpl.nnz + 1, dtype=np.float64)
            sub = tmpl[free][:, free].tocsr()
            sub.sort_indices()
            sel = sub.data.astype(np.int64) - 1
            red = (sel, sub.indices.copy(), sub.indptr.copy(), len(free))
            self._reductions = {key: red}
        return red

    def reduce(self, K: sp.csr_matrix, free: np.ndarray) -> sp.csr_matrix:
        sel, ind, ptr, nf = self.reduction(free)
        return sp.csr_matrix((K.data[sel], ind, ptr), shape=(nf, nf))
