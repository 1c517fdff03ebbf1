#!/usr/bin/env python3
"""Write urdf/ur5.urdf and urdf/planar2.urdf from the facts in shared/reference/ur5.md.

Link frames are chosen so that the URDF and the DH model agree exactly: link i's frame is
DH frame i-1 rotated by q_i, and joint i+1 sits at F_i = Tz(d_i) Tx(a_i) Rx(alpha_i) in it.
Centres of mass and inertias given in DH frame i are therefore placed through F_i.
Run: python3 scripts/gen_urdf.py [--out DIR]   (writes the two files; no third-party modules).
"""
import math, pathlib

D = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823]
A = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0]
AL = [math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0]
MASS = [3.7, 8.393, 2.275, 1.219, 1.219, 0.1879]
COM = [[0, -0.02561, 0.00193], [0.2125, 0, 0.11336], [0.15, 0, 0.0265],
       [0, -0.0018, 0.01634], [0, 0.0018, 0.01634], [0, 0, -0.001159]]
INERTIA = [  # (ixx, ixy, ixz, iyy, iyz, izz) about the COM, DH frame i axes
    (0.0067, 0, 0, 0.0064, 0, 0.0067), (0.0149, 0, 0, 0.3564, 0, 0.3553),
    (0.0025, 0, 0.0034, 0.0551, 0, 0.0546), (0.0012, 0, 0, 0.0012, 0, 0.0009),
    (0.0012, 0, 0, 0.0012, 0, 0.0009), (0.0001, 0, 0, 0.0001, 0, 0.0001)]
EFFORT = [150, 150, 150, 28, 28, 28]
NAMES = ["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link"]
JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]


def f(x):
    return ('%.15g' % x) if abs(x) > 1e-15 else "0"


def fixed_point(i, p):
    """F_i applied to p: Rx(alpha_i) p + (a_i, 0, d_i)."""
    c, s = math.cos(AL[i]), math.sin(AL[i])
    return [p[0] + A[i], c * p[1] - s * p[2], s * p[1] + c * p[2] + D[i]]


def inertial(m, xyz, rpy, I):
    return (f'    <inertial>\n      <origin xyz="{" ".join(map(f, xyz))}" rpy="{" ".join(map(f, rpy))}"/>\n'
            f'      <mass value="{f(m)}"/>\n'
            f'      <inertia ixx="{f(I[0])}" ixy="{f(I[1])}" ixz="{f(I[2])}" iyy="{f(I[3])}" iyz="{f(I[4])}" izz="{f(I[5])}"/>\n'
            f'    </inertial>\n')


def visual(r, l, xyz, rpy=(0, 0, 0), mat="ur_blue", name=None):
    """A primitive cylinder for viewers (no collision geometry, no meshes)."""
    n = f' name="{name}"' if name else ""
    return (f'    <visual{n}>\n      <origin xyz="{" ".join(map(f, xyz))}" rpy="{" ".join(map(f, rpy))}"/>\n'
            f'      <geometry><cylinder radius="{f(r)}" length="{f(l)}"/></geometry>\n'
            f'      <material name="{mat}"/>\n    </visual>')


H = math.pi / 2
# UR's published UR5 dimensions: base 149 mm across; the shoulder offset (135.85 mm) and the
# elbow offset (119.7 mm) along the joint axes put the upper arm's tube at z = 0.13585 and
# the forearm's at 0.13585 - 0.1197 of their DH link frames; tube lengths |a2|, |a3|.
SHOULDER_OFFSET, ELBOW_OFFSET = 0.13585, 0.1197
VISUALS = {
    "base_link": [visual(0.0745, 0.05, [0, 0, 0.025], mat="ur_grey")],
    "shoulder_link": [visual(0.06, 0.06, [0, 0, 0.06]),
                      visual(0.06, 0.14, [0, -0.068, D[0]], [H, 0, 0], mat="ur_grey")],
    "upper_arm_link": [visual(0.045, -A[1], [A[1] / 2, 0, SHOULDER_OFFSET], [0, H, 0]),
                       visual(0.05, 0.14, [A[1], 0, 0.075], mat="ur_grey")],
    "forearm_link": [visual(0.038, -A[2], [A[2] / 2, 0, SHOULDER_OFFSET - ELBOW_OFFSET], [0, H, 0])],
    "wrist_1_link": [visual(0.038, 0.11, [0, 0, 0.06], mat="ur_grey")],
    "wrist_2_link": [visual(0.038, 0.1, [0, 0, 0.045], mat="ur_grey")],
    "wrist_3_link": [visual(0.038, 0.07, [0, 0, 0.035], mat="ur_grey"),
                     visual(0.0315, 0.012, [0, 0, D[5] - 0.006])],
    "ft_sensor": [visual(0.04, 0.0375, [0, 0, -0.01875], mat="sensor_black")],
    # the shell as its inertial; the handle bar crosses the orthosis frame, the TCP
    "orthosis": [visual(0.05, 0.2, [0, 0, 0.1], mat="orthosis_white", name="orthosis_shell"),
                 visual(0.015, 0.14, [0, 0, 0.015], [H, 0, 0], mat="handle_orange", name="handle")],
}
MATERIALS = [("ur_blue", "0.35 0.55 0.75 1"), ("ur_grey", "0.7 0.7 0.7 1"),
             ("sensor_black", "0.15 0.15 0.15 1"), ("orthosis_white", "0.95 0.95 0.92 0.6"),
             ("handle_orange", "0.95 0.55 0.1 1")]


