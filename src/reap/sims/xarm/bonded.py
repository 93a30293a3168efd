"""One mock-up standing in the xArm scene on its adhesive root, until the bond breaks.

Chapter 5's scene holds one of these; chapter 7b's holds several, the target and its
neighbours, each with its own bond (a twist that breaks one leaves the others standing).
The bond's physics is described in ``reap.sims.xarm.mockups``.
"""

from __future__ import annotations

import math
import os
import tempfile

import numpy as np
import pybullet as pb

from reap.sims.xarm.mockups import (
    BOND_BEND_X,
    BOND_BEND_Y,
    BOND_PULL,
    BOND_TWIST,
    MOCKUP_LINK,
    AdhesiveBond,
    MockupGeometry,
    mockup_urdf,
)


class BondedMockup:
    """A mock-up at ``xy`` turned by ``yaw``, rooted to ``table`` until its bond breaks.

    While rooted the body is the URDF with the four bond joints at the stem base; at the
    break it is replaced by a free body with the same pose and velocity (``body`` changes).
    """

    def __init__(self, client, table: int, geometry: MockupGeometry, bond: AdhesiveBond, xy, yaw: float):
        self.client, self.table = client, table
        self.geometry, self.bond = geometry, bond
        self.xy, self.yaw = (float(xy[0]), float(xy[1])), float(yaw)
        self.body = self._load(rooted=True)
        self.rooted = True
        self.max_twist = 0.0
        self.break_time: float | None = None

    def _load(self, rooted: bool, pose=None) -> int:
        """Load the mock-up; rooted ones stand on their bond at the layout's yaw."""
        c = self.client
        fd, path = tempfile.mkstemp(suffix=".urdf")
        try:
            with os.fdopen(fd, "w") as handle:
                handle.write(mockup_urdf(self.geometry, rooted=rooted))
            if rooted:
                body = c.loadURDF(
                    path,
                    basePosition=[*self.xy, 0.0],
                    baseOrientation=pb.getQuaternionFromEuler([0, 0, self.yaw]),
                    useFixedBase=True,
                    flags=pb.URDF_USE_INERTIA_FROM_FILE,
                )
            else:
                body = c.loadURDF(
                    path, basePosition=list(pose[0]), baseOrientation=list(pose[1]), flags=pb.URDF_USE_INERTIA_FROM_FILE
                )
        finally:
            os.unlink(path)
        if rooted:
            for link in range(-1, c.getNumJoints(body)):
                c.setCollisionFilterPair(body, self.table, link, -1, 0)
        return body

    def update_bond(self, elapsed: float) -> None:
        """Rigid-plastic putty: bounded resistance on each joint, damage from twist."""
        c, bond = self.client, self.bond
        twist = c.getJointState(self.body, BOND_TWIST)[0]
        stretch = c.getJointState(self.body, BOND_PULL)[0]
        self.max_twist = max(self.max_twist, abs(twist))
        damage = bond.damage(self.max_twist)
        if damage >= 1.0 or stretch >= bond.pull_break_stretch:
            self.break_bond(elapsed)
            return
        for joint, limit in (
            (BOND_TWIST, bond.twist_yield_torque),
            (BOND_BEND_X, bond.bend_yield_torque),
            (BOND_BEND_Y, bond.bend_yield_torque),
        ):
            c.setJointMotorControl2(self.body, joint, pb.VELOCITY_CONTROL, targetVelocity=0.0, force=limit)
        c.setJointMotorControl2(
            self.body,
            BOND_PULL,
            pb.POSITION_CONTROL,
            targetPosition=0.0,
            targetVelocity=0.0,
            positionGain=1.0,
            velocityGain=1.0,
            force=bond.pull_hold(damage),
        )

    def break_bond(self, elapsed: float) -> None:
        """Replace the rooted mock-up by a free body with the same pose and velocity."""
        c = self.client
        state = c.getLinkState(self.body, MOCKUP_LINK, computeLinkVelocity=1)
        com_pos, com_orn, lin, ang = state[0], state[1], state[6], state[7]
        link_pose = (state[4], state[5])
        c.removeBody(self.body)
        self.body = self._load(rooted=False, pose=link_pose)
        c.resetBasePositionAndOrientation(self.body, com_pos, com_orn)  # base = centre-of-mass frame
        c.resetBaseVelocity(self.body, lin, ang)
        self.rooted = False
        self.break_time = elapsed

    def damage(self) -> float:
        return self.bond.damage(self.max_twist)

    def frame(self) -> tuple[np.ndarray, np.ndarray]:
        """Centre of mass and rotation of the mock-up's principal frame (z along the stem)."""
        if self.rooted:
            pos, quat = self.client.getLinkState(self.body, MOCKUP_LINK, computeForwardKinematics=1)[0:2]
        else:
            pos, quat = self.client.getBasePositionAndOrientation(self.body)
        return np.asarray(pos), np.asarray(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)

    def pose(self) -> dict:
        """Cap centre, stem-base point and the yaw of the tilt direction, from the simulation."""
        com, rot = self.frame()
        axis = rot[:, 2]
        g = self.geometry
        cap = com + axis * (g.cap_centre_s - g.com_s)
        base = com - axis * g.com_s
        tilt_yaw = math.atan2(axis[1], axis[0]) if np.hypot(axis[0], axis[1]) > 1e-6 else self.yaw
        # The frame's x-axis is horizontal-ish; its yaw follows the twist.
        body_yaw = math.atan2(rot[1, 0], rot[0, 0])
        return {"cap_centre": cap, "base": base, "tilt_yaw": tilt_yaw, "body_yaw": body_yaw}

    def on_table(self) -> bool:
        return bool(self.client.getContactPoints(self.body, self.table))

    def pad_contacts(self, robot: int, pad_joints) -> list:
        """Per pad, its contact points with this mock-up."""
        return [self.client.getContactPoints(robot, self.body, linkIndexA=j) for j in pad_joints]
