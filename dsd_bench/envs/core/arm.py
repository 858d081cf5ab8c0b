"""A 7-DoF Franka-like arm with a parallel gripper, built from MuJoCo primitives.

The kinematic chain copies the Franka Emika Panda's (joint offsets, axes and limits
from its published DH parameters); links are capsules, so no mesh or optional
package is needed and software rendering stays cheap. Every suite builds its scene
with :func:`scene_xml`: the arm plus the suite's own bodies, cameras and lights.

Names in the compiled model (with ``prefix=""``):

* joints ``joint1`` ... ``joint7``, finger slides ``finger_left``, ``finger_right``;
* position actuators ``act1`` ... ``act7`` (joint angle targets, rad) and
  ``act_finger_left``/``act_finger_right`` (finger opening per side, m);
* site ``tcp``: the tool-centre point between the finger tips. Its frame is the
  world frame when the arm is at :data:`HOME_QPOS` (x forward, y left, z up); the
  gripper points along the site's -z axis.

Bodies carry ``gravcomp="1"`` (the joint servos never fight gravity) and arm geoms
do not collide unless ``arm_collisions=True``: then links and fingers (pads with
``condim=4``, friction 1.5) collide with the floor and with geoms whose ``conaffinity``
has bit 2 set (``conaffinity="3"``), never with each other.

>>> import mujoco
>>> from dsd_bench.envs.core.arm import scene_xml, HOME_QPOS
>>> model = mujoco.MjModel.from_xml_string(scene_xml())
>>> model.nu, model.njnt
(9, 9)
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["HOME_QPOS", "JOINT_RANGES", "FINGER_RANGE", "arm_xml", "scene_xml"]

#: Joint angles of the home posture (rad): gripper pointing down in front of the base.
HOME_QPOS = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, np.pi / 4])

#: Joint limits (rad), the Panda's.
JOINT_RANGES = np.array([
    [-2.8973, 2.8973], [-1.7628, 1.7628], [-2.8973, 2.8973], [-3.0718, -0.0698],
    [-2.8973, 2.8973], [-0.0175, 3.7525], [-2.8973, 2.8973],
])

#: Opening range of each finger (m from the hand's centre line).
FINGER_RANGE = (0.0, 0.04)

# Panda link offsets in MJCF form: (pos, quat) of link i in link i-1, then a capsule
# (from, to) in the link's own frame for its visual/collision shape.
_LINKS = [
    ("0 0 0.333", "1 0 0 0", "0 0 -0.25 0 0 0", 0.06),
    ("0 0 0", "1 -1 0 0", "0 0 0 0 -0.316 0", 0.06),
    ("0 -0.316 0", "1 1 0 0", "0 0 0 0.0825 0 0", 0.055),
    ("0.0825 0 0", "1 1 0 0", "0 0 0 -0.0825 0.384 0", 0.055),
    ("-0.0825 0.384 0", "1 -1 0 0", "0 0 -0.06 0 0 0.04", 0.05),
    ("0 0 0", "1 1 0 0", "0 0 0 0.088 0 0", 0.045),
    ("0.088 0 0", "1 1 0 0", "0 0 0 0 0 0.07", 0.04),
]
_MASSES = (4.0, 4.0, 3.0, 3.0, 2.5, 1.5, 0.8)
_TCP_OFFSET = 0.1034  # flange to finger-tip centre, m
_HAND_QUAT = "0.9238795 0 0 -0.3826834"  # the Panda hand's -45 deg about the flange z


@functools.lru_cache(maxsize=None)
def _tcp_site_quat() -> str:
    """The ``tcp`` site's quaternion in the hand frame: world-aligned at HOME_QPOS."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(scene_xml(_tcp_quat="1 0 0 0"))
    data = mujoco.MjData(model)
    data.qpos[:7] = HOME_QPOS
    mujoco.mj_kinematics(model, data)
    hand_rot = data.site_xmat[model.site("tcp").id].reshape(3, 3)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, hand_rot.T.copy().ravel())  # R_hand^T: site = world at home
    return " ".join(f"{q:.10f}" for q in quat)


