"""The compiled closed loop: one numba episode kernel and its parallel batch driver.

Nothing here re-implements physics or control. The hot pure functions of the package
(plant RK4, LQR and PFL laws, camera projection, pitch correction, triangulation, the
switched servo law) are registered with :func:`numba.extending.register_jitable` *at
import of this module*: they stay the very same Python function objects, so the Python
path keeps calling them as plain Python, and numba compiles those same sources when this
module's kernels call them. What lives here is the orchestration of
:class:`wipservo.sim.Simulator` (the order of operations per tick, zero-order hold, the
status rules) and of :class:`wipservo.sim.VisualServoSource` (camera -> features ->
servo, latency and lost-landmark rules) written as one loop over flat arrays; the tests
check it against the Python path.

Episode description (built by :mod:`wipservo.sim.compiled`): an int64 array ``ip`` and
a float64 array ``fp`` with the layouts of the ``I_*`` and ``F_*`` constants below.
"""

from __future__ import annotations

import hashlib
import math
import os

import numpy as np
from numba import njit, prange
from numba.extending import register_jitable

from ..control import base as _base
from ..control import lqr as _lqr
from ..control import pfl as _pfl
from ..control import servo as _servo
from ..dynamics import integrate as _integrate
from ..dynamics import kinematics as _kinematics
from ..dynamics import trig as _trig
from ..dynamics import wip as _wip
from ..vision import _kernels as _vk

# --------------------------------------------------------------------------- one source
#: The package functions compiled into the kernels (registered, not copied).
JITABLE_FUNCTIONS = (
    _trig.sincos,
    _wip.generalized_forces, _wip.xi_bias, _wip.xi_bias_sc, _wip.yaw_inertia, _wip.xi_accel,
    _wip.xi_accel_sc, _wip.torque_free_row, _wip.torque_free_row_sc,
    _integrate.wip_deriv_scalar, _integrate.wip_deriv, _integrate.wip_rk4_scalar,
    _integrate.wip_rk4_inplace,
    _kinematics.unicycle_step, _kinematics.wrap_angle, _base.saturate,
    _lqr.lqr_law, _lqr.lqr_reference_rates, _pfl._pfl_terms, _pfl._pfl_terms_sc, _pfl.pfl_law,
    _pfl.pfl_outer_loop, *_servo.JITABLE_FUNCTIONS,
    _vk.project_point, _vk.in_image, _vk.pitch_correct_exact_point,
    _vk.pitch_correct_first_order_point, _vk.bearing_point, _vk.triangulate_theta_error,
    _vk.wrap_angle, _vk.triangulate_theta_candidates, _vk.track_theta_error,
)
#: Inlined at numba IR level (``inline="always"``), so that LLVM sees the whole plant step
#: and controller law inside the lockstep lane loop and can vectorize it (LLVM's own
#: inliner leaves these functions as calls, and a call stops the loop vectorizer).
INLINED_FUNCTIONS = (
    _integrate.wip_deriv_scalar, _integrate.wip_rk4_scalar,
    _lqr.lqr_law, _pfl.pfl_law, _pfl.pfl_outer_loop,
)
for _fn in JITABLE_FUNCTIONS:
    if any(_fn is f for f in INLINED_FUNCTIONS):
        register_jitable(inline="always")(_fn)
    else:
        register_jitable(_fn)

wip_rk4_inplace = _integrate.wip_rk4_inplace
wip_rk4_scalar = _integrate.wip_rk4_scalar
unicycle_step = _kinematics.unicycle_step
lqr_law = _lqr.lqr_law
lqr_reference_rates = _lqr.lqr_reference_rates
pfl_law = _pfl.pfl_law
pfl_outer_loop = _pfl.pfl_outer_loop
servo_law = _servo.servo_law
project_point = _vk.project_point
in_image = _vk.in_image
pitch_correct_exact_point = _vk.pitch_correct_exact_point
pitch_correct_first_order_point = _vk.pitch_correct_first_order_point
bearing_point = _vk.bearing_point
triangulate_theta_error = _vk.triangulate_theta_error
triangulate_theta_candidates = _vk.triangulate_theta_candidates
track_theta_error = _vk.track_theta_error
vision_wrap_angle = _vk.wrap_angle
M_MODE, M_SWITCHES, DONE = _servo.M_MODE, _servo.M_SWITCHES, _servo.DONE
N_MEM = _servo.N_MEM

# --------------------------------------------------------------------------- cache stamp
_THIS_FILE = os.path.abspath(__file__)


def _dependency_digest() -> bytes:
    """sha256 over the sources of every module whose functions the kernels compile."""
    h = hashlib.sha256()
    mods = sorted({fn.__module__ for fn in JITABLE_FUNCTIONS} | {__name__})
    import sys

    for name in mods:
        path = getattr(sys.modules[name], "__file__", None)
        if path and os.path.exists(path):
            with open(path, "rb") as fh:
                h.update(fh.read())
    h.update(np.__version__.encode())
    return h.digest()


def _install_cache_locator() -> None:
    """Make numba's on-disk cache of these kernels depend on all compiled sources.

    numba keys a cached kernel on its own file only; the physics and control functions
    it inlines live in other files. This prepends a locator (numba's documented
    extension point, ``CacheImpl._locator_classes``) that behaves like the default one
    for this file but stamps the cache with a digest of every dependency, so editing,
    e.g., ``dynamics/wip.py`` recompiles instead of loading a stale kernel.
    """
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover - numba internals moved
        return
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    if impl is None or not hasattr(impl, "_locator_classes"):  # pragma: no cover
        return
    if any(getattr(c, "_wipservo", False) for c in impl._locator_classes):
        return
    defaults = list(impl._locator_classes)
    digest = _dependency_digest()

    class _DependencyStampedLocator:
        _wipservo = True

        @classmethod
        def from_function(cls, py_func, py_file):  # noqa: ANN001, ANN206 - numba API
            if os.path.abspath(py_file) != _THIS_FILE:
                return None
            for base in defaults:
                loc = base.from_function(py_func, py_file)
                if loc is not None:
                    stamp = loc.get_source_stamp()
                    loc.get_source_stamp = lambda stamp=stamp: (stamp, digest)
                    return loc
            return None

    impl._locator_classes = [_DependencyStampedLocator] + defaults


