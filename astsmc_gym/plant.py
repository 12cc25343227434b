r"""Batched dynamics of the perturbed 3-DOF arm: the only copy of the physics.

Every joint i of every episode j in a batch obeys (deg, s, V)

.. math::

    \ddot\theta = a u + b \dot\theta + c \theta + f(t, \dot\theta),\qquad
    f = \rho b \dot\theta + A \sin(2\pi\nu t + \varphi)
        - F \tanh(\dot\theta / v_F)

(viscous mismatch, sinusoidal vibration, smoothed Coulomb friction). Arrays of per-joint
quantities have shape ``(n, 3)``. The state of a batch is one array ``(4, n, 3)``: the angle
theta [deg], the rate theta_d [deg/s], and the vibration's phase carried as
``w_s, w_c = sin, cos(2 pi nu t + phi)``.

Integration over one control period h with the voltage held (zero-order hold):

* the linear part (a u, b(1 + rho), c) and the sinusoid are integrated **exactly**, from one
  matrix exponential per joint and episode of the augmented system (Van Loan's method)::

      d/dt [theta, theta_d, w_s, w_c, g, g'] =
          [[0, 1, 0,  0, 0, 0],
           [c, b(1+rho), A, 0, 1, 0],
           [0, 0, 0, omega, 0, 0],
           [0, 0, -omega, 0, 0, 0],
           [0, 0, 0, 0, 0, 1],
           [0, 0, 0, 0, 0, 0]] [...]

  where g(tau) = g_k + tau (g_{k+1} - g_k) / h is the remaining forcing;
* the remaining forcing g = a u - F tanh(theta_d / v_F) is taken linear over the period
  between its values at the start and at an exactly-integrated predictor (the ETD2RK scheme
  of Cox and Matthews, J. Comput. Phys. 2002), which is exact for constant forcing and second
  order in the friction.

Against the analytic open-loop response to a constant voltage the error is round-off only.

The per-period update, :func:`advance`, is one compiled loop (numba) over the joints of a
flattened batch: one call per step whatever the batch size, so a scalar env pays one dispatch
and a vector env of thousands of episodes one pass over memory, on SIMD registers (it is
compiled with numba's ``noalias`` flag, see :mod:`astsmc_gym._jit`, and computes the friction's
:func:`tanh` inline). It is written without fast-math, so it follows IEEE arithmetic element
by element and gives the same bits for an episode whatever batch it sits in, and wherever.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numba
import numpy as np
import scipy.linalg
from threadpoolctl import ThreadpoolController

from astsmc_gym._jit import njit_noalias

__all__ = [
    "COEF_NAMES",
    "Discretization",
    "PlantParams",
    "advance",
    "derivatives",
    "flat_views",
    "perturbation",
    "step",
    "tanh",
    "tanh_array",
]


@dataclass(frozen=True)
class PlantParams:
    """Per-episode plant and perturbation parameters, arrays of shape ``(n, 3)``.

    Attributes:
        a: input gain a_i [deg/s^2/V].
        b: true velocity coefficient b_i [1/s] (the value an adaptive law should find).
        c: position coefficient c_i [1/s^2].
        rho: viscous mismatch rho_i, f gets rho_i b_i theta_d_i [-].
        vibration_amp: vibration amplitude A_i [deg/s^2].
        vibration_freq: vibration frequency nu_i [Hz].
        vibration_phase: vibration phase phi_i [rad].
        friction: smoothed Coulomb friction level F_i [deg/s^2].
        friction_width: velocity scale v_F of the tanh smoothing [deg/s].

    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    rho: np.ndarray
    vibration_amp: np.ndarray
    vibration_freq: np.ndarray
    vibration_phase: np.ndarray
    friction: np.ndarray
    friction_width: np.ndarray

    def __post_init__(self) -> None:
        shapes = {f.name: np.shape(getattr(self, f.name)) for f in fields(self)}
        first = shapes["a"]
        if len(first) != 2 or first[1] != 3 or any(s != first for s in shapes.values()):
            raise ValueError(f"PlantParams arrays must all have shape (n, 3); got {shapes}")

    @property
    def n(self) -> int:
        """Number of episodes in the batch."""
        return int(self.a.shape[0])

    @classmethod
    def stack(cls, rows: list[PlantParams]) -> PlantParams:
        """Concatenate batches along the episode axis."""
        return cls(**{f.name: np.concatenate([getattr(r, f.name) for r in rows]) for f in fields(cls)})


