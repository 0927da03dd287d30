"""The terrain belief: the base ground height and the lowered sections (announced or detected)."""

from __future__ import annotations

from dataclasses import dataclass
import math


@dataclass
class Section:
    """A lowered terrain section along world x (planned: announced; unplanned: detected)."""

    x_start_m: float  # [m]
    x_end_m: float  # [m] (inf: a curb)
    depth_m: float  # > 0 down [m]
    planned: bool  # announced in advance [-]


class TerrainBelief:
    """The ground the planner expects: a base height (from the feet at the first observation)
    minus the depth of any section containing x."""

    def __init__(self) -> None:
        self.z_ground0_m: float | None = None  # base ground height, set by the first update [m]
        self.sections: list[Section] = []

    def ground_at(self, x_m: float) -> float:
        """Expected ground height at world x [m] (base ground minus known sections)."""
        z = self.z_ground0_m if self.z_ground0_m is not None else 0.0
        for s in self.sections:
            if s.x_start_m <= x_m < s.x_end_m:
                return z - s.depth_m
        return z

    def announce(self, depth_m: float, x_start_m: float, length_m: float) -> bool:
        """Add a planned section [x_start, x_start + length); False if it is already known (a
        transient_local re-delivery of the same event)."""
        for sec in self.sections:
            if sec.planned and abs(sec.x_start_m - x_start_m) < 1e-6:
                return False
        self.sections.append(Section(x_start_m, x_start_m + length_m, depth_m, planned=True))
        return True

    def detected(self, x_m: float, depth_m: float, length_m: float) -> Section:
        """The unplanned section containing x with its depth set to depth_m; a new one of
        length_m centred on x when there is none."""
        sec = next(
            (s for s in self.sections if not s.planned and s.x_start_m <= x_m < s.x_end_m), None
        )
        if sec is None:
            half = 0.5 * length_m
            sec = Section(x_m - half, x_m + half, depth_m, planned=False)
            self.sections.append(sec)
        sec.depth_m = depth_m
        return sec

    def planned_downstep_section(
        self, x_stance_m: float, x_target_m: float, margin_m: float
    ) -> Section | None:
        """The announced section a forward step from the near level lands in (its target no
        more than margin_m before the section start), else None."""
        for sec in self.sections:
            if (
                sec.planned
                and sec.x_start_m - margin_m <= x_target_m < sec.x_end_m
                and x_stance_m < sec.x_start_m  # from the near level (re-entry: nominal)
                and x_target_m > x_stance_m  # a forward step: the surfaces are forward downsteps
            ):
                return sec
        return None

    def clear_far_edge(self, x_m: float, margin_m: float) -> float:
        """x moved off the far edge of a known section: a target within margin_m of x_end goes
        to x_end + margin_m (a foot must not land half on each level)."""
        for sec in self.sections:
            if (
                math.isfinite(sec.x_end_m)
                and sec.x_end_m - margin_m <= x_m < sec.x_end_m + margin_m
            ):
                return sec.x_end_m + margin_m
        return x_m
