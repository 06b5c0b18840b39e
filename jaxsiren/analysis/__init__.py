"""Cosmology from sirens: Lambda-CDM Fisher forecasts and NUTS posteriors (`inference`),
Gaussian-process H(z) (`gp`), and joint GW + GRB rates with the years a target
sigma(H0)/H0 needs (`rates`)."""
