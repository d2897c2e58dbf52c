"""An (m, n) matrix stored as column blocks C_b = L_b R_b, with small inner dimension r_b.

Why: contact actuators on one rigid body all reach the generalized coordinates through that
body's 6 x nv Jacobian, C_b = J6_b^T W_b with W_b the (6, k_b) actuator wrenches. Keeping the
factors makes C^T y cost 6 k_b and C diag(w) C^T cost 36 k_b instead of nv k_b and nv^2 k_b.
A plain dense block is the special case L_b = identity (stored as None).
"""

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np


class FactoredShapeError(ValueError):
    """A block's factors do not fit together or with the matrix's row count."""

    def __init__(self, block: int, problem: str) -> None:
        super().__init__(f"factored matrix block {block}: {problem}")
        self.block = block
        self.problem = problem


@dataclass(frozen=True)
class MatrixBlock:
    """Columns left @ right of the full matrix; left None means the identity (a dense block)."""

    left: np.ndarray | None  # (m, r)
    right: np.ndarray  # (r, k), r = m when left is None

    def __post_init__(self) -> None:
        # Row-major factors: the products below run twice as fast on them.
        object.__setattr__(self, "right", np.ascontiguousarray(self.right, dtype=float))
        if self.left is not None:
            object.__setattr__(self, "left", np.ascontiguousarray(self.left, dtype=float))

    @property
    def n_cols(self) -> int:
        return self.right.shape[1]

    def dense(self) -> np.ndarray:
        return self.right if self.left is None else self.left @ self.right


@dataclass(frozen=True)
class FactoredMatrix:
    """Column-blocked matrix with fast products; blocks are placed left to right."""

    n_rows: int
    blocks: tuple[MatrixBlock, ...]
    # (block, start, stop, left_start) per block, computed once: the products run inside the
    # solver's loop. left_start: the block's columns in `_left_stack` (None for a dense block).
    # Plain Python here: a frame builds about twenty of these (one per column block, lifted to
    # the chair's rows, then joined), and numpy's per-call overhead on such short lists cost
    # more than the rest of the problem assembly.
    _spans: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        spans, start, left_start = [], 0, 0
        for b, block in enumerate(self.blocks):
            right, left = block.right, block.left
            if right.ndim != 2:
                raise FactoredShapeError(b, f"right factor must be 2-D, got {right.shape}")
            r, k = right.shape
            if left is None and r != self.n_rows:
                raise FactoredShapeError(b, f"dense block has {r} rows, matrix has {self.n_rows}")
            if left is not None and left.shape != (self.n_rows, r):
                raise FactoredShapeError(b, f"left factor {left.shape} != ({self.n_rows}, {r})")
            spans.append((block, start, start + k, None if left is None else left_start))
            start += k
            left_start += 0 if left is None else r
        object.__setattr__(self, "_spans", tuple(spans))

    @cached_property
    def _left_stack(self) -> np.ndarray:
        """[L_1, L_2, ...] of the factored blocks, stacked when a product first needs it."""
        lefts = [b.left for b in self.blocks if b.left is not None]
        return np.hstack(lefts) if lefts else np.zeros((self.n_rows, 0))

    @property
    def shape(self) -> tuple[int, int]:
        return self.n_rows, (self._spans[-1][2] if self._spans else 0)

    def offsets(self) -> np.ndarray:
        return np.array([0] + [hi for _, _, hi, _ in self._spans], dtype=int)

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """C @ x. The factored blocks' inner products are stacked and share one left product:
        a handful of 25 x 6 products cost more in call overhead than in arithmetic."""
        out = np.zeros(self.n_rows)
        inner = np.empty(self._left_stack.shape[1])
        for block, lo, hi, ls in self._spans:
            if ls is None:
                out += block.right @ x[lo:hi]
            else:
                np.dot(block.right, x[lo:hi], out=inner[ls : ls + block.right.shape[0]])
        if inner.size:
            out += self._left_stack @ inner
        return out

    def rmatvec(self, y: np.ndarray) -> np.ndarray:
        """C^T @ y, written block by block into one array (one left product for all blocks)."""
        out = np.empty(self.shape[1])
        inner = self._left_stack.T @ y
        for block, lo, hi, ls in self._spans:
            u = y if ls is None else inner[ls : ls + block.right.shape[0]]
            np.dot(u, block.right, out=out[lo:hi])
        return out

    def weighted_gram(self, w: np.ndarray) -> np.ndarray:
        """C diag(w) C^T, (m, m)."""
        out = np.zeros((self.n_rows, self.n_rows))
        for block, lo, hi, _ in self._spans:
            inner = (block.right * w[lo:hi]) @ block.right.T
            out += inner if block.left is None else block.left @ inner @ block.left.T
        return out

    def block_grams(self, sqrt_w: np.ndarray) -> list[np.ndarray]:
        """R_b diag(w_b) R_b^T per block (the inner part of `weighted_gram`), from sqrt(w) >= 0:
        A A^T with A = R_b diag(sqrt w_b) runs as one symmetric rank-k update."""
        grams = []
        for block, lo, hi, _ in self._spans:
            A = block.right * sqrt_w[lo:hi]
            grams.append(A @ A.T)
        return grams

    def reseed_block_grams(self, w: np.ndarray, seed: "GramSeed", rebuild_fraction: float) -> list[np.ndarray]:
        """block_grams(sqrt(w)) from another matrix's block grams: a block whose right factor is
        the same array as the seed's block at that position is updated with the columns whose
        weight changed (if fewer than `rebuild_fraction` of them did), the others are built.

        Why: a contact block's right factor is its device's constant wrenches (only the left
        factor moves with the body), so from one frame to the next its gram changes only where
        an actuator's free status did."""
        grams = []
        for b, (block, lo, hi, _) in enumerate(self._spans):
            prior = seed.blocks[b] if b < len(seed.blocks) else None
            if prior is not None and prior[0] is block.right:
                dw = w[lo:hi] - prior[1]
                idx = np.flatnonzero(dw)
                if idx.size <= rebuild_fraction * (hi - lo):
                    cols = block.right[:, idx]
                    grams.append(prior[2] + (cols * dw[idx]) @ cols.T)
                    continue
            A = block.right * np.sqrt(w[lo:hi])
            grams.append(A @ A.T)
        return grams

    def gram_seed(self, w: np.ndarray, grams: list[np.ndarray]) -> "GramSeed":
        """The block grams at weights w, kept for `reseed_block_grams` of a later matrix."""
        return GramSeed(tuple((block.right, w[lo:hi], G) for (block, lo, hi, _), G in zip(self._spans, grams)))

    def update_block_grams(self, grams: list[np.ndarray], changed: np.ndarray, dw: np.ndarray) -> None:
        """Add the contribution of weight changes dw at the sorted column indices `changed`."""
        cuts = np.searchsorted(changed, [lo for _, lo, _, _ in self._spans] + [self.shape[1]])
        for b, (block, lo, _, _) in enumerate(self._spans):
            idx = changed[cuts[b] : cuts[b + 1]]
            if idx.size:
                cols = block.right[:, idx - lo]
                grams[b] += (cols * dw[cuts[b] : cuts[b + 1]]) @ cols.T

    def assemble_gram(self, grams: list[np.ndarray]) -> np.ndarray:
        """sum_b L_b G_b L_b^T: C diag(w) C^T from the block grams. The factored blocks' grams
        go on the diagonal of one matrix G, so that part is the single product L G L^T with
        L = [L_1, L_2, ...] (per-block products cost more in call overhead than arithmetic)."""
        out = np.zeros((self.n_rows, self.n_rows))
        G = np.zeros((self._left_stack.shape[1],) * 2)
        for (block, _, _, ls), inner in zip(self._spans, grams):
            if ls is None:
                out += inner
            else:
                G[ls : ls + inner.shape[0], ls : ls + inner.shape[0]] = inner
        if G.size:
            out += (self._left_stack @ G) @ self._left_stack.T
        return out

    def dense(self) -> np.ndarray:
        if not self.blocks:
            return np.zeros((self.n_rows, 0))
        return np.hstack([b.dense() for b in self.blocks])


