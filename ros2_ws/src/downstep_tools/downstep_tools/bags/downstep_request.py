"""A downstep request from the command line, validated before anything is sent (no ROS)."""

from dataclasses import dataclass
import math

KINDS = ('planned', 'unplanned')
MAX_HEIGHT_M = 0.3  # deepest downstep accepted [m]


class DownstepRequestError(ValueError):
    """A downstep request with a value outside what is accepted."""


@dataclass(frozen=True)
class DownstepRequest:
    """One downstep event to inject (downstep_msgs/DownstepEvent semantics)."""

    kind: str  # 'planned' (planner told in advance) or 'unplanned' (detected on contact) [-]
    height_m: float  # how far the section is lowered, positive = down, in (0, 0.3] [m]
    length_m: float | None = None  # lowered section length, > 0, inf = a curb; None: one step [m]
    x_start_m: float | None = None  # world x where the section begins; None: automatic [m]

    def __post_init__(self):
        if self.kind not in KINDS:
            raise DownstepRequestError(
                f'unknown kind {self.kind!r}: accepted kinds are {", ".join(KINDS)}'
            )
        if not isinstance(self.height_m, (int, float)) or math.isnan(self.height_m):
            raise DownstepRequestError(
                f'height {self.height_m!r} is not a number: accepted a depth in metres, '
                f'0 < H <= {MAX_HEIGHT_M}'
            )
        if not 0 < self.height_m <= MAX_HEIGHT_M:
            raise DownstepRequestError(
                f'height {self.height_m} m out of range: accepted 0 < H <= {MAX_HEIGHT_M} m '
                "(positive = down; e.g. 0.1 for the paper's 10 cm)"
            )
        if self.length_m is not None and (math.isnan(self.length_m) or self.length_m <= 0):
            raise DownstepRequestError(
                f'length {self.length_m} m invalid: accepted L > 0 m, inf for a curb, or omit '
                'it for the default (one step)'
            )
        if self.x_start_m is not None and not math.isfinite(self.x_start_m):
            raise DownstepRequestError(
                f'x-start {self.x_start_m} invalid: accepted a finite world x in m, or omit it '
                'for automatic placement'
            )

    def describe(self) -> str:
        length = 'one step' if self.length_m is None else f'{self.length_m} m'
        where = 'automatic placement' if self.x_start_m is None else f'x_start {self.x_start_m} m'
        return f'{self.kind} downstep of {self.height_m} m, length {length}, {where}'
