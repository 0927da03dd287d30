"""Time series of a downstep run from its MCAP bag alone (mcap + mcap_ros2; no workspace code).

`load(bag)` decodes the low-rate topics (state at 200 Hz, controller status, references, terrain,
events) into numpy arrays; `downstep_facts(series)` derives what the summary and the figures
report about the downstep (kind, depth, where and when the foot met it, detection, GRF, recovery).
Times are sim seconds: the header stamps (a type without a header would get the bag's log
time, which the recorder writes on the sim clock too: the latest /clock at receipt).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
import math
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np

from downstep_tools.bags.recover import check_bag

CONTACT_FZ_N = 30.0  # vertical foot force above which a foot is loaded [N]
DEBOUNCE_S = 0.05  # a touchdown needs the foot unloaded this long before [s]
RECOVERY_TOL = 0.10  # "returned to nominal": within 10 % [-]
KIND_PLANNED, KIND_UNPLANNED = 0, 1  # downstep_msgs/DownstepEvent.KIND_*
DOWNSTEP_DETECTED = 2  # downstep_msgs/PlannerReference.DOWNSTEP_DETECTED
MODE_WALK = 1  # downstep_msgs/PlannerReference.MODE_WALK
FOOT_HEIGHT_M = 0.02  # foot point above the ground at contact (planner.yaml) [m]
LEVEL_Z_M = 0.0  # the level ground's surface in the world (cassie_mujoco_bridge.terrain) [m]
# The two force peaks of the foot that meets the downstep, counted from its touchdown:
# - the impact: the collision, the peak within 50 ms (B. M. Nigg, Biomechanics of Running
#   Shoes, 1986, calls impact forces those that peak within 50 ms of the first contact; gait
#   biomechanics tells this "impact peak" from the later "active" peak, e.g. Liu and Nigg,
#   J. Biomech. 33, 2000) [s];
# - the weight acceptance (loading) peak: within 0.2 s, when the leg takes the body's weight
#   in the single support after the DSP; there the controller follows the human F^d [s].
IMPACT_WINDOW_S = 0.05
LOADING_WINDOW_S = 0.2
FLOOR_WINDOW_S = 0.3  # the foot that met the section stood on its floor within this [s]
FLOOR_SHARE = 0.7  # ... its foot point at least this share of the depth below the level [-]
FOOT_HALF_EXTENT_M = 0.10  # foot capsule half-length + radius along the sole (bridge model) [m]
EDGE_MARGIN_M = 0.015  # ... and its whole sole within it, the heel this far past its start [m]
WEIGHT_N = 33.312 * 9.81  # Cassie's weight (reference MJCF mass) [N]
STATUS_DECIMATE = 10  # keep every 10th /controller/status (2 kHz -> 200 Hz), plus GRF peaks

TOPICS = (
    '/cassie/state/low_rate',
    '/cassie/foot_force_peak',
    '/controller/status',
    '/planner/reference',
    '/downstep/terrain',
    '/downstep/announce',
    '/downstep/inject',
)


def stamp_s(msg) -> float:
    """The header stamp of a message in seconds [s]."""
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


@dataclass
class Series:
    """Arrays per topic; missing topics are empty arrays / lists."""

    t: np.ndarray = field(default_factory=lambda: np.zeros(0))  # state time [s]
    com: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # CoM world [m]
    vcom: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # CoM vel world [m/s]
    pelvis: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # pelvis world [m]
    foot: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))  # [left, right] [m]
    fz: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # ground force z [N]
    contact: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), bool))  # flags
    mode: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # CassieState mode
    # /cassie/foot_force_peak: per low-rate sample, the largest vertical foot force over the
    # 2 kHz ticks since the previous one (empty in bags without that topic) [s, N]
    fz_peak_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fz_peak: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    st_t: np.ndarray = field(default_factory=lambda: np.zeros(0))  # status time [s]
    st_grf: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # QP GRF z [N]
    st_lo: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # band lower [N]
    st_hi: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # band upper [N]
    st_zd: np.ndarray = field(default_factory=lambda: np.zeros(0))  # z_com desired [m]
    st_za: np.ndarray = field(default_factory=lambda: np.zeros(0))  # z_com actual (model) [m]
    st_domain: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    st_fallback: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    st_backup: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    st_count: int = 0  # status messages in the bag (before decimation) [-]
    refs: list = field(default_factory=list)  # (t_s, PlannerReference)
    terrain: list = field(default_factory=list)  # (t_s, TerrainState)
    announce: list = field(default_factory=list)  # (t_s, DownstepEvent)
    inject: list = field(default_factory=list)  # (t_s, DownstepEvent)


def load(bag: Path, status_decimate: int = STATUS_DECIMATE) -> Series:
    """Decode the bag's low-rate topics (the 2 kHz /controller/status decimated, peaks kept)."""
    check_bag(bag)  # a truncated or empty bag: one line (BagError), not a reader's traceback
    raw = defaultdict(list)
    st_rows = []
    k = 0
    pending_peak = None
    with open(bag, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, msg in reader.iter_decoded_messages(topics=list(TOPICS)):
            topic = channel.topic
            if topic == '/controller/status':
                row = (
                    stamp_s(msg),
                    msg.grf_left_z,
                    msg.grf_right_z,
                    msg.grf_left_lower,
                    msg.grf_right_lower,
                    msg.grf_left_upper,
                    msg.grf_right_upper,
                    msg.z_com_desired,
                    msg.z_com_actual,
                    msg.domain,
                    msg.fallback_in_use,
                    msg.backup_in_use,
                )
                # keep the GRF peak of each decimation window so that impacts are not lost
                if pending_peak is None or max(row[1], row[2]) > max(
                    pending_peak[1], pending_peak[2]
                ):
                    pending_peak = row
                k += 1
                if k % status_decimate == 0:
                    st_rows.append(pending_peak)
                    pending_peak = None
                continue
            t = stamp_s(msg) if hasattr(msg, 'header') else message.log_time * 1e-9
            raw[topic].append((t, msg))
    if pending_peak is not None:
        st_rows.append(pending_peak)
    s = Series()
    states = raw.get('/cassie/state/low_rate', [])
    if states:
        s.t = np.array([t for t, _ in states])
        s.com = np.array(
            [[m.com_position.x, m.com_position.y, m.com_position.z] for _, m in states]
        )
        s.vcom = np.array(
            [[m.com_velocity.x, m.com_velocity.y, m.com_velocity.z] for _, m in states]
        )
        s.pelvis = np.array(
            [
                [m.pelvis_pose.position.x, m.pelvis_pose.position.y, m.pelvis_pose.position.z]
                for _, m in states
            ]
        )
        s.foot = np.array(
            [
                [
                    [m.left_foot_position.x, m.left_foot_position.y, m.left_foot_position.z],
                    [m.right_foot_position.x, m.right_foot_position.y, m.right_foot_position.z],
                ]
                for _, m in states
            ]
        )
        s.fz = np.array(
            [[m.left_foot_wrench.force.z, m.right_foot_wrench.force.z] for _, m in states]
        )
        s.contact = np.array([[m.left_contact, m.right_contact] for _, m in states], bool)
        s.mode = np.array([m.mode for _, m in states], int)
    if st_rows:
        a = np.array(st_rows, dtype=float)
        s.st_t = a[:, 0]
        s.st_grf = a[:, 1:3]
        s.st_lo = a[:, 3:5]
        s.st_hi = a[:, 5:7]
        s.st_zd, s.st_za = a[:, 7], a[:, 8]
        s.st_domain = a[:, 9].astype(int)
        s.st_fallback = a[:, 10].astype(bool)
        s.st_backup = a[:, 11].astype(bool)
    s.st_count = k
    peaks = raw.get('/cassie/foot_force_peak', [])
    if peaks:
        s.fz_peak_t = np.array([t for t, _ in peaks])
        s.fz_peak = np.array([[m.vector.x, m.vector.y] for _, m in peaks])
    s.refs = raw.get('/planner/reference', [])
    s.terrain = raw.get('/downstep/terrain', [])
    s.announce = raw.get('/downstep/announce', [])
    s.inject = raw.get('/downstep/inject', [])
    return s


def commanded_speed(s: Series) -> float:
    """The forward speed of the last walking /planner/reference [m/s]; NaN if none."""
    return next((m.velocity_x for _, m in reversed(s.refs) if m.mode == MODE_WALK), math.nan)


def touchdowns(t: np.ndarray, fz: np.ndarray) -> np.ndarray:
    """The touchdowns of one foot: indices where fz rises above CONTACT_FZ_N after the foot was
    unloaded for at least DEBOUNCE_S (the one touchdown detector of the tools: the run summary,
    the bag facts, the benches and the one-process loop count steps with it)."""
    on = fz > CONTACT_FZ_N
    out, t_off = [], None
    for i in range(1, len(on)):
        if on[i - 1] and not on[i]:
            t_off = t[i]
        elif on[i] and not on[i - 1] and t_off is not None and t[i] - t_off >= DEBOUNCE_S:
            out.append(i)
    return np.array(out, int)


def all_touchdowns(s: Series) -> list[tuple[float, int, np.ndarray]]:
    """(t, leg 0 left / 1 right, foot position at the touchdown), time ordered."""
    out = []
    for leg in (0, 1):
        for i in touchdowns(s.t, s.fz[:, leg]):
            out.append((float(s.t[i]), leg, s.foot[i, leg].copy()))
    return sorted(out, key=lambda r: r[0])


def step_lengths(s: Series) -> list[tuple[float, float, int]]:
    """(t of touchdown, x distance from the other foot's last touchdown, leg) per touchdown."""
    tds = all_touchdowns(s)
    out = []
    last = {0: None, 1: None}
    for t, leg, p in tds:
        other = last[1 - leg]
        if other is not None:
            out.append((t, float(p[0] - other[0]), leg))
        last[leg] = p
    return out


def section(s: Series) -> dict | None:
    """The downstep section as the terrain last reported it (with its drop time, if any)."""
    for t, m in reversed(s.terrain):
        if m.active:
            return {
                'kind': int(m.kind),
                'depth_m': float(m.depth),
                'x_start_m': float(m.x_start),
                'x_end_m': float(m.x_end),
                'drop_time_s': float(m.drop_time),
                'reported_s': t,
            }
    return None


def _first_index(mask: np.ndarray) -> int:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else -1


def _leg_peak(s: Series, t_met: float, leg: int, window_s: float) -> dict | None:
    """The peak vertical GRF of `leg` in [t_met, t_met + window_s] (sim ground truth), with the
    controller's force (QP) and band over the same window; None when no sample falls in it.

    From /cassie/foot_force_peak when the bag has it (the peak over every 2 kHz tick; the
    window's first sample also covers the 5 ms before t_met, in which the foot touched down),
    else from the 200 Hz state samples, which can miss a 2-5 ms touchdown spike; 'source' says
    which.
    """
    if s.fz_peak_t.size:
        t_src, f_src, source = s.fz_peak_t, s.fz_peak, 'foot_force_peak'
    else:
        t_src, f_src, source = s.t, s.fz, 'state samples'
    wi = (t_src >= t_met) & (t_src <= t_met + window_s)
    if not wi.any():
        return None
    k = int(np.argmax(f_src[wi, leg]))
    t_k = float(t_src[wi][k])
    fz = float(f_src[wi][k, leg])
    out = {
        'fz_n': fz,
        't_s': t_k,
        'body_weights': fz / WEIGHT_N,
        'window_s': window_s,
        'source': source,
    }
    wsi = (s.st_t >= t_met) & (s.st_t <= t_met + window_s)
    if wsi.any():
        lo, hi = s.st_lo[wsi, leg], s.st_hi[wsi, leg]
        out.update(
            band_upper_max_n=float(np.nanmax(hi)) if np.isfinite(hi).any() else math.nan,
            band_lower_min_n=float(np.nanmin(lo)) if np.isfinite(lo).any() else math.nan,
            qp_fz_max_n=float(np.max(s.st_grf[wsi, leg])),
        )
        j = int(np.argmin(np.abs(s.st_t - t_k)))
        out['band_at_peak_n'] = [float(s.st_lo[j, leg]), float(s.st_hi[j, leg])]
    return out


def downstep_facts(s: Series, speed_cmd_mps: float, z_com_nominal_m: float = math.nan) -> dict:
    """What happened at the downstep, from the bag.

    - met: the first touchdown of a foot inside [x_start, x_end) (ground truth, foot force);
    - detection (unplanned): the first /planner/reference with downstep_status DETECTED, and the
      penetration then: the expected foot height (ground_height of the step's last reference
      before the detection + FOOT_HEIGHT_M) minus the swing foot's height in the state then;
    - impact peak (the collision): the downstep leg's vertical GRF within IMPACT_WINDOW_S
      (50 ms) of meeting (peak hold, else state samples: `_leg_peak`), with the controller's
      force and band there;
    - loading peak (weight acceptance): the same within LOADING_WINDOW_S (0.2 s);
    - peak vertical GRF from the state (foot wrench, all feet) from 0.1 s before the meeting to
      the end of the second step after it; and the controller's band at the peak;
    - recovery: steps after the meeting until the mean CoM height over a step (above the stance
      ground) and the mean forward CoM speed over a step stay within 10 % of nominal.
    """
    out: dict = {}
    sec = section(s)
    if sec is None:
        return {'present': False}
    out.update(
        present=True,
        kind='planned' if sec['kind'] == KIND_PLANNED else 'unplanned',
        depth_m=sec['depth_m'],
        x_start_m=sec['x_start_m'],
        x_end_m=sec['x_end_m'],
    )
    if math.isfinite(sec['drop_time_s']):
        out['drop_time_s'] = sec['drop_time_s']
    out['announced'] = len(s.announce) > 0
    out['announce_times_s'] = [t for t, _ in s.announce]
    out['injected_times_s'] = [t for t, _ in s.inject]
    if s.announce:
        a = s.announce[0][1]
        out['announce'] = {
            'kind': int(a.kind),
            'depth_m': float(a.depth),
            'x_start_m': float(a.x_start),
            'length_m': float(a.length),
        }
    tds = all_touchdowns(s)
    met = next(
        ((t, leg, p) for t, leg, p in tds if sec['x_start_m'] <= p[0] < sec['x_end_m']), None
    )
    if met is None:
        out['met'] = None
        return out
    t_met, leg_met, p_met = met
    out['met'] = {
        't_s': t_met,
        'x_m': float(p_met[0]),
        'leg': 'left' if leg_met == 0 else 'right',
        'foot_z_m': float(p_met[2]),
    }
    # the foot really stood on the lowered floor, not bridging the near edge with its heel on
    # the upper level (the foot then pivots about the edge and its point may sink most of the
    # depth; seen with the heel end up to 0.4 cm inside the edge): its whole sole landed within
    # the section, the heel end at least EDGE_MARGIN_M past the near edge (a toe near the far
    # riser is fine), and its lowest loaded foot point there within FLOOR_WINDOW_S went down
    # FLOOR_SHARE of the depth
    sole_inside = (
        p_met[0] - FOOT_HALF_EXTENT_M >= sec['x_start_m'] + EDGE_MARGIN_M
        and p_met[0] + FOOT_HALF_EXTENT_M <= sec['x_end_m']
    )
    wf = (s.t >= t_met) & (s.t <= t_met + FLOOR_WINDOW_S)
    wf &= s.fz[:, leg_met] > CONTACT_FZ_N
    wf &= (s.foot[:, leg_met, 0] >= sec['x_start_m']) & (s.foot[:, leg_met, 0] < sec['x_end_m'])
    z_floor = LEVEL_Z_M - sec['depth_m'] + FOOT_HEIGHT_M
    z_low = float(np.min(s.foot[wf, leg_met, 2])) if wf.any() else math.nan
    out['met'].update(
        foot_z_min_m=z_low,
        floor_foot_z_m=z_floor,
        sole_inside=bool(sole_inside),
        floor_reached=bool(
            sole_inside
            and math.isfinite(z_low)
            and z_low <= LEVEL_Z_M + FOOT_HEIGHT_M - FLOOR_SHARE * sec['depth_m']
        ),
    )
    # the pelvis went down with the foot: lowest pelvis/CoM height within 0.6 s after meeting
    i_met = _first_index(s.t >= t_met)
    before = (s.t >= t_met - 1.0) & (s.t < t_met - 0.4)
    after = (s.t >= t_met) & (s.t < t_met + 0.6)
    if before.any() and after.any():
        out['pelvis_z_before_m'] = float(np.mean(s.pelvis[before, 2]))
        out['pelvis_z_min_after_m'] = float(np.min(s.pelvis[after, 2]))
        out['pelvis_drop_m'] = out['pelvis_z_before_m'] - out['pelvis_z_min_after_m']
        out['com_z_before_m'] = float(np.mean(s.com[before, 2]))
        out['com_z_min_after_m'] = float(np.min(s.com[after, 2]))
    # CoM lowering before the swing foot lands (planned vs unplanned): CoM height at the
    # meeting against its mean over the step before the downstep step
    if i_met >= 0 and before.any():
        out['com_z_at_touchdown_m'] = float(s.com[i_met, 2])
        out['com_lowered_before_touchdown_m'] = out['com_z_before_m'] - float(s.com[i_met, 2])
    # detection
    det = next(((t, m) for t, m in s.refs if m.downstep_status == DOWNSTEP_DETECTED), None)
    if det is not None:
        t_det, m_det = det
        j = _first_index(s.t >= t_det)
        swing = 1 - int(m_det.stance_leg)
        # the ground the planner expected under the swing foot before it detected anything:
        # the last reference of the same step before the detection
        prior = [
            m
            for t, m in s.refs
            if t < t_det
            and m.step_index == m_det.step_index
            and m.downstep_status != DOWNSTEP_DETECTED
        ]
        z_expected = (prior[-1].ground_height if prior else 0.0) + FOOT_HEIGHT_M
        z_foot = float(s.foot[j, swing, 2]) if j >= 0 else math.nan
        out['detection'] = {
            't_s': t_det,
            'dt_after_drop_s': t_det - sec['drop_time_s']
            if math.isfinite(sec['drop_time_s'])
            else math.nan,
            'dt_before_touchdown_s': t_met - t_det,
            'foot_below_expected_m': z_expected - z_foot,
            'expected_foot_z_m': z_expected,
            'foot_z_m': z_foot,
            'depth_estimate_first_m': float(m_det.downstep_depth),
            'depth_estimate_final_m': float(
                max(m.downstep_depth for t, m in s.refs if m.downstep_status == DOWNSTEP_DETECTED)
            ),
            'step_index': int(m_det.step_index),
        }
    else:
        out['detection'] = None
    # impact (collision) and weight-acceptance peaks of the downstep leg after meeting it
    for key, window in (
        ('grf_impact_peak', IMPACT_WINDOW_S),
        ('grf_loading_peak', LOADING_WINDOW_S),
    ):
        pk = _leg_peak(s, t_met, leg_met, window)
        if pk is not None:
            out[key] = pk
    # peak vertical GRF around the downstep (ground truth) and the controller's band
    tds_after = [r for r in tds if r[0] > t_met]
    t_win_end = tds_after[1][0] if len(tds_after) >= 2 else s.t[-1]
    w = (s.t >= t_met - 0.1) & (s.t <= t_win_end)
    if w.any():
        fz = s.fz[w]
        i, leg = np.unravel_index(np.argmax(fz), fz.shape)
        t_pk = float(s.t[w][i])
        out['grf_peak'] = {
            'fz_n': float(fz[i, leg]),
            't_s': t_pk,
            'leg': 'left' if leg == 0 else 'right',
        }
        ws = (s.st_t >= t_met - 0.1) & (s.st_t <= t_win_end)
        if ws.any():
            g = s.st_grf[ws]
            i2, leg2 = np.unravel_index(np.argmax(g), g.shape)
            out['grf_peak_qp'] = {
                'fz_n': float(g[i2, leg2]),
                't_s': float(s.st_t[ws][i2]),
                'band_lower_n': float(s.st_lo[ws][i2, leg2]),
                'band_upper_n': float(s.st_hi[ws][i2, leg2]),
            }
            # the measured force on the downstep leg against the band over the window
            hi = s.st_hi[ws][:, leg_met]
            ok = np.isfinite(hi)
            out['grf_band_upper_max_n'] = float(np.nanmax(hi)) if ok.any() else math.nan
    # recovery: steps (touchdowns) after meeting until height and speed are within 10 %
    nominal_z = z_com_nominal_m
    if not math.isfinite(nominal_z) and before.any():
        nominal_z = out['com_z_before_m']
    out['recovery'] = recovery_steps(s, t_met, sec, speed_cmd_mps, nominal_z)
    # distance walked past the downstep (pelvis x at the end beyond x_end)
    out['distance_past_section_m'] = float(s.pelvis[-1, 0] - sec['x_end_m'])
    return out


def recovery_steps(s: Series, t_met: float, sec: dict, v_nom: float, z_nom: float) -> dict:
    """Count touchdowns after the meeting until the CoM height above the ground under the CoM
    and the forward CoM speed, each averaged over the gait cycle (two steps) that starts at the
    touchdown, are within RECOVERY_TOL of nominal and stay so for the rest of the run; the
    nominal speed is the mean speed over the 4 steps before the downstep (the robot's real
    walking speed), falling back to the command."""
    tds = [r[0] for r in all_touchdowns(s)]
    before = [t for t in tds if t < t_met][-5:]
    v_ref = v_nom
    if len(before) >= 2:
        m = (s.t >= before[0]) & (s.t < before[-1])
        v_ref = float(np.mean(s.vcom[m, 0])) if m.any() else v_nom
    after = [t for t in tds if t >= t_met - 1e-9]
    ok_z, ok_v = [], []
    # means over one gait cycle (two steps) from each touchdown: the 0.6 m/s gait has a
    # period-2 speed oscillation of about +-15 % on flat ground, which a one-step mean would
    # count as "not recovered" for ever
    for a, b in zip(after[:-2], after[2:], strict=False):
        m = (s.t >= a) & (s.t < b)
        if not m.any():
            continue
        x = s.com[m, 0]
        ground = np.where((x >= sec['x_start_m']) & (x < sec['x_end_m']), -sec['depth_m'], 0.0)
        z = float(np.mean(s.com[m, 2] - ground))
        v = float(np.mean(s.vcom[m, 0]))
        ok_z.append(abs(z - z_nom) <= RECOVERY_TOL * z_nom)
        ok_v.append(abs(v - v_ref) <= RECOVERY_TOL * abs(v_ref))

    def settle(ok):
        # number of steps after which ok holds to the end (None: never)
        for k in range(len(ok)):
            if all(ok[k:]):
                return k
        return None

    return {
        'steps_com_height': settle(ok_z),
        'steps_forward_speed': settle(ok_v),
        'nominal_com_height_m': z_nom,
        'nominal_speed_mps': v_ref,
        'steps_evaluated': len(ok_z),
    }