def arm_xml(prefix: str = "", base_pos: str = "0 0 0", *, arm_collisions: bool = False,
            marker: bool = False, wrist_camera: bool = False, _tcp_quat: str | None = None) -> tuple[str, str]:
    """The arm's ``<body>`` tree and its ``<actuator>`` entries, as two MJCF strings.

    ``prefix`` is prepended to every name (for several arms in one scene);
    ``marker=True`` adds an emissive light sphere (geom ``{prefix}marker``) at the tcp;
    ``wrist_camera=True`` adds a camera ``{prefix}wrist`` on the hand looking along the fingers.
    """
    if _tcp_quat is None:
        _tcp_quat = _tcp_site_quat()
    # with collisions: contype 2 / conaffinity 1 - the arm touches the floor and any geom whose
    # conaffinity has bit 2 set (scene objects use conaffinity="3"), never itself
    col = 'contype="2" conaffinity="1"' if arm_collisions else 'contype="0" conaffinity="0"'
    p = prefix
    body = [f'<body name="{p}link0" pos="{base_pos}">',
            f'<geom type="cylinder" size="0.08 0.05" pos="0 0 0.05" rgba="0.2 0.2 0.22 1" {col}/>']
    for i, ((pos, quat, fromto, radius), mass) in enumerate(zip(_LINKS, _MASSES), start=1):
        lo, hi = JOINT_RANGES[i - 1]
        rgba = "0.92 0.92 0.94 1" if i % 2 else "0.25 0.25 0.28 1"
        body.append(f'<body name="{p}link{i}" pos="{pos}" quat="{quat}" gravcomp="1">')
        body.append(f'<joint name="{p}joint{i}" axis="0 0 1" range="{lo} {hi}" armature="0.1" damping="2"/>')
        body.append(f'<geom type="capsule" fromto="{fromto}" size="{radius}" mass="{mass}" rgba="{rgba}" {col}/>')
    fcol = (col + ' condim="4" friction="1.5 0.05 0.001" solref="0.01 1" solimp="0.95 0.99 0.001"'
            if arm_collisions else col)
    body.append(f'<body name="{p}hand" pos="0 0 0.107" quat="{_HAND_QUAT}" gravcomp="1">')
    body.append(f'<geom type="box" size="0.025 0.09 0.025" pos="0 0 0.03" mass="0.6" rgba="0.92 0.92 0.94 1" {col}/>')
    for side, sign in (("left", 1), ("right", -1)):
        body.append(f'<body name="{p}finger_{side}_body" pos="0 0 0.0584" gravcomp="1">')
        body.append(f'<joint name="{p}finger_{side}" type="slide" axis="0 {sign} 0" '
                    f'range="{FINGER_RANGE[0]} {FINGER_RANGE[1]}" damping="10" armature="0.01"/>')
        body.append(f'<geom type="box" size="0.01 0.008 0.027" pos="0 {sign * 0.008} 0.027" mass="0.05" '
                    f'rgba="0.25 0.25 0.28 1" {fcol}/>')
        body.append("</body>")
    if wrist_camera:
        body.append(f'<camera name="{p}wrist" pos="0.0 0.06 -0.01" xyaxes="1 0 0 0 -0.94 -0.34" fovy="70"/>')
    body.append(f'<site name="{p}tcp" pos="0 0 {_TCP_OFFSET}" quat="{_tcp_quat}" size="0.005" rgba="1 0 0 0"/>')
    if marker:
        body.append(f'<geom name="{p}marker" type="sphere" size="0.012" pos="0 0 {_TCP_OFFSET}" '
                    'rgba="1 0.95 0.4 1" material="light_marker" contype="0" conaffinity="0"/>')
    body.append("</body>" * 9)
    act = [f'<position name="{p}act{i}" joint="{p}joint{i}" kp="4000" kv="100" '
           f'ctrlrange="{JOINT_RANGES[i - 1][0]} {JOINT_RANGES[i - 1][1]}"/>' for i in range(1, 8)]
    act += [f'<position name="{p}act_finger_{side}" joint="{p}finger_{side}" kp="300" kv="20" '
            f'ctrlrange="{FINGER_RANGE[0]} {FINGER_RANGE[1]}"/>' for side in ("left", "right")]
    return "\n".join(body), "\n".join(act)


def scene_xml(worldbody: str = "", *, offscreen: tuple[int, int] = (640, 480), timestep: float = 0.005,
              arm_collisions: bool = False, marker: bool = False, assets: str = "",
              wrist_camera: bool = False, extra: str = "", option: str = "",
              _tcp_quat: str | None = None) -> str:
    """A complete MJCF scene: floor, a head light, the arm at the origin and ``worldbody``.

    ``worldbody`` holds the suite's own bodies, cameras and lights (MJCF text);
    ``offscreen`` is the largest (width, height) any renderer of this model will use;
    ``assets`` is extra ``<asset>`` content (textures, materials); ``extra`` is MJCF
    appended after ``<actuator>`` (e.g. ``<contact>`` exclusions); ``wrist_camera``: see
    :func:`arm_xml`; ``option`` holds extra ``<option>`` attributes (e.g. ``'cone="elliptic"'``).
    """
    body, act = arm_xml(arm_collisions=arm_collisions, marker=marker, wrist_camera=wrist_camera,
                        _tcp_quat=_tcp_quat)
    w, h = offscreen
    return f"""<mujoco model="dsd_bench_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep}" integrator="implicitfast" {option}/>
  <visual>
    <global offwidth="{w}" offheight="{h}"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <asset>
    <material name="light_marker" emission="1" rgba="1 0.95 0.4 1"/>
    <material name="floor" rgba="0.55 0.55 0.58 1" reflectance="0"/>
    {assets}
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.05" material="floor" contype="1" conaffinity="1"/>
    {body}
    {worldbody}
  </worldbody>
  <actuator>
    {act}
  </actuator>
  {extra}
</mujoco>"""
