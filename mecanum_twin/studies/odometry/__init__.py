"""The odometry calibration from a log of the wheels' encoders and an external pose (docs/calibration.md,
"Odometry from encoders and a pose"): :mod:`.fit` (the fit, its residual, the slip figures, the validation on a
held-out log), :mod:`.run` (the command's files), :mod:`.testlogs` (encoder-only logs made from the twin's)."""
from mecanum_twin.studies.odometry.fit import FULL, PLAIN, Fit, calibrate, slip_figures, validate

__all__ = ["FULL", "PLAIN", "Fit", "calibrate", "slip_figures", "validate"]
