"""The corrected robot as a robot YAML file (the schema of :mod:`linecal_env.robot_config`).

The nominal MDH table, limits, signs, coupling, tool and ``pulses_per_degree`` are copied
from the robot the identification started from; ``errors`` holds every offset of the
corrected model (degrees, mm); ``calibration`` records, per identified or held parameter, the
value, the change, its std and status, plus the method, result file and data it came from.
:func:`load_robot` of the file gives the corrected model; its ``nominal()`` the controller's.
"""

from __future__ import annotations

import math
from datetime import datetime, timezone

import numpy as np
import yaml

from linecal_env.calibration.corrected_model import IDENTIFIED, NOT_ESTIMATED, CorrectedRobot
from linecal_env.robot_config import CalibrationRecord, RobotConfig
from linecal_env.yaml_io import parse_yaml

SELF_CHECK_MM = 1e-9  # the reloaded model must put the tool where the corrected model does


def calibration_record(corrected: CorrectedRobot, result_file: str, created: str | None = None) -> CalibrationRecord:
    """The ``calibration`` block of the exported file (degrees, mm)."""
    ident = corrected.identified
    parameters = {}
    for c in corrected.changes:
        if c.status == NOT_ESTIMATED:
            continue
        parameters[c.name] = {
            "value": c.after,
            "change": c.change if c.status == IDENTIFIED else 0.0,
            "std": c.std if math.isfinite(c.std) else None,
            "unit": c.unit,
            "status": "identified" if c.status == IDENTIFIED else "held",
            "note": c.note,
        }
    return CalibrationRecord.model_validate(
        {
            "method": ident.method,
            "result_file": result_file,
            "data": ident.data,
            "identified_on": ident.robot,
            "created": created or datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "parameters": parameters,
            "not_estimated": [c.name for c in corrected.changes if c.status == NOT_ESTIMATED],
        }
    )


def corrected_config(start: RobotConfig, corrected: CorrectedRobot, result_file: str,
                     created: str | None = None) -> RobotConfig:
    """``start`` (the config the identification used) with the corrected errors and the record."""
    record = calibration_record(corrected, result_file, created)
    errors = corrected.model.errors.to_config(nonzero_only=True) if corrected.model.errors else {}
    for c in corrected.changes:
        if c.status == IDENTIFIED or (c.status != NOT_ESTIMATED and c.after != 0.0):
            errors[c.name] = c.after  # the same number as the record, so the two agree exactly
    source = f"{start.source.rstrip()}; corrected by linecal export from {result_file} ({record.method})"
    return start.model_copy(update={"errors": errors, "calibration": record, "source": source})


def corrected_robot_yaml(start: RobotConfig, corrected: CorrectedRobot, result_file: str,
                         created: str | None = None) -> str:
    """The YAML text of :func:`corrected_config`, checked to reload into the corrected model."""
    config = corrected_config(start, corrected, result_file, created)
    data = config.model_dump(mode="json", exclude_none=True)
    for entry in data["calibration"]["parameters"].values():
        if not entry.get("note"):
            entry.pop("note", None)
    header = (
        f"# {config.name}, corrected by `linecal export` from {result_file}.\n"
        "# mdh is the nominal table (what the controller runs); errors are the offsets of the\n"
        "# corrected model (deg, mm); calibration records value, change, std and status of every\n"
        "# identified or held parameter. Held parameters are unchanged: the data could not see them.\n"
    )
    text = header + yaml.dump(data, Dumper=_ConfigDumper, sort_keys=False, allow_unicode=True, width=110)
    _check_reload(text, corrected)
    return text


class _ConfigDumper(yaml.SafeDumper):
    """Block style, except one-line rows: lists of scalars and mappings of a few scalars."""


def _represent_list(dumper: yaml.SafeDumper, data: list):
    flow = all(not isinstance(v, (list, dict)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


def _represent_dict(dumper: yaml.SafeDumper, data: dict):
    flow = len(data) <= 6 and all(not isinstance(v, (list, dict)) for v in data.values())
    return dumper.represent_mapping("tag:yaml.org,2002:map", data.items(), flow_style=flow)


_ConfigDumper.add_representer(list, _represent_list)
_ConfigDumper.add_representer(dict, _represent_dict)


def _check_reload(text: str, corrected: CorrectedRobot) -> None:
    """The written file must describe the corrected model (a guard against schema drift)."""
    model = RobotConfig.model_validate(parse_yaml(text, "the corrected robot YAML")).to_model()
    q = np.radians([[0, 10, -20, 30, -40, 50], [15, -5, 25, -35, 45, -55]])
    q = np.clip(q, model.joint_limits[:, 0], model.joint_limits[:, 1])
    shift = np.abs(model.fk(q)[:, :3, 3] - corrected.model.fk(q)[:, :3, 3]).max()
    if not shift < SELF_CHECK_MM:
        raise RuntimeError(f"exported robot file does not reload into the corrected model ({shift:.3g} mm apart)")

