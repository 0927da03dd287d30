"""Unplanned-downstep detection from swing-foot penetration below the expected ground (Sec. IV-A).

The swing foot point should not go below z_expected = ground + foot_height while it is in the
air. Penetration d = z_expected - z_foot. A downstep is DETECTED on the first tick with
d > threshold and no contact; from then on the depth estimate is the largest penetration seen
(updated continuously while the foot keeps descending) and, at contact, the penetration at
contact (the measured depth, used to step back up). The slope of the H-LIP follows as
theta = atan(-d / u) with u the current step size (hlip.slope_from_depth).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from downstep_planner.hlip import slope_from_depth


@dataclass
class DetectionState:
    """What the detector knows after a tick."""

    detected: bool = False  # a downstep has been found this step [-]
    t_detect_s: float = math.nan  # sim time of the detection [s]
    depth_m: float = 0.0  # current depth estimate, > 0 down [m]
    final: bool = False  # the foot touched down: depth_m is the measured depth [-]
    slope_rad: float = 0.0  # theta = atan(-depth / step size) [rad]


class PenetrationDetector:
    """Stateful detector for one swing phase (call `reset` at each lift-off)."""

    def __init__(self, threshold_m: float = 0.015, max_depth_m: float = 0.2) -> None:
        if not threshold_m > 0.0:
            raise ValueError(f'threshold_m must be > 0, got {threshold_m}')
        self.threshold_m = threshold_m
        self.max_depth_m = max_depth_m
        self.state = DetectionState()

    def reset(self) -> None:
        self.state = DetectionState()

    def update(
        self, t_s: float, z_foot_m: float, z_expected_m: float, contact: bool, step_size_m: float
    ) -> DetectionState:
        """One tick: foot point height, the expected foot height at touchdown, contact flag."""
        st = self.state
        if st.final:
            return st
        d = z_expected_m - z_foot_m
        if not st.detected:
            if d > self.threshold_m and not contact:
                st.detected, st.t_detect_s = True, t_s
                st.depth_m = min(d, self.max_depth_m)
        else:
            if contact:
                st.depth_m = min(max(d, self.threshold_m), self.max_depth_m)
                st.final = True
            else:
                st.depth_m = min(max(st.depth_m, d), self.max_depth_m)
        if st.detected:
            st.slope_rad = slope_from_depth(st.depth_m, step_size_m)
        return st
