"""The downstep section: flat ground plus one section lowered by h, its events and its geometry.

Pure Python (no MuJoCo, no ROS): `Terrain` validates downstep requests, places the section,
decides when an unplanned section drops, and says where the three ground boxes go; `CassieSim`
moves the MuJoCo geoms accordingly. The robot walks along +x; the ground's level surface is z = 0.

Ground geometry (three boxes, no floor plane, so a lowered section really has a gap above it):
  before  : top at z = 0,  covers x in [x_start - 2 L, x_start]
  section : top at z = -d, covers x in [x_start, x_start + 2 L]   (d = current depth)
  after   : top at z = 0,  covers x in [x_end, x_end + 2 L]        (lies on top of `section`)
with L = ground_half_length_m. A curb (x_end = inf) keeps `after` beyond the section box.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum, IntEnum
import math
from typing import NamedTuple

from .params import TerrainParams

LEVEL_Z_M = 0.0  # height of the level ground surface in the world frame [m]
SIDES = ('left', 'right')
PLACEMENT_CLEARANCE_M = 0.02  # automatic placement: section start beyond the landing foot [m]


class Kind(IntEnum):
    """Kind of downstep (values match downstep_msgs/DownstepEvent.KIND_*)."""

    PLANNED = 0  # lowered when placed (before the robot reaches it); the planner is told
    UNPLANNED = 1  # level until the swing foot approaches it, then drops suddenly by h


class Phase(Enum):
    """Where the terrain's current event stands."""

    NONE = 'none'  # flat ground, no event yet
    PENDING = 'pending'  # accepted with automatic placement; placed at the next touchdown
    ARMED = 'armed'  # unplanned section placed, still level
    LOWERED = 'lowered'  # section at depth; the robot has not passed it yet
    PASSED = 'passed'  # both feet beyond the section's end: the event is over


UNDER_WAY = (Phase.PENDING, Phase.ARMED, Phase.LOWERED)


class FootState(NamedTuple):
    """What the terrain watches of one foot (contact capsule centre, world frame)."""

    x_m: float  # capsule centre x [m]
    z_m: float  # capsule centre z [m]
    contact: bool  # the foot touches the ground [-]


@dataclass(frozen=True)
class DownstepRequest:
    """A downstep as requested on /downstep/inject (raw values, validated by `Terrain`)."""

    kind: int  # Kind value [-]
    depth_m: float  # positive = down [m]
    length_m: float  # 0 or NaN = default (one step); inf = a curb [m]
    x_start_m: float  # NaN = automatic placement [m]

    def describe(self) -> str:
        """One line for the log."""
        return (
            f'downstep kind={self.kind} depth={self.depth_m!r} length={self.length_m!r} '
            f'x_start={self.x_start_m!r}'
        )


@dataclass(frozen=True)
class Section:
    """A placed section."""

    kind: Kind
    depth_m: float  # requested depth, positive = down [m]
    x_start_m: float  # world x where the section begins [m]
    x_end_m: float  # world x where it ends; inf for a curb [m]
    placed_s: float  # sim time it was placed [s]
    landing_side: str  # foot expected to land in it ('left', 'right', '' = not predicted)


@dataclass(frozen=True)
class Decision:
    """Answer to a request: accepted or not and why; the section if it was placed at once."""

    accepted: bool
    reason: str  # why it was rejected, or what was done
    section: Section | None  # None when rejected or when placement waits for a touchdown


@dataclass(frozen=True)
class TerrainChange:
    """Something `Terrain.update` did, for the node to log and announce."""

    what: str  # 'placed', 'dropped', 'passed' or 'placement_rejected'
    t_s: float  # sim time [s]
    section: Section | None
    reason: str = ''

    def describe(self) -> tuple[bool, str]:
        """(is a warning, one line for the log)."""
        t = f't = {self.t_s:.4f} s'
        if self.what == 'placed':
            return False, f'{t}: placed {self.reason}'
        if self.what == 'placement_rejected':
            return True, f'{t}: automatic placement REJECTED: {self.reason}; terrain unchanged'
        if self.what == 'dropped':
            depth = self.section.depth_m if self.section is not None else math.nan
            return False, f'{t}: unplanned section dropped by {depth:g} m ({self.reason})'
        return False, f'{t}: the robot {self.what} the section {self.reason}'.rstrip()


