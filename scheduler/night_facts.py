"""The facts of a night that someone acts on: what to enter, how good it is, can it be trusted.

The report's headline and its JSON (the terminal summary, :mod:`scheduler.night_summary`,
prints result.json, whose predicted accuracy is the same function of the same fit):
:func:`night_facts` reads the campaign store and the night's
across-set result (:func:`scheduler.factories.across_sets`, i.e.
:meth:`~linecal_env.identification.multi_set.MultiSetResult.to_json`) and returns a JSON-ready
dict:

- ``result`` — which fit the night's numbers come from: the joint fit of the consistent sets,
  the covariance-weighted mean of the sets' estimates, or the one set there is;
- ``joint_zero`` — the joint-zero corrections per controller axis (degrees, and encoder pulses
  when the robot config has ``pulses_per_degree``) with their std
  (:mod:`linecal_env.calibration.joint_zero`);
- ``accuracy`` — the predicted errors after correction, relative (between pose pairs: what
  `linecal validate` measures) and absolute, with what the parameters the night could not see
  cost (:mod:`linecal_env.calibration.predicted_accuracy`: the figures result.json holds);
- ``sets`` / ``rejections`` — each set's consistency test (χ², dof, p) and every rejected point
  and set in one list (:func:`rejections`, :func:`describe_rejection`);
- ``trust`` — a verdict (``trust``, ``caution``, ``do not use``) with the reasons behind it.

Units: degrees and mm (pulses for the pulse columns), as in the identification JSON.
"""

from __future__ import annotations

import json
import math
from typing import Any

from linecal_env.calibration.corrected_model import correct_robot
from linecal_env.calibration.joint_zero import JointZeroCorrections, joint_zero_corrections
from linecal_env.calibration.predicted_accuracy import predicted_accuracy as core_predicted_accuracy
from linecal_env.calibration.predicted_accuracy import worth_applying
from linecal_env.calibration.result_file import IdentifiedParameters, load_result_json_text
from linecal_env.identification.fitter import robot_from_json
from linecal_env.identification.result import STATUS_OK, STATUS_WEAK, WEAK_STD
from linecal_env.kinematic_errors import parameter_unit
from linecal_env.robot_config import load_robot
from linecal_env.robot_model import RobotModel
from scheduler.store import CampaignStore

TRUST, CAUTION, DO_NOT_USE = "trust", "caution", "do not use"
OK, WARN, BAD, INFO = "ok", "warn", "bad", "info"


# -- which result is the night's ----------------------------------------------------------


def night_result(results: dict[int, dict], across: dict | None) -> tuple[dict | None, str]:
    """The identification-result JSON the night's numbers come from, and what it is.

    The joint fit of the consistent sets when there is one; else the covariance-weighted mean
    of the sets' estimates (in the schema of an identification result); else, with one set,
    that set's own result. ``(None, why)`` when there is no usable result.
    """
    across = across or {}
    if isinstance(across.get("joint"), dict):
        accepted = ", ".join(map(str, across.get("accepted", [])))
        return across["joint"], f"joint fit of the consistent sets ({accepted})"
    params = across.get("parameters") or {}
    if params:
        robot = next((r.get("robot", "") for r in results.values() if r.get("robot")), "")
        fixed = sorted({n for r in results.values() for n in r.get("fixed", []) if n not in params})
        doc = {
            "method": across.get("method", "covariance-weighted mean"),
            "robot": robot,
            "estimates": {
                n: {"value": p["mean"], "std": p["std"], "unit": p.get("unit", parameter_unit(n)),
                    "status": _status(n, p["std"])}
                for n, p in params.items()
            },
            "fixed": fixed,
            "fixed_reasons": {n: next((r.get("fixed_reasons", {}).get(n, "") for r in results.values()), "")
                              for n in fixed},
            "correlation": across.get("correlation", {}),
            "converged": True,
        }
        accepted = ", ".join(map(str, across.get("accepted", [])))
        return doc, f"covariance-weighted mean of the consistent sets ({accepted})"
    if len(results) == 1:
        (set_id, only), = results.items()
        return only, f"set {set_id} alone (one set: no cross-check)"
    if not results:
        return None, "no set was identified"
    return None, str(across.get("note", "no across-set result"))


def _status(name: str, std: float | None) -> str:
    """``ok`` or ``weak`` (std coarser than 0.1° / 0.1 mm), as an identification result says it."""
    if std is None or not math.isfinite(std):
        return STATUS_WEAK
    return STATUS_WEAK if std > WEAK_STD[parameter_unit(name)] else STATUS_OK


