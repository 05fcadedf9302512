"""The pose measurement (Fig. 2's arrow from the robot to the observer): what the loop hands the observer and
the controller instead of the true pose. Batched: run i has its own noise, quantization, sample period, delay
and random stream.

Per run and control step ``k`` (docs/scenarios.md, ``[sensing]``):

1. every ``sample_every`` control periods a sample is taken: the true pose plus Gaussian noise
   (``noise_std`` per axis, seeded), rounded to the ``quantization`` step per axis (0: none);
2. between samples the last sample is held (zero-order hold);
3. the controller sees the held sample of ``delay_steps`` control periods ago (the first sample before that).

Noise is drawn in blocks of :data:`BLOCK` samples per run from the run's own generator, so a run's stream
does not depend on the batch it is in. The per-step arithmetic is compiled (mecanum_twin/blocks/sensing_kernels.py).

The wheel encoders (:func:`encoder_readings`) are what a log of the run records (``run --log-out``,
docs/logs.md); the closed loop never reads them (the paper's controller uses the pose only), so their keys
change no run's numbers. Per run, from the plant's wheel speeds ``w_k`` at ``t_k = k T``:

1. the wheel angle, integrated over each control period by the trapezoid rule from ``phi_0 = 0``, rounded
   to the nearest count of ``2 pi / encoder_counts_per_rev`` (0: an ideal encoder, not rounded);
2. the reported speed: ``tachometer``, the plant's speed at ``t_k``; or ``counts``, the difference of the
   counted angles over the last control period divided by ``T`` (none in row 0);
3. plus white Gaussian noise ``wheel_speed_noise_std``, from a generator of its own
   (``default_rng([seed, ENCODER_STREAM])``): the pose sensor's stream (``default_rng(seed)``) is untouched.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mecanum_twin.blocks import sensing_kernels as _k
from mecanum_twin.io.tomlfile import Option

BLOCK = 1000

# A scenario's [sensing] keys (docs/scenarios.md); sample_period becomes SensorSpec.sample_every
SENSING_OPTIONS = {
    "noise_std": Option("vector", (0.0, 0.0, 0.0), "standard deviation of white Gaussian noise on the measured "
                        "pose, drawn from seed", lo=0.0, unit="m, m, rad"),
    "quantization": Option("vector", (0.0, 0.0, 0.0), "resolution of the pose sensor per axis (0: continuous)",
                           lo=0.0, unit="m, m, rad"),
    "sample_period": Option("number", None, "the sensor samples every sample_period s (default: control_period); "
                            "a whole multiple of control_period", lo=0.0, lo_open=True, unit="s"),
    "delay_steps": Option("int", 0, "the observer and controller see the sample of delay_steps control periods "
                          "ago", lo=0, hi=1000),
    # the wheel encoders: what a log of the run records (run --log-out); the loop does not read them
    "encoder_counts_per_rev": Option("int", 0, "counts per wheel revolution of the wheel encoders; the logged "
                                     "angles are whole counts (0: an ideal encoder)", lo=0),
    "wheel_speed_noise_std": Option("number", 0.0, "standard deviation of white Gaussian noise on each logged "
                                    "wheel speed, drawn from seed (a stream of its own)", lo=0.0, unit="rad/s"),
    "wheel_speed_source": Option("choice", "tachometer", "the logged wheel speed: the plant's at the sample "
                                 "(tachometer) or the counted angle's difference over the last control period "
                                 "(counts)", choices=("tachometer", "counts")),
}
ENCODER_STREAM = 1       # the encoders' generator is default_rng([seed, ENCODER_STREAM]); the pose sensor's is
                         # default_rng(seed), which they leave untouched


@dataclass(frozen=True)
class SensorSpec:
    """One run's pose sensor."""

    noise_std: tuple = (0.0, 0.0, 0.0)       # [m, m, rad] standard deviation per axis
    quantization: tuple = (0.0, 0.0, 0.0)    # [m, m, rad] resolution per axis; 0 = continuous
    sample_every: int = 1                    # control periods between samples
    delay_steps: int = 0                     # control periods of transport delay
    # the wheel encoders (logged only; the pose sensor and the loop do not read them)
    encoder_counts_per_rev: int = 0          # 0 = an ideal encoder
    wheel_speed_noise_std: float = 0.0       # [rad/s]
    wheel_speed_source: str = "tachometer"   # or "counts"

    @property
    def ideal(self) -> bool:
        """The pose sensor gives the true pose (the encoders play no part: the loop never reads them)."""
        return (not any(self.noise_std) and not any(self.quantization) and self.sample_every == 1
                and self.delay_steps == 0)

    @property
    def encoder_ideal(self) -> bool:
        """The logged wheel speeds are the plant's and the angles unquantized."""
        return (self.encoder_counts_per_rev == 0 and self.wheel_speed_noise_std == 0
                and self.wheel_speed_source == "tachometer")


