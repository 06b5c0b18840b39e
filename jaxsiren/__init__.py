"""jaxsiren: differentiable gravitational-wave standard-siren forecasts in JAX.

The library never switches on float64 itself; entry points that need it (SNR, Fisher
inversions, catalogs) raise with the one line to add:
``jax.config.update("jax_enable_x64", True)``.

Layout, in the order data flows (each imports only from those before it; the
import-linter contracts in pyproject.toml hold this): `constants`; `cosmology` and
`gw` (noise, detectors, waveform, network, Fisher); `sirens` (priors, counterparts,
populations, catalogs, streams); `analysis` (inference, GP, joint rates); `study`
(configurations, design, the paper's pipeline and report); `cli` (the command).
Private helpers: `_checks`, `_chunks` (batching and sharding), `_compile`, `_io`,
`_quadrature`.
"""

from jaxsiren import constants
from jaxsiren.analysis.gp import fit_gp, hubble_from_distances, reconstruct
from jaxsiren.analysis.inference import cosmology_fisher, fisher_sigmas, sample_posterior
from jaxsiren.analysis.rates import GWSelection, JointRates, gw_selection, joint_rates
from jaxsiren.cosmology import (
    Cosmology,
    FlatLambdaCDM,
    FlatW0WaCDM,
    age,
    comoving_distance,
    cosmic_time,
    differential_comoving_volume,
    hubble_parameter,
    lookback_time,
    luminosity_distance,
    redshift_at_time,
)
from jaxsiren.gw import network as network_module
from jaxsiren.gw.detectors import (
    Detector,
    antenna_pattern,
    cosmic_explorer,
    detector_tensor,
    et_triangle,
    position,
)
from jaxsiren.gw.fisher import Inverse, MarginalFisher, fisher_matrix, invert_fisher, marginal_fisher
from jaxsiren.gw.network import Network, network, snr, whitened_strain
from jaxsiren.gw.psd import NoiseCurve, load_noise_curve, noise_curve
from jaxsiren.gw.waveform import (
    PARAMETER_NAMES,
    SOURCE_FIELDS,
    SourceParams,
    f_lso,
    pn_phase,
    strain,
    strain_envelope,
    strain_phase,
    time_to_merger,
)
from jaxsiren.sirens import counterpart
from jaxsiren.sirens.catalog import Catalog, read_catalog, simulate_catalog, write_catalog
from jaxsiren.sirens.population import FiducialSFR, HopkinsSFR, KistlerSFR, Population
from jaxsiren.sirens.priors import (
    DistanceError,
    FaceOnPrior,
    FlatPrior,
    JetPrior,
    MeasuredVPrior,
    Prior,
    TabulatedPrior,
    distance_error,
    lensing_error,
    sigma_dl_0,
    total_error,
)
from jaxsiren.sirens.stream import StreamedCatalog, open_stream, stream_catalog
from jaxsiren.study import assemble
from jaxsiren.study.config import Configuration, load_configuration, preset
from jaxsiren.study.design import (
    Design,
    Forecast,
    PopulationSample,
    forecast,
    forecast_gradient,
    population_sample,
)

__version__ = "0.1.0"

__all__ = [
    "GWSelection",
    "JointRates",
    "TabulatedPrior",
    "counterpart",
    "gw_selection",
    "joint_rates",
    "MarginalFisher",
    "marginal_fisher",
    "Design",
    "Forecast",
    "PopulationSample",
    "assemble",
    "forecast",
    "forecast_gradient",
    "population_sample",
    "Catalog",
    "Configuration",
    "FiducialSFR",
    "HopkinsSFR",
    "KistlerSFR",
    "Population",
    "cosmology_fisher",
    "fisher_sigmas",
    "fit_gp",
    "hubble_from_distances",
    "load_configuration",
    "preset",
    "read_catalog",
    "reconstruct",
    "sample_posterior",
    "simulate_catalog",
    "stream_catalog",
    "open_stream",
    "StreamedCatalog",
    "write_catalog",
    "DistanceError",
    "FaceOnPrior",
    "FlatPrior",
    "Inverse",
    "JetPrior",
    "MeasuredVPrior",
    "Prior",
    "distance_error",
    "fisher_matrix",
    "invert_fisher",
    "lensing_error",
    "sigma_dl_0",
    "total_error",
    "PARAMETER_NAMES",
    "SOURCE_FIELDS",
    "Cosmology",
    "Detector",
    "FlatLambdaCDM",
    "FlatW0WaCDM",
    "Network",
    "NoiseCurve",
    "SourceParams",
    "age",
    "antenna_pattern",
    "comoving_distance",
    "constants",
    "cosmic_explorer",
    "cosmic_time",
    "detector_tensor",
    "differential_comoving_volume",
    "et_triangle",
    "f_lso",
    "hubble_parameter",
    "load_noise_curve",
    "lookback_time",
    "luminosity_distance",
    "network",
    "network_module",
    "noise_curve",
    "pn_phase",
    "position",
    "redshift_at_time",
    "snr",
    "strain",
    "strain_envelope",
    "strain_phase",
    "time_to_merger",
    "whitened_strain",
]