_install_cache_locator()

# --------------------------------------------------------------------------- layouts
# int64 episode array
(I_PLANT, I_CTRL, I_LQR_REF, I_PFL_ZERO, I_PFL_LITERAL, I_REF, I_METHOD, I_THETA_TRUE,
 I_LATENCY, I_N_STEPS, I_CONTROL_EVERY, I_FRAME_EVERY, I_RECORD_EVERY, I_HAS_GOAL,
 I_SEED, I_NOISE) = range(16)
N_I = 16
PLANT_WIP, PLANT_UNICYCLE = 0, 1
CTRL_NONE, CTRL_LQR, CTRL_PFL = 0, 1, 2
REF_CONSTANT, REF_VISUAL = 0, 1
METHOD_EXACT, METHOD_FIRST_ORDER, METHOD_RAW = 0, 1, 2

# float64 episode array
F_PA = 0                   # plant parameters (WIPParams.as_array), 21
F_UNI = 21                 # unicycle R, W, v_limit, omega_limit
F_DT, F_FALL, F_TAU_PLANT, F_CONST_V, F_CONST_W = 25, 26, 27, 28, 29
F_CPA = 30                 # controller model parameters, 21
F_K = 51                   # LQR gain (2, 6) row-major, 12
F_TAU_CTRL, F_K1, F_K2, F_KRHO, F_RHO_MAX, F_KOMEGA = 63, 64, 65, 66, 67, 68
F_G = 69                   # servo gains, N_GAINS (control.servo)
F_PTS = F_G + _servo.N_GAINS  # landmark dots (5, 3), 15
(F_LAM, F_AXLE, F_MOUNT, F_HMIN, F_HMAX, F_NMIN, F_NMAX, F_LX, F_LY, F_FACING, F_SIZE,
 F_LOST_TIMEOUT, F_PIX_STD, F_RANGE_STD, F_PITCH_STD, F_DROPOUT) = range(F_PTS + 15, F_PTS + 31)
# theta_tilde tracker (ThetaTracking): enabled flag, assumed bearing noise sigma_b,
# process_std, min_quality, gate, llr_lock, max_acquire_frames
(F_TR_ON, F_TR_SIGMA_B, F_TR_PROC, F_TR_QMIN, F_TR_GATE, F_TR_LLR,
 F_TR_MAXACQ) = range(F_PTS + 31, F_PTS + 38)
N_F = F_PTS + 38
N_PA = 21

# status codes: index into wipservo.sim.result.STATUSES
ST_RUNNING, ST_COMPLETED, ST_DONE, ST_FELL, ST_LOST, ST_TIMEOUT, ST_DIVERGED = range(-1, 6)
# diagnostic array: why and where the run ended (for the messages)
D_K, D_CAUSE, D_INDEX, D_VALUE = 0, 1, 2, 3
D_SPRE = 4                 # pre-step state (9) of a plant-step divergence
D_UAPP = 13                # applied input (2) of that step
N_DIAG = 15
CAUSE_NONE, CAUSE_CONTROLLER, CAUSE_PLANT = 0, 1, 2
# summary array
(S_STATUS, S_T_END, S_MAX_RHO, S_RMS_RHO, S_MAX_TAU, S_N_REC, S_N_FRAMES, S_MODE,
 S_SWITCHES, S_K_END, S_INFO_SEEN, S_SERVO_RAN) = range(12)
N_SUMMARY = 12
# frame columns (after "t"): the keys VisualServoSource records, in its order
N_FRAME_BASE = 8 + 4 * 5
N_FRAME_COLS = 1 + N_FRAME_BASE + 5
N_INFO_LQR, N_INFO_PFL = 5, 7
N_INFO = 7

_NAN = math.nan
_DBL_MIN = 2.2250738585072014e-308


# --------------------------------------------------------------------------- helpers
@register_jitable
def _two_prod(x: float, y: float) -> tuple[float, float]:
    """Exact product x y = p + e (Dekker / Veltkamp split)."""
    p = x * y
    c = 134217729.0 * x
    xh = c - (c - x)
    xl = x - xh
    c = 134217729.0 * y
    yh = c - (c - y)
    yl = y - yh
    return p, ((xh * yh - p) + xh * yl + xl * yh) + xl * yl


@register_jitable
def _vector_norm2(x0: float, x1: float, mx: float) -> float:
    """CPython's ``vector_norm`` for two finite, non-negative entries, max ``mx`` > 0."""
    e = math.frexp(mx)[1]
    scale = math.ldexp(1.0, -e)
    csum, f1, f2 = 1.0, 0.0, 0.0
    for x in (x0 * scale, x1 * scale):
        hi, lo = _two_prod(x, x)
        s = csum + hi
        f2 += (csum - s) + hi
        csum = s
        f1 += lo
    h = math.sqrt(csum - 1.0 + (f1 + f2))
    hi, lo = _two_prod(-h, h)
    s = csum + hi
    f2 += (csum - s) + hi
    csum = s
    f1 += lo
    x = csum - 1.0 + (f1 + f2)
    h += x / (2.0 * h)
    return h / scale


@register_jitable
def py_hypot(a: float, b: float) -> float:
    """CPython's ``math.hypot`` (its correctly rounded ``vector_norm``) bit for bit.

    numba's ``math.hypot`` calls the C library, which differs from CPython in the last
    bit for about 0.5 % of arguments; this port keeps the compiled and Python paths
    bit-identical.
    """
    x0, x1 = abs(a), abs(b)
    if math.isinf(x0) or math.isinf(x1):
        return math.inf
    if x0 != x0 or x1 != x1:
        return _NAN
    mx = x0 if x0 > x1 else x1
    if mx == 0.0:
        return mx
    if math.frexp(mx)[1] < -1023:  # subnormal: scale up first, as CPython does
        return _DBL_MIN * _vector_norm2(x0 / _DBL_MIN, x1 / _DBL_MIN, mx / _DBL_MIN)
    return _vector_norm2(x0, x1, mx)


