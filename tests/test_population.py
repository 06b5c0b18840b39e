import importlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate, optimize, stats

import jaxsiren as js
from jaxsiren.constants import HUBBLE_TIME_GYR_KM_S_MPC

population = importlib.import_module("jaxsiren.sirens.population")

H0, OM = 67.8, 0.308


def test_sfr_values():
    # physics_facts.md 2.1: fiducial SFR(0, 1, 2, 5, 10) in Msun/yr/Mpc^3.
    sfr = population.FiducialSFR()
    np.testing.assert_allclose(
        sfr(jnp.array([0.0, 1, 2, 5, 10])), [0.019679, 0.094455, 0.178, 0.042378, 0.002452], atol=6e-7
    )
    # Overflow-safe: finite and positive far beyond the table.
    assert bool(jnp.all(jnp.isfinite(sfr(jnp.array([300.0, 1e3]))))) and float(sfr(1e3)) >= 0.0
    # Kistler and Hopkins against their formulas written out directly.
    z = np.array([0.3, 2.0, 7.0])
    k = ((1 + z) ** -34 + ((1 + z) / 5160) ** 3 + ((1 + z) / 11.5) ** 25) ** -0.1
    np.testing.assert_allclose(population.KistlerSFR()(z), k, rtol=1e-12)
    hop = population.HopkinsSFR()
    assert float(hop(0.5) / hop(0.0)) == pytest.approx(1.5**3.44, rel=1e-12)
    # Continuous at the breaks.
    for b in (0.97, 4.48):
        assert float(hop(b - 1e-9)) == pytest.approx(float(hop(b + 1e-9)), rel=1e-7)


def scipy_merger_rate(z):
    """R_m(z) with scipy: quad over t_d, z_f(t) by brentq on the closed-form LCDM age."""
    ol = 1 - OM
    th = HUBBLE_TIME_GYR_KM_S_MPC / H0

    def age(zz):
        return 2 * th / (3 * np.sqrt(ol)) * np.arcsinh(np.sqrt(ol / OM) * (1 + zz) ** -1.5)

    def z_of_t(t):
        return optimize.brentq(lambda zz: age(zz) - t, -0.5, 1e4, xtol=1e-13, rtol=1e-14)

    sfr = population.FiducialSFR()
    tz = age(z)

    def integrand(u):
        return float(sfr(z_of_t(tz - np.exp(u))))

    upper = np.log(tz - age(100.0))
    val = integrate.quad(integrand, np.log(0.02), upper, epsrel=1e-10, limit=200)[0]
    return val / np.log(th / 0.02)


@pytest.mark.parametrize("z", [0.0, 1.0, 3.0, 6.0])
def test_merger_rate_against_scipy(cosmo, z):
    # The delay convolution, independently: quad + brentq on the closed-form age. Our
    # 256-node Gauss-Legendre and the 4096-point z(t) table agree to 1e-6.
    ours = float(population.merger_rate(cosmo, population.Population(), z))
    assert ours == pytest.approx(scipy_merger_rate(z), rel=1e-6)


def test_merger_rate_published(cosmo):
    # physics_facts.md 2.2: R_m(0) = 0.033062 (P_d normalised on [t_min, t_H]), peak z = 1.65.
    pop = population.Population()
    assert float(population.merger_rate(cosmo, pop, 0.0)) == pytest.approx(0.033062, abs=1e-6)
    z = jnp.linspace(0.0, 4.0, 401)
    assert float(z[jnp.argmax(population.merger_rate(cosmo, pop, z))]) == pytest.approx(1.65, abs=0.011)


@pytest.mark.parametrize("sfr, peak", [("fiducial", 1.55), ("kistler", 1.12), ("hopkins", 1.07)])
def test_redshift_distribution_peaks(cosmo, sfr, peak):
    # physics_facts.md 2.1 and 2.3 (same convention, computed there); grid step 0.0025.
    table = population.redshift_table(cosmo, population.Population(sfr=population.SFR_MODELS[sfr]()))
    assert float(table.z[jnp.argmax(table.pdf)]) == pytest.approx(peak, abs=0.01)
    assert float(table.cdf[-1]) == 1.0 and bool(jnp.all(jnp.diff(table.cdf) >= 0))


def test_hopkins_sfr_differentiable_in_its_breaks():
    # The breaks are fields of a pytree a user may fit: the gradient through the pieces and
    # the continuity constants equals a central difference. Step 1e-5 on a break of ~1:
    # truncation ~h^2 times the third derivative ~1e-10, rounding ~1e-16/1e-5 = 1e-11
    # relative; tolerance 1e-7.
    def log_sfr(b0, z=1.5):
        return jnp.log(population.HopkinsSFR(breaks=(b0, 4.48))(z))

    h = 1e-5
    fd = (log_sfr(0.97 + h) - log_sfr(0.97 - h)) / (2 * h)
    assert float(jax.grad(log_sfr)(0.97)) == pytest.approx(float(fd), rel=1e-7)


def test_fiducial_density_values(cosmo):
    table = population.redshift_table(cosmo, population.Population())
    # physics_facts.md 2.3: P(1) = 0.3394, P(3) = 0.1670, int_5^10 P = 0.022.
    assert float(jnp.interp(1.0, table.z, table.pdf)) == pytest.approx(0.3394, abs=2e-4)
    assert float(jnp.interp(3.0, table.z, table.pdf)) == pytest.approx(0.1670, abs=2e-4)
    assert 1 - float(jnp.interp(5.0, table.z, table.cdf)) == pytest.approx(0.022, abs=1e-3)


