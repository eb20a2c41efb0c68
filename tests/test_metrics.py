import numpy as np
import pytest

from sb3_multicritic import similarity


@pytest.mark.parametrize(
    ("vector", "expected"),
    [
        ([1.0, 1.0, 1.0], 1.0),
        ([5.0, 5.0], 1.0),
        ([1.0, 0.0], 1.0 - abs(1.0 - 1.0 / np.sqrt(2.0))),
        ([-2.0, -2.0], -1.0),
        ([3.0, -3.0], 0.0),
        ([0.0, 0.0, 0.0], 1.0),
    ],
)
def test_similarity_values(vector, expected):
    assert similarity(np.array(vector)) == pytest.approx(expected)


def test_similarity_is_scale_invariant_and_drops_with_imbalance():
    balanced, skewed = np.array([1.0, 1.1, 0.9]), np.array([10.0, 1.0, 0.5])
    assert similarity(balanced) == pytest.approx(similarity(7.0 * balanced))
    assert similarity(skewed) < similarity(balanced) < 1.0


@pytest.mark.parametrize("bad", [[], [1.0, np.nan], [np.inf, 1.0]])
def test_similarity_rejects_bad_vectors(bad):
    with pytest.raises(ValueError, match="finite"):
        similarity(np.array(bad))
