"""UR5e kinematics in closed form (numpy): the DH forward map and the 8-branch analytic inverse.

The reference the batched DLS solver of `tasks/ik.py` is checked against. Frames follow the published
UR5e Denavit-Hartenberg table (Universal Robots, "DH parameters for calculations of kinematics and
dynamics"): `A_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`, frame 0 the arm's base (z up the first
axis), frame 6 the tool flange. The inverse follows K. P. Hawkins, "Analytic inverse kinematics for
the Universal Robots UR-5/UR-10 arms" (Georgia Tech, 2013): shoulder (q1) two ways, wrist (q5) two
ways, elbow (q3) two ways.
"""

import numpy as np

# UR5e DH table (m, rad).
D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])

_EPS = 1e-9


def dh(q: float, i: int) -> np.ndarray:
    """The (4, 4) DH transform of joint `i` (0-based) at angle `q`: frame i -> frame i + 1."""
    cq, sq = np.cos(q), np.sin(q)
    ca, sa = np.cos(ALPHA[i]), np.sin(ALPHA[i])
    return np.array(
        [
            [cq, -sq * ca, sq * sa, A[i] * cq],
            [sq, cq * ca, -cq * sa, A[i] * sq],
            [0.0, sa, ca, D[i]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def forward(q: np.ndarray) -> np.ndarray:
    """Flange pose (4, 4) in the arm's base frame for joint angles `q` (6,)."""
    T = np.eye(4)
    for i in range(6):
        T = T @ dh(q[i], i)
    return T


def inverse(T06: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """All closed-form solutions for a flange pose.

    Args:
        T06: (4, 4) flange pose in the arm's base frame.
        tol: how far an arccos/arcsin argument may stray past +-1 (round-off) and still count.

    Returns:
        (k, 6) joint angles in (-pi, pi], k <= 8, each verified by `forward` to reproduce `T06`
        within 1e-6; k = 0 when the pose is out of reach. At the wrist singularity (sin q5 = 0)
        q6 is free and set to 0.
    """
    T06 = np.asarray(T06, float)
    p05 = T06 @ np.array([0.0, 0.0, -D[5], 1.0])
    r = np.hypot(p05[0], p05[1])
    if r < D[3] - tol:
        return np.zeros((0, 6))
    psi = np.arctan2(p05[1], p05[0])
    phi = np.arccos(np.clip(D[3] / max(r, _EPS), -1.0, 1.0))
    T60 = np.linalg.inv(T06)
    sols = []
    for q1 in (psi + phi + np.pi / 2, psi - phi + np.pi / 2):
        s1, c1 = np.sin(q1), np.cos(q1)
        c5 = (T06[0, 3] * s1 - T06[1, 3] * c1 - D[3]) / D[5]
        if abs(c5) > 1.0 + tol:
            continue
        for q5 in (np.arccos(np.clip(c5, -1, 1)), -np.arccos(np.clip(c5, -1, 1))):
            s5 = np.sin(q5)
            if abs(s5) < _EPS:
                q6 = 0.0
            else:
                q6 = np.arctan2(
                    (-T60[1, 0] * s1 + T60[1, 1] * c1) / s5,
                    (T60[0, 0] * s1 - T60[0, 1] * c1) / s5,
                )
            T14 = np.linalg.inv(dh(q1, 0)) @ T06 @ np.linalg.inv(dh(q5, 4) @ dh(q6, 5))
            p13 = T14 @ np.array([0.0, -D[3], 0.0, 1.0])
            p13 = p13[:3]
            n13 = np.linalg.norm(p13)
            c3 = (n13**2 - A[1] ** 2 - A[2] ** 2) / (2 * A[1] * A[2])
            if abs(c3) > 1.0 + tol:
                continue
            for q3 in (np.arccos(np.clip(c3, -1, 1)), -np.arccos(np.clip(c3, -1, 1))):
                q2 = -np.arctan2(p13[1], -p13[0]) + np.arcsin(
                    np.clip(A[2] * np.sin(q3) / max(n13, _EPS), -1, 1)
                )
                T34 = np.linalg.inv(dh(q2, 1) @ dh(q3, 2)) @ T14
                q4 = np.arctan2(T34[1, 0], T34[0, 0])
                q = np.array([q1, q2, q3, q4, q5, q6])
                q = np.angle(np.exp(1j * q))  # wrap to (-pi, pi]
                if np.abs(forward(q) - T06).max() < 1e-6:
                    sols.append(q)
    return np.array(sols).reshape(-1, 6)


def reachable(T06: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> bool:
    """Whether some closed-form solution of a flange pose lies inside the joint limits.

    A solution counts when each angle, or the same angle shifted by a whole turn, is in limits.

    Args:
        T06: (4, 4) flange pose in the arm's base frame.
        lower, upper: (6,) joint limits (rad).
    """
    for q in inverse(T06):
        shifts = q[:, None] + 2 * np.pi * np.array([-1.0, 0.0, 1.0])
        inside = (shifts >= lower[:, None]) & (shifts <= upper[:, None])
        if np.all(inside.any(axis=1)):
            return True
    return False