@register_jitable
def _clip(x: float, lim: float) -> float:
    """``np.clip(x, -lim, lim)`` for a finite x."""
    return -lim if x < -lim else (lim if x > lim else x)


@register_jitable
def _randn() -> float:
    return np.random.standard_normal()  # noqa: NPY002 - numba's per-thread generator


# --------------------------------------------------------------------------- episode
@register_jitable
def _record_row(nrec, t, s, u_cmd0, u_cmd1, u0, u1, ref0, ref1, info, rec_t, rec_s, rec_ucmd,
                rec_u, rec_ref, rec_info):
    """Write record row ``nrec`` (the Simulator's ``_record``)."""
    rec_t[nrec] = t
    for i in range(9):
        rec_s[nrec, i] = s[i]
    rec_ucmd[nrec, 0], rec_ucmd[nrec, 1] = u_cmd0, u_cmd1
    rec_u[nrec, 0], rec_u[nrec, 1] = u0, u1
    rec_ref[nrec, 0], rec_ref[nrec, 1] = ref0, ref1
    for i in range(N_INFO):
        rec_info[nrec, i] = info[i]


@register_jitable
def _accumulate(rho, u0, u1, max_rho, sum_rho2, max_tau):
    """Running max |rho|, sum rho^2 and max |tau| over the recorded rows."""
    ar = abs(rho)
    if ar > max_rho:
        max_rho = ar
    sum_rho2 += rho * rho
    if abs(u0) > max_tau:
        max_tau = abs(u0)
    if abs(u1) > max_tau:
        max_tau = abs(u1)
    return max_rho, sum_rho2, max_tau


