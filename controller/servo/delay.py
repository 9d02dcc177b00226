"""Compensation of the bus's known transport delay for the torque laws.

A torque computed from the state sampled at SYNC k acts over [SYNC k+1, SYNC k+2] (synchronous
RPDOs, CiA 301), i.e. about ``lead`` = 1.5 cycles later. Evaluating the law with the reference at
t + lead but the state measured at t would read the delay itself as a tracking error (the PD terms
then drive the arm ahead of the reference by about q̇·lead). So the measured state is first
extrapolated to t + lead with the expected acceleration (a Smith-predictor-like step).
"""

from __future__ import annotations

import numpy as np
from vrc.controller.servo.laws import JointFeedback


def predict_state(fb: JointFeedback, lead: float, qdd: np.ndarray) -> JointFeedback:
    """The state ``lead`` s after ``fb`` under constant acceleration ``qdd`` (n,) rad/s²:
    q + q̇ L + ½ q̈ L², q̇ + q̈ L."""
    return JointFeedback(fb.q + lead * fb.qd + (0.5 * lead * lead) * qdd, fb.qd + lead * qdd)