_BLAS: list[ThreadpoolController] = []


def _blas() -> ThreadpoolController:
    """The process's BLAS thread pools, inspected once (a limit then costs about 10 us)."""
    if not _BLAS:
        _BLAS.append(ThreadpoolController())
    return _BLAS[0]


def perturbation(p: PlantParams, t: np.ndarray | float, theta_d: np.ndarray) -> np.ndarray:
    r"""The lumped perturbation f_i(t) [deg/s^2], shape ``(n, 3)``.

    .. math:: f = \rho b \dot\theta + A \sin(2\pi\nu t + \varphi) - F\tanh(\dot\theta/v_F)

    Args:
        p: plant parameters.
        t: time since the episode's start [s], scalar or shape ``(n, 1)``.
        theta_d: joint rates [deg/s], shape ``(n, 3)``.

    """
    return (
        p.rho * p.b * theta_d
        + p.vibration_amp * np.sin(2.0 * np.pi * p.vibration_freq * t + p.vibration_phase)
        - p.friction * tanh_array(theta_d / p.friction_width)
    )


def derivatives(
    p: PlantParams, t: np.ndarray | float, theta: np.ndarray, theta_d: np.ndarray, u: np.ndarray
) -> np.ndarray:
    """Continuous-time joint acceleration theta_dd [deg/s^2] of eq. (1), shape ``(n, 3)``.

    This is the model's definition; :func:`step` integrates it. ``u`` is the applied
    (saturated) voltage [V].
    """
    return p.a * u + p.b * theta_d + p.c * theta + perturbation(p, t, theta_d)


#: per-joint coefficients of one period's map, the first axis of :attr:`Discretization.coef`
COEF_NAMES = (
    "p00",
    "p01",
    "s0",
    "c0",
    "g00",  # angle row of the exact map
    "p10",
    "p11",
    "s1",
    "c1",  # rate row (its forcing coefficient g10 equals p01: see Discretization)
    "cos",
    "sin",  # rotation of the vibration's phase over one period
    "a",
    "rho_b",
    "vibration_amp",
    "inv_width",  # a [deg/s^2/V], rho b [1/s], A [deg/s^2], 1/v_F [s/deg]
    "neg_friction",
    "g01",
    "g11",  # -F [deg/s^2]; response to a forcing ramp
)