@register_jitable
def _episode(ip, fp, s0, record, rec_t, rec_s, rec_ucmd, rec_u, rec_ref, rec_info,
             frames, summ, s_out, diag):
    """Run one closed loop; the ``Simulator.step`` semantics, tick by tick.

    Writes the records (when ``record``), the summary ``summ``, the final state ``s_out``
    and the end diagnostics ``diag``.
    """
    plant = ip[I_PLANT]
    ctrl = ip[I_CTRL]
    lqr_ref = ip[I_LQR_REF]
    pfl_zero = ip[I_PFL_ZERO] != 0
    pfl_literal = ip[I_PFL_LITERAL] != 0
    ref_kind = ip[I_REF]
    method = ip[I_METHOD]
    theta_true_src = ip[I_THETA_TRUE] != 0
    latency = ip[I_LATENCY]
    n_steps = ip[I_N_STEPS]
    control_every = ip[I_CONTROL_EVERY]
    frame_every = ip[I_FRAME_EVERY]
    record_every = ip[I_RECORD_EVERY]
    has_goal = ip[I_HAS_GOAL] != 0
    noisy = ip[I_NOISE] != 0
    if noisy:
        np.random.seed(ip[I_SEED] % 4294967296)  # noqa: NPY002 - numba's generator

    pa = fp[F_PA:F_PA + N_PA]
    uni_r, uni_w = fp[F_UNI], fp[F_UNI + 1]
    uni_vlim, uni_wlim = fp[F_UNI + 2], fp[F_UNI + 3]
    dt = fp[F_DT]
    fall_limit = fp[F_FALL]
    tau_plant = fp[F_TAU_PLANT]
    cpa = fp[F_CPA:F_CPA + N_PA]
    K = fp[F_K:F_K + 12].reshape((2, 6))
    tau_ctrl = fp[F_TAU_CTRL]
    K1, K2, k_rho = fp[F_K1], fp[F_K2], fp[F_KRHO]
    rho_max, k_omega = fp[F_RHO_MAX], fp[F_KOMEGA]
    g = fp[F_G:F_G + _servo.N_GAINS]
    pts = fp[F_PTS:F_PTS + 15].reshape((5, 3))
    lam, axle_h, mount_h = fp[F_LAM], fp[F_AXLE], fp[F_MOUNT]
    h_min, h_max, n_min, n_max = fp[F_HMIN], fp[F_HMAX], fp[F_NMIN], fp[F_NMAX]
    lx, ly, facing, lm_size = fp[F_LX], fp[F_LY], fp[F_FACING], fp[F_SIZE]
    lost_timeout = fp[F_LOST_TIMEOUT]
    pix_std, range_std = fp[F_PIX_STD], fp[F_RANGE_STD]
    pitch_std, dropout = fp[F_PITCH_STD], fp[F_DROPOUT]
    c_R, c_W = cpa[3], cpa[4]
    tr_on = fp[F_TR_ON] != 0.0
    tr_sigma_b, tr_proc, tr_qmin = fp[F_TR_SIGMA_B], fp[F_TR_PROC], fp[F_TR_QMIN]
    tr_gate, tr_llr, tr_maxacq = fp[F_TR_GATE], fp[F_TR_LLR], fp[F_TR_MAXACQ]

    s = s0.copy()
    s_pre = np.empty(9)
    work = np.empty((5, 9))
    u_cmd0 = u_cmd1 = 0.0
    u0 = u1 = 0.0
    ref0 = ref1 = 0.0
    info = np.full(N_INFO, _NAN)
    ctrl_ran = False
    info_seen = False
    # LQR reference memory
    lqr_tprev_ok = False
    lqr_tprev = 0.0
    th_r_ref_i = th_l_ref_i = 0.0
    dth_r_prev = dth_l_prev = 0.0
    # visual source memory
    m = np.zeros(N_MEM)
    lost = False
    lost_since = 0.0
    theta_est = _NAN
    tk_est = tk_var = tk_tprev = _NAN
    tk_llr = tk_phase = tk_nacq = 0.0
    qlen = latency + 1
    q_t = np.empty(qlen)
    q_r = np.empty(qlen)
    q_v = np.empty(qlen)
    q_theta = np.empty(qlen)
    q_beta = np.empty(qlen)
    q_head = 0
    q_n = 0
    hh = np.empty(5)
    nn = np.empty(5)
    hc = np.empty(5)
    nc = np.empty(5)
    vis = np.zeros(5, dtype=np.bool_)
    servo_ran = False
    # controller outputs (defined on every path for the type inference)
    c0 = c1 = raw_l = raw_r = 0.0
    th_r_ref = th_l_ref = 0.0
    rho_d = alpha = h21 = h22 = guard = 0.0

    nrec = 0
    nfr = 0
    last_t = 0.0
    max_rho = 0.0
    sum_rho2 = 0.0
    max_tau = 0.0
    status = ST_RUNNING
    cause = CAUSE_NONE
    d_index = 0
    d_value = 0.0
    k = 0
    fcount = ccount = rcount = 0
    while True:
        t = k * dt
        do_record = False
        if fcount == 0:
            # ---------------------------------------------------- reference source
            fstatus = ST_RUNNING
            frame_servo = False
            if ref_kind == REF_CONSTANT:
                ref0, ref1 = fp[F_CONST_V], fp[F_CONST_W]
            else:
                x, y, psi, rho = s[0], s[1], s[2], s[3]
                rho_meas = rho + (pitch_std * _randn() if pitch_std != 0.0 else 0.0)
                nvis = 0
                for i in range(5):
                    hi, ni, zc = project_point(pts[i, 0], pts[i, 1], pts[i, 2], x, y, psi, rho,
                                               axle_h, mount_h, lam)
                    if pix_std != 0.0 and zc > 0.0:
                        hi += pix_std * _randn()
                        ni += pix_std * _randn()
                    vis[i] = zc > 0.0 and in_image(hi, ni, h_min, h_max, n_min, n_max)
                    if dropout != 0.0 and np.random.random() < dropout:  # noqa: NPY002
                        vis[i] = False
                    if vis[i]:
                        nvis += 1
                    hh[i] = hi
                    nn[i] = ni
                    if method == METHOD_EXACT:
                        hc[i], nc[i] = pitch_correct_exact_point(hi, ni, rho_meas, lam)
                    elif method == METHOD_FIRST_ORDER:
                        hc[i], nc[i] = pitch_correct_first_order_point(hi, ni, rho_meas, lam)
                    else:
                        hc[i], nc[i] = hi, ni
                r_true = py_hypot(x - lx, y - ly)
                r = r_true + (range_std * _randn() if range_std != 0.0 else 0.0)
                theta_true = vision_wrap_angle(math.atan2(y - ly, x - lx) - facing)
                beta_true = vision_wrap_angle(math.atan2(y - ly, x - lx) + math.pi - psi)
                beta = bearing_point(hc[0], lam) if vis[0] else _NAN
                if theta_true_src:
                    theta = theta_true
                elif tr_on:
                    c1 = c2 = c3 = c4 = _NAN
                    if vis[0] and vis[1] and vis[4] and vis[2] and vis[3]:
                        b_plus = bearing_point((hc[1] + hc[4]) / 2.0, lam)
                        b_minus = bearing_point((hc[2] + hc[3]) / 2.0, lam)
                        c1, c2, c3, c4, _cq = triangulate_theta_candidates(
                            beta, b_plus, b_minus, r, lm_size, mount_h * math.sin(rho_meas))
                    (tk_est, tk_var, tk_llr, tk_phase, tk_nacq, tk_tprev,
                     theta_est) = track_theta_error(
                        tk_est, tk_var, tk_llr, tk_phase, tk_nacq, tk_tprev, t, s[4], beta, r,
                        lm_size, c1, c2, c3, c4, tr_sigma_b, tr_proc, tr_qmin, tr_gate,
                        tr_llr, tr_maxacq)
                    theta = theta_est
                else:
                    if vis[0] and vis[1] and vis[4] and vis[2] and vis[3]:
                        b_plus = bearing_point((hc[1] + hc[4]) / 2.0, lam)
                        b_minus = bearing_point((hc[2] + hc[3]) / 2.0, lam)
                        est = triangulate_theta_error(beta, b_plus, b_minus, r, lm_size,
                                                      mount_h * math.sin(rho_meas))
                        if math.isfinite(est):
                            theta_est = est
                    theta = theta_est
                v_now = s[4]
                visible = vis[0]
                vd = 0.0
                wd = 0.0
                queue_it = True
                if not visible:
                    if not lost:
                        lost = True
                        lost_since = t
                    if t - lost_since >= lost_timeout:
                        fstatus = ST_LOST
                        d_value = beta_true
                        queue_it = False
                else:
                    lost = False
                if queue_it:
                    j = (q_head + q_n) % qlen
                    q_t[j], q_r[j], q_v[j], q_theta[j], q_beta[j] = t, r, v_now, theta, beta
                    q_n += 1
                    if q_n > latency:
                        j = q_head
                        q_head = (q_head + 1) % qlen
                        q_n -= 1
                        if visible and math.isfinite(q_beta[j]) and math.isfinite(q_theta[j]):
                            vd, wd = servo_law(g, m, q_t[j], q_beta[j], q_r[j], q_theta[j],
                                               q_v[j])
                            frame_servo = True
                            servo_ran = True
                            if int(m[M_MODE]) == DONE:
                                fstatus = ST_DONE
                ref0, ref1 = vd, wd
                if record:
                    fr = frames[nfr]
                    fr[1], fr[2], fr[3], fr[4] = beta, beta_true, r, r_true
                    fr[5], fr[6], fr[7], fr[8] = theta, theta_true, float(nvis), rho_meas
                    for i in range(5):
                        fr[9 + 4 * i] = hh[i]
                        fr[10 + 4 * i] = nn[i]
                        fr[11 + 4 * i] = hc[i]
                        fr[12 + 4 * i] = nc[i]
                    if frame_servo:
                        fr[29], fr[30], fr[31] = m[M_MODE], m[_servo.M_BETA_T], m[_servo.M_D]
                        fr[32], fr[33] = vd, wd
                    else:
                        for i in range(29, 34):
                            fr[i] = _NAN
            if record:
                frames[nfr, 0] = t
            nfr += 1
            if fstatus != ST_RUNNING:
                status = fstatus
                do_record = True
        if status == ST_RUNNING and ccount == 0:
            # ---------------------------------------------------- balance controller
            if ctrl == CTRL_NONE:
                c0, c1 = ref0, ref1
            elif ctrl == CTRL_LQR:
                v, omega = s[4], s[5]
                th_l, th_r = s[7], s[8]
                dth_r = (v + 0.5 * c_W * omega) / c_R
                dth_l = (v - 0.5 * c_W * omega) / c_R
                dth_r_ref, dth_l_ref = lqr_reference_rates(cpa, ref0, ref1)
                if lqr_ref == 0:
                    if not lqr_tprev_ok:
                        th_r_ref_i, th_l_ref_i = th_r, th_l
                    else:
                        hstep = t - lqr_tprev
                        th_r_ref_i += dth_r_prev * hstep
                        th_l_ref_i += dth_l_prev * hstep
                    th_r_ref, th_l_ref = th_r_ref_i, th_l_ref_i
                elif lqr_ref == 1:
                    th_r_ref, th_l_ref = th_r, th_l
                else:
                    th_r_ref, th_l_ref = -th_l, -th_r
                lqr_tprev_ok = True
                lqr_tprev = t
                dth_r_prev, dth_l_prev = dth_r_ref, dth_l_ref
                c0, c1, raw_l, raw_r = lqr_law(K, th_r, dth_r, th_l, dth_l, s[3], s[6],
                                               th_r_ref, dth_r_ref, th_l_ref, dth_l_ref,
                                               tau_ctrl)
            else:
                v, omega = s[4], s[5]
                a, alpha, rho_d = pfl_outer_loop(v, omega, ref0, ref1, k_rho, rho_max,
                                                 k_omega, pfl_zero)
                c0, c1, raw_l, raw_r, h21, h22, guard = pfl_law(
                    cpa, s[3], v, omega, s[6], a, alpha, rho_d, K1, K2, pfl_literal, tau_ctrl)
            u_cmd0, u_cmd1 = c0, c1
            if not (math.isfinite(c0) and math.isfinite(c1)):
                status = ST_DIVERGED
                cause = CAUSE_CONTROLLER
                d_index = 0 if not math.isfinite(c0) else 1
                do_record = True
            else:
                if plant == PLANT_WIP:
                    u0, u1 = _clip(c0, tau_plant), _clip(c1, tau_plant)
                else:
                    u0, u1 = _clip(c0, uni_vlim), _clip(c1, uni_wlim)
                ctrl_ran = True
                if ctrl == CTRL_LQR:
                    info[0] = 0.0
                    info[1] = 1.0 if (c0 != raw_l or c1 != raw_r) else 0.0
                    info[2], info[3] = th_r_ref, th_l_ref
                    info[4] = raw_l + raw_r
                elif ctrl == CTRL_PFL:
                    info[0], info[1], info[2], info[3], info[4] = rho_d, alpha, h21, h22, guard
                    info[5] = 1.0 if (c0 != raw_l or c1 != raw_r) else 0.0
                    info[6] = raw_l + raw_r
        if status == ST_RUNNING and rcount == 0:
            do_record = True
        if do_record:
            # ---------------------------------------------------- record
            if record:
                _record_row(nrec, t, s, u_cmd0, u_cmd1, u0, u1, ref0, ref1, info, rec_t,
                            rec_s, rec_ucmd, rec_u, rec_ref, rec_info)
            if ctrl_ran:
                info_seen = True
            last_t = t
            max_rho, sum_rho2, max_tau = _accumulate(s[3], u0, u1, max_rho, sum_rho2, max_tau)
            nrec += 1
        if status != ST_RUNNING:
            break
        # -------------------------------------------------------- plant step
        for i in range(9):
            s_pre[i] = s[i]
        if plant == PLANT_WIP:
            wip_rk4_inplace(pa, s, u0, u1, dt, work)
        else:
            s[0], s[1], s[2] = unicycle_step(s[0], s[1], s[2], u0, u1, dt)
            s[4], s[5] = u0, u1
            s[7] += (u0 - 0.5 * uni_w * u1) / uni_r * dt
            s[8] += (u0 + 0.5 * uni_w * u1) / uni_r * dt
        k += 1
        t = k * dt
        # k % every == 0 without integer divisions in the hot loop
        fcount += 1
        if fcount == frame_every:
            fcount = 0
        ccount += 1
        if ccount == control_every:
            ccount = 0
        rcount += 1
        if rcount == record_every:
            rcount = 0
        finite = True
        for i in range(9):
            if not math.isfinite(s[i]):
                finite = False
                d_index = i
                break
        if not finite:
            status = ST_DIVERGED
            cause = CAUSE_PLANT
            break
        end = False
        if plant == PLANT_WIP and abs(s[3]) > fall_limit:
            status = ST_FELL
            end = True
        elif k >= n_steps:
            status = ST_TIMEOUT if has_goal else ST_COMPLETED
            end = True
        if end:
            if record:
                _record_row(nrec, t, s, u_cmd0, u_cmd1, u0, u1, ref0, ref1, info, rec_t,
                            rec_s, rec_ucmd, rec_u, rec_ref, rec_info)
            if ctrl_ran:
                info_seen = True
            last_t = t
            max_rho, sum_rho2, max_tau = _accumulate(s[3], u0, u1, max_rho, sum_rho2, max_tau)
            nrec += 1
            break

    summ[S_STATUS] = status
    summ[S_T_END] = last_t if nrec > 0 else 0.0
    summ[S_MAX_RHO] = max_rho
    summ[S_RMS_RHO] = math.sqrt(sum_rho2 / nrec) if nrec > 0 else 0.0
    summ[S_MAX_TAU] = max_tau
    summ[S_N_REC] = nrec
    summ[S_N_FRAMES] = nfr
    summ[S_MODE] = m[M_MODE] if servo_ran else _NAN
    summ[S_SWITCHES] = m[M_SWITCHES] if servo_ran else _NAN
    summ[S_K_END] = k
    summ[S_INFO_SEEN] = 1.0 if info_seen else 0.0
    summ[S_SERVO_RAN] = 1.0 if servo_ran else 0.0
    for i in range(9):
        s_out[i] = s[i]
    diag[D_K] = k
    diag[D_CAUSE] = cause
    diag[D_INDEX] = d_index
    diag[D_VALUE] = d_value
    for i in range(9):
        diag[D_SPRE + i] = s_pre[i]
    diag[D_UAPP], diag[D_UAPP + 1] = u0, u1


