r"""Cosmology from a catalog of sirens: Fisher forecasts by jacfwd and blackjax NUTS (paper Sec. 3.3).

Data: redshifts z_n (known from the counterpart), mock distances d_obs,n and their errors
sigma_n. Likelihood $\ln L = -\frac12 \sum_n [(d_{obs,n} - d_L(z_n; p))/\sigma_n]^2$.

* `cosmology_fisher`: $\Gamma_{ij} = \sum_n \partial_i d_L(z_n) \partial_j d_L(z_n)/\sigma_n^2$, the
  derivatives by ``jax.jacfwd`` of `jaxsiren.cosmology.luminosity_distance` with respect to
  any fields of the cosmology pytree (H0, Om; w0, wa for `FlatW0WaCDM`).
* `sample_posterior`: NUTS (blackjax) with Stan's window adaptation, flat priors on a box
  (default H0 in [20, 150] km/s/Mpc, Om in [0.01, 0.99], w0 in [-3, 1], wa in [-5, 5]),
  started from the maximum posterior found with optimistix, several chains by vmap, with
  rank-normalised split R-hat and ESS from blackjax.diagnostics.
* `selection=` in both (a `jaxsiren.analysis.redshift_selection.RedshiftSelection`): a GW +
  GRB-selected sample's likelihood gains sum_n ln p(z_n | detected, theta), normalised by
  the selection alpha(theta) (that module's docstring).
"""

import functools
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxsiren._checks import require_x64
from jaxsiren._chunks import as_traced
from jaxsiren._compile import jit
from jaxsiren.constants import C_KM_S
from jaxsiren.cosmology import Cosmology, luminosity_distance
from jaxsiren.gw.fisher import invert_fisher
from jaxsiren.sirens.catalog import Catalog
from jaxsiren.sirens.error_budget import total_error


def _blackjax():
    """blackjax, imported on first use: importing it starts JAX's backend, which must wait
    until an entry point has had the chance to call `jax.distributed.initialize`."""
    import blackjax
    import blackjax.adaptation.base

    return blackjax


PRIOR_BOUNDS = {"H0": (20.0, 150.0), "Om": (0.01, 0.99), "w0": (-3.0, 1.0), "wa": (-5.0, 5.0)}
RHAT_MAX = 1.01


def cosmology_values(cosmo: Cosmology, names: tuple[str, ...]) -> jax.Array:
    return jnp.stack([jnp.asarray(getattr(cosmo, n), dtype=float) for n in names])


def with_values(cosmo: Cosmology, names: tuple[str, ...], values) -> Cosmology:
    return eqx.tree_at(
        lambda c: tuple(getattr(c, n) for n in names), cosmo, tuple(values[i] for i in range(len(names)))
    )


def _check_names(cosmo, names):
    names = tuple(names)
    missing = [n for n in names if not hasattr(cosmo, n)]
    if missing or not names:
        raise ValueError(f"parameters {missing or names} are not fields of {type(cosmo).__name__}")
    return names


def cosmology_fisher(cosmo: Cosmology, z, sigma, params=("H0", "Om"), *, selection=None) -> jax.Array:
    """Fisher matrix (k, k) of distance data at redshifts `z` with errors `sigma` [Mpc].

    `selection` (a `jaxsiren.analysis.redshift_selection.RedshiftSelection`): add the
    expected information of the events' redshifts in a sample so selected,
    ``selection.fisher(cosmo, params, len(z))``."""
    require_x64("jaxsiren.cosmology_fisher")
    names = _check_names(cosmo, params)
    fim = _cosmology_fisher(as_traced(cosmo), z, sigma, names)
    if selection is not None:
        fim = fim + selection.fisher(cosmo, names, int(np.shape(z)[0]))
    return fim


@jit
def _cosmology_fisher(cosmo, z, sigma, names):
    # One compiled program per catalog size and parameter set (names are static).
    z, sigma = jnp.asarray(z, dtype=float), jnp.asarray(sigma, dtype=float)
    jac = jax.jacfwd(lambda p: luminosity_distance(with_values(cosmo, names, p), z))(
        cosmology_values(cosmo, names)
    )
    return jnp.einsum("ni,nj,n->ij", jac, jac, 1.0 / sigma**2)


