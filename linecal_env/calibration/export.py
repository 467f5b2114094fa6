"""Everything ``linecal export`` writes for one result: corrected robot YAML, URDF, joint zeros.

Files (in the output folder; ``NAME`` is the robot's name):

- ``NAME_calibrated.yaml`` — the corrected robot in the robot-config schema (loadable by
  :func:`~linecal_env.robot_config.load_robot`), with the calibration record;
- ``NAME_calibrated.urdf`` — a URDF of the corrected model (joint variable = C q, see
  :mod:`linecal_env.urdf`);
- ``NAME_joint_zero.csv`` — the joint-zero corrections in controller terms with their std.

Nothing is written until every content is built and the YAML is checked to reload.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from linecal_env.atomic_files import write_files_atomically
from linecal_env.calibration.corrected_model import CorrectedRobot, correct_robot
from linecal_env.calibration.joint_zero import JointZeroCorrections, joint_zero_corrections
from linecal_env.calibration.result_file import IdentifiedParameters
from linecal_env.calibration.robot_export import corrected_robot_yaml
from linecal_env.robot_config import RobotConfig
from linecal_env.urdf import urdf_string


@dataclass(frozen=True)
class ExportBundle:
    """The built contents and where they go."""

    corrected: CorrectedRobot
    joint_zero: JointZeroCorrections
    files: dict[Path, str]

    @property
    def robot_yaml(self) -> Path:
        return next(p for p in self.files if p.suffix == ".yaml")

    def write(self) -> None:
        write_files_atomically(dict(self.files))


def build_export(config: RobotConfig, identified: IdentifiedParameters, out_dir: Path,
                 created: str | None = None) -> ExportBundle:
    """Build (not write) the export of ``identified`` applied to the robot of ``config``."""
    robot = config.to_model()
    corrected = correct_robot(robot, identified)
    zeros = joint_zero_corrections(corrected)
    stem = f"{robot.name}_calibrated"
    files = {
        out_dir / f"{stem}.yaml": corrected_robot_yaml(config, corrected, identified.source, created),
        out_dir / f"{stem}.urdf": urdf_string(corrected.model),
        out_dir / f"{robot.name}_joint_zero.csv": zeros.to_csv(),
    }
    return ExportBundle(corrected, zeros, files)
