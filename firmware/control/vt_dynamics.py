"""Dynamics of the vector-thrust family about the body origin O, (2.10)-(2.12), and the
regressor of its 10 inertial parameters.  Pure math (numpy).

Model, re-derived (Newton-Euler about O with the CoM at r_g in {b}; v the velocity of O in
{b}, omega = [p, q, r]; the seed's scalar rows (2.10), (2.11) agree with it term by term):

    m (v' + w x v) + w' x (m r_g) + w x (w x (m r_g)) = F_p + F_g,    F_g = m R^T [0, 0, -g]
    I w' + w x I w + (m r_g) x (v' + w x v)            = tau_p + (m r_g) x R^T [0, 0, -g]

i.e. M nu' = N + A U with M = [[m I, -S(m r_g)], [S(m r_g), I]] (as printed) and
N = [-m w x v - w x (w x m r_g) + F_g;  -w x I w - (m r_g) x (w x v) + r_g x F_g]; the
printed N has rows 3, 5, 6 garbled (row 5's gravity terms belong to row 6, row 3's -m g C C is
missing) and (2.3) reads C_theta C_theta C_phi for C_theta C_phi.

Theta = [m, m r_gx, m r_gy, m r_gz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]: the seed's list with the
two entries it drops (Ixz, Iyy) restored in row-major order.  M a - N is linear in Theta:
``regressor(a, R, v, w) @ Theta == M(Theta) a - N(Theta)``, with columns

    m:        [a_v + w x v - g_b ; 0]                     (g_b = R^T [0, 0, -g])
    m r_g,k:  [(S(a_w) + S(w)^2) e_k ; -S(a_v + w x v - g_b) e_k]
    I:        [0 ; L(a_w) + S(w) L(w)]                    (L(x) Theta_I = I x)
"""
from __future__ import annotations

import numpy as np

from firmware.frames import cross3

GRAVITY = 9.81
THETA_NAMES = ("m", "m_rgx", "m_rgy", "m_rgz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")
N_THETA = len(THETA_NAMES)


def skew(a) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def inertia_columns(x) -> np.ndarray:
    """L(x) (3 x 6): L(x) [Ixx, Ixy, Ixz, Iyy, Iyz, Izz] = I x."""
    x1, x2, x3 = x
    return np.array([[x1, x2, x3, 0.0, 0.0, 0.0], [0.0, x1, 0.0, x2, x3, 0.0], [0.0, 0.0, x1, 0.0, x2, x3]])


def theta_of(mass: float, com, inertia_origin: np.ndarray) -> np.ndarray:
    """Theta from m, r_g and I_O (3x3)."""
    I = np.asarray(inertia_origin)
    return np.concatenate([[mass], mass * np.asarray(com, float),
                           [I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2]]])


def inertia_from_theta(theta) -> np.ndarray:
    xx, xy, xz, yy, yz, zz = theta[4:]
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def gravity_body(R: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """g_b = R^T [0, 0, -g]: gravity per unit mass in {b}."""
    return -g * R[2, :]


def regressor(a, R, v, w, g: float = GRAVITY) -> np.ndarray:
    """Y (6 x 10) with Y Theta = M a - N at attitude R, body velocity v, rates w."""
    a = np.asarray(a, float)
    av, aw = a[:3], a[3:]
    c = av + cross3(w, v) - gravity_body(R, g)
    Y = np.zeros((6, N_THETA))
    Y[:3, 0] = c
    sw = skew(w)
    Y[:3, 1:4] = skew(aw) + sw @ sw
    Y[3:, 1:4] = -skew(c)
    Y[3:, 4:] = inertia_columns(aw) + sw @ inertia_columns(w)
    return Y


def mass_matrix(theta) -> np.ndarray:
    """M of (2.12) from Theta."""
    m, mr = theta[0], np.asarray(theta[1:4])
    S = skew(mr)
    return np.block([[m * np.eye(3), -S], [S, inertia_from_theta(theta)]])


def nonlinear_terms(theta, R, v, w, g: float = GRAVITY) -> np.ndarray:
    """N of (2.12), re-derived (see the module docstring)."""
    m, mr, I = theta[0], np.asarray(theta[1:4]), inertia_from_theta(theta)
    gb = gravity_body(R, g)
    force = -m * np.cross(w, v) - np.cross(w, np.cross(w, mr)) + m * gb
    torque = -np.cross(w, I @ w) - np.cross(mr, np.cross(w, v)) + np.cross(mr, gb)
    return np.concatenate([force, torque])