# --------------------------------------------------------------------------- entry points
@njit(cache=True, error_model="numpy")
def run_episode(ip, fp, s0, rec_t, rec_s, rec_ucmd, rec_u, rec_ref, rec_info, frames, summ,
                s_out, diag):
    """One recorded episode (arrays preallocated by the caller)."""
    _episode(ip, fp, s0, True, rec_t, rec_s, rec_ucmd, rec_u, rec_ref, rec_info, frames,
             summ, s_out, diag)


@njit(cache=True, parallel=True, error_model="numpy")
def run_batch_kernel(IP, FP, S0, SUMM, S_OUT, DIAG):
    """N independent unrecorded episodes in parallel (``prange`` over the rows)."""
    n = IP.shape[0]
    for e in prange(n):
        rec_t = np.empty(0)
        rec_2 = np.empty((0, 2))
        rec_s = np.empty((0, 9))
        rec_info = np.empty((0, N_INFO))
        frames = np.empty((0, N_FRAME_COLS))
        _episode(IP[e], FP[e], S0[e], False, rec_t, rec_s, rec_2, rec_2, rec_2, rec_info,
                 frames, SUMM[e], S_OUT[e], DIAG[e])


@njit(cache=True, error_model="numpy")
def run_batch_serial(IP, FP, S0, SUMM, S_OUT, DIAG):
    """The same as :func:`run_batch_kernel` on one thread (for timing and checks)."""
    n = IP.shape[0]
    for e in range(n):
        rec_t = np.empty(0)
        rec_2 = np.empty((0, 2))
        rec_s = np.empty((0, 9))
        rec_info = np.empty((0, N_INFO))
        frames = np.empty((0, N_FRAME_COLS))
        _episode(IP[e], FP[e], S0[e], False, rec_t, rec_s, rec_2, rec_2, rec_2, rec_info,
                 frames, SUMM[e], S_OUT[e], DIAG[e])


