import numpy as np
import pytest

from designer import graphs
from tests.thesis import DENSE_LAPLACIAN


@pytest.mark.parametrize("topology", ["ring", "path", "complete", "star"])
@pytest.mark.parametrize("n", [2, 3, 5, 8, 13])
def test_closed_form_spectrum_matches_eigvalsh(topology, n):
    lap = graphs.laplacian(topology, n)
    closed = graphs.spectrum(lap, topology).all_values
    dense = graphs.spectrum(lap, "edges").all_values  # eigvalsh path
    assert closed.shape == (n,)
    np.testing.assert_allclose(np.sort(closed), np.sort(np.linalg.eigvalsh(lap)), atol=1e-10)
    np.testing.assert_allclose(closed, dense, atol=1e-9)


def test_ring5_is_3_121():
    lap = graphs.laplacian("ring", 5)
    assert np.all(np.diag(lap) == 2)
    assert lap[0, 1] == lap[0, 4] == -1 and lap[0, 2] == 0
    spec = graphs.spectrum(lap, "ring")
    assert spec.multiplicities == (1, 2, 2)
    assert graphs.max_degree(lap) == 2
    assert graphs.neighbours(lap, 0) == [1, 4]


def test_dense_laplacian_3_134():
    graphs.validate_laplacian(DENSE_LAPLACIAN)
    np.testing.assert_allclose(graphs.spectrum(DENSE_LAPLACIAN).values, [0, 2, 3, 4, 5], atol=1e-9)


def test_misprinted_4_108_is_rejected():
    # (4.108) prints row 3 of (3.134) wrongly; eigvalsh reads one triangle and would accept it.
    bad = DENSE_LAPLACIAN.copy()
    bad[2] = [0, -1, 3, -1, 0]
    with pytest.raises(graphs.GraphError, match="symmetric"):
        graphs.validate_laplacian(bad)


def test_rejections():
    with pytest.raises(graphs.GraphError, match="disconnected"):
        graphs.laplacian("edges", 4, [[0, 1], [2, 3]])
    with pytest.raises(graphs.GraphError, match="n >= 2"):
        graphs.laplacian("ring", 1)
    with pytest.raises(graphs.GraphError, match="self-loop"):
        graphs.laplacian("edges", 3, [[0, 0], [1, 2]])
    with pytest.raises(graphs.GraphError, match="twice"):
        graphs.laplacian("edges", 3, [[0, 1], [1, 0], [1, 2]])
    with pytest.raises(graphs.GraphError, match="outside"):
        graphs.laplacian("edges", 3, [[0, 3]])
    with pytest.raises(graphs.GraphError, match="row"):
        graphs.validate_laplacian(np.array([[1.0, -1.0], [-1.0, 2.0]]))
    with pytest.raises(graphs.GraphError, match="positive off-diagonal"):
        graphs.validate_laplacian(np.array([[0.0, 1.0, -1.0], [1.0, 0.0, -1.0], [-1.0, -1.0, 2.0]]))
