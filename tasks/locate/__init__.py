"""Locating a user photo: rank instances, reject objects not in the map, pick a goal."""

from tasks.locate.calibration import (
    Calibration,
    CalibrationError,
    calibrate_threshold,
    calibration_path,
    load_calibration,
    save_calibration,
)
from tasks.locate.goal import GOAL_RADIUS_M, Goal, navigation_goal
from tasks.locate.locate import Candidate, LocateResult, locate_photo
from tasks.locate.scoring import InstanceScores, best_excluding, instance_scores
from tasks.locate.threshold import DecisionRates, choose_threshold, decision_rates

__all__ = [
    "GOAL_RADIUS_M",
    "Calibration",
    "CalibrationError",
    "Candidate",
    "DecisionRates",
    "Goal",
    "InstanceScores",
    "LocateResult",
    "best_excluding",
    "calibrate_threshold",
    "calibration_path",
    "choose_threshold",
    "decision_rates",
    "instance_scores",
    "load_calibration",
    "locate_photo",
    "navigation_goal",
    "save_calibration",
]