@dataclass(frozen=True)
class TerrainStatus:
    """Mirror of downstep_msgs/TerrainState."""

    active: bool  # a section exists (armed, lowered or passed) [-]
    kind: int  # Kind of the section [-]
    depth_m: float  # requested depth [m]
    current_depth_m: float  # depth it has now (0 while armed) [m]
    x_start_m: float  # [m], NaN without a section
    x_end_m: float  # [m], inf for a curb, NaN without a section
    drop_time_s: float  # sim time an unplanned section dropped, NaN otherwise [s]


def ground_boxes(
    half_length_m: float, x_start_m: float | None, x_end_m: float | None, depth_m: float
) -> dict[str, tuple[float, float]]:
    """Centre x and TOP z of the ground boxes ('before', 'section', 'after') of half length
    `half_length_m` for a section over [x_start_m, x_end_m] (x_end_m inf: a curb) at depth
    `depth_m`; x_start_m None: no section, flat over [-L, 3L] [m]."""
    L = half_length_m
    if x_start_m is None:
        x0, x1, d = L, math.inf, 0.0
    else:
        x0, x1, d = x_start_m, x_end_m, depth_m
    after_x = x1 + L if math.isfinite(x1) else x0 + 3.0 * L
    return {
        'before': (x0 - L, LEVEL_Z_M),
        'section': (x0 + L, LEVEL_Z_M - d),
        'after': (after_x, LEVEL_Z_M),
    }