def fisher_sigmas(cosmo: Cosmology, z, sigma, params=("H0", "Om")) -> jax.Array:
    """1-sigma marginal errors from `cosmology_fisher`, in the parameters' units."""
    inv = invert_fisher(cosmology_fisher(cosmo, z, sigma, params))
    return jnp.sqrt(jnp.diagonal(inv.cov))


class SubsetErrors(eqx.Module):
    """Errors for random subsets of the catalog (paper Fig. lcdm error)."""

    sizes: np.ndarray
    """Number of events in each subset, (n_sizes,)."""
    sigmas: np.ndarray
    """Marginal errors (n_resample, n_sizes, k); resample 0 is one draw as in the paper."""
    names: tuple[str, ...] = eqx.field(static=True)


def subset_errors(
    key, cosmo, z, sigma, sizes=tuple(range(100, 1001, 100)), n_resample=200, params=("H0", "Om")
):
    """Fisher errors for `n_resample` random subsets of each size (without replacement)."""
    names = _check_names(cosmo, params)
    sizes = tuple(int(n) for n in sizes)
    if max(sizes) > np.shape(z)[0]:
        raise ValueError(f"subset sizes up to {max(sizes)} but the catalog has {np.shape(z)[0]} events")
    sig = _subset_sigmas(key, as_traced(cosmo), z, sigma, sizes, int(n_resample), names)
    return SubsetErrors(sizes=np.asarray(sizes), sigmas=np.asarray(sig), names=names)


@jit
def _subset_sigmas(key, cosmo, z, sigma, sizes, n_resample, names):
    z, sigma = jnp.asarray(z, dtype=float), jnp.asarray(sigma, dtype=float)
    jac = jax.jacfwd(lambda p: luminosity_distance(with_values(cosmo, names, p), z))(
        cosmology_values(cosmo, names)
    )
    contrib = jnp.einsum("ni,nj,n->nij", jac, jac, 1.0 / sigma**2)  # per-event Fisher terms

    def one(k):
        perm = jax.random.permutation(k, z.shape[0])
        # A subset of size N is the first N of a permutation: the Fisher matrix of a
        # subset is a sum of per-event terms, so a cumulative sum gives every size.
        cum = jnp.cumsum(contrib[perm], axis=0)[jnp.asarray(sizes) - 1]
        return jnp.sqrt(jnp.diagonal(invert_fisher(cum).cov, axis1=-2, axis2=-1))

    return jax.vmap(one)(jax.random.split(key, n_resample))


def events_for_precision(sizes, rel_sigma, target=0.01):
    """Events needed for a relative error `target` from sigma ∝ N^(-1/2) fitted to (sizes, rel_sigma).

    `rel_sigma` may carry leading resample axes; returns the same leading shape.
    """
    sizes = np.asarray(sizes, dtype=float)
    log_a = np.mean(np.log(np.asarray(rel_sigma)) + 0.5 * np.log(sizes), axis=-1)
    return np.exp(2.0 * log_a) / target**2


# --- NUTS ---------------------------------------------------------------------------------


class Posterior(eqx.Module):
    """Chains and summaries of `sample_posterior`."""

    names: tuple[str, ...] = eqx.field(static=True)
    samples: np.ndarray
    """(n_chains, n_samples, k)."""
    mean: np.ndarray
    std: np.ndarray
    interval68: np.ndarray
    """(k, 2): 16th and 84th percentiles."""
    rhat: np.ndarray
    ess: np.ndarray
    divergences: int
    map_estimate: np.ndarray
    converged: bool
    """False if any R-hat exceeds RHAT_MAX: then the summaries must not be reported."""

    @classmethod
    def from_chains(cls, names, samples, divergences, map_estimate, *, stacklevel: int = 1) -> "Posterior":
        """Summaries of chains (n_chains, n_samples, k), whoever drew them: R-hat and ESS
        (blackjax), mean, std and the 68% interval of the pooled draws. Warns and sets
        ``converged=False`` if any R-hat > RHAT_MAX (the warning points `stacklevel`
        frames above the caller)."""
        names = tuple(names)
        samples = np.asarray(samples, dtype=float)
        if samples.ndim != 3 or samples.shape[0] < 2 or samples.shape[2] != len(names):
            raise ValueError(
                f"samples must be (n_chains >= 2, n_samples, {len(names)}), got shape {samples.shape}"
            )
        rhat, ess = (np.asarray(x) for x in _diagnostics(jnp.asarray(samples)))
        flat = samples.reshape(-1, len(names))
        converged = bool(np.all(rhat <= RHAT_MAX))
        if not converged:
            warnings.warn(
                f"NUTS did not converge: R-hat {dict(zip(names, np.round(rhat, 4), strict=True))} > "
                f"{RHAT_MAX}; do not report these summaries (Posterior.converged is False)",
                RuntimeWarning,
                stacklevel=stacklevel + 1,
            )
        return cls(
            names=names,
            samples=samples,
            mean=flat.mean(0),
            std=flat.std(0),
            interval68=np.percentile(flat, [16, 84], axis=0).T,
            rhat=rhat,
            ess=ess,
            divergences=int(np.sum(divergences)),
            map_estimate=np.asarray(map_estimate),
            converged=converged,
        )

    def to_arviz_dict(self) -> dict:
        """{"posterior": {name: (chain, draw)}} as accepted by ``arviz.from_dict``."""
        return {"posterior": {n: self.samples[..., i] for i, n in enumerate(self.names)}}


