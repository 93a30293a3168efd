"""Chapter 6's failure causes: why a failed trial failed, read against the grasp envelope.

A failed trial's cause comes from the true grasp-point error when servoing ended, as
eval.json stores it per trial: ``xy_error`` (the horizontal distance) and ``z_error``
(> 0: the gripper is too high).  Each error is divided by its tolerance; z is asymmetric,
a z_error > 0 is compared with the tolerance above the grasp point and one < 0 with the
tolerance below it.  The error furthest beyond its tolerance (the larger ratio, at least
1) names the cause, "xy" or "z"; a failure with both errors inside is "other".

Where the tolerances come from.  The reference is the simulated gripper's grasp envelope
measured in the same run (``reap.ch6.envelope``, envelope.json): how far from the grasp
point servoing may end and the replayed manipulation still pick the mushroom, read per
direction (x-y at the grasp height, z above and below on the axis).
`tolerances_from_envelope` turns that record into `FailureTolerances`; Table 6.2 and the
findings re-read every evaluation's causes against it (`relabel_causes`) before counting.

The cause an evaluation writes into eval.json when a trial ends is provisional: it is
labelled before (and without) the envelope, against the fixed `PROVISIONAL` thresholds
(x-y 10 mm, z 4 mm either way).  Nothing reported counts those labels.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

CAUSES = ("xy", "z", "other")
XY_TOLERANCE = 0.010  # m, the provisional x-y threshold (see the module docstring)
Z_TOLERANCE = 0.004  # m, the provisional z threshold, above and below alike

# envelope.json's tolerance keys: (key, its grid_limits_mm key, name)
_REACHES = (("xy_mm", "dxy", "x-y"), ("z_above_mm", "z_above", "z above"), ("z_below_mm", "z_below", "z below"))


@dataclass(frozen=True)
class FailureTolerances:
    """How far (m) the grasp-point error may go before it explains a failure, and where that came from.

    ``xy``: horizontal radius; ``z_above``: how far too high; ``z_below``: how far too low
    (a positive distance).
    """

    xy: float
    z_above: float
    z_below: float
    source: str

    def __post_init__(self) -> None:
        for name in ("xy", "z_above", "z_below"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"FailureTolerances.{name} must be a finite distance >= 0 (m), not {value!r}")

    @property
    def provisional(self) -> bool:
        """Whether these are the fixed thresholds of evaluation time rather than a measured envelope."""
        return self == PROVISIONAL

    def as_record(self) -> dict:
        """As eval records and tables hold them: millimetres and the source."""
        return {
            "xy_mm": round(self.xy * 1e3, 9),
            "z_above_mm": round(self.z_above * 1e3, 9),
            "z_below_mm": round(self.z_below * 1e3, 9),
            "source": self.source,
        }

    def describe(self) -> str:
        """The thresholds in words, e.g. "x–y beyond 16 mm, z more than 4 mm too high or 6 mm too low"."""
        return (
            f"x–y beyond {self.xy * 1e3:g} mm, z more than {self.z_above * 1e3:g} mm too high "
            f"or {self.z_below * 1e3:g} mm too low"
        )


PROVISIONAL = FailureTolerances(
    XY_TOLERANCE,
    Z_TOLERANCE,
    Z_TOLERANCE,
    "fixed provisional thresholds of evaluation time (reap.ch6.causes.PROVISIONAL), no grasp envelope read",
)


def tolerances_from_envelope(record: Mapping, path: str | os.PathLike = "envelope.json") -> FailureTolerances:
    """The failure tolerances an envelope.json record's ``tolerances`` hold (``path`` names it in errors).

    A reach of None (not even the ideal grasp held) is an error: no cause can be read
    against an envelope that holds nowhere.  A reach at the grid's limit means the gripper
    never failed inside the grid in that direction: the limit is used, and ``source`` says
    it is a lower bound.
    """
    tol = record.get("tolerances") if isinstance(record, Mapping) else None
    if not isinstance(tol, Mapping):
        raise ValueError(f"{path}: not a grasp-envelope record (it has no 'tolerances')")
    missing = [key for key in [k for k, _, _ in _REACHES] + ["grid_limits_mm"] if key not in tol]
    if missing:
        raise ValueError(f"{path}: the envelope's tolerances lack {', '.join(missing)}")
    threshold = tol.get("threshold")
    holding = f"at least {float(threshold):.0%} of trials succeeding" if threshold is not None else "its threshold"
    values, bounds = {}, []
    for key, limit_key, name in _REACHES:
        reach, limit = tol[key], tol["grid_limits_mm"][limit_key]
        if reach is None:
            raise ValueError(
                f"{path}: the grasp envelope holds nowhere, not even at the ideal grasp ({name} reach is None: fewer "
                f"than {holding} with no offset), so no failure cause can be read against it"
            )
        reach = float(reach)
        if limit is not None and reach >= float(limit):
            reach = float(limit)
            bounds.append(f"{name} held to the grid's edge, {reach:g} mm: a lower bound")
        values[key] = reach * 1e-3
    notes = "; ".join([f"a reach holds with {holding}", *bounds])
    source = f"grasp envelope {os.fspath(path)} ({notes})"
    return FailureTolerances(values["xy_mm"], values["z_above_mm"], values["z_below_mm"], source)


def load_tolerances(path: str | os.PathLike) -> FailureTolerances:
    """`tolerances_from_envelope` of the envelope.json at ``path``."""
    try:
        with open(path, encoding="utf-8") as fh:
            record = json.load(fh)
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not a JSON grasp-envelope record ({err})") from err
    return tolerances_from_envelope(record, path)


def _ratio(error: float, tolerance: float) -> float:
    if tolerance > 0:
        return error / tolerance
    return math.inf if error > 0 else 0.0


def classify_failure(
    success: bool, xy_error: float, z_error: float, tolerances: FailureTolerances = PROVISIONAL
) -> str | None:
    """None for a success; else "xy", "z" or "other" against ``tolerances`` (see the module docstring).

    ``xy_error`` and ``z_error`` in m, z_error > 0 too high.  The default, `PROVISIONAL`,
    is the label of evaluation time only.
    """
    if success:
        return None
    z = float(z_error)
    ratios = {
        "xy": _ratio(abs(float(xy_error)), tolerances.xy),
        "z": _ratio(z, tolerances.z_above) if z > 0 else _ratio(-z, tolerances.z_below),
    }
    cause = max(ratios, key=ratios.get)
    return cause if ratios[cause] >= 1.0 else "other"


def count_causes(trials: Iterable[Mapping]) -> dict[str, int]:
    """{cause: how many of ``trials`` failed of it}, every cause of CAUSES present (successes count for none)."""
    causes = [t["cause"] for t in trials]
    return {c: causes.count(c) for c in CAUSES}


def relabel_causes(record: Mapping, tolerances: FailureTolerances) -> dict:
    """A copy of a chapter-6 eval record (approach or baseline) with every failed trial's cause
    re-read from its stored ``xy_error`` and ``z_error`` against ``tolerances``.

    ``trial_results[i]["cause"]``, ``causes_per_trial`` and the ``causes`` counts follow;
    ``cause_tolerances`` records the tolerances used.  The record itself is not changed.
    """
    out = dict(record)
    trials = record.get("trial_results")
    if trials is not None:
        where = record.get("_path") or f"{record.get('variant', 'a chapter-6')} eval record"
        relabelled = []
        for i, trial in enumerate(trials):
            trial = dict(trial)
            if trial.get("success"):
                trial["cause"] = None
            else:
                if trial.get("xy_error") is None or trial.get("z_error") is None:
                    raise ValueError(
                        f"{where}: trial_results[{i}] failed but holds no xy_error and z_error to read its cause from"
                    )
                trial["cause"] = classify_failure(False, trial["xy_error"], trial["z_error"], tolerances)
            relabelled.append(trial)
        out["trial_results"] = relabelled
        if "causes_per_trial" in record:
            out["causes_per_trial"] = [t["cause"] for t in relabelled]
        if "causes" in record:
            out["causes"] = count_causes(relabelled)
    out["cause_tolerances"] = tolerances.as_record()
    return out
