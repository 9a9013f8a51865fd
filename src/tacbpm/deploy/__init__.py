"""Deployment on a real hand: ONNX export, the fixed-rate runtime, tactile processing and calibration."""

from tacbpm.deploy.calibration import Calibration, fit_servo_gains, fit_tactile
from tacbpm.deploy.runtime import DeployRuntime, FrameError
from tacbpm.deploy.tactile_filter import TactileFilter

__all__ = ["Calibration", "DeployRuntime", "FrameError", "TactileFilter", "fit_servo_gains", "fit_tactile"]
