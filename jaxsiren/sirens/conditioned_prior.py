"""The inclination prior of GW + GRB detected events, conditioned on redshift.

Nearby joint events are seen further off axis than distant ones (a nearby burst is bright
enough off axis; a distant one only near the core), so one prior pooled over all
redshifts is too wide for the distant events and too narrow for the nearby ones. Applied
to every event it shifts each event's d_L posterior by a redshift-dependent amount and so
biases H0 by an amount that does not shrink with N. `RedshiftBinnedPrior` holds
p(iota | z, detected) in redshift bins (`Z_EDGES`), from the same per-node weights as the
pooled prior (`jaxsiren.analysis.rates.joint_rates`), and analyses each event with its
own bin's prior. Finer bins tend to the continuous conditional; a bin holding less than
`MIN_BIN_WEIGHT` of the joint events takes the pooled prior (too few sources for a table).
"""

import dataclasses

import numpy as np

from jaxsiren.sirens.distance_errors import distance_error
from jaxsiren.sirens.priors import DistanceError, PriorTable, TabulatedPrior

Z_EDGES = (0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.65, 0.8, 1.0, 1.3, 1.7, 2.2, 3.0, np.inf)
"""Redshift bin edges of `RedshiftBinnedPrior` (narrower where the prior changes fastest)."""
MIN_BIN_WEIGHT = 1e-3
"""Joint-event weight below which a bin takes the pooled prior."""


def redshift_bin(z, xp=np):
    """Index of each redshift's bin in `Z_EDGES` (0 .. len(Z_EDGES) - 2); ``xp=jnp`` inside
    a trace."""
    edges = xp.asarray(Z_EDGES)
    return xp.clip(xp.searchsorted(edges, xp.asarray(z), side="right") - 1, 0, len(Z_EDGES) - 2)


@dataclasses.dataclass(frozen=True, eq=False)
class RedshiftBinnedPrior:
    """p(iota | z, detected): one `TabulatedPrior` per redshift bin (module docstring)."""

    priors: tuple[TabulatedPrior, ...]
    """The prior of each bin of `Z_EDGES` (the pooled one where the bin is nearly empty)."""
    weights: np.ndarray
    """Fraction of the joint events in each bin."""
    mean_iota_deg: np.ndarray
    """Mean inclination [deg] of the joint events in each bin (nan-free: 0 where empty)."""
    pooled: TabulatedPrior

    @classmethod
    def from_node_sums(cls, iota, node_sums, pooled: TabulatedPrior) -> "RedshiftBinnedPrior":
        """From per-bin weighted sums of P_GW P_GRB at the inclination nodes `iota` [rad]
        ((K, n) for K bins; the isotropic sin(iota) is applied here, as for the pooled one)."""
        iota, sums = np.asarray(iota), np.asarray(node_sums)
        if sums.shape != (len(Z_EDGES) - 1, iota.shape[0]):
            raise ValueError(f"node_sums must be ({len(Z_EDGES) - 1}, {iota.shape[0]}), got {sums.shape}")
        density = np.sin(iota) * sums
        total = density.sum(-1)
        weights = total / total.sum() if total.sum() > 0 else np.zeros_like(total)
        use = weights >= MIN_BIN_WEIGHT
        priors = tuple(
            TabulatedPrior.from_density(iota, d) if ok else pooled for d, ok in zip(density, use, strict=True)
        )
        mean = np.where(total > 0, (density * iota).sum(-1) / np.where(total > 0, total, 1.0), 0.0)
        return cls(priors=priors, weights=weights, mean_iota_deg=np.degrees(mean), pooled=pooled)

    def log_density_at(self, iota, z) -> np.ndarray:
        """ln p(iota | z) (normalised on [0, pi/2]) at inclinations `iota` [rad] (..., m) of
        events at redshifts `z` (...): the bins' densities interpolated linearly in z between
        bin centres (constant beyond the outermost), the continuous conditional the bins
        step through."""
        iota, z = np.asarray(iota, float), np.asarray(z, float)
        grid = np.asarray(self.pooled.iota)
        dens = []
        for p in self.priors:
            d = np.exp(np.asarray(p.log_density))
            dens.append(d / np.trapezoid(d, grid))
        dens = np.asarray(dens)  # (K, n)
        edges = np.asarray(Z_EDGES)
        top = np.where(np.isfinite(edges[1:]), edges[1:], edges[:-1] + 1.0)
        centres = 0.5 * (edges[:-1] + top)
        k = np.clip(np.searchsorted(centres, z, side="right") - 1, 0, len(centres) - 2)
        t = np.clip((z - centres[k]) / (centres[k + 1] - centres[k]), 0.0, 1.0)
        at = np.stack([np.interp(iota, grid, d) for d in dens])  # (K, ..., m)
        lo = np.take_along_axis(np.moveaxis(at, 0, -1), k[..., None, None], -1)[..., 0]
        hi = np.take_along_axis(np.moveaxis(at, 0, -1), (k + 1)[..., None, None], -1)[..., 0]
        mix = (1.0 - t[..., None]) * lo + t[..., None] * hi
        return np.log(np.maximum(mix, 1e-300))

    def table(self) -> PriorTable:
        """The bins' priors as one `PriorTable`, row k for bin k (`redshift_bin`)."""
        return PriorTable.stack(self.priors)

    def distance_error(self, fim, dl, v, z, method: str = "posterior", **kw) -> DistanceError:
        """`distance_error` of each event with its redshift bin's prior (one batched call
        on `table`); `method` and the keywords (``distance_prior``, ``devices``, ...) as there."""
        return distance_error(fim, dl, v, self.table(), method, prior_index=redshift_bin(z), **kw)


__all__ = ["MIN_BIN_WEIGHT", "Z_EDGES", "RedshiftBinnedPrior", "redshift_bin"]
