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

The per-period update is one compiled loop (numba): one call per step whatever the batch
size, so a scalar env pays one dispatch and a vector env of thousands of episodes one pass
over memory. It is written without fast-math, so it follows IEEE arithmetic element by
element and gives the same bits for an episode whatever batch it sits in.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numba
import numpy as np
import scipy.linalg

__all__ = [
    "COEF_NAMES",
    "CORR_NAMES",
    "Discretization",
    "PlantParams",
    "correct_element",
    "derivatives",
    "perturbation",
    "predict",
    "step",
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
        - p.friction * np.tanh(theta_d / p.friction_width)
    )


def derivatives(
    p: PlantParams, t: np.ndarray | float, theta: np.ndarray, theta_d: np.ndarray, u: np.ndarray
) -> np.ndarray:
    """Continuous-time joint acceleration theta_dd [deg/s^2] of eq. (1), shape ``(n, 3)``.

    This is the model's definition; :func:`step` integrates it. ``u`` is the applied
    (saturated) voltage [V].
    """
    return p.a * u + p.b * theta_d + p.c * theta + perturbation(p, t, theta_d)


#: coefficients of the predictor, the last axis of :attr:`Discretization.coef`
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
)
#: coefficients of the corrector, the last axis of :attr:`Discretization.corr`
CORR_NAMES = ("neg_friction", "g01", "g11")  # -F [deg/s^2]; response to a forcing ramp


@dataclass
class Discretization:
    """Exact one-period maps of a batch for a control period ``dt`` [s].

    ``coef`` has shape ``(n, 3, 15)`` and ``corr`` ``(n, 3, 3)`` (one joint's coefficients
    side by side in memory), named by :data:`COEF_NAMES` and :data:`CORR_NAMES`;
    ``inv_width`` = 1 / v_F [s/deg] is also kept apart, contiguous. Over one period, with
    ``g_k`` the forcing at its start and ``dg = g_{k+1} - g_k`` [deg/s^2]::

        theta_next   = p00 theta + p01 theta_d + s0 w_s + c0 w_c + g00 g_k + g01 dg
        theta_d_next = p10 theta + p11 theta_d + s1 w_s + c1 w_c + p01 g_k + g11 dg

    (The rate's response to a constant forcing, g10 = int_0^h [e^{Ls}]_11 ds, equals p01 =
    [e^{Lh}]_01, since d/dt [e^{Lt}]_01 = [e^{Lt}]_11: one coefficient fewer to stream.)
        w_s_next = cos w_s + sin w_c,   w_c_next = cos w_c - sin w_s     (of omega h)
    """

    dt: float
    coef: np.ndarray
    corr: np.ndarray
    inv_width: np.ndarray

    def __getattr__(self, name: str) -> np.ndarray:
        if name in COEF_NAMES:
            return self.coef[..., COEF_NAMES.index(name)]
        if name in CORR_NAMES:
            return self.corr[..., CORR_NAMES.index(name)]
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
        e = scipy.linalg.expm(m * dt)  # per-matrix algorithm: batch size does not change bits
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

        def pack(names: tuple[str, ...]) -> np.ndarray:
            return np.ascontiguousarray(np.stack([rows[k] for k in names], axis=-1), dtype=np.float64)

        return cls(dt=float(dt), coef=pack(COEF_NAMES), corr=pack(CORR_NAMES), inv_width=pack(("inv_width",))[..., 0])

    def assign(self, rows: np.ndarray, other: Discretization) -> None:
        """Overwrite the maps of episodes ``rows`` with those of ``other`` (same dt)."""
        if other.dt != self.dt:
            raise ValueError(f"cannot mix control periods {self.dt} s and {other.dt} s in one batch")
        self.coef[rows] = other.coef
        self.corr[rows] = other.corr
        self.inv_width[rows] = other.inv_width