def night_robot(results: dict[int, dict]) -> tuple[RobotModel | None, str]:
    """The robot model the sets were identified with, and where it came from.

    From a set's recorded fit inputs (the exact model of the campaign: tool, limits, pulses per
    degree) when there are any, else the shipped robot config the result names.
    """
    for _, r in sorted(results.items()):
        fitter = (r.get("fit_inputs") or {}).get("fitter") or {}
        if isinstance(fitter.get("robot"), dict):
            try:
                return robot_from_json(fitter["robot"]), "the model recorded with the sets' fit inputs"
            except (KeyError, TypeError, ValueError):
                continue
    name = next((r.get("robot") for _, r in sorted(results.items()) if r.get("robot")), None)
    if not name:
        return None, "no robot recorded with the results"
    try:
        return load_robot(name), f"the shipped robot config {name!r}"
    except (OSError, ValueError) as exc:
        return None, f"robot {name!r}: {exc}"


# -- joint zeros and predicted accuracy ----------------------------------------------------


def joint_zero_json(corrections: JointZeroCorrections) -> dict[str, Any]:
    """The per-axis corrections as JSON (degrees, pulses; None where not identified)."""
    return {
        "robot": corrections.robot,
        "meaning": "add to the angle the controller reports (pulses: add to the reported count; "
                   "a stored zero-position count decreases by it)",
        "pulses_note": corrections.pulses_note,
        "axes": [
            {
                "axis": f"J{a.axis}",
                "degrees": _num(a.degrees),
                "std_deg": _num(a.std_deg),
                "pulses": _num(a.pulses),
                "std_pulses": _num(a.std_pulses),
                "status": a.status,
                "parameters": list(a.parameters),
                "note": a.note,
            }
            for a in corrections.axes
        ],
    }


def predicted_accuracy(start: RobotModel, identified: IdentifiedParameters) -> dict[str, Any]:
    """The night's predicted accuracy after correction: the very figures result.json holds
    (:func:`linecal_env.calibration.predicted_accuracy.predicted_accuracy`, same poses and seed)."""
    return core_predicted_accuracy(start, identified).to_json()


# -- rejections, one list -------------------------------------------------------------------


def rejections(store: CampaignStore, across: dict | None) -> list[dict[str, Any]]:
    """Every rejected or unfinished set and every rejected point, in one list (set, then point).

    Items: ``kind`` (``set`` or ``point``), ``set``, ``line``/``roll``/``point`` (points only),
    ``status`` (``rejected``, ``aborted``, ``unfinished``, ``failed``), ``by`` (who rejected it:
    ``consistency test``, ``campaign``, ``identification``), ``reason`` and ``at``.
    """
    items: list[dict[str, Any]] = []
    for s in store.sets():
        if s["status"] != "done":
            status = "unfinished" if s["status"] == "running" else s["status"]
            items.append({"kind": "set", "set": int(s["id"]), "status": status, "by": "campaign",
                          "reason": s["reason"] or ("still running or interrupted" if status == "unfinished" else ""),
                          "at": s["finished_at"] or s["started_at"]})
    for key, reason in sorted(((across or {}).get("rejected") or {}).items(), key=lambda kv: int(kv[0])):
        own: dict[str, Any] = next((p for p in (across or {}).get("per_set", []) if str(p.get("set")) == str(key)), {})
        failed = bool(own.get("error")) and own.get("error") == reason
        items.append({"kind": "set", "set": int(key), "status": "failed" if failed else "rejected",
                      "by": "identification" if failed else "consistency test", "reason": reason, "at": None})
    for p in store.rejected_points():
        items.append({"kind": "point", "set": int(p["set_id"]), "line": int(p["line"]), "roll": float(p["roll"]),
                      "point": int(p["point"]), "status": "rejected", "by": "campaign", "reason": p["reason"],
                      "moves": p["moves"], "at": p["at"]})
    items.sort(key=lambda r: (r["set"], r["kind"] != "set", r.get("line", 0), r.get("roll", 0.0), r.get("point", 0)))
    return items


def rejection_where(item: dict[str, Any]) -> str:
    """``set 3`` or ``set 1, line 1, roll 90°, point 4``."""
    if item["kind"] == "set":
        return f"set {item['set']}"
    return f"set {item['set']}, line {item['line']}, roll {item['roll']:g}°, point {item['point']}"


def describe_rejection(item: dict[str, Any]) -> str:
    """One line for any item of :func:`rejections` (the same wording everywhere)."""
    return f"{rejection_where(item)} {item['status']} by the {item['by']}: {item['reason'] or 'no reason recorded'}"


# -- the facts -----------------------------------------------------------------------------


