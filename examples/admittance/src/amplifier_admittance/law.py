"""The admittance law as flat functions: the law protocol of ``amplifier.controllers.protocol``.

Admittance control (Hogan, "Impedance control: an approach to manipulation", ASME J. Dyn.
Syst. Meas. Control 107(1), 1985; for human power amplifiers Kazerooni, "Human-robot
interaction via the transfer of power and information signals", IEEE Trans. SMC 20(2),
1990) measures the force at the port and commands the motion of a virtual system. Here the
virtual system is a mass-spring-damper driven by the amplified port force of the
amplifier's supply rate (the project's docs/physics.md §6)::

    ML dv_d/dt = (rho+1) Fh + Fe - B v_d - K (x_d - x_r),    dx_d/dt = v_d,    ML = Mp + Mv

(forces N, ``B`` N s/m, ``K`` N/m, positions m, velocities m/s, masses kg), integrated over
each control period ``h`` s by semi-implicit Euler (``v_d += h a_d``, then ``x_d += h
v_d``: symplectic, so the undamped virtual spring-mass neither gains nor loses energy on
average, for periods below ``2 sqrt(ML/K)``).
The piston (``Mp dv/dt = Fa + Fh + Fe``, docs/physics.md §5, friction apart) follows the
virtual motion with the acceleration ``a_d + 2 w (v_d - v) + w^2 (x_d - x)`` (critically
damped error dynamics of bandwidth ``w`` rad/s), so the actuator force it asks for is::

    Fa_ref = Mp (a_d + 2 w (v_d - v) + w^2 (x_d - x)) - Fh - Fe        (N)

plus the offset an outer wrapper sets. With ``B = K = w = 0`` this is the amplification
law ``Fa*`` of docs/physics.md §6. The force is realised by the law this one wraps (the
module global ``inner``): ``force_scaling`` with ``rho = 0`` and no virtual mass, whose
reference is then its offset alone, the project's flow-inversion servo on either actuator.

The law's own storage is the virtual spring's energy ``K (x_d - x_r)^2 / 2`` J (>= 0); the
monitor counts the virtual mass's kinetic energy itself (``(Mp + Mv) v^2 / 2``).

Numbers ``k`` (``K_*``): the common ones of ``amplifier.controllers.base`` (``K_MP`` kg,
``K_MV`` kg, ``K_RHO``, ...), then ``B``, ``K``, ``x_r`` (nan: the piston's position at the
first sample), ``w`` and the wrapper's offset N; the inner law's numbers follow
(``k[N_K:]``). State ``st`` (``S_*``): the last sample's time s, ``x_d`` m, ``v_d`` m/s,
the rest position m, ``Fa_ref`` N; the inner law's state follows (``st[N_S:]``).
"""

from __future__ import annotations

import math

from amplifier.controllers import base, protocol
from amplifier.controllers.signals import M_FE, M_FH, M_T, M_V, M_X

K_MP, K_MV, K_RHO = base.K_MP, base.K_MV, base.K_RHO
K_DAMPING, K_STIFFNESS, K_REST, K_BANDWIDTH, K_OFFSET = range(base.N_COMMON, base.N_COMMON + 5)
N_K = base.N_COMMON + 5
S_T, S_X, S_V, S_REST, S_REF = range(5)
N_S = 5

inner = protocol
"""The force servo's law (bound to its compiled copy by the loop's compiler)."""


def reset(st) -> None:
    """Before a run: no sample yet (the virtual system starts where the piston is)."""
    for i in range(N_S):
        st[i] = math.nan


def reference_force(k, st, t, x, v, Fh, Fe) -> float:
    """``Fa_ref`` N at the sample ``(t s, x m, v m/s, Fh N, Fe N)``: one step of the virtual
    system, then the force that makes the piston follow it (module docstring)."""
    if math.isfinite(st[S_T]):
        h = t - st[S_T]
    else:  # the first sample: the virtual system starts at the piston's state
        st[S_X], st[S_V] = x, v
        st[S_REST] = k[K_REST] if math.isfinite(k[K_REST]) else x
        h = 0.0
    st[S_T] = t
    ML = k[K_MP] + k[K_MV]
    a = ((k[K_RHO] + 1.0) * Fh + Fe - k[K_DAMPING] * st[S_V]
         - k[K_STIFFNESS] * (st[S_X] - st[S_REST])) / ML
    st[S_V] += h * a
    st[S_X] += h * st[S_V]
    w = k[K_BANDWIDTH]
    force = k[K_MP] * (a + 2.0 * w * (st[S_V] - v) + w * w * (st[S_X] - x)) - Fh - Fe
    st[S_REF] = force + k[K_OFFSET]
    return st[S_REF]


def spring_energy(k, st) -> float:
    """``K (x_d - x_r)^2 / 2`` J; 0 before the first sample."""
    d = st[S_X] - st[S_REST]
    return 0.5 * k[K_STIFFNESS] * d * d if math.isfinite(d) else 0.0


# ------------------------------------------------------------------ the law protocol


def sample(k, st, m, cmd) -> None:
    """The control sample: the reference, then the servo's command(s) for it."""
    force = reference_force(k, st, m[M_T], m[M_X], m[M_V], m[M_FH], m[M_FE])
    inner.set_offset(k[N_K:], force)
    inner.sample(k[N_K:], st[N_S:], m, cmd)


def storage(k, st, m) -> float:
    """The virtual spring's energy J, plus the servo's own (none)."""
    return spring_energy(k, st) + inner.storage(k[N_K:], st[N_S:], m)


def reference(k, st) -> float:
    """``Fa_ref`` N of the last sample."""
    return st[S_REF]


def applied(k, st, cmd) -> None:
    """An outer wrapper's applied command, passed on to the servo."""
    inner.applied(k[N_K:], st[N_S:], cmd)


def set_offset(k, force) -> None:
    """The force N an outer wrapper (a passivity controller's damper) adds to ``Fa_ref``."""
    k[K_OFFSET] = force