@dataclass(frozen=True)
class GramSeed:
    """Per block: its right factor (compared by identity), the weights and the gram R diag(w) R^T."""

    blocks: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]


# A factored block with at most this many columns is merged with its small factored neighbours
# (see `concatenate`); the seats' (~4,000 columns each) stay on their own.
SMALL_BLOCK_COLUMNS = 512


def concatenate(matrices: list[FactoredMatrix]) -> FactoredMatrix:
    """Side-by-side concatenation [C_1, C_2, ...], with neighbouring blocks merged: dense blocks
    into one dense block, small factored blocks (<= SMALL_BLOCK_COLUMNS columns) into one with
    the lefts side by side and the rights block-diagonal ([L_1 L_2] blockdiag(R_1, R_2) =
    [L_1 R_1, L_2 R_2]).

    Why: the products run block by block inside the solver's loop, and on a chair frame (twelve
    blocks: muscles, generators, two seats, two soles, two chair feet, residuals, leg residuals,
    plate and mat slacks) numpy's per-call overhead on the small blocks cost more than the
    seats' arithmetic (a C x took 106 us where the two seats' products take 24 us). Large
    factored blocks are kept as given: their right factors are device constants that the
    solver's gram seeds recognise by identity (`reseed_block_grams`)."""
    n_rows = {m.n_rows for m in matrices}
    if len(n_rows) != 1:
        raise FactoredShapeError(-1, f"blocks disagree on the row count: {sorted(n_rows)}")
    runs: list[list[MatrixBlock]] = []
    for block in (b for m in matrices for b in m.blocks):
        group = _merge_group(block)
        if runs and group is not None and _merge_group(runs[-1][0]) == group:
            runs[-1].append(block)
        else:
            runs.append([block])
    return FactoredMatrix(n_rows.pop(), tuple(_merged(run) for run in runs))


def _merge_group(block: MatrixBlock) -> str | None:
    if block.left is None:
        return "dense"
    return "small" if block.n_cols <= SMALL_BLOCK_COLUMNS else None


def _merged(run: list[MatrixBlock]) -> MatrixBlock:
    if len(run) == 1:
        return run[0]
    if run[0].left is None:
        return MatrixBlock(None, np.hstack([b.right for b in run]))
    right = np.zeros((sum(b.right.shape[0] for b in run), sum(b.n_cols for b in run)))
    r = k = 0
    for b in run:
        right[r : r + b.right.shape[0], k : k + b.n_cols] = b.right
        r, k = r + b.right.shape[0], k + b.n_cols
    return MatrixBlock(np.hstack([b.left for b in run]), right)