def _num(value: Any) -> float | None:
    if value is None:
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def set_tests(store: CampaignStore, across: dict | None) -> list[dict[str, Any]]:
    """Per set: status in the store, poses, its consistency test (χ², dof, p) and verdict."""
    by_set = {int(p["set"]): p for p in (across or {}).get("per_set", [])}
    threshold = (across or {}).get("false_rejection")
    rejected = {int(k) for k in ((across or {}).get("rejected") or {})}
    accepted = {int(k) for k in (across or {}).get("accepted", [])}
    counts: dict[int, int] = {}
    for p in store.poses():
        counts[int(p["set_id"])] = counts.get(int(p["set_id"]), 0) + 1
    out: list[dict[str, Any]] = []
    for s in store.sets():
        k = int(s["id"])
        t = by_set.get(k, {})
        if k in rejected:
            verdict = "rejected"
        elif k in accepted:
            verdict = "consistent" if t.get("dof") else "accepted (not tested)"
        else:
            verdict = "not in the across-set result"
        out.append({
            "set": k,
            "status": s["status"],
            "poses": counts.get(k, 0),
            "chi2": _num(t.get("chi2")),
            "dof": t.get("dof"),
            "p_value": _num(t.get("p_value")),
            "compared_with": t.get("compared_with", []),
            "threshold": threshold,
            "verdict": verdict,
            "reason": t.get("reason", "") or t.get("note", ""),
        })
    return out


def night_facts(store: CampaignStore, across: dict | None) -> dict[str, Any]:
    """The night's decision facts (see the module docstring), JSON-ready."""
    results = store.results()
    result, label = night_result(results, across)
    robot, robot_source = night_robot(results)
    facts: dict[str, Any] = {
        "result": {"source": label, "method": None if result is None else result.get("method")},
        "robot": {"name": None if robot is None else robot.name, "source": robot_source},
        "joint_zero": None,
        "accuracy": None,
        "weak": [],
        "held": {},
        "sets": set_tests(store, across),
        "rejections": rejections(store, across),
        "notes": [],
    }
    identified = None
    if result is not None:
        try:
            identified = load_result_json_text(json.dumps(result, allow_nan=False), label)
        except ValueError as exc:
            facts["notes"].append(f"the night's result cannot be applied: {exc}")
    if identified is not None:
        facts["weak"] = list(identified.weak)
        facts["held"] = dict(identified.held_reasons)
        if robot is None:
            facts["notes"].append(f"no joint-zero corrections or predicted accuracy: {robot_source}")
        else:
            try:
                facts["joint_zero"] = joint_zero_json(joint_zero_corrections(correct_robot(robot, identified)))
            except ValueError as exc:
                facts["notes"].append(f"no joint-zero corrections: {exc}")
            try:
                facts["accuracy"] = predicted_accuracy(robot, identified)
            except ValueError as exc:
                facts["notes"].append(f"no predicted accuracy: {exc}")
    facts["trust"] = trust_verdict(store, across, result, facts)
    return facts


def trust_verdict(store: CampaignStore, across: dict | None, result: dict | None, facts: dict[str, Any]) -> dict[str, Any]:
    """``verdict`` (trust, caution, do not use), a one-line ``summary`` and the ``reasons`` (level, text).

    Do not use: no result, a fit that did not converge, or two sets that disagree with nobody to
    say which is wrong. Caution: a set rejected or unfinished, one set only (nothing to check it
    against), a weak joint-zero estimate. Otherwise trust: every set agrees with the others
    within its own uncertainty.
    """
    across = across or {}
    reasons: list[tuple[str, str]] = []
    planned = int(store.config().get("sets") or 0)
    sets = store.sets()
    done = [s for s in sets if s["status"] == "done"]
    if result is None:
        reasons.append((BAD, f"no calibration result: {facts['result']['source']}"))
    elif result.get("converged") is False:
        reasons.append((BAD, f"the fit did not converge: {result.get('message', '')}"))
    tests = [t for t in facts["sets"] if t["verdict"] == "consistent"]
    if across.get("unresolved"):
        reasons.append((BAD, across["unresolved"]))
    elif tests:
        worst = min(tests, key=lambda t: t["p_value"] if t["p_value"] is not None else 1.0)
        reasons.append((OK, f"{len(tests)} set(s) consistent with the joint fit of the others (each set's own "
                            f"covariance; smallest p = {_fmt_p(worst['p_value'])} at set {worst['set']}, "
                            f"threshold {across.get('false_rejection')})"))
    elif len(done) == 1 or len(store.results()) == 1:
        reasons.append((WARN, "one set only: nothing to check it against; run more sets"))
    set_items = [r for r in facts["rejections"] if r["kind"] == "set"]
    for item in set_items:
        level = WARN if item["status"] in ("rejected", "failed", "aborted", "unfinished") else INFO
        reasons.append((level, describe_rejection(item) + (" (excluded from the result)" if item["status"] != "unfinished" else "")))
    if planned and len(done) < planned:
        reasons.append((WARN, f"{len(done)} of {planned} planned sets done"))
    points = [r for r in facts["rejections"] if r["kind"] == "point"]
    poses = len(store.poses())
    if points:
        reasons.append((INFO, f"{len(points)} point(s) rejected during the night, {poses} accepted (listed below)"))
    weak = facts.get("weak") or []
    jz_weak = [n for n in weak if n.startswith("dtheta")]
    if jz_weak:
        reasons.append((WARN, f"weak joint-zero estimate(s) (std coarser than 0.1°): {', '.join(jz_weak)}"))
    other_weak = [n for n in weak if not n.startswith("dtheta")]
    if other_weak:
        reasons.append((INFO, f"weak estimate(s), applied as fitted: {', '.join(other_weak)}"))
    held = facts.get("held") or {}
    if held:
        reasons.append((INFO, f"held (the data cannot see them; unchanged): {', '.join(held)}"))
    reasons.extend(accuracy_reasons(facts.get("accuracy")))
    for note in facts.get("notes", []):
        reasons.append((WARN, note))
    levels = {lvl for lvl, _ in reasons}
    verdict = DO_NOT_USE if BAD in levels else CAUTION if WARN in levels else TRUST
    summary = {
        TRUST: "the night can be trusted: enter the corrections",
        CAUTION: "usable with care: read the warnings before entering the corrections",
        DO_NOT_USE: "do not enter these corrections",
    }[verdict]
    return {"verdict": verdict, "summary": summary, "reasons": [{"level": lvl, "text": t} for lvl, t in reasons]}


