"""Small 6-DoF arms with a parallel gripper, built from MuJoCo primitives (WidowX-like, UR5-like).

An :class:`ArmDescription` is the data of one such arm: link offsets, joint axes and
limits, the home posture and the finger range. :func:`arm_xml` turns it into an MJCF
body tree plus actuators with the same names as the Franka-like arm of
:mod:`dsd_bench.envs.core.arm` (``joint1`` ... ``jointN``, ``finger_left``/``finger_right``,
``act1`` ... ``actN``, ``act_finger_left``/``act_finger_right``, site ``tcp``
world-aligned at the home posture with the gripper along its -z axis), so the
:class:`~dsd_bench.envs.core.controller.DeltaEEFController` drives it with
``arm=description``.

* :data:`WIDOWX`: a WidowX-250-like arm (waist, shoulder, elbow, forearm roll, wrist
  pitch, wrist roll; 25 cm upper arm and forearm, fingers opening 0..3.7 cm per side);
* :data:`UR5`: a UR5-like arm with the same joint layout, scaled links (42.5 / 39.2 cm)
  and a wider gripper.

>>> import mujoco
>>> from dsd_bench.envs.core.controller import DeltaEEFController
>>> body, act = arm_xml(WIDOWX)
>>> xml = f'<mujoco><compiler angle="radian"/><worldbody>{body}</worldbody><actuator>{act}</actuator></mujoco>'
>>> model = mujoco.MjModel.from_xml_string(xml)
>>> model.nu, model.njnt
(8, 8)
>>> ctrl = DeltaEEFController(model, mujoco.MjData(model), arm=WIDOWX)
>>> ctrl.reset_to_home()
>>> [round(float(v), 3) for v in ctrl.tcp_pos]
[0.28, 0.0, 0.16]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ArmDescription", "WIDOWX", "UR5", "arm_xml"]


@dataclass(frozen=True)
class ArmDescription:
    """One primitive 6-DoF arm.

    ``links``: per joint ``(pos in the parent, joint axis, capsule end in the link frame, radius)``;
    ``hand_offset``: wrist-roll body to tcp (m, along the link's x axis, the gripper axis);
    ``home``: joint angles of the home posture; ``joint_ranges``: ``(n, 2)`` limits (rad);
    ``finger_range``: opening per finger (m); ``kp``/``kv``: joint servo gains.
    """

    name: str
    links: tuple
    hand_offset: float
    home: tuple
    joint_ranges: tuple
    finger_range: tuple
    kp: float = 1500.0
    kv: float = 60.0
    finger_size: tuple = (0.022, 0.006, 0.009)  # half extents (along the gripper, closing, across)

    @property
    def n_joints(self) -> int:
        return len(self.links)


_PI = np.pi
WIDOWX = ArmDescription(
    name="widowx",
    links=(("0 0 0.072", "0 0 1", "0 0 0.039", 0.035),
           ("0 0 0.039", "0 1 0", "0.05 0 0.25", 0.025),
           ("0.05 0 0.25", "0 1 0", "0.10 0 0", 0.022),
           ("0.10 0 0", "1 0 0", "0.15 0 0", 0.02),
           ("0.15 0 0", "0 1 0", "0.065 0 0", 0.018),
           ("0.065 0 0", "1 0 0", "0.03 0 0", 0.02)),
    hand_offset=0.075,
    home=(0.0, -0.0474317, 0.3025533, 0.0, 1.3156743, 0.0),
    joint_ranges=((-3.1, 3.1), (-1.88, 1.99), (-2.15, 1.6), (-3.1, 3.1), (-1.75, 2.15), (-3.1, 3.1)),
    finger_range=(0.0, 0.037),
)
UR5 = ArmDescription(
    name="ur5",
    links=(("0 0 0.089", "0 0 1", "0 0 0.05", 0.06),
           ("0 0 0.05", "0 1 0", "0 0 0.425", 0.05),
           ("0 0 0.425", "0 1 0", "0.25 0 0", 0.04),
           ("0.25 0 0", "1 0 0", "0.142 0 0", 0.035),
           ("0.142 0 0", "0 1 0", "0.09 0 0", 0.03),
           ("0.09 0 0", "1 0 0", "0.04 0 0", 0.03)),
    hand_offset=0.12,
    home=(0.0, 0.2809818, -0.0563078, 0.0, 1.3461223, 0.0),
    joint_ranges=((-3.1, 3.1), (-3.1, 3.1), (-3.1, 3.1), (-3.1, 3.1), (-3.1, 3.1), (-3.1, 3.1)),
    finger_range=(0.0, 0.045),
)


def arm_xml(arm: ArmDescription = WIDOWX, base_pos: str = "0 0 0", *, arm_collisions: bool = True) -> tuple[str, str]:
    """The arm's ``<body>`` tree and ``<actuator>`` entries (two MJCF strings).

    Joint ranges are in radians: the enclosing model needs ``<compiler angle="radian"/>``.

    Pads collide (``contype 2 / conaffinity 1``, ``condim 4``, friction 1.5) with geoms
    whose conaffinity has bit 2 set when ``arm_collisions``; links never collide.
    """
    col = 'contype="0" conaffinity="0"'
    fcol = ('contype="2" conaffinity="1" condim="4" friction="1.5 0.05 0.001" solref="0.01 1" '
            'solimp="0.95 0.99 0.001"' if arm_collisions else col)
    body = [f'<body name="base" pos="{base_pos}">',
            f'<geom type="cylinder" size="0.05 0.036" pos="0 0 0.036" rgba="0.15 0.15 0.17 1" {col}/>']
    for i, (pos, axis, end, radius) in enumerate(arm.links, start=1):
        lo, hi = arm.joint_ranges[i - 1]
        rgba = "0.12 0.12 0.14 1" if i % 2 else "0.3 0.3 0.33 1"
        body.append(f'<body name="link{i}" pos="{pos}" gravcomp="1">')
        body.append(f'<joint name="joint{i}" axis="{axis}" range="{lo} {hi}" armature="0.05" damping="1"/>')
        body.append(f'<geom type="capsule" fromto="0 0 0 {end}" size="{radius}" mass="0.3" rgba="{rgba}" {col}/>')
    fx, fy, fz = arm.finger_size
    base = arm.hand_offset - 2 * fx + 0.002
    for side, sign in (("left", 1), ("right", -1)):
        body.append(f'<body name="finger_{side}_body" pos="{base} 0 0" gravcomp="1">')
        body.append(f'<joint name="finger_{side}" type="slide" axis="0 {sign} 0" '
                    f'range="{arm.finger_range[0]} {arm.finger_range[1]}" damping="10" armature="0.01"/>')
        body.append(f'<geom type="box" size="{fx} {fy} {fz}" pos="{fx} {sign * fy} 0" mass="0.03" '
                    f'rgba="0.3 0.3 0.33 1" {fcol}/>')
        body.append("</body>")
    # site frame = world frame at home: x_site = z_link, y_site = y_link, z_site = -x_link
    body.append(f'<site name="tcp" pos="{arm.hand_offset} 0 0" quat="0.70710678 0 -0.70710678 0" size="0.005" '
                'rgba="1 0 0 0"/>')
    body.append('<camera name="wrist" pos="0.0 0 0.06" xyaxes="0 -1 0 0.34 0 0.94" fovy="75"/>')
    body.append("</body>" * (arm.n_joints + 1))
    act = [f'<position name="act{i}" joint="joint{i}" kp="{arm.kp}" kv="{arm.kv}" '
           f'ctrlrange="{arm.joint_ranges[i - 1][0]} {arm.joint_ranges[i - 1][1]}"/>' for i in range(1, arm.n_joints + 1)]
    act += [f'<position name="act_finger_{side}" joint="finger_{side}" kp="800" kv="20" '
            f'ctrlrange="{arm.finger_range[0]} {arm.finger_range[1]}"/>' for side in ("left", "right")]
    return "\n".join(body), "\n".join(act)
