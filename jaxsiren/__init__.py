"""jaxsiren: differentiable gravitational-wave standard-siren forecasts in JAX.

The library never switches on float64 itself; entry points that need it (SNR, Fisher
inversions, catalogs) raise with the one line to add:
``jax.config.update("jax_enable_x64", True)``.
"""

from jaxsiren import assemble, constants, counterpart
from jaxsiren import network as network_module
from jaxsiren.catalog import Catalog, read_catalog, simulate_catalog, write_catalog
from jaxsiren.config import Configuration, load_configuration, preset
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
from jaxsiren.design import Design, Forecast, PopulationSample, forecast, population_sample
from jaxsiren.detectors import (
    Detector,
    antenna_pattern,
    cosmic_explorer,
    detector_tensor,
    et_triangle,
    position,
)
from jaxsiren.fisher import Inverse, MarginalFisher, fisher_matrix, invert_fisher, marginal_fisher
from jaxsiren.gp import fit_gp, hubble_from_distances, reconstruct
from jaxsiren.inference import cosmology_fisher, fisher_sigmas, sample_posterior
from jaxsiren.network import Network, network, snr, whitened_strain
from jaxsiren.population import FiducialSFR, HopkinsSFR, KistlerSFR, Population
from jaxsiren.priors import (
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
from jaxsiren.psd import NoiseCurve, load_noise_curve, noise_curve
from jaxsiren.rates import GWSelection, JointRates, gw_selection, joint_rates
from jaxsiren.stream import StreamedCatalog, open_stream, stream_catalog
from jaxsiren.waveform import (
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
