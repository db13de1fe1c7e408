"""Inverse kinematics of the iiwa's tool centre point (TCP): damped least squares.

Used by the scripted expert (zipdpl/sim/expert.py), which plans in Cartesian space and outputs joint
targets, and to derive the scene's home pose. It works on its own ``MjData`` so that it never
touches the simulation's state::

    ik = TcpIK(model)
    q = ik.solve(q_start, target_pos, target_rot)   # (7,) arm joint angles

Plumbing, not the paper's method: the paper's operator taught the robot by hand (direct teaching).
"""

import mujoco
import numpy as np

ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))


class TcpIK:
    """Damped least-squares IK of the "tcp" site (position and orientation), 7 arm joints."""

    def __init__(self, model: mujoco.MjModel, damping: float = 1e-3, rot_weight: float = 0.3):
        self.m = model
        self.d = mujoco.MjData(model)
        self.site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        self.qadr = np.array([model.jnt_qposadr[model.joint(n).id] for n in ARM_JOINTS])
        self.dadr = np.array([model.jnt_dofadr[model.joint(n).id] for n in ARM_JOINTS])
        self.lo = model.jnt_range[[model.joint(n).id for n in ARM_JOINTS], 0]
        self.hi = model.jnt_range[[model.joint(n).id for n in ARM_JOINTS], 1]
        self.damping = damping  # Tikhonov damping (m^2): keeps steps bounded near singularities
        self.rot_weight = rot_weight  # metres per radian: how much an orientation error weighs
        self._jp = np.zeros((3, model.nv))
        self._jr = np.zeros((3, model.nv))

    def tcp_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics: TCP position (3,) and rotation (3, 3) for arm angles q (7,)."""
        self.d.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.m, self.d)
        return self.d.site_xpos[self.site].copy(), self.d.site_xmat[self.site].reshape(3, 3).copy()

    def solve(self, q0, pos, rot, iters: int = 20, tol: float = 1e-5) -> np.ndarray:
        """Arm angles (7,) putting the TCP at ``pos`` (3,), rotation ``rot`` (3, 3), from ``q0``."""
        q = np.array(q0, dtype=float)
        for _ in range(iters):
            p, r = self.tcp_pose(q)
            e_pos = pos - p  # (3,)
            # orientation error as a rotation vector: 0.5 * sum_i r_i x rd_i (small-angle form)
            e_rot = 0.5 * (
                np.cross(r[:, 0], rot[:, 0])
                + np.cross(r[:, 1], rot[:, 1])
                + np.cross(r[:, 2], rot[:, 2])
            )
            err = np.concatenate([e_pos, self.rot_weight * e_rot])  # (6,)
            if np.linalg.norm(err) < tol:
                break
            mujoco.mj_comPos(self.m, self.d)
            mujoco.mj_jacSite(self.m, self.d, self._jp, self._jr, self.site)
            jac = np.vstack(
                [self._jp[:, self.dadr], self.rot_weight * self._jr[:, self.dadr]]
            )  # (6, 7)
            dq = jac.T @ np.linalg.solve(jac @ jac.T + self.damping * np.eye(6), err)
            # a small pull toward the middle of the joint ranges uses the 7th (redundant) joint
            null = np.eye(7) - np.linalg.pinv(jac) @ jac
            dq += null @ (-0.05 * (q - 0.5 * (self.lo + self.hi)))
            q = np.clip(q + dq, self.lo, self.hi)
        return q


def rot_from_axes(x_axis, z_axis) -> np.ndarray:
    """Rotation matrix (3, 3) whose columns are x, z x x, z (z kept exact, x made orthogonal)."""
    z = np.asarray(z_axis, float) / np.linalg.norm(z_axis)
    x = np.asarray(x_axis, float) - np.dot(x_axis, z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])
