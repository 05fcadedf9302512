"""Faults the fake robot injects (``live fake-robot --faults FILE``, docs/live.md "The fake robot"): a TOML file
of ``[[fault]]`` rows, each a ``kind`` at a ``time`` [s of the scenario]:

* ``payload``: ``mass`` kg added to what the robot carries (the plant's ``set_payload``, as a scenario's payload
  event);
* ``k_a``: wheel ``wheel``'s torque constant times ``factor`` (a motor losing torque: ``k_a_scale``);
* ``friction``: wheel ``wheel``'s viscous friction times ``factor`` (a roller or bearing dragging: ``k_v_scale``);
* ``slip``: wheel ``wheel`` slips: from then on its encoder turns ``ratio`` faster than its contact point moves
  over the floor (its speed and angle as the robot reports them; the chassis moves as before);
* ``grip``: wheel ``wheel``'s rollers grip the floor with Coulomb coefficient ``mu`` (``floor_friction`` is
  every roller's): below the floor's, the wheel slips on it and the chassis feels it (the twin plant only:
  its rollers' contacts take their own coefficient, MuJoCo's ``geom_priority``; the ideal plant rolls without
  slip).

``k_a`` and ``friction`` rebuild the plant with the changed parameters and carry its pose and velocity over
(the ideal plant's whole state; the twin's rollers start again from rolling without slip; a payload and the
grips before are kept).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mecanum_twin.io.tomlfile import InputError, Option, check_choice, check_declared, read_toml
from mecanum_twin.plants.base import Plant

KINDS = {
    "payload": {"mass": Option("number", None, "mass added", lo=0.0, lo_open=True, unit="kg", required=True)},
    "k_a": {"wheel": Option("int", None, "the wheel, 1..4 (eq. 4)", lo=1, hi=4, required=True),
            "factor": Option("number", None, "on the wheel's k_a", lo=0.0, lo_open=True, required=True)},
    "friction": {"wheel": Option("int", None, "the wheel, 1..4 (eq. 4)", lo=1, hi=4, required=True),
                 "factor": Option("number", None, "on the wheel's k_v", lo=0.0, lo_open=True, required=True)},
    "slip": {"wheel": Option("int", None, "the wheel, 1..4 (eq. 4)", lo=1, hi=4, required=True),
             "ratio": Option("number", None, "the encoder's speed over the ground speed, less one", lo=0.0,
                             lo_open=True, required=True)},
    "grip": {"wheel": Option("int", None, "the wheel, 1..4 (eq. 4)", lo=1, hi=4, required=True),
             "mu": Option("number", None, "the Coulomb coefficient of the wheel's rollers on the floor", lo=0.0,
                          lo_open=True, required=True)},
}
TWIN_ONLY = ("grip",)       # kinds the ideal plant cannot show
TIME = Option("number", None, "when the fault starts", lo=0.0, unit="s", required=True)


class FaultError(InputError):
    """A bad faults file: one line naming the file, the row and key, and what is allowed."""


@dataclass(frozen=True)
class Fault:
    kind: str
    time: float
    wheel: int = 0          # 1..4 (0: not a wheel's fault)
    value: float = 0.0      # mass, factor, ratio or mu

    def describe(self) -> str:
        what = {"payload": f"+{self.value:g} kg payload", "k_a": f"wheel {self.wheel} k_a x {self.value:g}",
                "friction": f"wheel {self.wheel} friction x {self.value:g}",
                "slip": f"wheel {self.wheel} slipping ({self.value:g})",
                "grip": f"wheel {self.wheel} rollers' floor friction {self.value:g}"}[self.kind]
        return f"{what} at {self.time:g} s"


def read_faults(path, duration: float, plant: str | None = None) -> list[Fault]:
    """The faults of the file at ``path``, sorted by time, each checked (a time within ``duration``; a kind the
    ``plant`` can show)."""
    src = str(path)
    raw, _ = read_toml(Path(path), FaultError, "faults file")
    if set(raw) - {"fault"}:
        raise FaultError(f"{src}: {sorted(set(raw) - {'fault'})[0]}: unknown key; allowed: [[fault]] rows")
    rows = raw.get("fault", [])
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise FaultError(f"{src}: fault: expected an array of tables ([[fault]])")
    out = []
    for i, row in enumerate(rows):
        key = f"fault[{i}]"
        kind = check_choice(FaultError, src, f"{key}.kind", row.get("kind"), list(KINDS))
        if kind in TWIN_ONLY and plant not in (None, "mujoco"):
            raise FaultError(f"{src}: {key}.kind: {kind} needs the twin plant (the ideal plant rolls without "
                             f"slip); allowed here: {', '.join(k for k in KINDS if k not in TWIN_ONLY)}")
        declared = {"time": Option(**{**dataclasses.asdict(TIME), "hi": duration}), **KINDS[kind]}
        got = check_declared(FaultError, src, key, {k: v for k, v in row.items() if k != "kind"}, declared,
                             f"a {kind} fault")
        for name, o in declared.items():
            if name not in got:
                raise FaultError(f"{src}: {key}.{name}: missing; required for a {kind} fault ({o.doc})")
        value = next(float(got[k]) for k in ("mass", "factor", "ratio", "mu") if k in got)
        out.append(Fault(kind, float(got["time"]), int(got.get("wheel", 0)), value))
    return sorted(out, key=lambda f: f.time)


class FaultedPlant(Plant):
    """A plant of one run whose parameters change at the faults' times (module doc): ``make(params)`` builds the
    plant for a set of parameters; the loop sees one plant throughout. The slip faults are the encoders':
    :func:`slipped_encoders`."""

    def __init__(self, make, params, faults: list[Fault]):
        self.make, self.faults = make, [f for f in faults if f.kind != "slip"]
        self.grips: list[Fault] = []
        self.inner = make(params)
        self.params = self.inner.params
        self.payload = float(params.payload_mass)
        self.engine_time_s = 0.0

    def reset(self, q, q_v) -> None:
        self.inner.reset(q, q_v)

    def step(self, U, t: float, dt: float, active=None) -> None:
        while self.faults and self.faults[0].time <= t + 1e-12:
            self._apply(self.faults.pop(0))
        self.inner.step(U, t, dt, active)

    def _apply(self, f: Fault) -> None:
        if f.kind == "payload":
            self.set_payload(np.array([self.payload + f.value]), np.array([True]))
            return
        if f.kind == "grip":
            self.grips.append(f)
            self._grip()
            return
        p = self.params[0]
        field = {"k_a": "k_a_scale", "friction": "k_v_scale"}[f.kind]
        scale = list(getattr(p, field))
        scale[f.wheel - 1] *= f.value
        q, q_v = self.inner.measure(), self.inner.info().q_v
        self.engine_time_s += float(getattr(self.inner, "engine_time_s", 0.0))
        self.inner.close()
        self.inner = self.make(dataclasses.replace(p, **{field: tuple(scale)}))
        self.params = self.inner.params
        self.inner.reset(q, q_v)
        self.inner.set_payload(np.array([self.payload]), np.array([True]))
        self._grip()

    def _grip(self) -> None:
        """The grips so far on the twin plant's models: each wheel's roller geoms (``wheel<i>_roller*``) take
        their coefficient, and the contact takes theirs over the floor's (``geom_priority``)."""
        if not self.grips:
            return
        import mujoco        # the twin plant's own library: only a grip fault needs it here
        for m in self.inner.models:
            names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(m.ngeom)]
            for f in self.grips:
                rollers = [g for g, name in enumerate(names) if name.startswith(f"wheel{f.wheel}_roller")]
                m.geom_friction[rollers, 0] = f.value
                m.geom_priority[rollers] = 1
        self.inner.batch.set_models(self.inner.models)

    def measure(self):
        return self.inner.measure()

    def info(self):
        return self.inner.info()

    def set_payload(self, mass, which) -> None:
        if which[0]:
            self.payload = float(mass[0])
        self.inner.set_payload(mass, which)

    def close(self) -> None:
        self.engine_time_s += float(getattr(self.inner, "engine_time_s", 0.0))
        self.inner.close()


def slipped_encoders(t: np.ndarray, phi: np.ndarray, w: np.ndarray, faults: list[Fault]):
    """The encoders' angles and speeds (n, 4) with each slip fault applied from its time on (module doc)."""
    phi, w = phi.copy(), w.copy()
    for f in faults:
        if f.kind != "slip":
            continue
        j, on = f.wheel - 1, t >= f.time
        if on.any():
            k = int(np.argmax(on))
            w[on, j] *= 1.0 + f.value
            phi[on, j] = phi[k, j] + (1.0 + f.value) * (phi[on, j] - phi[k, j])
    return phi, w
