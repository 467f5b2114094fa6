"""Using a calibration: corrected model, controller corrections, compensation, validation.

- :mod:`.result_file` — :func:`load_result_json`: an identification result to apply
- :mod:`.corrected_model` — :func:`correct_robot`: the estimates added, held ones unchanged
- :mod:`.robot_export` — the corrected robot as a robot YAML with its calibration record
- :mod:`.joint_zero` — :func:`joint_zero_corrections`: degrees (and pulses) per controller axis
- :mod:`.export` — :func:`build_export`: the files of ``linecal export``
- :mod:`.compensation` — :func:`compensate`: commanded poses for a nominal-model controller
- :mod:`.pose_csv` — pose CSV in, compensated CSV out
- :mod:`.accuracy` — absolute, registered and relative accuracy figures
- :mod:`.validation` — :func:`validate_accuracy` on random workspace poses, before/after
- :mod:`.accuracy_plot` — histogram PNG of a validation
- :mod:`.predicted_accuracy` — the predicted errors after correction (relative and absolute)
- :mod:`.night_outcome` — :class:`NightOutcome`: a night's corrections, predicted accuracy and
  verdict, built once into result.json and rendered by the summary and the report
- (output files are written with :func:`linecal_env.atomic_files.write_files_atomically`)
"""

from linecal_env.calibration.accuracy import AccuracyFigures, ErrorStats, accuracy_figures
from linecal_env.calibration.compensation import Compensation, compensate
from linecal_env.calibration.corrected_model import CorrectedRobot, ParameterChange, correct_robot
from linecal_env.calibration.export import ExportBundle, build_export
from linecal_env.calibration.joint_zero import AxisCorrection, JointZeroCorrections, joint_zero_corrections
from linecal_env.calibration.pose_csv import PoseFileError, PoseTable, compensation_csv, parse_pose_csv, read_pose_csv
from linecal_env.calibration.result_file import IdentifiedParameters, ResultFileError, load_result_json
from linecal_env.calibration.validation import (
    AFTER,
    BEFORE,
    PERFECT,
    ValidationReport,
    WorkspaceSampling,
    model_reach,
    sample_workspace,
    validate_accuracy,
)

__all__ = [
    "AFTER",
    "AccuracyFigures",
    "AxisCorrection",
    "BEFORE",
    "Compensation",
    "CorrectedRobot",
    "ErrorStats",
    "ExportBundle",
    "IdentifiedParameters",
    "JointZeroCorrections",
    "PERFECT",
    "ParameterChange",
    "PoseFileError",
    "PoseTable",
    "ResultFileError",
    "ValidationReport",
    "WorkspaceSampling",
    "accuracy_figures",
    "build_export",
    "compensate",
    "compensation_csv",
    "correct_robot",
    "joint_zero_corrections",
    "load_result_json",
    "model_reach",
    "parse_pose_csv",
    "read_pose_csv",
    "sample_workspace",
    "validate_accuracy",
]