# --------------------------------------------------------------------------- SIMD lockstep
#: lanes per block of the lockstep kernel (the block's state lives in L1)
SIMD_BLOCK = 64


@register_jitable(inline="always")
def _tuple21(a, o):
    """``a[o:o + 21]`` as a tuple: constant-index loads that a lane loop hoists."""
    return (a[o], a[o + 1], a[o + 2], a[o + 3], a[o + 4], a[o + 5], a[o + 6], a[o + 7],
            a[o + 8], a[o + 9], a[o + 10], a[o + 11], a[o + 12], a[o + 13], a[o + 14],
            a[o + 15], a[o + 16], a[o + 17], a[o + 18], a[o + 19], a[o + 20])


@register_jitable(inline="always")
def _simd_stats(rec, rho, u0, u1, t, ctrl_ran, nrec, maxrho, sumrho2, maxtau, lastt, seen):
    """One record's summary statistics (the ``do_record`` block of :func:`_episode`)."""
    ar = abs(rho)
    au0, au1 = abs(u0), abs(u1)
    m = ar if ar > maxrho else maxrho
    mt = au0 if au0 > maxtau else maxtau
    mt = au1 if au1 > mt else mt
    return (nrec + 1.0 if rec else nrec, m if rec else maxrho,
            sumrho2 + rho * rho if rec else sumrho2, mt if rec else maxtau,
            t if rec else lastt, 1.0 if (rec and ctrl_ran != 0.0) else seen)


