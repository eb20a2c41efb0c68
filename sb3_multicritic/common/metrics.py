"""Metrics of the paper ("Metrics" section)."""

import numpy as np


def similarity(reward_vector: np.ndarray) -> float:
    """
    Similarity of the components of a mean reward vector: :math:`S(\\hat r) = 1 - |1 - \\cos(\\hat r, \\mathbf{1})|`.

    :math:`\\cos(\\hat r, \\mathbf{1}) = \\hat r \\cdot \\mathbf{1} / (|\\hat r|\\,|\\mathbf{1}|)`.
    The ideal value 1.0 means all
    components are equal and positive; equal negative components give -1.0. For the zero vector the
    cosine is undefined; all its components are equal, so its similarity is defined as 1.0.

    :param reward_vector: mean reward per component over a window of episodes, shape (k,)
    :return: the similarity, in [-1, 1]
    """
    vector = np.asarray(reward_vector, dtype=np.float64).reshape(-1)
    if vector.size == 0 or not np.all(np.isfinite(vector)):
        raise ValueError(f"similarity needs a non-empty finite reward vector, got {reward_vector!r}")
    norm = np.linalg.norm(vector)
    if norm == 0.0:
        return 1.0
    cosine = vector.sum() / (norm * np.sqrt(vector.size))
    return float(1.0 - abs(1.0 - cosine))
