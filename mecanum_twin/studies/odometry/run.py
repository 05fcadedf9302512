"""``mecanum-twin odometry``'s work (docs/calibration.md, "Odometry from encoders and a pose"): the full and the
plain calibration of one log, their slip figures, the validation on a held-out log, and the two files it writes:
``odometry.toml`` (a ``[plant_params]`` table of ``r``, ``l_1``, ``l_2`` that ``run``/``replay --params`` read,
and an ``[odometry]`` table of the factors, which ``replay --kinematic --params`` reads) and ``odometry.json``."""
from __future__ import annotations

from pathlib import Path

from mecanum_twin.io.files import atomic_write, toml_value, write_json
from mecanum_twin.io.logfile import Log
from mecanum_twin.logs.kinematic import ODOMETRY_OPTIONS, Odometry
from mecanum_twin.model.params import Params
from mecanum_twin.studies.odometry.fit import FULL, MAX_OFFSET_S, PLAIN, WINDOW_S, calibrate, slip_figures, validate

TARGET_RATIO = 3.0      # the calibrated odometry's held-out errors at least this many times below the nominal's


def calibrate_log(log: Log, nominal: Params, holdout: Log | None = None, *, window: float = WINDOW_S,
                  max_offset: float = MAX_OFFSET_S, counts_per_turn: int | None = None) -> dict:
    """The full and the plain fit of ``log`` from ``nominal``, their slip figures on it and, with ``holdout``, the
    three models' errors there with the targets checked: the report (``odometry.json``), its fits kept under
    ``"_models"`` (the :class:`~mecanum_twin.logs.kinematic.Odometry` objects, not written)."""
    full = calibrate(log, nominal, FULL, window=window, max_offset=max_offset)
    plain = calibrate(log, nominal, PLAIN, window=window, max_offset=max_offset)
    models = {"nominal": Odometry(nominal), "plain": plain.odometry, "full": full.odometry}
    report = {"nominal": {"r": nominal.r, "l_1 + l_2": nominal.l_1 + nominal.l_2},
              "full": full.summary(nominal, counts_per_turn), "plain": plain.summary(nominal),
              "window_s": window,
              "slip": {name: slip_figures(log, models[name], window, max_offset) for name in ("nominal", "full")},
              "fit_log_errors": validate(log, models)}
    if holdout is not None:
        errs = validate(holdout, models)
        n, p, f = errs["nominal"], errs["plain"], errs["full"]
        report["holdout"] = {
            "errors": errs,
            "targets": {
                "rms_ratio_nominal_over_full": n["position_rms"] / f["position_rms"],
                "end_ratio_nominal_over_full": n["position_end"] / f["position_end"],
                "ratio_required": TARGET_RATIO,
                "full_at_most_plain": f["position_rms"] <= p["position_rms"] and f["position_end"] <= p["position_end"],
            }}
        t = report["holdout"]["targets"]
        t["met"] = bool(t["rms_ratio_nominal_over_full"] >= TARGET_RATIO
                        and t["end_ratio_nominal_over_full"] >= TARGET_RATIO and t["full_at_most_plain"])
    report["_models"] = models
    return report


def odometry_toml(odo: Odometry, source: str) -> str:
    """odometry.toml's text (module doc)."""
    p = odo.params
    lines = [f"# the odometry calibrated from {source} (mecanum-twin odometry; docs/calibration.md)",
             "# r: the mean of the four wheels' rolling radii; l_1, l_2: the fitted l_1 + l_2 in the nominal ratio",
             "[plant_params]", f"r = {toml_value(p.r)}", f"l_1 = {toml_value(p.l_1)}", f"l_2 = {toml_value(p.l_2)}",
             "", "[odometry]"]
    for name, v in odo.factors().items():
        lines.append(f"{name} = {toml_value(list(v) if isinstance(v, tuple) else v)}   # {ODOMETRY_OPTIONS[name].doc}")
    return "\n".join(lines) + "\n"


def write_outputs(out: Path, report: dict, source: str) -> list[Path]:
    """odometry.toml and odometry.json in ``out``: the paths."""
    models = report["_models"]
    atomic_write(out / "odometry.toml", odometry_toml(models["full"], source))
    write_json(out / "odometry.json", {k: v for k, v in report.items() if k != "_models"})
    return [out / "odometry.toml", out / "odometry.json"]
