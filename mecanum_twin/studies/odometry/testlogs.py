"""Encoder-only logs made from a log the twin wrote (``run --log-out``): what a lab's robot without a voltage or a
command log would record, for the odometry benchmark and tests (docs/calibration.md, "Odometry from encoders
and a pose").

:func:`encoder_only` keeps every ``every``-th row, the time, the encoders' angles and the pose, and makes of them
what a lab's sensors report:

* the wheel angles: the twin's true angles (the log's ``phi``, which must be unquantized: ``[sensing]``'s
  ``encoder_counts_per_rev = 0``) delayed by ``time_offset`` (the angle logged at ``t`` is the wheel's at
  ``t - time_offset``, linear between the twin's rows, the first held), times ``encoder_scale`` per wheel (an
  encoder that counts ``encoder_scale_j`` times the turns its declared counts per turn say), counted in
  whole ticks of ``2 pi / counts_per_turn`` (0: not rounded); ``w`` is left out (the reader derives it);
* the pose: plus white Gaussian noise ``pose_noise`` (m, m, rad) from ``default_rng(seed)``;
* no voltage and no command; the metadata's provenance (the twin's parameters: the truth) left out, only
  ``robot`` and ``notes`` kept.
"""
from __future__ import annotations

import numpy as np

from mecanum_twin.io.logfile import Log, LogError


def encoder_only(log: Log, *, every: int = 1, time_offset: float = 0.0, encoder_scale=(1.0, 1.0, 1.0, 1.0),
                 counts_per_turn: int = 0, pose_noise=(0.0, 0.0, 0.0), seed: int = 0) -> Log:
    """The encoder-only log of the twin's ``log`` (module doc)."""
    if log.phi is None or log.pose is None:
        raise LogError("log: no phi or no pose; allowed: a log the twin wrote (run --log-out)")
    phi = np.stack([np.interp(log.t - time_offset, log.t, log.phi[:, j]) for j in range(4)], -1)
    phi = phi * np.asarray(encoder_scale, float)
    if counts_per_turn:
        res = 2 * np.pi / counts_per_turn
        phi = np.round(phi / res) * res + 0.0
    rows = np.arange(0, len(log.t), int(every))
    rng = np.random.default_rng(seed)
    pose = log.pose[rows] + np.asarray(pose_noise, float) * rng.standard_normal((len(rows), 3))
    meta = {k: log.metadata[k] for k in ("robot",) if k in log.metadata}
    meta["notes"] = (f"encoder-only log made from the twin's (every {int(every)} rows; encoders {time_offset:g} s "
                     f"late, scaled {list(encoder_scale)}, {counts_per_turn} counts per turn; pose noise "
                     f"{list(pose_noise)})")
    return Log(log.t[rows], phi=phi[rows], pose=pose, metadata=meta)
