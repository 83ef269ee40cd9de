"""handeye: robot hand-eye calibration (AX = XB and AX = YB).

The core is the dual-quaternion method of Daniilidis and Bayro-Corrochano; see
``handeye.solvers.daniilidis``. Conventions: ``T_a_b`` maps frame-b points into frame a;
metres and radians; quaternions ``wxyz``.
"""

import logging

from handeye import geometry, motions, solvers
from handeye._version import __version__
from handeye.calibration import calibrate
from handeye.cameras import MultiCameraCalibration, calibrate_cameras
from handeye.compare import compare
from handeye.diagnostics.doctor import diagnose
from handeye.errors import (
    CalibrationFailedError,
    ConventionError,
    DegenerateMotionError,
    HandEyeError,
    InputError,
)
from handeye.estimation.kinematics import Chain
from handeye.estimation.model import NoiseModel
from handeye.planning import Plan, plan
from handeye.result import Calibration, Frames

__all__ = [
    "Calibration",
    "CalibrationFailedError",
    "Chain",
    "ConventionError",
    "DegenerateMotionError",
    "Frames",
    "HandEyeError",
    "InputError",
    "MultiCameraCalibration",
    "NoiseModel",
    "Plan",
    "__version__",
    "calibrate",
    "calibrate_cameras",
    "compare",
    "diagnose",
    "geometry",
    "motions",
    "plan",
    "solvers",
]

logging.getLogger(__name__).addHandler(logging.NullHandler())