def cylinder(m, r, l):
    ixx = m * (3 * r * r + l * l) / 12
    return (ixx, 0, 0, ixx, 0, m * r * r / 2)


ur5 = ['<?xml version="1.0"?>', '''<!--
  UR5 (CB3) for rehab, written from shared/reference/ur5.md.
  Kinematics: Universal Robots' standard DH table (d1 0.089159, a2 -0.425, a3 -0.39225,
  d4 0.10915, d5 0.09465, d6 0.0823 m; alpha = pi/2, 0, 0, pi/2, -pi/2, 0).
  Frames: link i's frame is DH frame i-1 rotated by q_i; joint i+1 sits at
  Tz(d_i) Tx(a_i) Rx(alpha_i) in it, so this file and the DH model agree exactly
  (tested to 1e-9). base_link = DH frame 0, tool0 (flange) = DH frame 6.
  Dynamics: masses and centres of mass per DH link frame from the reference table (link 3
  centre of mass x = 0.15 m as UR publishes it; the thesis has 0.1199 m); inertias about the
  centre of mass from the thesis appendix C, where I5 = I4 and I6 = 0.0001 kg m^2 are printed
  (a solid cylinder of link 5, 1.219 kg, r 0.038 m, L 0.105 m, gives 0.0016/0.0009: the same
  order). The centres of mass and inertias are placed through Tz(d_i) Tx(a_i) Rx(alpha_i).
  Limits: +-2 pi on every joint; pi rad/s; 150 N m (base, shoulder, elbow), 28 N m (wrists).
  Tooling (separate links so their masses are visible to model and simulation):
  - ft_sensor: a 6-axis F/T sensor, 0.3 kg, 37.5 mm tall; its measuring frame is the
    link frame, at the sensor's top face;
  - orthosis: the handle/outer shell m2 of Kovacs & Stepan (case study m2 = 3 kg), hanging
    on the sensor through the compliant safety relaxer (s2); rigid here, compliant in
    rehab-sim. Solid cylinder r 0.05 m, L 0.2 m. Load the chain with tip "tool0" to leave the
    tooling out of the arm model, "ft_sensor" or "orthosis" to fold it in.
  Visual geometry, for viewers only (no collision geometry, no meshes): primitive cylinders
  sized from UR's published UR5 dimensions (base 149 mm across; the shoulder offset 135.85 mm
  and the elbow offset 119.7 mm along the joint axes place the upper arm's and the forearm's
  tubes; tube lengths |a2| and |a3|; the 63 mm flange). The sensor, the orthosis shell and the
  handle bar (named visuals "orthosis_shell" and "handle") are sized as their inertials; the
  handle crosses the orthosis frame, the TCP the patient holds. scripts/gen_urdf.py writes it.
-->''', '<robot name="ur5">'] + [f'  <material name="{n}"><color rgba="{c}"/></material>' for n, c in MATERIALS] + [
       '  <link name="base_link">', *VISUALS["base_link"], inertial(4.0, [0, 0, 0.03], [0, 0, 0], cylinder(4.0, 0.075, 0.06)).rstrip("\n"), '  </link>']