@dataclass
class Discretization:
    """Exact one-period maps of a batch for a control period ``dt`` [s].

    ``coef`` has shape ``(18, n, 3)``, one row per name of :data:`COEF_NAMES` (rows side by
    side in memory, so that a compiled loop reads each as a contiguous stream); an attribute
    of that name is the row, ``(n, 3)``. Over one period, with ``g_k`` the forcing at its
    start and ``dg = g_{k+1} - g_k`` [deg/s^2]::

        theta_next   = p00 theta + p01 theta_d + s0 w_s + c0 w_c + g00 g_k + g01 dg
        theta_d_next = p10 theta + p11 theta_d + s1 w_s + c1 w_c + p01 g_k + g11 dg

    (The rate's response to a constant forcing, g10 = int_0^h [e^{Ls}]_11 ds, equals p01 =
    [e^{Lh}]_01, since d/dt [e^{Lt}]_01 = [e^{Lt}]_11: one coefficient fewer to stream.)
        w_s_next = cos w_s + sin w_c,   w_c_next = cos w_c - sin w_s     (of omega h)
    """

    dt: float
    coef: np.ndarray

    def __getattr__(self, name: str) -> np.ndarray:
        if name in COEF_NAMES:
            return self.coef[COEF_NAMES.index(name)]
        raise AttributeError(name)

    @classmethod
    def from_params(cls, p: PlantParams, dt: float) -> Discretization:
        """Compute the maps by one 6x6 matrix exponential per joint and episode."""
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        n = p.n
        omega = 2.0 * np.pi * p.vibration_freq
        m = np.zeros((n, 3, 6, 6))
        m[..., 0, 1] = 1.0
        m[..., 1, 0] = p.c
        m[..., 1, 1] = p.b * (1.0 + p.rho)
        m[..., 1, 2] = p.vibration_amp
        m[..., 1, 4] = 1.0
        m[..., 2, 3] = omega
        m[..., 3, 2] = -omega
        m[..., 4, 5] = 1.0
        # per-matrix algorithm: batch size does not change bits. One BLAS thread: a 6x6 product
        # gains nothing from threads, and on a loaded machine their hand-offs made these orders
        # of magnitude slower
        with _blas().limit(limits=1, user_api="blas"):
            e = scipy.linalg.expm(m * dt)
        rows = {
            "p00": e[..., 0, 0],
            "p01": e[..., 0, 1],
            "s0": e[..., 0, 2],
            "c0": e[..., 0, 3],
            "g00": e[..., 0, 4],
            "p10": e[..., 1, 0],
            "p11": e[..., 1, 1],
            "s1": e[..., 1, 2],
            "c1": e[..., 1, 3],
            "cos": e[..., 2, 2],
            "sin": e[..., 2, 3],
            "a": p.a,
            "rho_b": p.rho * p.b,
            "vibration_amp": p.vibration_amp,
            "inv_width": 1.0 / p.friction_width,
            "neg_friction": -p.friction,
            "g01": e[..., 0, 5] / dt,
            "g11": e[..., 1, 5] / dt,
        }
        coef = np.ascontiguousarray(np.stack([rows[k] for k in COEF_NAMES]), dtype=np.float64)
        return cls(dt=float(dt), coef=coef)

    def assign(self, rows: np.ndarray, other: Discretization) -> None:
        """Overwrite the maps of episodes ``rows`` with those of ``other`` (same dt), in place."""
        if other.dt != self.dt:
            raise ValueError(f"cannot mix control periods {self.dt} s and {other.dt} s in one batch")
        self.coef[:, rows] = other.coef


# Cephes' exp coefficients: e^r = (Q + rP) / (Q - rP) on |r| <= ln 2 / 2, after
# x = k ln 2 + r (S. L. Moshier, Cephes Math Library)
_EP = (1.26177193074810590878e-4, 3.02994407707441961300e-2, 9.99999999999999999910e-1)
_EQ = (3.00198505138664455042e-6, 2.52448340349684104192e-3, 2.27265548208155028766e-1, 2.00000000000000000009e0)
_LOG2E = 1.4426950408889634
_LN2_HI, _LN2_LO = 6.93145751953125e-1, 1.42860682030941723212e-6


@numba.njit(cache=True, inline="always")
def tanh(x: float) -> float:  # pragma: no cover - compiled
    r"""The hyperbolic tangent, within 3 ulp of the exact value, in straight-line arithmetic
    that LLVM vectorises (libm's and numpy's tanh are calls it cannot; tested against
    ``math.tanh``).

    With :math:`y = 2|x| = k \ln 2 + r` and Cephes' :math:`e^r - 1 = 2rP/(Q - rP)`,
    :math:`\mathrm{expm1}(y) = (2^k\,2rP + (2^k - 1)(Q - rP)) / (Q - rP)` carries no
    cancellation for small :math:`|x|`, and

    .. math:: \tanh|x| = \frac{\mathrm{expm1}(2|x|)}{\mathrm{expm1}(2|x|) + 2}

    takes one division. :math:`|x|` is capped at 20, beyond which tanh is 1 in double
    precision. The sign is copied from x (so -0 gives -0); NaN gives NaN. The result is the
    same on every machine (IEEE operations only), where numpy's SIMD tanh may differ in the
    last bit between CPUs.
    """
    ax = abs(x)
    ax = ax if ax < 20.0 else 20.0  # and 20 for NaN, so that k stays a valid shift
    y = 2.0 * ax
    kf = np.floor(y * _LOG2E + 0.5)
    r = (y - kf * _LN2_HI) - kf * _LN2_LO
    rr = r * r
    px = r * ((_EP[0] * rr + _EP[1]) * rr + _EP[2])
    qx = ((_EQ[0] * rr + _EQ[1]) * rr + _EQ[2]) * rr + _EQ[3]
    e2k = np.float64(np.int64(1) << np.int64(kf))  # 2^k, k <= 58
    d = qx - px
    num = e2k * (px + px) + (e2k - 1.0) * d  # expm1(2|x|) (Q - rP)
    t = np.copysign(num / (num + (d + d)), x)
    return t if x == x else x