def correction_uncertainty(acc: dict[str, Any]) -> float:
    """The estimates' own 1σ on the pair distances (mm), what applying the correction risks; a result
    written before it was recorded gives its whole predicted error instead."""
    value = acc.get("correction_uncertainty_mm_rms")
    return float(value if isinstance(value, (int, float)) else acc["relative_distance_mm_rms"])


def largest_unseen(acc: dict[str, Any], most: int) -> list[tuple[str, float]]:
    """The ``most`` parameters not estimated that cost the predicted accuracy most (mm of relative
    distance, largest first; those that cost nothing — under 0.5 µm — left out)."""
    costs = acc.get("held_cost_mm_rms") or {}
    return [(n, v) for n, v in costs.items() if v is not None and v >= 5e-4][:most]


def tcp_note(acc: dict[str, Any]) -> str | None:
    """What the figures assume of the TCP (taught on the arm after the calibration is entered)
    and what the parameters it takes in would cost one taken from a drawing."""
    costs = {n: v for n, v in (acc.get("tcp_cost_mm_rms") or {}).items() if isinstance(v, (int, float))}
    if not costs:
        return None
    listed = ", ".join(f"{n} {v:.3f} mm" for n, v in costs.items())
    return (f"for a TCP taught on the arm after the calibration is entered (the controller's TCP teach takes in "
            f"{', '.join(costs)}, which moves the tool along J6 as a longer tool would and no line sees); with a "
            f"TCP from a drawing add {listed}")


def accuracy_reasons(acc: dict[str, Any] | None) -> list[tuple[str, str]]:
    """What the predicted accuracy rests on: a warning when the correction is not worth applying,
    and whether most of it is measured or the assumed priors of what the night could not see."""
    if not acc or acc.get("relative_distance_mm_rms") is None:
        return []
    total, noise = acc["relative_distance_mm_rms"], acc.get("relative_distance_mm_rms_noise_only")
    out: list[tuple[str, str]] = []
    moved, sigma = acc.get("correction_distance_mm_rms"), correction_uncertainty(acc)
    if isinstance(moved, (int, float)) and not worth_applying(moved, sigma):
        out.append((WARN, f"not worth applying: the correction changes pair distances by {moved:.3f} mm RMS, no more "
                          f"than its own uncertainty ({sigma:.3f} mm) would"))
    if isinstance(noise, (int, float)) and noise**2 < 0.5 * total**2:
        top = ", ".join(f"{n} {v:.2f} mm" for n, v in largest_unseen(acc, 4))
        out.append((INFO, f"the predicted {total:.3f} mm relative distance error is mostly what the night could not see "
                          f"({top}; assumed priors, not measured; the data alone would give {noise:.3f} mm): estimate "
                          "them (poses off the line, identification.params) or state their priors "
                          "(identification.priors) from a measurement"))
    else:
        out.append((OK, f"predicted relative distance error {total:.3f} mm RMS after correction, most of it measured "
                        "(the estimates' noise), the rest the priors of what the night could not see"))
    note = tcp_note(acc)
    if note:
        out.append((INFO, f"the predicted figures are {note}"))
    return out


def _fmt_p(p: float | None) -> str:
    return "n/a" if p is None else f"{p:.2g}"
