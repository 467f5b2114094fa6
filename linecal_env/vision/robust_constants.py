"""Constants of the robust statistics, shared by the numpy code and the compiled kernels
(:mod:`linecal_env.vision._kernels`, which must not import the modules that dispatch to it)."""

from __future__ import annotations

TUKEY_C = 4.685  # biweight tuning constant: 95 % efficiency for Gaussian residuals
MAD_TO_SIGMA = 1.4826  # median absolute deviation -> sigma of a Gaussian
