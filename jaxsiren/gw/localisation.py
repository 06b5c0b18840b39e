r"""Sky localisation from the Fisher matrix: the area of the cl credible region.

With the other parameters marginalised, the posterior of the direction is Gaussian in
$(\theta, \phi)$ with covariance $C$ (the inverse of the Schur complement of the Fisher
matrix onto the two angles). On the sphere its cl credible region is an ellipse of area

$\Omega_{cl} = -2\pi \ln(1 - cl)\, |\sin\theta| \sqrt{C_{\theta\theta} C_{\phi\phi} - C_{\theta\phi}^2}$

(Barack & Cutler 2004, PRD 69, 082005, for cl = 1 - 1/e; any level by the chi-squared
quantile of two degrees of freedom, $-2\ln(1 - cl)$), the form GWFAST and
gwbench report. theta is the polar angle of the source direction, as in `SourceParams`.
"""

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from jaxsiren._checks import is_concrete, require_x64
from jaxsiren._chunks import as_input
from jaxsiren._compile import jit
from jaxsiren.gw.fisher import marginal_fisher
from jaxsiren.gw.waveform import SourceParams

SKY = ("theta", "phi")
SQ_DEG_PER_SR = (180.0 / np.pi) ** 2


def sky_area(
    fim: Float[ArrayLike, "*n k k"],
    params: SourceParams,
    wrt: tuple[str, ...],
    prior: dict[str, float] | None = None,
    cl: float = 0.9,
) -> Float[Array, "*n"]:
    """Area [deg^2] of each event's `cl` credible sky region, from its Fisher matrix over `wrt`.

    `fim` is a Fisher matrix over `wrt` (any order) holding "theta" and "phi", e.g.
    ``fisher_matrix(params, net, ALL_PARAMETERS)``; `params` the events (their theta [rad]).
    Every other parameter of `wrt` is marginalised with the Gaussian priors `prior` of
    `marginal_fisher` (0: known; absent or inf: free). Batched over the events and
    differentiable in `fim` and `params`. Where the (theta, phi) block carries no
    information (singular, e.g. a source with no signal, or not positive definite) the
    area is +inf, never NaN; a concrete `fim` that is not finite and symmetric is refused.
    """
    require_x64("jaxsiren.sky_area")
    wrt = tuple(wrt)
    missing = [p for p in SKY if p not in wrt]
    if missing:
        raise ValueError(f"sky_area needs a Fisher matrix over theta and phi; wrt {wrt} lacks {missing}")
    if not 0.0 < cl < 1.0:
        raise ValueError(f"cl must lie in (0, 1), got {cl!r}")
    fim = as_input(fim)
    if fim.shape[-2:] != (len(wrt), len(wrt)):
        raise ValueError(f"fim must end in ({len(wrt)}, {len(wrt)}) for wrt {wrt}, got shape {fim.shape}")
    if is_concrete(fim):
        a = np.asarray(fim)
        if not np.all(np.isfinite(a)):
            raise ValueError("fim must be finite (a Fisher matrix); it holds inf or NaN")
        scale = np.sqrt(np.abs(np.diagonal(a, axis1=-2, axis2=-1)))
        outer = np.maximum(scale[..., :, None] * scale[..., None, :], 1e-300)
        asym = np.abs(a - np.swapaxes(a, -1, -2)) / outer
        if np.any(asym > 1e-8):
            raise ValueError("fim must be symmetric (a Fisher matrix); |F - F^T| exceeds 1e-8 of its scale")
    sky = marginal_fisher(fim, wrt, SKY, prior).fim
    return _area(sky, jnp.asarray(params.theta), -2.0 * np.log1p(-cl))


@jit
def _area(sky, theta, chi2_quantile):
    """pi chi2_quantile |sin theta| / sqrt(det F_sky) [deg^2], +inf where det F_sky <= 0."""
    det = sky[..., 0, 0] * sky[..., 1, 1] - sky[..., 0, 1] ** 2
    # Relative to the diagonal: a determinant at round-off of the product is no information;
    # one that is not positive definite (negative diagonal) localises nothing either.
    ok = (det > 1e-12 * jnp.abs(sky[..., 0, 0] * sky[..., 1, 1])) & (sky[..., 0, 0] > 0)
    root = jnp.sqrt(jnp.where(ok, det, 1.0))
    area = jnp.pi * chi2_quantile * jnp.abs(jnp.sin(theta)) / root * SQ_DEG_PER_SR
    return jnp.where(ok, area, jnp.inf)


def area_fraction_below(area_deg2, limits=(1.0, 10.0, 100.0)) -> dict[str, float]:
    """Fraction of events whose area [deg^2] is below each limit, keyed by the limit."""
    a = np.asarray(area_deg2)
    return {f"{x:g}": float(np.mean(a < x)) for x in limits}


__all__ = ["SKY", "area_fraction_below", "sky_area"]