@pytest.fixture(scope="module")
def draws(cosmo):
    pop = population.Population()
    table = population.redshift_table(cosmo, pop)
    src = population.draw_sources(
        jax.random.key(11), jnp.arange(20_000), table, pop, js.FaceOnPrior(0.05), cosmo
    )
    return pop, table, src


def test_sampler_follows_p_of_z(draws):
    # KS test against the tabulated CDF; with 2e4 draws a correct sampler fails at p < 1e-3
    # once in a thousand seeds.
    _, table, src = draws
    cdf = lambda x: np.interp(x, np.asarray(table.z), np.asarray(table.cdf))  # noqa: E731
    assert stats.kstest(np.asarray(src.z), cdf).pvalue > 1e-3


def test_sampled_parameters(draws, cosmo):
    pop, _, src = draws
    p = src.params
    # Isotropic sky, uniform psi, tc over a sidereal day, v = 1 - |N(0, 0.05)|.
    assert stats.kstest(np.cos(np.asarray(p.theta)), "uniform", args=(-1, 2)).pvalue > 1e-3
    assert stats.kstest(np.asarray(p.psi), "uniform", args=(0, np.pi)).pvalue > 1e-3
    assert stats.kstest(1 - np.asarray(p.v), "halfnorm", args=(0, 0.05)).pvalue > 1e-3
    assert float(jnp.max(p.tc)) < js.constants.SIDEREAL_DAY_S
    np.testing.assert_allclose(p.dl, js.luminosity_distance(cosmo, src.z), rtol=1e-14)
    # Source-frame chirp mass of N(1.33, 0.09) pairs: mean 1.33 * 2^(-1/5) to < 1%.
    mc_src = np.asarray(p.mc / (1 + src.z))
    assert np.mean(mc_src) == pytest.approx(1.33 * 2**-0.2, rel=0.01)


def test_determinism_independent_of_batching(draws, cosmo):
    pop, table, src = draws
    # The batch of 20,000 ran as five blocks of DRAW_BLOCK = 4096 (the last padded); these
    # run as one padded block each, so every source sits at another place in its block and
    # in its chunk of 256. Each is the same, to the last bit, wherever it was computed.
    for lo, n in ((5120, 512), (1001, 300)):
        idx = jnp.arange(lo, lo + n)
        part = population.draw_sources(jax.random.key(11), idx, table, pop, js.FaceOnPrior(0.05), cosmo)
        whole = jax.tree.map(lambda x, lo=lo, n=n: x[lo : lo + n], src)
        for a, b in zip(jax.tree.leaves(part), jax.tree.leaves(whole), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_jet_prior_samples():
    keys = jax.random.split(jax.random.key(0), 20_000)
    v = jax.vmap(js.JetPrior(0.0775).sample)(keys)
    assert stats.kstest(np.arccos(np.asarray(v)), "halfnorm", args=(0, 0.0775)).pvalue > 1e-3


def test_population_validation():
    with pytest.raises(ValueError, match="mass_std"):
        population.Population(mass_std=-0.1)
    with pytest.raises(ValueError, match="z_max"):
        population.Population(z_max=50.0)


def test_spins_and_tides_are_drawn_beside_the_paper_sources(draws, cosmo):
    pop, table, src = draws
    spun = population.Population(spin_max=0.05, lambda_14=190.0)
    idx = jnp.arange(4096)
    got = population.draw_sources(jax.random.key(11), idx, table, spun, js.FaceOnPrior(0.05), cosmo)
    # The paper's fields are the sources without spins, bit for bit (spins from their own key).
    for f in js.SOURCE_FIELDS[:9]:
        np.testing.assert_array_equal(getattr(got.params, f), np.asarray(getattr(src.params, f))[:4096])
    assert all(getattr(src.params, f) is None for f in ("chi1", "chi2", "lambda1", "lambda2"))
    chi = np.concatenate([np.asarray(got.params.chi1), np.asarray(got.params.chi2)])
    # Uniform on [-0.05, 0.05]: KS (fails at p < 1e-3 once in a thousand seeds).
    assert stats.kstest(chi, "uniform", args=(-0.05, 0.1)).pvalue > 1e-3
    # Lambda = 190 (1.4/m)^6 of the source-frame masses, the heavier body first.
    p = got.params
    m = np.asarray(p.mc) / (1 + np.asarray(got.z)) * np.asarray(p.eta) ** -0.6
    delta = np.sqrt(1 - 4 * np.asarray(p.eta))
    m1, m2 = m * (1 + delta) / 2, m * (1 - delta) / 2
    np.testing.assert_allclose(p.lambda1, 190.0 * (1.4 / m1) ** 6, rtol=1e-12)
    np.testing.assert_allclose(p.lambda2, 190.0 * (1.4 / m2) ** 6, rtol=1e-12)
    assert np.all(np.asarray(p.lambda1) <= np.asarray(p.lambda2))
    with pytest.raises(ValueError, match="spin_max"):
        population.Population(spin_max=1.5)
    with pytest.raises(ValueError, match="lambda_14"):
        population.Population(lambda_14=-1.0)