def write_chains(post: Posterior, path) -> None:
    """The chains as a .npz: one (chain, draw) array per parameter, plus rhat and ess.

    ``arviz.from_dict({"posterior": read_chains(path)})`` opens it (`read_chains`).
    """
    from jaxsiren._io import atomic_write

    arrays = {n: post.samples[..., i] for i, n in enumerate(post.names)}
    extra = {"_rhat": post.rhat, "_ess": post.ess, "_names": np.array(post.names)}
    atomic_write(path, lambda f: np.savez(f, **arrays, **extra))


def read_chains(path) -> dict:
    """{name: (chain, draw) array} from `write_chains`, the posterior group of arviz.from_dict."""
    with np.load(path, allow_pickle=False) as data:
        return {str(n): np.asarray(data[str(n)]) for n in data["_names"]}


class DistanceModel(eqx.Module):
    """A fast flat-cosmology d_L(z_n) at fixed redshifts: Gauss-Legendre between sorted z.

    ``model(cosmo)`` gives d_L at `z` [Mpc]. The comoving integral is accumulated over the
    intervals between consecutive sorted redshifts, each cut into pieces of at most
    `DISTANCE_MAX_STEP` in z, with `DISTANCE_NODES` nodes per piece: ~3.3 evaluations of
    E(z) per event for a 1,000-event catalog instead of 32 (a NUTS run takes half the
    time of 8 nodes per interval). Against scipy quad within 1e-12 relative for
    Omega_m from 0.2 to 0.99 and w0-wa cosmologies (tests/test_inference.py). Its arrays
    are pytree leaves, so a jitted sampler is reused for any catalog of one size.
    """

    z: jax.Array
    nodes: jax.Array
    weights: jax.Array
    ends: jax.Array
    """Per event, the index of the last piece below its redshift (into the running sum)."""

    def __call__(self, cosmo: Cosmology) -> jax.Array:
        chi = jnp.cumsum(jnp.sum(self.weights / cosmo.efunc(self.nodes), axis=-1))
        return (1.0 + self.z) * (C_KM_S / cosmo.H0) * chi[self.ends]


# 3-node Gauss-Legendre on pieces of at most 0.05 in z: the error per piece is
# h^7 (3!)^4 / (7 (6!)^3) f^(6) ~ 5e-7 h^7 f^(6) for f = 1/E(z); measured against scipy
# quad <= 8e-13 relative over z in (0, 20] (Omega_m = 0.99 the worst), while 4 nodes on
# 0.2 reach 1e-14 with 20% more evaluations for 1,000 events.
DISTANCE_NODES = 3
DISTANCE_MAX_STEP = 0.05


