"""The full Fisher marginalised onto (d_L, v): Schur complement with nuisance priors (issue 11 part 2)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsiren as js
from jaxsiren._compile import jit
from jaxsiren.gw import fisher

WRT = js.PARAMETER_NAMES  # tc, phic, mc, eta, theta, phi, psi, v, dl


@pytest.fixture(scope="module")
def loud(cosmo):
    # A loud, inclined event (rho ~ 300 on ET+CE): well conditioned in all nine parameters.
    ev = js.SourceParams(mc=1.2 * 1.05, eta=0.24, dl=js.luminosity_distance(cosmo, 0.05), theta=1.1, phi=2.3,
                         psi=0.4, v=0.5, tc=2000.0, phic=0.7)  # fmt: skip
    net = js.network("ET+CE", n_freq=41)
    return ev, net, js.fisher_matrix(ev, net, WRT)


def test_schur_complement_is_the_block_of_the_inverse(loud):
    _, _, fim = loud
    m = js.marginal_fisher(fim, WRT, keep=("dl", "v"))
    assert not bool(m.ill_conditioned)
    cov = np.linalg.inv(np.asarray(fim, dtype=np.float64))
    idx = [WRT.index("dl"), WRT.index("v")]
    block = cov[np.ix_(idx, idx)]
    # Relative to each entry's scale: the 9x9 inverse loses ~log10(cond) ~ 6 digits.
    np.testing.assert_allclose(np.linalg.inv(np.asarray(m.fim)), block, rtol=1e-6)


def test_zero_and_infinite_widths(loud):
    _, _, fim = loud
    nuisance = [p for p in WRT if p not in ("dl", "v")]
    known = js.marginal_fisher(fim, WRT, prior={p: 0.0 for p in nuisance})
    # All nuisances known exactly: the paper's (d_L, v) block, exactly.
    idx = jnp.array([WRT.index("dl"), WRT.index("v")])
    np.testing.assert_array_equal(np.asarray(known.fim), np.asarray(fim)[np.ix_(idx, idx)])
    free = js.marginal_fisher(fim, WRT, prior={p: np.inf for p in nuisance})
    plain = js.marginal_fisher(fim, WRT)
    np.testing.assert_array_equal(np.asarray(free.fim), np.asarray(plain.fim))
    # A finite prior lies between: more information than none, less than knowing.
    mid = js.marginal_fisher(fim, WRT, prior={"tc": 1e-3, "theta": 1e-3, "phi": 1e-3})
    s = lambda m: np.sqrt(np.linalg.inv(np.asarray(m.fim))[0, 0])  # noqa: E731
    assert s(known) < s(mid) < s(plain)


def test_marginal_sigma_dl_against_finite_differences(loud):
    ev, net, fim = loud
    # Independent: central differences of the whitened strains (steps as in
    # test_fisher.py: phase changes ~1e-4..1e-3 rad, far above round-off) and numpy's inverse.
    x0 = fisher.parameter_values(ev, WRT)
    steps = jnp.array([1e-7, 1e-6, 1e-8 * float(ev.mc), 1e-8, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6 * float(ev.dl)])

    @jit  # one program for the 18 evaluations, not ~4,000 eager operations each
    def strains(x):
        return js.whitened_strain(fisher.with_parameters(ev, WRT, x), net).reshape(-1)

    cols = [(strains(x0 + jnp.zeros(9).at[i].set(steps[i])) - strains(x0 - jnp.zeros(9).at[i].set(steps[i])))
            / (2 * steps[i]) for i in range(9)]  # fmt: skip
    jac = np.asarray(jnp.stack(cols, -1))
    fd = np.real(jac.conj().T @ jac)
    sigma_fd = np.sqrt(np.linalg.inv(fd)[WRT.index("dl"), WRT.index("dl")])
    m = js.marginal_fisher(fim, WRT)
    sigma = np.sqrt(np.linalg.inv(np.asarray(m.fim))[0, 0])
    # The FD Fisher agrees to ~1e-5 of the diagonal; marginalising amplifies that by the
    # conditioning of the nuisance block (cond ~ 1e6 scaled): 1e-3 relative.
    assert sigma == pytest.approx(sigma_fd, rel=1e-3)
    err = js.distance_error(m.fim, ev.dl, ev.v, js.FaceOnPrior(0.05))
    assert np.isfinite(float(err.sigma))


def test_only_degeneracies_that_reach_the_kept_parameters_are_flagged():
    # phi_c and psi enter a face-on signal only through one combination: a singular
    # nuisance block (condition beyond 1e12) that d_L does not see is not flagged, and the
    # result is the kept block itself, finite.
    f = np.diag([1.0, 1.0, 4.0, 9.0])
    f[0, 1] = f[1, 0] = 1.0  # (a, b) perfectly degenerate
    m = js.marginal_fisher(jnp.asarray(f), ("a", "b", "dl", "v"), keep=("dl", "v"))
    assert float(m.condition) > 1e12 and not bool(m.ill_conditioned)
    np.testing.assert_allclose(np.asarray(m.fim), f[2:, 2:], rtol=1e-12)
    # A nearly degenerate pair (lambda_min = 1e-13, above the pseudo-inverse's cut at 1e-14
    # of the largest) that carries half of d_L's information: an error of FISHER_ROUNDOFF
    # x lambda_max (1e-15 x 2) on lambda_min moves F_dd by c^2 eps lambda_max / lambda^2 =
    # 0.04, and the marginal F_dd is 4 - c^2 / lambda = 2: 0.02 of itself; flagged.
    delta = 1e-13
    g = np.diag([1.0, 1.0, 4.0, 9.0])
    g[0, 1] = g[1, 0] = 1.0 - delta
    x = np.sqrt(delta)  # coupling c = sqrt(2) x along (1, -1)/sqrt(2): c^2 / lambda = 2
    g[0, 2], g[1, 2] = x, -x
    g[2, 0], g[2, 1] = x, -x
    m = js.marginal_fisher(jnp.asarray(g), ("a", "b", "dl", "v"), keep=("dl", "v"))
    assert bool(m.ill_conditioned)
    assert float(m.sensitivity) == pytest.approx(0.02, rel=1e-3)
    assert np.all(np.isfinite(np.asarray(m.fim)))
    with pytest.raises(ValueError, match="keep must name"):
        js.marginal_fisher(jnp.asarray(f), ("a", "b", "dl", "v"), keep=("mc",))
    with pytest.raises(ValueError, match="prior width of a"):
        js.marginal_fisher(jnp.asarray(f), ("a", "b", "dl", "v"), prior={"a": -1.0})


def test_no_information_has_a_finite_gradient(loud):
    # An event no detector saw (all off under a duty cycle) has a zero Fisher matrix: its
    # marginal is 0, and the gradient through it is finite (a zero matrix's degenerate
    # eigenvalues would make eigh's NaN), while the loud event's is unchanged.
    _, _, fim = loud
    both = jnp.stack([jnp.zeros_like(fim), fim])

    def total(f):
        return jnp.sum(js.marginal_fisher(f, WRT, keep=("dl", "v")).fim)

    m = js.marginal_fisher(both, WRT, keep=("dl", "v"))
    np.testing.assert_array_equal(np.asarray(m.fim[0]), 0.0)
    grad = jax.grad(total)(both)
    assert np.all(np.isfinite(np.asarray(grad)))
    np.testing.assert_allclose(np.asarray(grad[1]), np.asarray(jax.grad(total)(fim)), rtol=1e-12)


def test_the_flag_marks_what_round_off_moves():
    # Independent of the flag's derivation: the same events with the parameters in the
    # reverse order give the same matrix up to round-off, so where sigma_dL differs by
    # more than 1e-3 between the two orders the result is round-off, and must be flagged;
    # where it is not flagged the two agree to 1e-3. B is near face-on (the psi-phi_c
    # degeneracy): 39 of its first 100 events flagged, against 98 by the old condition.
    from jaxsiren.study import pipeline

    cfg = js.preset("B").replace(n_events=48)
    cat = pipeline.simulate(cfg)
    ev = jax.tree.map(np.asarray, cat.params)
    net = pipeline.network_of(cfg)
    rev = tuple(reversed(WRT))
    prior = pipeline.priors_of(cfg)[0]
    keep, nuisance = ("dl", "v"), {"theta": 0.0, "phi": 0.0}
    m = js.marginal_fisher(js.fisher_matrix(ev, net, WRT), WRT, keep, nuisance)
    m_rev = js.marginal_fisher(js.fisher_matrix(ev, net, rev), rev, keep, nuisance)
    s, s_rev = (np.asarray(js.distance_error(x.fim, ev.dl, ev.v, prior).sigma) for x in (m, m_rev))
    moved = np.abs(s / s_rev - 1) > 1e-3
    flagged = np.asarray(m.ill_conditioned)
    assert np.all(flagged[moved]) and 0 < flagged.sum() < flagged.size