def step(state: np.ndarray, action: np.ndarray, u_max: float, d: Discretization) -> tuple[np.ndarray, np.ndarray]:
    """Advance a batch by one control period with the (saturated) input held.

    Args:
        state: ``(4, n, 3)``: angle [deg], rate [deg/s], and ``sin, cos(2 pi nu t + phi)`` of
            the vibration at the period's start; updated in place to the period's end.
        action: commanded voltage [V], ``(n, 3)``, float32 or float64, finite (see
            ``check_action``).
        u_max: saturation [V]; the applied voltage is ``clip(action, -u_max, u_max)``.
        d: the discretisation of this batch.

    Returns:
        ``(u, f)``: the applied voltage [V] and the perturbation f_i at the period's start
        [deg/s^2], both ``(n, 3)``.

    """
    u, f, z0, z1 = predict(state, action, u_max, d)
    _correct(state, d.corr, z0, z1)
    return u, f


def predict(
    state: np.ndarray, action: np.ndarray, u_max: float, d: Discretization, arg0: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The first half of :func:`step`: the exact step with the forcing held (ETD2RK's
    predictor), in place. Returns ``(u, f, z0, z1)``; :func:`correct_element` over every
    element with ``z0, z1`` completes the step (a caller may fuse that loop with its own).
    ``arg0`` may pass ``theta_d * inv_width`` when the caller already has it; it is then
    overwritten by its tanh (the z0 returned), saving an array per period.
    """
    if arg0 is None:
        z0 = np.tanh(state[1] * d.inv_width)  # numpy's SIMD tanh: one algorithm for every element
    else:
        z0 = np.tanh(arg0, out=arg0)  # in place: the caller's buffer now holds z0
    out = _predict(state, action, float(u_max), d.coef, d.corr, z0)
    return out[0], out[1], z0, np.tanh(out[2], out=out[2])


@numba.njit(cache=True, nogil=True)
def _predict(
    state: np.ndarray, action: np.ndarray, u_max: float, k: np.ndarray, kc: np.ndarray, z0: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """Exact step with the forcing held at its start value (the ETD2RK predictor); rotates
    the vibration's phase. Returns ``(3, n, 3)``: u, f and the friction's argument at the
    predicted rate.
    """
    n = action.shape[0]
    out = np.empty((3, n, 3))  # u, f, arg in one allocation
    u_out, f_out, arg = out[0], out[1], out[2]
    for i in range(n):
        for j in range(3):
            c = k[i, j]
            u = min(max(np.float64(action[i, j]), -u_max), u_max)
            th, om, ws, wc = state[0, i, j], state[1, i, j], state[2, i, j], state[3, i, j]
            q0 = kc[i, j, 0] * z0[i, j]
            g = c[11] * u + q0
            om1 = c[5] * th + c[6] * om + c[7] * ws + c[8] * wc + c[1] * g
            state[0, i, j] = c[0] * th + c[1] * om + c[2] * ws + c[3] * wc + c[4] * g
            state[1, i, j] = om1
            state[2, i, j] = c[9] * ws + c[10] * wc
            state[3, i, j] = c[9] * wc - c[10] * ws
            arg[i, j] = om1 * c[14]
            u_out[i, j] = u
            f_out[i, j] = c[12] * om + c[13] * ws + q0
    return out


@numba.njit(cache=True, inline="always")
def correct_element(
    state: np.ndarray, kc: np.ndarray, z0: np.ndarray, z1: np.ndarray, i: int, j: int
) -> None:  # pragma: no cover
    """ETD2RK's corrector for joint j of episode i: add the response to the friction's change
    over the period, taken linear in time (compiled; call from numba code).
    """
    dq = kc[i, j, 0] * z1[i, j] - kc[i, j, 0] * z0[i, j]
    state[0, i, j] += kc[i, j, 1] * dq
    state[1, i, j] += kc[i, j, 2] * dq


@numba.njit(cache=True, nogil=True)
def _correct(state: np.ndarray, kc: np.ndarray, z0: np.ndarray, z1: np.ndarray) -> None:  # pragma: no cover
    for i in range(z0.shape[0]):
        for j in range(3):
            correct_element(state, kc, z0, z1, i, j)
