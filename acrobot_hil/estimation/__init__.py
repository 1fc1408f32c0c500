"""State estimation: the stage between the joint measurement and the controller (see ``stage``)."""

from acrobot_hil.estimation.kalman import Estimate, KalmanEstimator
from acrobot_hil.estimation.stage import EstimatedController, with_estimator

__all__ = ["Estimate", "EstimatedController", "KalmanEstimator", "with_estimator"]