def encoder_readings(spec: SensorSpec, T: float, wheel_speed: np.ndarray, seed: int):
    """One run's encoders (module doc): ``(phi, w)``, each (n, 4), from the plant's wheel speeds (n, 4) [rad/s]
    at ``t_k = k T``. ``phi`` [rad] starts at 0; ``w`` [rad/s] is NaN in row 0 for ``counts``. The noise is the
    first ``4 n`` draws of the run's encoder stream, so a shorter (diverged) run's noise is a prefix of it."""
    ws = np.asarray(wheel_speed, float)
    n = len(ws)
    phi = np.zeros_like(ws)
    if n > 1:
        phi[1:] = np.cumsum(0.5 * T * (ws[:-1] + ws[1:]), axis=0)
    cpr = spec.encoder_counts_per_rev
    if cpr:
        res = 2 * np.pi / cpr
        phi = np.round(phi / res) * res + 0.0       # + 0.0: no -0.0
    if spec.wheel_speed_source == "counts":
        w = np.full_like(ws, np.nan)
        w[1:] = np.diff(phi, axis=0) / T
    else:
        w = ws.copy()
    if spec.wheel_speed_noise_std:
        rng = np.random.default_rng([seed, ENCODER_STREAM])
        w = w + spec.wheel_speed_noise_std * rng.standard_normal((n, 4))
    return phi, w


class PoseSensor:
    """B pose sensors. ``measure(q, k)`` maps the true poses (B, 3) at control step ``k`` to measurements.

    The arithmetic is the compiled :func:`~mecanum_twin.blocks.sensing_kernels.pose_measure` (its module docstring:
    the contract), called by :meth:`measure` and, with :meth:`kernel_args`, by a compiled chunk loop; the
    noise is drawn here in numpy, ahead (:meth:`ready`)."""

    def __init__(self, specs, seeds):
        self.specs = list(specs)
        self.noise = np.array([s.noise_std for s in self.specs], float).reshape(-1, 3)
        self.quant = np.array([s.quantization for s in self.specs], float).reshape(-1, 3)
        self.every = np.array([s.sample_every for s in self.specs], np.int64)
        self.delay = np.array([s.delay_steps for s in self.specs], np.int64)
        self.rngs = [np.random.default_rng(seed) for seed in seeds]
        self.noisy = bool(np.any(self.noise > 0))
        self.quantized = bool(np.any(self.quant > 0))
        self.ideal = all(s.ideal for s in self.specs)
        B = len(self.specs)
        flags = np.zeros(3, np.int64)
        flags[_k.S_IDEAL], flags[_k.S_NOISY], flags[_k.S_DELAYED] = self.ideal, self.noisy, self.delay.any()
        self._z = np.zeros((B, 2 * BLOCK if self.noisy else 0, 3))   # noise drawn ahead, from sample cnt[0]
        self._cnt = np.zeros(3, np.int64)
        hist = np.zeros((int(self.delay.max()) + 1 if B else 1, B, 3))
        self._args = (flags, self.noise, self.quant, self.every, self.delay, self._z, self._cnt,
                      np.zeros((B, 3)), hist)

    kernel = staticmethod(_k.pose_measure)

    def kernel_args(self) -> tuple:
        """``args`` of ``kernel(args, q, k, y)``: the sensor's own arrays, updated in place."""
        return self._args

    def measure(self, q: np.ndarray, k: int) -> np.ndarray:
        if self.ideal:
            return q
        q = np.ascontiguousarray(q, float)
        self.ready(1)
        y = np.empty(q.shape)
        _k.pose_measure(self._args, q, int(k), y)
        return y

    def ready(self, n: int) -> None:
        """Noise drawn ahead for at least ``n`` <= :data:`BLOCK` more steps: each noisy run's generator gives
        blocks of :data:`BLOCK` 3-vectors, in order, so its stream does not depend on the batch or on when the
        blocks are drawn."""
        if not self.noisy:
            return
        z, cnt = self._z, self._cnt
        j, end = int(cnt[0]), int(cnt[1])
        if end - j >= n:
            return
        if n > BLOCK:
            raise ValueError(f"PoseSensor.ready: at most {BLOCK} steps ahead, asked for {n}")
        z[:, :end - j] = z[:, j:end].copy()
        end -= j
        while end < n:
            for i, rng in enumerate(self.rngs):
                if self.noise[i].any():
                    z[i, end:end + BLOCK] = rng.standard_normal((BLOCK, 3))
            end += BLOCK
        cnt[0], cnt[1] = 0, end
