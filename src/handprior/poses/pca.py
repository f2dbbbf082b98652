"""Principal components of initial states, in joint space (radians).

The space is either all 28 joints or the 14 arm joints (``arms_only``). Components are unit vectors in that space;
their sign is fixed so that each component's largest-magnitude loading is positive (SVD leaves it arbitrary).
Coordinates are radians along a component, measured from the mean of the fitted states.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handprior.errors import InputError
from handprior.embodiment import ARM_INDICES, DOF

ALL_DIMS = np.arange(DOF)


@dataclass(frozen=True)
class PCAFit:
    """A PCA of initial states.

    Attributes:
        dims: the 28-D indices the PCA sees (all 28, or the 14 arm joints).
        mean: mean of the fitted states over ``dims``, radians.
        components: (k, len(dims)) orthonormal rows, largest explained variance first.
        explained_variance: variance along each component, rad².
        explained_variance_ratio: fraction of the total variance along each component.
        n_samples: how many states were fitted.
    """

    dims: np.ndarray
    mean: np.ndarray
    components: np.ndarray
    explained_variance: np.ndarray
    explained_variance_ratio: np.ndarray
    n_samples: int

    @property
    def arms_only(self) -> bool:
        return len(self.dims) != DOF

    @property
    def space(self) -> str:
        return "arms" if self.arms_only else "all"

    def project(self, q: np.ndarray) -> np.ndarray:
        """Coordinates (..., k) of 28-D poses (..., 28), radians along each component."""
        q = np.asarray(q, dtype=float)
        return (q[..., self.dims] - self.mean) @ self.components.T

    def direction(self, component: int) -> np.ndarray:
        """The 28-D unit vector of 1-based ``component`` (zero outside :attr:`dims`)."""
        if not 1 <= component <= len(self.components):
            raise InputError(f"component {component} does not exist: the fit has {len(self.components)} components")
        out = np.zeros(DOF)
        out[self.dims] = self.components[component - 1]
        return out


def fit_pca(states: np.ndarray, arms_only: bool = False) -> PCAFit:
    """PCA of ``states`` (N, 28), N ≥ 2, over all joints or the arm joints only."""
    states = np.asarray(states, dtype=float)
    if states.ndim != 2 or states.shape[1] != DOF:
        raise InputError(f"states must have shape (N, {DOF}), got {states.shape}")
    if len(states) < 2:
        raise InputError(f"a PCA needs at least 2 initial states, got {len(states)}")
    dims = ARM_INDICES if arms_only else ALL_DIMS
    x = states[:, dims]
    mean = x.mean(axis=0)
    _, singular, vt = np.linalg.svd(x - mean, full_matrices=False)
    variance = singular**2 / (len(x) - 1)
    keep = variance > 1e-12 * max(variance.max(), 1e-300)
    if not keep.any():
        raise InputError(f"the {len(states)} initial states are all identical: no principal direction")
    vt, variance = vt[keep], variance[keep]
    largest = np.argmax(np.abs(vt), axis=1)
    vt = vt * np.sign(vt[np.arange(len(vt)), largest])[:, None]
    return PCAFit(
        dims=dims,
        mean=mean,
        components=vt,
        explained_variance=variance,
        explained_variance_ratio=variance / variance.sum(),
        n_samples=len(states),
    )