def distance_model(z) -> DistanceModel:
    """The `DistanceModel` of the redshifts `z` (> 0)."""
    z = np.asarray(z, dtype=float)
    order = np.argsort(z)
    lo = np.concatenate([[0.0], z[order][:-1]])
    gap = z[order] - lo
    pieces = np.maximum(1, np.ceil(gap / DISTANCE_MAX_STEP - 1e-9)).astype(int)
    # Piece j of interval i spans lo_i + gap_i * [j, j + 1] / pieces_i.
    first = np.repeat(np.cumsum(pieces) - pieces, pieces)
    j = np.arange(pieces.sum()) - first
    per = np.repeat(gap / pieces, pieces)
    a = np.repeat(lo, pieces) + per * j
    x, w = np.polynomial.legendre.leggauss(DISTANCE_NODES)
    ends = np.empty(len(z), dtype=int)
    ends[order] = np.cumsum(pieces) - 1
    nodes, weights = a[:, None] + per[:, None] * (x + 1) / 2, per[:, None] / 2 * w
    # N events make N pieces plus the splits of wide gaps (tens for 1,000 events). Padded
    # with weightless pieces to N + 256 k, k >= 1, so catalogs of one size share one
    # compiled sampler.
    splits = len(a) - len(z)
    pad = len(z) + 256 * max(1, -(-splits // 256)) - len(a)
    nodes = np.concatenate([nodes, np.ones((pad, DISTANCE_NODES))])
    weights = np.concatenate([weights, np.zeros((pad, DISTANCE_NODES))])
    return DistanceModel(
        z=jnp.asarray(z), nodes=jnp.asarray(nodes), weights=jnp.asarray(weights), ends=jnp.asarray(ends)
    )


def _log_posterior(values, cosmo, names, bounds, dl_fn, d_obs, sigma, selection=None):
    lo, hi = bounds[:, 0], bounds[:, 1]
    inside = jnp.all((values > lo) & (values < hi))
    safe = jnp.clip(values, lo, hi)  # finite gradients outside; the -inf rejects the point
    at = with_values(cosmo, names, safe)
    dl = dl_fn(at)
    log_l = -0.5 * jnp.sum(((d_obs - dl) / sigma) ** 2)
    if selection is not None:  # (RedshiftSelection, SelectedRedshifts)
        log_l = log_l + selection[0].log_likelihood(at, selection[1], dl)
    return jnp.where(inside, log_l, -jnp.inf)


def nuts_chains(logdensity, warm_keys, sample_keys, starts, n_warmup, n_samples, *, dense_mass, vectorized):
    """(positions (n_chains, n_samples, k), divergent flags) of NUTS chains: blackjax's
    window adaptation (`n_warmup` steps, a dense or diagonal mass matrix) from `starts`,
    then `n_samples` draws; one key of each of `warm_keys` and `sample_keys` per chain.
    `vectorized`: the chains as one vmap (lock-step), else one after another (lax.map)."""
    blackjax = _blackjax()
    warmup = blackjax.window_adaptation(
        blackjax.nuts,
        logdensity,
        is_mass_matrix_diagonal=not dense_mass,
        adaptation_info_fn=blackjax.adaptation.base.get_filter_adapt_info_fn(),
    )

    def run_chain(k_warm, k_samp, start):
        (state, params), _ = warmup.run(k_warm, start, num_steps=n_warmup)
        nuts = blackjax.nuts(logdensity, **params)

        def step(st, kk):
            st, info = nuts.step(kk, st)
            return st, (st.position, info.is_divergent)

        _, (pos, div) = jax.lax.scan(step, state, jax.random.split(k_samp, n_samples))
        return pos, div

    if vectorized:
        return jax.vmap(run_chain)(warm_keys, sample_keys, starts)
    return jax.lax.map(lambda a: run_chain(*a), (warm_keys, sample_keys, starts))


@jit  # with the CPU options: 2.9 -> 2.1 s to compile, 0.80 -> 0.58 s to run (fast run's sizes)
def _run_nuts(
    key, cosmo, bounds, dl_fn, d_obs, sigma, selection, *, names, n_chains, n_warmup, n_samples, vectorized
):
    import optimistix as optx  # here, not at import: 0.12 s of `import jaxsiren`

    logdensity = functools.partial(
        _log_posterior, cosmo=cosmo, names=names, bounds=bounds, dl_fn=dl_fn, d_obs=d_obs, sigma=sigma,
        selection=selection,
    )  # fmt: skip
    x0 = cosmology_values(cosmo, names)
    solver = optx.BFGS(rtol=1e-10, atol=1e-10)
    sol = optx.minimise(lambda x, _: -logdensity(x), solver, x0, max_steps=500, throw=False)
    x_map = jnp.where(jnp.isfinite(logdensity(sol.value)), sol.value, x0)
    k_init, k_chains = jax.random.split(key)
    # Starts spread around the maximum posterior by 1e-3 of each value.
    starts = x_map * (1.0 + 1e-3 * jax.random.normal(k_init, (n_chains, x0.shape[0])))
    keys = jax.vmap(jax.random.split)(jax.random.split(k_chains, n_chains))
    pos, div = nuts_chains(
        logdensity,
        keys[:, 0],
        keys[:, 1],
        starts,
        n_warmup,
        n_samples,
        dense_mass=True,
        vectorized=vectorized,
    )
    return pos, div, x_map


@jit(quick=True)
def _diagnostics(pos):
    """(R-hat, ESS) of chains (n_chains, n_samples, k): one program, not ~60 eager ones.

    Compiled without LLVM's optimisation passes: once per posterior, it compiles in 0.4
    instead of 0.8 s and runs in 36 instead of 22 ms (4 x 2,000 x 2 samples); R-hat is
    the same to the last bit, the ESS (its FFT) to 2e-15."""
    blackjax = _blackjax()
    return blackjax.rhat(pos, chain_axis=0, sample_axis=1), blackjax.ess(pos, chain_axis=0, sample_axis=1)


def sample_posterior(
    key,
    cosmo: Cosmology,
    z,
    d_obs,
    sigma,
    params=("H0", "Om"),
    *,
    bounds: dict | None = None,
    n_chains: int = 4,
    n_warmup: int = 1000,
    n_samples: int = 2000,
    chain_method: str = "sequential",
    selection=None,
) -> Posterior:
    """NUTS posterior of `params` of `cosmo` (its other fields fixed) given distance data.

    `selection` (a `jaxsiren.analysis.redshift_selection.RedshiftSelection`): the
    likelihood of a GW + GRB-selected sample gains the selection term
    sum_n ln p(z_n | detected, theta), whose normalisation is alpha(theta).
    `cosmo` sets the fiducial values (the optimiser's start) and the fixed parameters.
    Flat priors on `bounds` (default `PRIOR_BOUNDS`). `chain_method` is "sequential"
    (lax.map, the default: 2.7x faster in run time and 2.8x in ESS/s on this CPU,
    benchmarks/README.md) or "vectorized" (vmap, chains in lock-step: each step costs the
    longest trajectory; for accelerators).
    Warns and sets ``converged=False`` if any R-hat > 1.01.
    """
    require_x64("jaxsiren.sample_posterior")
    names = _check_names(cosmo, params)
    if chain_method not in ("vectorized", "sequential"):
        raise ValueError(f"chain_method must be 'vectorized' or 'sequential', got {chain_method!r}")
    if n_chains < 2:
        raise ValueError("R-hat needs n_chains >= 2")
    box = {**PRIOR_BOUNDS, **(bounds or {})}
    bounds_arr = jnp.asarray([box[n] for n in names], dtype=float)
    pos, div, x_map = _run_nuts(
        key,
        as_traced(cosmo),
        bounds_arr,
        distance_model(z),
        jnp.asarray(d_obs, dtype=float),
        jnp.asarray(sigma, dtype=float),
        None if selection is None else (selection, selection.events(z)),
        names=names,
        n_chains=int(n_chains),
        n_warmup=int(n_warmup),
        n_samples=int(n_samples),
        vectorized=chain_method == "vectorized",
    )
    return Posterior.from_chains(names, pos, div, x_map, stacklevel=2)


# --- Data from a catalog --------------------------------------------------------------------


def catalog_data(cat: Catalog, errors: str = "total"):
    """(z, d_obs, sigma) [Mpc] of a catalog for the cosmology fits.

    ``errors="total"``: the catalog's own mock distances and sigma_tot (instrumental with
    the prior, and the error budget's terms). ``errors="sigma0"``: the paper's comparison
    case, 2 d_L/rho in quadrature with the budget's terms (lensing alone in the paper's);
    the mock distances are redrawn with the same standard-normal deviates scaled to that
    error, so both cases share one noise realisation.
    """
    if errors == "total":
        return cat.z, cat.d_obs, cat.sigma_tot
    if errors == "sigma0":
        deviate = (cat.d_obs - cat.dl) / cat.sigma_tot
        s0 = np.asarray(total_error(cat.sigma_0, cat.sigma_lens, cat.sigma_pv, cat.sigma_redshift))
        return cat.z, cat.dl + s0 * deviate, s0
    raise ValueError(f"errors must be 'total' or 'sigma0', got {errors!r}")
