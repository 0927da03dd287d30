"""The robot's body frames as a transform tree (what /tf and /tf_static carry), pure numpy.

One frame per MuJoCo body of the robot, named as the body (the URDF's link names,
`cassie_description.urdf`): world -> pelvis (the free joint) and parent -> child for every body
below it, as robot_state_publisher would publish them. A body welded to its parent (no joint)
is static (/tf_static, once); the others move (/tf). Each transform is read from MuJoCo's
kinematics of the current state (xpos, xquat of the child relative to its parent), so it is the
pose the simulator has, whatever the joint type (hinges and the rods' ball joints alike).
"""

from __future__ import annotations

from cassie_description.constants import PELVIS_BODY
from cassie_description.urdf import body_name, robot_bodies
import mujoco
import numpy as np

WORLD_FRAME = 'world'


def _hamilton_matrix() -> np.ndarray:
    """M (16, 4) with (a (x) b) = outer(a, b).ravel() @ M for quaternions w x y z."""
    m = np.zeros((4, 4, 4))
    # (w, x, y, z) of a (x) b, term by term: sign, index in a, index in b
    terms = (
        ((1, 0, 0), (-1, 1, 1), (-1, 2, 2), (-1, 3, 3)),
        ((1, 0, 1), (1, 1, 0), (1, 2, 3), (-1, 3, 2)),
        ((1, 0, 2), (-1, 1, 3), (1, 2, 0), (1, 3, 1)),
        ((1, 0, 3), (1, 1, 2), (-1, 2, 1), (1, 3, 0)),
    )
    for k, row in enumerate(terms):
        for sign, i, j in row:
            m[i, j, k] = sign
    return m.reshape(16, 4)


_HAMILTON = _hamilton_matrix()
_CONJUGATE = np.array([1.0, -1.0, -1.0, -1.0])  # of a unit quaternion
# conj(a) (x) b = outer(a, b).ravel() @ _CONJUGATE_HAMILTON: the conjugate's signs on a's rows
_CONJUGATE_HAMILTON = (_HAMILTON.reshape(4, 4, 4) * _CONJUGATE[:, None, None]).reshape(16, 4)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of (n, 4) quaternions w x y z, row by row."""
    return (a[:, :, None] * b[:, None, :]).reshape(-1, 16) @ _HAMILTON


class BodyFrames:
    """Parent -> child transforms of the robot's bodies (see the module docstring)."""

    def __init__(self, model: mujoco.MjModel, root: str = PELVIS_BODY):
        bodies = robot_bodies(model, root)
        root_id = bodies[0]
        moving = [root_id] + [b for b in bodies[1:] if int(model.body_jntnum[b]) > 0]
        welded = [b for b in bodies[1:] if int(model.body_jntnum[b]) == 0]
        names = {b: body_name(model, b) for b in bodies}

        def parent_name(b: int) -> str:
            return WORLD_FRAME if b == root_id else names[int(model.body_parentid[b])]

        self.child = np.array(moving)  # body ids of the moving frames (the root first)
        # their parents' body ids (the root's is the world body, 0)
        self.parent = np.array([int(model.body_parentid[b]) for b in moving])
        self._child_parent = np.concatenate((self.child, self.parent))
        self.dynamic_names = [(parent_name(b), names[b]) for b in moving]  # (parent, child)
        self.static_names = [(parent_name(b), names[b]) for b in welded]
        # a welded body's transform is its body_pos / body_quat in the parent frame
        self.static_pos = np.array([model.body_pos[b] for b in welded]).reshape(-1, 3)
        self.static_quat_wxyz = np.array([model.body_quat[b] for b in welded]).reshape(-1, 4)
        self.frame_names = [names[b] for b in bodies]  # every frame but world

    def dynamic(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3) positions [m] and (n, 4) orientations (w x y z) of each moving child in its
        parent's frame, from the kinematics in `data` (xpos, xmat, xquat; read only)."""
        n = len(self.child)
        x = data.xpos[self._child_parent]  # children, then parents (one gather each)
        q = data.xquat[self._child_parent]
        rot_p = data.xmat[self.parent].reshape(n, 3, 3)
        pos = ((x[:n] - x[n:])[:, None, :] @ rot_p)[:, 0, :]  # R_p^T (x_c - x_p)
        outer = q[n:, :, None] * q[:n, None, :]
        return pos, outer.reshape(n, 16) @ _CONJUGATE_HAMILTON  # conj(q_p) (x) q_c