@njit_noalias()
def _tanh_array(x: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    for i in range(x.shape[0]):
        out[i] = tanh(x[i])


def tanh_array(x: np.ndarray) -> np.ndarray:
    """:func:`tanh` elementwise over an array (the friction's tanh everywhere in the package)."""
    x = np.asarray(x, dtype=np.float64)
    out = np.empty(x.size)
    _tanh_array(np.ascontiguousarray(x).reshape(-1), out)
    return out.reshape(x.shape)


@njit_noalias()
def advance(
    s0: np.ndarray, s1: np.ndarray, s2: np.ndarray, s3: np.ndarray, action: np.ndarray, k: np.ndarray, u_max: float
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """One period of every element (one joint of one episode) of a flattened batch, in place.

    ``s0..s3`` are theta [deg], theta_d [deg/s], w_s, w_c, each ``(n * 3,)``; ``action`` the
    commanded voltage [V], ``(n * 3,)``; ``k`` :attr:`Discretization.coef` as ``(18, n * 3)``
    (see :func:`flat_views`; the arrays must not overlap, see :mod:`astsmc_gym._jit`).
    ETD2RK (see the module's docstring): the exact step with the forcing
    g = a u - F tanh(theta_d / v_F) held at its start value (the predictor), then the response
    to its change over the period, taken linear in time between that value and its value at
    the predicted rate (the corrector). Returns the applied voltage u [V] and the perturbation
    f at the period's start [deg/s^2], each ``(n * 3,)``.
    """
    size = action.shape[0]
    u_out, f_out = np.empty(size), np.empty(size)
    for m in range(size):
        u = min(max(np.float64(action[m]), -u_max), u_max)
        th, om, ws, wc = s0[m], s1[m], s2[m], s3[m]
        q0 = k[15, m] * tanh(om * k[14, m])  # -F tanh(theta_d / v_F) at the start
        g = k[11, m] * u + q0
        om1 = k[5, m] * th + k[6, m] * om + k[7, m] * ws + k[8, m] * wc + k[1, m] * g
        th1 = k[0, m] * th + k[1, m] * om + k[2, m] * ws + k[3, m] * wc + k[4, m] * g
        dq = k[15, m] * tanh(om1 * k[14, m]) - q0  # the friction's change, at the predicted rate
        s0[m] = th1 + k[16, m] * dq
        s1[m] = om1 + k[17, m] * dq
        s2[m] = k[9, m] * ws + k[10, m] * wc
        s3[m] = k[9, m] * wc - k[10, m] * ws
        u_out[m] = u
        f_out[m] = k[12, m] * om + k[13, m] * ws + q0
    return u_out, f_out


def flat_views(state: np.ndarray, d: Discretization) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """The four state rows ``(n * 3,)`` and the coefficients ``(18, n * 3)`` as flat views,
    what :func:`advance` reads (``state`` must be C-contiguous; ``d.coef`` is).
    """
    if not state.flags.c_contiguous:
        raise ValueError("state must be a C-contiguous (4, n, 3) array")
    return tuple(state.reshape(4, -1)), d.coef.reshape(len(COEF_NAMES), -1)


def step(state: np.ndarray, action: np.ndarray, u_max: float, d: Discretization) -> tuple[np.ndarray, np.ndarray]:
    """Advance a batch by one control period with the (saturated) input held.

    Args:
        state: ``(4, n, 3)``, C-contiguous: angle [deg], rate [deg/s], and ``sin, cos(2 pi nu
            t + phi)`` of the vibration at the period's start; updated in place to the
            period's end.
        action: commanded voltage [V], ``(n, 3)``, float32 or float64, finite (see
            ``check_action``).
        u_max: saturation [V]; the applied voltage is ``clip(action, -u_max, u_max)``.
        d: the discretisation of this batch.

    Returns:
        ``(u, f)``: the applied voltage [V] and the perturbation f_i at the period's start
        [deg/s^2], both ``(n, 3)``.

    """
    rows, k = flat_views(state, d)
    n = action.shape[0]
    u, f = advance(*rows, np.ascontiguousarray(action).reshape(-1), k, float(u_max))
    return u.reshape(n, 3), f.reshape(n, 3)