class Terrain:
    """State machine of one downstep section at a time (see the README's `## Terrain`)."""

    def __init__(self, params: TerrainParams, foot_half_extent_m: float, foot_radius_m: float):
        """foot_half_extent_m: half the foot's extent along x (capsule half-length + radius)."""
        if not (foot_half_extent_m > 0 and foot_radius_m > 0):
            raise ValueError('foot_half_extent_m and foot_radius_m must be > 0')
        self.params = params
        self.foot_half_extent_m = float(foot_half_extent_m)
        self.foot_radius_m = float(foot_radius_m)
        self.reset()

    # --- state -------------------------------------------------------------------------------

    def reset(self) -> None:
        """Flat ground, no event."""
        self._section: Section | None = None
        self._stage = Phase.NONE  # stage of _section (ARMED, LOWERED, PASSED) or NONE
        self._pending: tuple[Kind, float, float] | None = None  # (kind, depth, length) to place
        self._depth_now = 0.0
        self._drop_time = math.nan
        self._air_s = [0.0, 0.0]
        self._z_prev = [math.nan, math.nan]
        self._contact_prev = [True, True]
        self._t_prev = math.nan
        self.geometry_version = 0  # incremented whenever the ground geometry changes

    @property
    def phase(self) -> Phase:
        return Phase.PENDING if self._pending is not None else self._stage

    @property
    def watching(self) -> bool:
        """True while an event is under way: only then does `update` need calling."""
        return self._pending is not None or self._stage in (Phase.ARMED, Phase.LOWERED)

    @property
    def section(self) -> Section | None:
        return self._section

    @property
    def current_depth_m(self) -> float:
        return self._depth_now

    def surface_height_m(self, x_m: float) -> float:
        """Height of the ground top surface at world x, now [m]."""
        s = self._section
        if s is not None and s.x_start_m <= x_m < s.x_end_m:
            return LEVEL_Z_M - self._depth_now
        return LEVEL_Z_M

    def status(self) -> TerrainStatus:
        s = self._section
        if s is None:
            return TerrainStatus(False, 0, 0.0, 0.0, math.nan, math.nan, math.nan)
        return TerrainStatus(
            True, int(s.kind), s.depth_m, self._depth_now, s.x_start_m, s.x_end_m, self._drop_time
        )

    def ground_boxes(self) -> dict[str, tuple[float, float]]:
        """Centre x and TOP z of each ground box ('before', 'section', 'after') [m]."""
        s = self._section
        L = self.params.ground_half_length_m
        if s is None:
            return ground_boxes(L, None, None, 0.0)
        return ground_boxes(L, s.x_start_m, s.x_end_m, self._depth_now)

    # --- events --------------------------------------------------------------------------------

    def request(self, req: DownstepRequest, feet: Sequence[FootState], t_s: float) -> Decision:
        """Validate a request; place it now (explicit x_start) or at the next touchdown (NaN).

        A rejected request changes nothing. `feet` are (left, right).
        """
        p = self.params
        if self.phase in UNDER_WAY:
            return Decision(
                False,
                f'an event is under way (phase {self.phase.value}); '
                'wait until the robot has passed the section',
                None,
            )
        if self._section is not None and math.isinf(self._section.x_end_m):
            return Decision(
                False,
                'a curb (infinite section) is in place; reset the simulation '
                'to inject another downstep',
                None,
            )
        try:
            kind = Kind(int(req.kind))
        except ValueError:
            return Decision(
                False, f'unknown kind {req.kind!r}; accepted: 0 (PLANNED), 1 (UNPLANNED)', None
            )
        d = float(req.depth_m)
        if not math.isfinite(d):
            return Decision(False, f'depth must be finite, got {d!r}', None)
        if d < 0.0:
            return Decision(False, f'depth must be >= 0 m (positive = down), got {d!r}', None)
        if d > p.max_depth_m:
            return Decision(
                False, f'depth {d:g} m exceeds max_depth_m = {p.max_depth_m:g} m', None
            )
        length = float(req.length_m)
        if math.isnan(length) or length == 0.0:
            length = p.default_length_m
        elif length == math.inf:
            pass
        elif not (p.min_length_m <= length <= p.ground_half_length_m):
            return Decision(
                False,
                f'length must be 0/NaN (default {p.default_length_m:g} m), '
                f'inf (a curb) or within [{p.min_length_m:g}, '
                f'{p.ground_half_length_m:g}] m, got {length!r}',
                None,
            )
        x0 = float(req.x_start_m)
        if math.isnan(x0):
            # Automatic placement: resolved at the next touchdown (see `_place_at_touchdown`).
            self._pending = (kind, d, length)
            self._track_from(feet, t_s)
            return Decision(
                True,
                'accepted; placed at the next touchdown '
                f'({p.auto_place_steps_ahead} step(s) of '
                f'{p.expected_step_length_m:g} m ahead of the landing foot)',
                None,
            )
        if not math.isfinite(x0):
            return Decision(False, f'x_start must be finite or NaN (automatic), got {x0!r}', None)
        section = Section(kind, d, x0, x0 + length, t_s, '')
        why = self._placement_problem(section, feet)
        if why:
            return Decision(False, why, None)
        self._place(section, t_s)
        self._track_from(feet, t_s)
        return Decision(True, self._placed_text(section), section)

    def update(self, feet: Sequence[FootState], t_s: float) -> TerrainChange | None:
        """Advance by one tick with the feet at sim time t_s; returns what changed, if anything.

        Touchdown: a foot's contact turns on after at least min_swing_s in the air (counted from
        the acceptance of the event at the earliest).
        Unplanned drop: a foot out of contact whose capsule centre is above [x_start, x_end],
        whose bottom (centre z - radius) is below approach_height_m above the level surface and
        which moved down since the last tick.
        """
        dt = t_s - self._t_prev if math.isfinite(self._t_prev) else 0.0
        self._t_prev = t_s
        change = None
        touchdown = -1
        for i in (0, 1):
            f = feet[i]
            if f.contact:
                if not self._contact_prev[i] and self._air_s[i] >= self.params.min_swing_s:
                    touchdown = i
                self._air_s[i] = 0.0
            else:
                self._air_s[i] += dt
            self._contact_prev[i] = f.contact

        if self._pending is not None:
            if touchdown >= 0:
                change = self._place_at_touchdown(touchdown, feet, t_s)
        elif self._stage is Phase.ARMED:
            s = self._section
            top = LEVEL_Z_M + self.params.approach_height_m
            for i in (0, 1):
                f = feet[i]
                if (
                    not f.contact
                    and s.x_start_m <= f.x_m <= s.x_end_m
                    and f.z_m - self.foot_radius_m < top
                    and f.z_m < self._z_prev[i]
                ):
                    self._depth_now = s.depth_m
                    self._drop_time = t_s
                    self._stage = Phase.LOWERED
                    self.geometry_version += 1
                    change = TerrainChange('dropped', t_s, s, f'{SIDES[i]} foot approached')
                    break
        if self._stage in (Phase.ARMED, Phase.LOWERED) and change is None:
            s = self._section
            e = self.foot_half_extent_m
            if all(f.x_m - e > s.x_end_m for f in feet):
                self._stage = Phase.PASSED
                change = TerrainChange(
                    'passed',
                    t_s,
                    s,
                    ''
                    if math.isfinite(self._drop_time) or s.kind is Kind.PLANNED
                    else 'passed without a drop',
                )
        self._z_prev[0] = feet[0].z_m
        self._z_prev[1] = feet[1].z_m
        return change

    # --- helpers -------------------------------------------------------------------------------

    def _track_from(self, feet: Sequence[FootState], t_s: float) -> None:
        """Start watching the feet now (air time counts from the acceptance of an event)."""
        self._t_prev = t_s
        self._air_s = [0.0, 0.0]
        self._contact_prev = [feet[0].contact, feet[1].contact]
        self._z_prev = [feet[0].z_m, feet[1].z_m]

    def _placement_problem(self, s: Section, feet: Sequence[FootState]) -> str:
        e = self.foot_half_extent_m
        for side, f in zip(SIDES, feet, strict=True):
            if f.contact and f.x_m + e > s.x_start_m and f.x_m - e < s.x_end_m:
                return (
                    f'the section [{s.x_start_m:.3f}, {s.x_end_m:.3f}] m would lie under the '
                    f'{side} foot in contact (x = {f.x_m:.3f} m); place it ahead of the feet'
                )
        far = self.params.ground_half_length_m / 2.0
        for side, f in zip(SIDES, feet, strict=True):
            if abs(f.x_m - s.x_start_m) > far:
                return (
                    f'x_start {s.x_start_m:.3f} m is more than {far:g} m from the {side} '
                    f'foot (x = {f.x_m:.3f} m)'
                )
        return ''

    def _place_at_touchdown(self, i: int, feet: Sequence[FootState], t_s: float) -> TerrainChange:
        """Automatic placement rule.

        At the first touchdown after acceptance, with the landing foot at x_td, the foot that
        lands n = auto_place_steps_ahead footholds later is expected at
        x_c = x_td + n * expected_step_length_m (the other foot when n is odd); the section is
        centred there: x_start = x_c - length / 2 (for a curb, x_c - default_length_m / 2), but
        not closer to the landing foot than PLACEMENT_CLEARANCE_M beyond its front edge (a long
        section then extends further ahead instead of under the foot).
        """
        p = self.params
        kind, depth, length = self._pending
        self._pending = None
        n = p.auto_place_steps_ahead
        x_c = feet[i].x_m + n * p.expected_step_length_m
        half = (p.default_length_m if math.isinf(length) else length) / 2.0
        x0 = max(x_c - half, feet[i].x_m + self.foot_half_extent_m + PLACEMENT_CLEARANCE_M)
        side = SIDES[i] if n % 2 == 0 else SIDES[1 - i]
        s = Section(kind, depth, x0, x0 + length, t_s, side)
        why = self._placement_problem(s, feet)
        if why:
            return TerrainChange('placement_rejected', t_s, None, why)
        self._place(s, t_s)
        return TerrainChange('placed', t_s, s, self._placed_text(s))

    def _place(self, s: Section, t_s: float) -> None:
        self._section = s
        self._drop_time = math.nan
        if s.kind is Kind.PLANNED:
            self._stage, self._depth_now = Phase.LOWERED, s.depth_m
        else:
            self._stage, self._depth_now = Phase.ARMED, 0.0
        self.geometry_version += 1

    @staticmethod
    def _placed_text(s: Section) -> str:
        what = (
            'lowered'
            if s.kind is Kind.PLANNED
            else 'armed (level until the swing foot approaches)'
        )
        who = f', {s.landing_side} foot expected to land in it' if s.landing_side else ''
        return (
            f'{s.kind.name.lower()} section of {s.depth_m:g} m over [{s.x_start_m:.3f}, '
            f'{s.x_end_m:.3f}] m {what}{who}'
        )
