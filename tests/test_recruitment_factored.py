"""The factored equilibrium matrix against its dense form."""

import numpy as np
import pytest

from exo_core.qp.factored import SMALL_BLOCK_COLUMNS, FactoredMatrix, FactoredShapeError, MatrixBlock, concatenate


@pytest.fixture()
def matrix():
    rng = np.random.default_rng(7)
    m = 9
    blocks = (MatrixBlock(None, rng.normal(size=(m, 4))), MatrixBlock(rng.normal(size=(m, 6)), rng.normal(size=(6, 50))),
              MatrixBlock(rng.normal(size=(m, 6)), rng.normal(size=(6, 30))))
    return FactoredMatrix(m, blocks)


def test_products_equal_the_dense_ones(matrix):
    rng = np.random.default_rng(8)
    D = matrix.dense()
    assert D.shape == matrix.shape == (9, 84)
    x, y, w = rng.normal(size=84), rng.normal(size=9), rng.uniform(0, 2, size=84)
    np.testing.assert_allclose(matrix.matvec(x), D @ x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(matrix.rmatvec(y), D.T @ y, rtol=1e-12, atol=1e-12)
    expected = (D * w) @ D.T
    np.testing.assert_allclose(matrix.weighted_gram(w), expected, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(matrix.assemble_gram(matrix.block_grams(np.sqrt(w))), expected, rtol=1e-12, atol=1e-10)


def test_incremental_gram_update(matrix):
    rng = np.random.default_rng(9)
    w0 = rng.uniform(0, 2, size=84)
    w1 = w0.copy()
    changed = np.array([1, 5, 40, 60, 83])
    w1[changed] = np.where(rng.random(5) > 0.5, 0.0, 3.0)
    grams = matrix.block_grams(np.sqrt(w0))
    matrix.update_block_grams(grams, changed, w1[changed] - w0[changed])
    np.testing.assert_allclose(matrix.assemble_gram(grams), matrix.weighted_gram(w1), rtol=1e-10, atol=1e-10)


def test_shapes_are_checked(matrix):
    with pytest.raises(FactoredShapeError):
        FactoredMatrix(3, (MatrixBlock(np.ones((4, 6)), np.ones((6, 2))),))
    with pytest.raises(FactoredShapeError):
        concatenate([matrix, FactoredMatrix(2, (MatrixBlock(None, np.ones((2, 2))),))])


def test_grams_reseeded_from_another_matrix_with_the_same_right_factors(matrix):
    # The next frame: the left factors move, the right factors (device wrenches) are the same
    # arrays except the last block's, and a few weights change.
    rng = np.random.default_rng(10)
    w0 = rng.uniform(0, 2, size=84)
    seed = matrix.gram_seed(w0, matrix.block_grams(np.sqrt(w0)))
    dense, first, last = matrix.blocks
    moved = FactoredMatrix(9, (MatrixBlock(None, dense.right), MatrixBlock(rng.normal(size=(9, 6)), first.right),
                               MatrixBlock(rng.normal(size=(9, 6)), last.right.copy())))
    w1 = w0.copy()
    w1[[2, 10, 30, 70]] = 0.0
    reseeded = moved.reseed_block_grams(w1, seed, rebuild_fraction=0.5)
    np.testing.assert_allclose(moved.assemble_gram(reseeded), moved.weighted_gram(w1), rtol=1e-10, atol=1e-10)
    # the seed's own grams are left as they were (the next frame must not write into them)
    np.testing.assert_allclose(matrix.assemble_gram(list(g for _, _, g in seed.blocks)), matrix.weighted_gram(w0),
                               rtol=1e-10, atol=1e-10)


def test_concatenate_merges_neighbouring_small_blocks_and_keeps_the_large_ones():
    # dense, dense | large factored | small, small factored | dense: five blocks become four
    # (the two dense ones and the two small factored ones each merge); the products equal the
    # dense matrix's, and the large block's right factor is the same array (gram seeds use it).
    rng = np.random.default_rng(11)
    m = 7
    large = MatrixBlock(rng.normal(size=(m, 6)), rng.normal(size=(6, SMALL_BLOCK_COLUMNS + 1)))
    parts = [FactoredMatrix(m, (b,)) for b in (
        MatrixBlock(None, rng.normal(size=(m, 3))), MatrixBlock(None, rng.normal(size=(m, 2))), large,
        MatrixBlock(rng.normal(size=(m, 6)), rng.normal(size=(6, 5))),
        MatrixBlock(rng.normal(size=(m, 4)), rng.normal(size=(4, 8))), MatrixBlock(None, rng.normal(size=(m, 2))))]
    joined = concatenate(parts)
    D = np.hstack([p.dense() for p in parts])
    assert len(joined.blocks) == 4 and joined.blocks[1].right is large.right
    x, y, w = rng.normal(size=D.shape[1]), rng.normal(size=m), rng.uniform(0, 2, size=D.shape[1])
    np.testing.assert_allclose(joined.dense(), D, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(joined.matvec(x), D @ x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(joined.rmatvec(y), D.T @ y, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(joined.assemble_gram(joined.block_grams(np.sqrt(w))), (D * w) @ D.T,
                               rtol=1e-12, atol=1e-10)
