"""Ridge regression for the probes: how much of a label a layer's features hold linearly."""

from __future__ import annotations

import numpy as np


def ridge_fit(X: np.ndarray, Y: np.ndarray, lam: float = 1.0) -> np.ndarray:
    """Ridge regression weights ``[F + 1, K]`` (the last row the intercept) of ``Y [M, K]`` on ``X [M, F]``."""
    X1 = np.c_[X, np.ones(len(X))]
    return np.linalg.solve(X1.T @ X1 + lam * np.eye(X1.shape[1]), X1.T @ Y)


def ridge_predict(w: np.ndarray, X: np.ndarray) -> np.ndarray:
    return np.c_[X, np.ones(len(X))] @ w