@register_jitable
def _simd_block(ip, fp, REF, S0, lo, hi, SUMM, S_OUT, DIAG):
    """Lanes ``lo:hi`` of a lockstep batch: one time loop, an inner loop over the lanes.

    All lanes share ``ip`` and ``fp`` (WIP plant, constant reference, LQR/PFL/no
    controller); lane j has its own initial state ``S0[j]`` and command ``REF[j]``. Per
    lane this is :func:`_episode` with ``record=False`` step for step (same functions,
    same operations in the same order, so the same bits): the per-lane status rules are
    written as selects, a finished lane stays frozen, and the counters that are the same
    for every lane (frame, control, record ticks) stay outside the lane loop. The lane
    loops call only branch-free functions without library calls (the plant RK4 with
    ``trig.sincos``), inlined, on one 1-D array per quantity, so LLVM vectorizes them.
    """
    B = hi - lo
    ctrl = ip[I_CTRL]
    lqr_ref = ip[I_LQR_REF]
    pfl_zero = ip[I_PFL_ZERO] != 0
    pfl_literal = ip[I_PFL_LITERAL] != 0
    n_steps = ip[I_N_STEPS]
    control_every = ip[I_CONTROL_EVERY]
    frame_every = ip[I_FRAME_EVERY]
    record_every = ip[I_RECORD_EVERY]
    has_goal = ip[I_HAS_GOAL] != 0
    pa = _tuple21(fp, F_PA)
    cpa = _tuple21(fp, F_CPA)
    dt = fp[F_DT]
    fall_limit = fp[F_FALL]
    tau_plant = fp[F_TAU_PLANT]
    K = ((fp[F_K], fp[F_K + 1], fp[F_K + 2], fp[F_K + 3], fp[F_K + 4], fp[F_K + 5]),
         (fp[F_K + 6], fp[F_K + 7], fp[F_K + 8], fp[F_K + 9], fp[F_K + 10], fp[F_K + 11]))
    tau_ctrl = fp[F_TAU_CTRL]
    K1, K2, k_rho = fp[F_K1], fp[F_K2], fp[F_KRHO]
    rho_max, k_omega = fp[F_RHO_MAX], fp[F_KOMEGA]
    c_R, c_W = cpa[3], cpa[4]
    end_status = float(ST_TIMEOUT if has_goal else ST_COMPLETED)
    running = float(ST_RUNNING)

    # structure of arrays: one row of SIMD_BLOCK lanes per quantity, all rows in one
    # buffer at constant offsets (LLVM then proves them disjoint without runtime checks);
    # lanes B.. of a short last block are padding, frozen from the start
    NB = SIMD_BLOCK
    W = np.zeros(42 * NB)
    x0, x1, x2, x3 = W[0 * NB:1 * NB], W[1 * NB:2 * NB], W[2 * NB:3 * NB], W[3 * NB:4 * NB]
    x4, x5, x6, x7 = W[4 * NB:5 * NB], W[5 * NB:6 * NB], W[6 * NB:7 * NB], W[7 * NB:8 * NB]
    x8, p0, p1, p2 = W[8 * NB:9 * NB], W[9 * NB:10 * NB], W[10 * NB:11 * NB], W[11 * NB:12 * NB]
    p3, p4, p5, p6 = W[12 * NB:13 * NB], W[13 * NB:14 * NB], W[14 * NB:15 * NB], W[15 * NB:16 * NB]
    p7, p8 = W[16 * NB:17 * NB], W[17 * NB:18 * NB]
    st, kend = W[18 * NB:19 * NB], W[19 * NB:20 * NB]
    u0, u1 = W[20 * NB:21 * NB], W[21 * NB:22 * NB]
    nrec, nfr = W[22 * NB:23 * NB], W[23 * NB:24 * NB]
    cause, didx = W[24 * NB:25 * NB], W[25 * NB:26 * NB]
    maxrho, sumrho2 = W[26 * NB:27 * NB], W[27 * NB:28 * NB]
    maxtau, lastt = W[28 * NB:29 * NB], W[29 * NB:30 * NB]
    ctrl_ran, seen = W[30 * NB:31 * NB], W[31 * NB:32 * NB]
    thr_i, thl_i = W[32 * NB:33 * NB], W[33 * NB:34 * NB]
    dthr_p, dthl_p = W[34 * NB:35 * NB], W[35 * NB:36 * NB]
    r0, r1 = W[36 * NB:37 * NB], W[37 * NB:38 * NB]
    for j in range(NB):
        e = lo + j if j < B else lo
        x0[j], x1[j], x2[j], x3[j], x4[j] = S0[e, 0], S0[e, 1], S0[e, 2], S0[e, 3], S0[e, 4]
        x5[j], x6[j], x7[j], x8[j] = S0[e, 5], S0[e, 6], S0[e, 7], S0[e, 8]
        r0[j], r1[j] = REF[e, 0], REF[e, 1]
        st[j] = running if j < B else float(ST_COMPLETED)
    lqr_tprev_ok = False
    lqr_tprev = 0.0
    k = 0
    fcount = ccount = rcount = 0
    n_alive = B
    while n_alive > 0:
        t = k * dt
        if fcount == 0:
            for j in range(NB):
                nfr[j] += 1.0 if st[j] == running else 0.0
        if ccount == 0:
            first = not lqr_tprev_ok
            hstep = t - lqr_tprev
            rtick = rcount == 0
            for j in range(NB):
                ref0, ref1 = r0[j], r1[j]
                rho, v, omega, rhodot = x3[j], x4[j], x5[j], x6[j]
                if ctrl == CTRL_LQR:
                    th_l, th_r = x7[j], x8[j]
                    dth_r = (v + 0.5 * c_W * omega) / c_R
                    dth_l = (v - 0.5 * c_W * omega) / c_R
                    dth_r_ref, dth_l_ref = lqr_reference_rates(cpa, ref0, ref1)
                    ir = th_r if first else thr_i[j] + dthr_p[j] * hstep
                    il = th_l if first else thl_i[j] + dthl_p[j] * hstep
                    thr_i[j], thl_i[j] = ir, il
                    th_r_ref = ir if lqr_ref == 0 else (th_r if lqr_ref == 1 else -th_l)
                    th_l_ref = il if lqr_ref == 0 else (th_l if lqr_ref == 1 else -th_r)
                    dthr_p[j], dthl_p[j] = dth_r_ref, dth_l_ref
                    c0, c1, _rl, _rr = lqr_law(K, th_r, dth_r, th_l, dth_l, rho, rhodot,
                                               th_r_ref, dth_r_ref, th_l_ref, dth_l_ref,
                                               tau_ctrl)
                elif ctrl == CTRL_PFL:
                    a, alpha, rho_d = pfl_outer_loop(v, omega, ref0, ref1, k_rho, rho_max,
                                                     k_omega, pfl_zero)
                    c0, c1, _rl, _rr, _h21, _h22, _g = pfl_law(
                        cpa, rho, v, omega, rhodot, a, alpha, rho_d, K1, K2, pfl_literal,
                        tau_ctrl)
                else:
                    c0, c1 = ref0, ref1
                alive = st[j] == running
                ok = math.isfinite(c0) and math.isfinite(c1)
                bad = alive and not ok
                good = alive and ok
                st[j] = float(ST_DIVERGED) if bad else st[j]
                cause[j] = float(CAUSE_CONTROLLER) if bad else cause[j]
                didx[j] = (1.0 if math.isfinite(c0) else 0.0) if bad else didx[j]
                kend[j] = float(k) if bad else kend[j]
                a0 = _clip(c0, tau_plant) if good else u0[j]
                a1 = _clip(c1, tau_plant) if good else u1[j]
                u0[j], u1[j] = a0, a1
                cr = 1.0 if good else ctrl_ran[j]
                ctrl_ran[j] = cr
                # this tick's record (a lane that diverged here records too)
                rec = (good and rtick) or bad
                (nrec[j], maxrho[j], sumrho2[j], maxtau[j], lastt[j], seen[j]) = _simd_stats(
                    rec, rho, a0, a1, t, cr, nrec[j], maxrho[j], sumrho2[j], maxtau[j],
                    lastt[j], seen[j])
            lqr_tprev_ok = True
            lqr_tprev = t
        elif rcount == 0:
            for j in range(NB):
                (nrec[j], maxrho[j], sumrho2[j], maxtau[j], lastt[j], seen[j]) = _simd_stats(
                    st[j] == running, x3[j], u0[j], u1[j], t, ctrl_ran[j], nrec[j],
                    maxrho[j], sumrho2[j], maxtau[j], lastt[j], seen[j])
        # ------------------------------------------------------------ plant step
        k += 1
        t = k * dt
        fcount += 1
        if fcount == frame_every:
            fcount = 0
        ccount += 1
        if ccount == control_every:
            ccount = 0
        rcount += 1
        if rcount == record_every:
            rcount = 0
        at_end = k >= n_steps
        fk = float(k)
        n_alive = 0
        for j in range(NB):
            alive = st[j] == running
            s0, s1, s2, s3, s4 = x0[j], x1[j], x2[j], x3[j], x4[j]
            s5, s6, s7, s8 = x5[j], x6[j], x7[j], x8[j]
            n0, n1, n2, n3, n4, n5, n6, n7, n8 = wip_rk4_scalar(
                pa, s0, s1, s2, s3, s4, s5, s6, s7, s8, u0[j], u1[j], dt)
            p0[j] = s0 if alive else p0[j]
            p1[j] = s1 if alive else p1[j]
            p2[j] = s2 if alive else p2[j]
            p3[j] = s3 if alive else p3[j]
            p4[j] = s4 if alive else p4[j]
            p5[j] = s5 if alive else p5[j]
            p6[j] = s6 if alive else p6[j]
            p7[j] = s7 if alive else p7[j]
            p8[j] = s8 if alive else p8[j]
            x0[j] = n0 if alive else s0
            x1[j] = n1 if alive else s1
            x2[j] = n2 if alive else s2
            x3[j] = n3 if alive else s3
            x4[j] = n4 if alive else s4
            x5[j] = n5 if alive else s5
            x6[j] = n6 if alive else s6
            x7[j] = n7 if alive else s7
            x8[j] = n8 if alive else s8
            # first non-finite entry, as the scalar loop finds it
            d = 8.0 if not math.isfinite(n8) else -1.0
            d = 7.0 if not math.isfinite(n7) else d
            d = 6.0 if not math.isfinite(n6) else d
            d = 5.0 if not math.isfinite(n5) else d
            d = 4.0 if not math.isfinite(n4) else d
            d = 3.0 if not math.isfinite(n3) else d
            d = 2.0 if not math.isfinite(n2) else d
            d = 1.0 if not math.isfinite(n1) else d
            d = 0.0 if not math.isfinite(n0) else d
            div = alive and d >= 0.0
            fell = alive and not div and abs(n3) > fall_limit
            done = alive and not div and not fell and at_end
            sj = st[j]
            sj = float(ST_DIVERGED) if div else sj
            sj = float(ST_FELL) if fell else sj
            sj = end_status if done else sj
            st[j] = sj
            cause[j] = float(CAUSE_PLANT) if div else cause[j]
            didx[j] = d if div else didx[j]
            kend[j] = fk if (div or fell or done) else kend[j]
            (nrec[j], maxrho[j], sumrho2[j], maxtau[j], lastt[j], seen[j]) = _simd_stats(
                fell or done, n3, u0[j], u1[j], t, ctrl_ran[j], nrec[j], maxrho[j],
                sumrho2[j], maxtau[j], lastt[j], seen[j])
            n_alive += 1 if sj == running else 0

    for j in range(B):
        e = lo + j
        nr = nrec[j]
        SUMM[e, S_STATUS] = st[j]
        SUMM[e, S_T_END] = lastt[j] if nr > 0 else 0.0
        SUMM[e, S_MAX_RHO] = maxrho[j]
        SUMM[e, S_RMS_RHO] = math.sqrt(sumrho2[j] / nr) if nr > 0 else 0.0
        SUMM[e, S_MAX_TAU] = maxtau[j]
        SUMM[e, S_N_REC] = nr
        SUMM[e, S_N_FRAMES] = nfr[j]
        SUMM[e, S_MODE] = _NAN
        SUMM[e, S_SWITCHES] = _NAN
        SUMM[e, S_K_END] = kend[j]
        SUMM[e, S_INFO_SEEN] = seen[j]
        SUMM[e, S_SERVO_RAN] = 0.0
        S_OUT[e, 0], S_OUT[e, 1], S_OUT[e, 2] = x0[j], x1[j], x2[j]
        S_OUT[e, 3], S_OUT[e, 4], S_OUT[e, 5] = x3[j], x4[j], x5[j]
        S_OUT[e, 6], S_OUT[e, 7], S_OUT[e, 8] = x6[j], x7[j], x8[j]
        stepped = kend[j] > 0
        pre = (p0[j], p1[j], p2[j], p3[j], p4[j], p5[j], p6[j], p7[j], p8[j])
        for i in range(9):
            DIAG[e, D_SPRE + i] = pre[i] if stepped else _NAN
        DIAG[e, D_K] = kend[j]
        DIAG[e, D_CAUSE] = cause[j]
        DIAG[e, D_INDEX] = didx[j]
        DIAG[e, D_VALUE] = 0.0
        DIAG[e, D_UAPP], DIAG[e, D_UAPP + 1] = u0[j], u1[j]


@njit(cache=True, parallel=True, error_model="numpy")
def run_batch_simd_kernel(ip, fp, REF, S0, SUMM, S_OUT, DIAG):
    """The lockstep batch: blocks of :data:`SIMD_BLOCK` lanes in parallel (``prange``)."""
    n = S0.shape[0]
    nb = (n + SIMD_BLOCK - 1) // SIMD_BLOCK
    for b in prange(nb):
        lo = b * SIMD_BLOCK
        hi = min(lo + SIMD_BLOCK, n)
        _simd_block(ip, fp, REF, S0, lo, hi, SUMM, S_OUT, DIAG)


@njit(cache=True, error_model="numpy")
def run_batch_simd_serial(ip, fp, REF, S0, SUMM, S_OUT, DIAG):
    """:func:`run_batch_simd_kernel` on one thread."""
    n = S0.shape[0]
    nb = (n + SIMD_BLOCK - 1) // SIMD_BLOCK
    for b in range(nb):
        lo = b * SIMD_BLOCK
        hi = min(lo + SIMD_BLOCK, n)
        _simd_block(ip, fp, REF, S0, lo, hi, SUMM, S_OUT, DIAG)
