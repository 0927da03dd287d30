"""A toy closed loop for planner tests: 3D LIP CoM, feet that track the references perfectly."""

from __future__ import annotations

from downstep_common.reference import ReferenceBuffer, evaluate
from downstep_common.reference_sample import Domain, Leg
from downstep_common.state import Observation
import numpy as np

from downstep_planner.planner import Planner


class LipSim:
    """CoM: LIP about the stance foot in SSP, constant velocity in DSP, held in STAND.

    The CoM height follows z_com^d; the swing foot follows the reference but cannot enter the
    ground, which is `ground(x)` (a callable, may change with time through `self.t`).
    """

    def __init__(self, planner: Planner, ground=None, dt=0.0005, foot_h=0.02, z0=0.877):
        self.planner = planner
        self.ground = ground or (lambda x, t: 0.0)
        self.dt, self.foot_h = dt, foot_h
        self.t = 0.0
        self.feet = {
            Leg.LEFT: np.array([0.0, 0.135, foot_h]),
            Leg.RIGHT: np.array([0.0, -0.135, foot_h]),
        }
        self.com = np.array([0.0, 0.0, z0])
        self.vcom = np.zeros(3)
        self.buf = ReferenceBuffer()
        self.published: list = []  # (t, ref)
        self.samples: list = []
        self.g = 9.81

    def contact(self, leg):
        f = self.feet[leg]
        return bool(f[2] <= self.ground(f[0], self.t) + self.foot_h + 1e-4)

    def obs(self):
        return Observation(
            t_s=self.t,
            p_com_in_world=self.com.copy(),
            v_com_in_world=self.vcom.copy(),
            p_left_foot_in_world=self.feet[Leg.LEFT].copy(),
            p_right_foot_in_world=self.feet[Leg.RIGHT].copy(),
            contact=np.array([self.contact(Leg.LEFT), self.contact(Leg.RIGHT)]),
        )

    def run(self, t_end, planner_dt=0.005, on_tick=None):
        n_sub = int(round(planner_dt / self.dt))
        k = 0
        while self.t < t_end:
            if k % n_sub == 0:
                for ref in self.planner.update(self.obs()):
                    self.buf.add(ref)
                    self.published.append((self.t, ref))
            ref = self.buf.active(self.t)
            if ref is not None:
                self.tick(ref)
            if on_tick:
                on_tick(self)
            self.t += self.dt
            k += 1

    def tick(self, ref):
        """Advance the toy plant by dt under the reference `ref` active now."""
        s = evaluate(ref, self.t)
        self.samples.append(s)
        dt = self.dt
        if s.domain == Domain.STAND:
            self.com[:2] += 0.02 * (s.xy_com - self.com[:2])  # slow servo over the support
            self.vcom[:2] = 0.0
        else:
            a = np.zeros(2)
            if s.domain == Domain.SSP:
                st = self.feet[s.stance_leg]
                zrel = s.z_com - (st[2] - self.foot_h)
                a = (self.g + s.ddz_com) / zrel * (self.com[:2] - st[:2])
            self.vcom[:2] += a * dt
            self.com[:2] += self.vcom[:2] * dt
        self.com[2], self.vcom[2] = s.z_com, s.dz_com
        if s.domain == Domain.SSP:
            sw = s.stance_leg.other
            p = s.p_swing.copy()
            zg = self.ground(p[0], self.t) + self.foot_h
            if self.contact(sw) and s.phase > 0.5:
                return  # landed: the foot stays put
            p[2] = max(p[2], zg)
            self.feet[sw] = p