prev = "base_link"
for i in range(6):
    com = fixed_point(i, COM[i])
    ur5.append(f'  <link name="{NAMES[i]}">')
    ur5.extend(VISUALS[NAMES[i]])
    ur5.append(inertial(MASS[i], com, [AL[i], 0, 0], INERTIA[i]).rstrip("\n"))
    ur5.append('  </link>')
    if i == 0:
        xyz, rpy = [0, 0, 0], [0, 0, 0]
    else:
        xyz, rpy = [A[i - 1], 0, D[i - 1]], [AL[i - 1], 0, 0]
    ur5.append(f'  <joint name="{JOINTS[i]}" type="revolute">\n    <parent link="{prev}"/>\n    <child link="{NAMES[i]}"/>\n'
               f'    <origin xyz="{" ".join(map(f, xyz))}" rpy="{" ".join(map(f, rpy))}"/>\n    <axis xyz="0 0 1"/>\n'
               f'    <limit lower="{f(-2 * math.pi)}" upper="{f(2 * math.pi)}" effort="{EFFORT[i]}" velocity="{f(math.pi)}"/>\n  </joint>')
    prev = NAMES[i]
ur5.append('  <link name="tool0"/>')
ur5.append(f'  <joint name="flange" type="fixed">\n    <parent link="wrist_3_link"/>\n    <child link="tool0"/>\n    <origin xyz="0 0 {f(D[5])}" rpy="0 0 0"/>\n  </joint>')
ur5.append('  <link name="ft_sensor">')
ur5.extend(VISUALS["ft_sensor"])
ur5.append(inertial(0.3, [0, 0, -0.01875], [0, 0, 0], cylinder(0.3, 0.0225, 0.0375)).rstrip("\n"))
ur5.append('  </link>')
ur5.append('  <joint name="ft_sensor_mount" type="fixed">\n    <parent link="tool0"/>\n    <child link="ft_sensor"/>\n    <origin xyz="0 0 0.0375" rpy="0 0 0"/>\n  </joint>')
ur5.append('  <link name="orthosis">')
ur5.extend(VISUALS["orthosis"])
ur5.append(inertial(3.0, [0, 0, 0.1], [0, 0, 0], cylinder(3.0, 0.05, 0.2)).rstrip("\n"))
ur5.append('  </link>')
ur5.append('  <joint name="safety_relaxer" type="fixed">\n    <parent link="ft_sensor"/>\n    <child link="orthosis"/>\n    <origin xyz="0 0 0" rpy="0 0 0"/>\n  </joint>')
ur5.append('</robot>\n')

p2 = ['<?xml version="1.0"?>', '''<!--
  The 2-link planar arm of Blokkum appendix B (table 9.2): l1 = l2 = 0.5 m, m1 = m2 = 8 kg,
  inertia about the centre of mass 10 kg m^2. The table gives one number per link; it is used
  for all three principal moments (only Izz matters for motion in the xy plane). The centres
  of mass are not given: we put them at mid-link (0.25 m). Joint axes are z; the arm moves in
  the xy plane; point gravity along -y for the vertical-plane case. Limits are not in the
  thesis: +-pi, 200 N m, 2 rad/s are ours.
-->''', '<robot name="planar2">', '  <link name="base_link"/>']
prev = "base_link"
for i in range(2):
    p2.append(f'  <link name="link{i+1}">')
    p2.append(inertial(8.0, [0.25, 0, 0], [0, 0, 0], (10, 0, 0, 10, 0, 10)).rstrip("\n"))
    p2.append('  </link>')
    xyz = [0, 0, 0] if i == 0 else [0.5, 0, 0]
    p2.append(f'  <joint name="joint{i+1}" type="revolute">\n    <parent link="{prev}"/>\n    <child link="link{i+1}"/>\n'
              f'    <origin xyz="{" ".join(map(f, xyz))}" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>\n'
              f'    <limit lower="{f(-math.pi)}" upper="{f(math.pi)}" effort="200" velocity="2"/>\n  </joint>')
    prev = f"link{i+1}"
p2.append('  <link name="tip"/>')
p2.append('  <joint name="tip_joint" type="fixed">\n    <parent link="link2"/>\n    <child link="tip"/>\n    <origin xyz="0.5 0 0" rpy="0 0 0"/>\n  </joint>')
p2.append('</robot>\n')

import sys
# `--out DIR` writes elsewhere (the test that the committed files are this script's output)
root = pathlib.Path(sys.argv[sys.argv.index("--out") + 1]) if "--out" in sys.argv else \
    pathlib.Path(__file__).resolve().parent.parent / "urdf"
(root / "ur5.urdf").write_text("\n".join(ur5))
(root / "planar2.urdf").write_text("\n".join(p2))
