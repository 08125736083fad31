"""Unicycle kinematics with the speeds in the state (issue 4, "Models").

State ``x = (x, y, theta, v, omega)`` in the world frame (m, m, rad, m/s, rad/s, SPEC §1) and
control ``u = (a, alpha)``, the linear and angular accelerations (m/s^2, rad/s^2). Because the
speeds are states, speed limits are bounds on the state and acceleration limits are bounds on
the control: both are local to one stage of a horizon, as a stage-wise solver (fatrop) needs.

Continuous model::

    x' = v cos(theta),  y' = v sin(theta),  theta' = omega,  v' = a,  omega' = alpha

Discretisation with a zero-order hold on ``u`` over ``dt``: classical RK4 (``integrator="rk4"``,
error O(dt^5) per step) or ``"exact"``. With constant accelerations ``v`` and ``omega`` are
exactly linear in time and ``theta`` exactly quadratic; the exact position is a Fresnel-type
integral, which ``"exact"`` evaluates by Gauss-Legendre quadrature of order 8 on the exact
``v(t)`` and ``theta(t)`` (machine precision for the step sizes used here). Both forms work on
numpy arrays and on casadi symbols (``SX``/``MX``), so the same model drives the simulator and
the MPC.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["Unicycle", "STATE_NAMES", "CONTROL_NAMES"]

STATE_NAMES = ("x", "y", "theta", "v", "omega")
CONTROL_NAMES = ("a", "alpha")

# Gauss-Legendre nodes and weights on [0, 1] (order 8) for the exact integrator.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


def _is_symbolic(z) -> bool:
    return isinstance(z, (ca.SX, ca.MX, ca.DM))


@dataclass(frozen=True)
class Unicycle:
    """Discrete unicycle ``x_{k+1} = F(x_k, u_k)`` with step ``dt``.

    Parameters
    ----------
    dt : float
        Step (s), > 0.
    integrator : {"rk4", "exact"}
        RK4, or exact speeds/heading with quadrature of the position (module docstring).

    Examples
    --------
    >>> m = Unicycle(dt=0.1)
    >>> m.step([0, 0, 0, 1.0, 0], [0, 0]).round(6).tolist()
    [0.1, 0.0, 0.0, 1.0, 0.0]
    """

    dt: float = 0.1
    integrator: str = "rk4"

    def __post_init__(self) -> None:
        dt = self.dt
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not np.isfinite(dt) \
                or dt <= 0:
            raise ValueError(f"dt: must be a finite number > 0, got {dt!r}")
        object.__setattr__(self, "dt", float(dt))
        if self.integrator not in ("rk4", "exact"):
            raise ValueError(f"integrator: must be 'rk4' or 'exact', got {self.integrator!r}")

    @staticmethod
    def derivative(x, u):
        """Continuous dynamics ``f(x, u)`` (numpy or casadi, same type as ``x``)."""
        if _is_symbolic(x) or _is_symbolic(u):
            return ca.vertcat(x[3] * ca.cos(x[2]), x[3] * ca.sin(x[2]), x[4], u[0], u[1])
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        return np.array([x[3] * np.cos(x[2]), x[3] * np.sin(x[2]), x[4], u[0], u[1]])

    def step(self, x, u, dt: float | None = None):
        """One step ``F(x, u)``; numpy in, numpy out, casadi in, casadi out."""
        h = self.dt if dt is None else float(dt)
        if self.integrator == "exact":
            return self._step_exact(x, u, h)
        if not (_is_symbolic(x) or _is_symbolic(u)):
            x = np.asarray(x, dtype=float)
            u = np.asarray(u, dtype=float)
        f = self.derivative
        k1 = f(x, u)
        k2 = f(x + 0.5 * h * k1, u)
        k3 = f(x + 0.5 * h * k2, u)
        k4 = f(x + h * k3, u)
        return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def _step_exact(self, x, u, h):
        sym = _is_symbolic(x) or _is_symbolic(u)
        cos, sin = (ca.cos, ca.sin) if sym else (np.cos, np.sin)
        if not sym:
            x = np.asarray(x, dtype=float)
            u = np.asarray(u, dtype=float)
        dx = 0.0
        dy = 0.0
        for s, w in zip(_GL_X, _GL_W, strict=True):
            t = float(s) * h
            v = x[3] + u[0] * t
            th = x[2] + x[4] * t + 0.5 * u[1] * t * t
            dx = dx + float(w) * h * v * cos(th)
            dy = dy + float(w) * h * v * sin(th)
        th_n = x[2] + x[4] * h + 0.5 * u[1] * h * h
        v_n = x[3] + u[0] * h
        om_n = x[4] + u[1] * h
        if sym:
            return ca.vertcat(x[0] + dx, x[1] + dy, th_n, v_n, om_n)
        return np.array([x[0] + dx, x[1] + dy, th_n, v_n, om_n])

    def function(self, name: str = "unicycle_step") -> ca.Function:
        """The step as a casadi ``Function`` ``(x[5], u[2]) -> x_next[5]`` (SX, expandable)."""
        x = ca.SX.sym("x", 5)
        u = ca.SX.sym("u", 2)
        return ca.Function(name, [x, u], [self.step(x, u)], ["x", "u"], ["x_next"])

    def rollout(self, x0, controls) -> np.ndarray:
        """States ``x_0 .. x_N`` (shape ``(N + 1, 5)``) under controls of shape ``(N, 2)``."""
        controls = np.asarray(controls, dtype=float).reshape(-1, 2)
        out = np.empty((controls.shape[0] + 1, 5))
        out[0] = np.asarray(x0, dtype=float)
        for k, u in enumerate(controls):
            out[k + 1] = self.step(out[k], u)
        return out
