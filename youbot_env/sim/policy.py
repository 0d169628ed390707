"""The batched feedforward + PI policy behind ``agents.FeedforwardPIPolicy``: its public entry points.

``pi_commands`` runs the fused kernel ``_kernels.pi_span`` over a batch of flat observations
(split over threads for large batches): per lane, X, X_d, X_d,next and the integral are read from
the observation, ``feedback_control`` gives the twist V of {e}, ``twist_to_speeds`` on J_e at the
observed arm joints gives the speeds, and the command over the action scale, clipped to
[-1, 1], is the action (``core._kernels.pi_lane``, the chain ``control.pi_step`` runs).
``policy_settings`` packs what it needs from a controller once.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import _kernels as K
from youbot_env.core import validate as checks
from youbot_env.core.control import Controller
from youbot_env.core.kinematics import geometry_vector
from youbot_env.core.params import GEOMETRY, N_CONTROLS
from youbot_env.sim import _kernels as EK

Array = NDArray[np.float64]
PICommand = Literal["action", "twist", "speeds"]
_MODES: dict[str, int] = {"action": EK.PI_ACTION, "twist": EK.PI_TWIST, "speeds": EK.PI_SPEEDS}
_NO_TWIST = np.zeros((1, 6))


def policy_settings(controller: Controller, dt: float, control_mode: str, action_scale: Array) -> Array:
    """The packed (``_kernels.POL.size``,) settings of ``pi_commands``.

    Args:
        controller: gains, joint limits and solver.
        dt: control period, s.
        control_mode: ``"speeds"`` (actions are speeds) or ``"twist"`` (actions are twists).
        action_scale: (d,) physical value of action +1, d = 9 (rad/s) or 6 (rad/s, m/s).
    """
    return K.pack(
        EK.POLICY_SETTINGS,
        settings=controller.settings(dt),
        Kp=controller.Kp,
        Ki=controller.Ki,
        geo=geometry_vector(GEOMETRY),
        scale=np.pad(action_scale, (0, N_CONTROLS - len(action_scale))),
        twist=float(control_mode == "twist"),
    )


def pi_commands(obs: Array, settings: Array, command: PICommand, width: int, V: Array | None = None) -> Array:
    """(n, width) FF+PI commands of observations obs (n, OBS_DIM), unchecked.

    Args:
        obs: (n, OBS_DIM) flat observations (any real dtype; float64 C-contiguous is not copied).
        settings: ``policy_settings``.
        command: ``"action"`` the normalised actions (width d); ``"twist"`` the twists V (width 6,
            rad/s and m/s, in {e}); ``"speeds"`` the wheel and joint speeds (width 9, rad/s,
            unclipped) of the given twists V at the observed arm joints.
        width: the output's width.
        V: (n, 6) twists for ``"speeds"``.
    """
    o = obs
    if not (o.dtype == np.float64 and o.flags.c_contiguous):
        o = np.ascontiguousarray(o, dtype=np.float64)
    n = o.shape[0]
    V_in = _NO_TWIST if V is None else np.ascontiguousarray(V, dtype=np.float64).reshape(n, 6)
    out = np.empty((n, width))
    K.run_chunks(EK.pi_span, n, o, settings, _MODES[command], V_in, out)
    return out


def previous_integral(integral: Array, X_err: Array, dt: float) -> Array:
    """The integral p before this step, such that ``p + X_err * dt == integral`` in floating point.

    The observation holds ``integral_t = integral_{t-1} + X_err_t dt``; ``feedback_control``
    takes ``integral_{t-1}`` and forms that sum itself. Any such p (``integral_{t-1}`` is one)
    gives the same twist; the ulp search is ``_kernels.previous_integral_lane``, the one the
    batched policy kernel runs on every observation.

    Args:
        integral: (...) integral_t (any shape, broadcast against ``X_err``).
        X_err: (...) X_err_t.
        dt: time step, s.

    Returns:
        (...) p, float64.

    Raises:
        TypeError: non-numeric inputs.
        ValueError: NaN/inf, shapes that do not broadcast, dt <= 0.

    Example:
        >>> p = previous_integral(np.array([0.3]), np.array([0.1]), 0.01)
        >>> bool(p + 0.1 * 0.01 == 0.3)
        True
    """
    integral, X_err = checks.array(integral, "integral", ()), checks.array(X_err, "X_err", ())
    dt = checks.number(dt, "dt", low=0.0, open_low=True)
    try:
        i, e = np.broadcast_arrays(integral, X_err)
    except ValueError:
        shapes = f"{integral.shape} and {X_err.shape}"
        raise ValueError(
            f"integral and X_err must broadcast against each other, got shapes {shapes}"
        ) from None
    flat_i, flat_e = np.ascontiguousarray(i).reshape(-1), np.ascontiguousarray(e).reshape(-1)
    out = np.empty_like(flat_i)
    EK.previous_integral_lane(flat_i, flat_e, float(dt), out)
    return out.reshape(i.shape)
