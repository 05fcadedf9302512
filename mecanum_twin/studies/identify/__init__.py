"""Identifying the plant's parameters from logs (issue 18; docs/calibration.md): the fit file (:mod:`.spec`), the
solver over a given residual with the batched Jacobian (:mod:`.solve`), the identifiability analysis
(:mod:`.identifiability`) and what a result writes (:mod:`.outputs`: identified.toml, identify.json's parameter
part, report.md's tables).

The residual is a function of a list of parameter vectors (one batch) in, a list of weighted residual vectors
out. :mod:`.run` builds it from the replay over the logs' pieces (``identify_logs``, the library call of the
``identify`` command, :mod:`.command`).
"""
from mecanum_twin.studies.identify.identifiability import Analysis, Identification, analyze, identify, intervals
from mecanum_twin.studies.identify.solve import FitResult, Residual, ResidualError, fit, jacobian, params_residual
from mecanum_twin.studies.identify.spec import (FD_SCHEME, FD_STEP, FITTABLE, FitError, FitParam, FitSpec, load_fit,
    parse_fit, signal_weights, weighted_residual)

__all__ = ["Analysis", "Identification", "analyze", "identify", "intervals", "FitResult", "Residual",
           "ResidualError", "fit", "jacobian", "params_residual", "FD_SCHEME", "FD_STEP", "FITTABLE", "FitError",
           "FitParam", "FitSpec", "load_fit", "parse_fit", "signal_weights", "weighted_residual"]
