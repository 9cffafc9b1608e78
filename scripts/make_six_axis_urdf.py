#!/usr/bin/env python3
"""Generate ``urdf/six_axis_arm.urdf`` from Table I of the paper.

Table I gives modified Denavit-Hartenberg parameters (Craig's convention:
row i holds alpha_{i-1}, a_{i-1}, d_i, theta_i), so the transform from link
frame i-1 to link frame i is ``RotX(alpha) TransX(a) RotZ(theta) TransZ(d)``.
Since ``RotX`` commutes with ``TransX`` and ``RotZ`` with ``TransZ``, this is a
URDF joint with ``xyz = (a, -sin(alpha) d, cos(alpha) d)``, ``rpy =
(alpha, 0, 0)`` and axis ``z``: link frame i of the URDF *is* DH frame i.

Each link gets one or two capsules (Pinocchio's convention: a named
``<cylinder>`` collision plus ``<collision_checking><capsule/>``), which every
other URDF tool reads as a plain cylinder. The radii are estimates for an arm
of this size class (a 6-axis arm of 1.27 m reach and 6-16 kg payload, e.g. the
KUKA KR 6/16 family whose upper arm is about 180 mm wide and whose wrist is
about 120 mm wide); they are parameters here, not data from the paper.

The forearm is two capsules of one radius, split at ``WRIST_HOUSING`` from the
wrist centre (their union is the old single forearm capsule, exactly), so that
self-collision between the flange/tool and the forearm is checked; see the
comment at ``WRIST_HOUSING``.

Usage:
    python scripts/make_six_axis_urdf.py [--tool-length 0.0] [--out urdf/six_axis_arm.urdf]

The shipped files are made with::

    python scripts/make_six_axis_urdf.py
    python scripts/make_six_axis_urdf.py --tool-length 0.1 --out urdf/six_axis_arm_tool.urdf

``--tool-length`` [m] places the end-effector frame ``ee`` that far along z6
from the wrist centre (Table I has no tool, so the default is 0: ``ee`` is the
wrist centre).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

#: Table I: (alpha_{i-1} [rad], a_{i-1} [m], d_i [m], lower [deg], upper [deg]).
TABLE_I = (
    (math.pi, 0.0, 0.0, -185.0, 185.0),
    (math.pi / 2, 0.300, 0.0, -55.0, 115.0),
    (0.0, 0.650, 0.0, -210.0, 70.0),
    (math.pi / 2, 0.155, -0.600, -350.0, 350.0),
    (-math.pi / 2, 0.0, 0.0, -135.0, 135.0),
    (math.pi / 2, 0.0, 0.0, -350.0, 350.0),
)

#: Joint velocity limits [deg/s], written as ``<limit velocity=...>`` [rad/s]. Table I gives
#: none. These are the axis speeds of a 150 kg-class six-axis industrial arm, as ABB's
#: product specification of the IRB 6700 gives them for its 150 kg / 3.20 m variant:
#: axes 1-3 at 100, 90 and 90 deg/s, wrist axes 4-6 at 190, 140 and 190 deg/s. The arm's
#: geometry is of a smaller class (see the capsule radii below),
#: so these speeds are on the safe side for it. Acceleration limits are not a URDF field:
#: see ``max_joint_acc_deg_s2`` in the README.
VELOCITY_DEG_S = (100.0, 90.0, 90.0, 190.0, 140.0, 190.0)

#: Capsules per link: (link, name, a, b (segment end points in the link frame [m]), radius [m]).
#: base_link is DH frame 0; its pedestal hangs below the shoulder plane
#: (joint 1 axis is -z0 because alpha_0 = pi, see the README).
CAPSULES = (
    ("link1", "link1_shoulder", (0.0, 0.0, 0.0), (0.300, 0.0, 0.0), 0.110),
    ("link2", "link2_upper_arm", (0.0, 0.0, 0.0), (0.650, 0.0, 0.0), 0.090),
    ("link3", "link3_elbow", (0.0, 0.0, 0.0), (0.155, 0.0, 0.0), 0.080),
    ("link3", "link3_forearm", (0.155, 0.0, 0.0), (0.155, 0.300, 0.0), 0.070),
)

#: Forearm after joint 4 (link 4): from joint 4's seat, 300 mm behind the wrist
#: centre, to the wrist centre, along +z4 (+z4 points from the wrist back to
#: the elbow, since d4 < 0), radius FOREARM_RADIUS. It is two capsules of that
#: radius split WRIST_HOUSING from the wrist centre, whose union is exactly the
#: single 300 mm capsule of before (a capsule is the union of the capsules of
#: the pieces of its segment), so no body shrinks for obstacles or other arms:
#:
#: * ``link4_0`` "wrist housing", (0, 0, WRIST_HOUSING) -> wrist centre: the
#:   fork round joint 5 that carries the flange between its arms. It contains
#:   the wrist centre, like the flange capsule, so the two always overlap and
#:   the planner's 95 % rule drops that pair (the joint itself keeps them apart).
#: * ``link4_1`` "forearm proper", (0, 0, 0.300) -> (0, 0, WRIST_HOUSING).
#:
#: Both pieces are still checked against obstacles, other arms and the base,
#: link 1 and link 2. The pair forearm proper / flange (link6) is real and is
#: kept: joint 4 moves both capsules together and joint 6 turns the flange
#: about its own axis, so their distance depends on theta5 alone. theta5 is
#: the angle between the flange axis +z6 and +z4: at theta5 = 0 the flange or
#: tool points straight back along the forearm (folded back; Table I's limits
#: +-135 deg are centred there, because the flange is put along +z6), at
#: |theta5| >= 90 deg it points away from it. With s = WRIST_HOUSING, L the link6 capsule length
#: (max(FLANGE_LENGTH, tool length)) and r = 0.065 + 0.050 = 0.115 m, the
#: surface distance is
#:     s - r                               for |theta5| >= 90 deg,
#:     s sin|theta5| - r                   while s cos|theta5| <= L,
#:     |s z4 - L z6| - r                   otherwise,
#: so with s = 150 mm it is 35 mm (7 times the 5 mm planning clearance) for
#: every |theta5| >= 90 deg and 15 mm at 60 deg, and the flange or tool
#: touches the forearm once folded within about 50 deg of it: below 49.2 deg
#: for the 80 mm flange, 50.1 deg for the 100 mm tool (52.8 / 53.1 deg with
#: the 5 mm clearance); at theta5 = 30 deg the distance is -25 / -34 mm, at
#: 0 -45 / -65 mm. So about the last 50 deg before folded are forbidden,
#: which is where wrists of this class stop too (their joint 5 turns about
#: +-120..135 deg from straight). 150 mm = 65 + 50 mm (the two radii) + 35 mm:
#: the forearm proper's end cap starts 85 mm behind the wrist centre, the fork
#: fills the rest. With one forearm capsule through the wrist centre, the pair
#: forearm / flange touched in every configuration and was never checked.
FOREARM_RADIUS = 0.065  # [m]
FOREARM_LENGTH = 0.300  # [m] joint 4's seat to the wrist centre (half of |d4|)
WRIST_HOUSING = 0.150  # [m] wrist centre to the start of the forearm proper

#: Wrist flange (and tool, if longer): a capsule along z6 from the wrist centre.
FLANGE_LENGTH = 0.080  # [m]
FLANGE_RADIUS = 0.050  # [m]

#: Pedestal of the base: a vertical capsule from the floor to the shoulder plane.
PEDESTAL_HEIGHT = 0.45  # [m]
PEDESTAL_RADIUS = 0.14  # [m]


def _fmt(values: tuple[float, ...] | list[float]) -> str:
    return " ".join(f"{v:.12g}" for v in values)


def _capsule_xml(name: str, a: tuple, b: tuple, radius: float) -> str:
    """A capsule as cylinder collision + visual, axis from a to b."""
    ax = [b[i] - a[i] for i in range(3)]
    length = math.sqrt(sum(c * c for c in ax))
    mid = [(a[i] + b[i]) / 2 for i in range(3)]
    # URDF cylinders lie along local z: rotate z onto the axis.
    ux, uy, uz = (c / length for c in ax)
    pitch = math.acos(max(-1.0, min(1.0, uz)))
    yaw = math.atan2(uy, ux) if abs(uz) < 1 - 1e-12 else 0.0
    # R = Rz(yaw) Ry(pitch) maps z onto (ux, uy, uz); URDF rpy = (0, pitch, yaw).
    origin = f'<origin xyz="{_fmt(mid)}" rpy="0 {pitch:.12g} {yaw:.12g}"/>'
    geom = f'<geometry><cylinder radius="{radius:.6g}" length="{length:.12g}"/></geometry>'
    return (
        f'    <collision name="{name}">{origin}{geom}</collision>\n'
        f'    <visual name="{name}_visual">{origin}{geom}'
        '<material name="orange"/></visual>\n'
        + "".join(
            f'    <visual name="{name}_cap{k}"><origin xyz="{_fmt(p)}" rpy="0 0 0"/>'
            f'<geometry><sphere radius="{radius:.6g}"/></geometry>'
            '<material name="orange"/></visual>\n'
            for k, p in enumerate((a, b))
        )
    )


def build_urdf(tool_length: float = 0.0) -> str:
    """Return the URDF text of the Table I arm.

    Args:
        tool_length: Distance [m] from the wrist centre to ``ee`` along z6.

    Returns:
        The URDF document.
    """
    links = ["base_link"] + [f"link{i}" for i in range(1, 7)]
    caps: dict[str, list[str]] = {name: [] for name in links}
    names: dict[str, list[str]] = {name: [] for name in links}
    # The pedestal: the floor is below the shoulder plane; joint 1 turns about
    # -z0, so "up" for the arm is -z0 ... see README: we keep the base frame of
    # Table I and place the pedestal along +z0 (i.e. below the arm).
    caps["base_link"].append(
        _capsule_xml("base_pedestal", (0.0, 0.0, PEDESTAL_HEIGHT), (0.0, 0.0, 0.0), PEDESTAL_RADIUS)
    )
    names["base_link"].append("base_pedestal")
    flange = ("link6", "link6_flange", (0.0, 0.0, 0.0),
              (0.0, 0.0, max(FLANGE_LENGTH, tool_length)), FLANGE_RADIUS)
    forearm = (
        ("link4", "link4_wrist_housing", (0.0, 0.0, WRIST_HOUSING), (0.0, 0.0, 0.0),
         FOREARM_RADIUS),
        ("link4", "link4_forearm", (0.0, 0.0, FOREARM_LENGTH), (0.0, 0.0, WRIST_HOUSING),
         FOREARM_RADIUS),
    )
    for link, name, a, b, r in (*CAPSULES, *forearm, flange):
        caps[link].append(_capsule_xml(name, a, b, r))
        names[link].append(name)
    inertial = (
        '    <inertial><mass value="1"/><origin xyz="0 0 0"/>'
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>\n'
    )
    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by scripts/make_six_axis_urdf.py from Table I of",
        "     'Offline decoupled path planning approach for effective coordination",
        f"     of multiple robots' (Robotica, 2009). tool_length = {tool_length} m. -->",
        '<robot name="six_axis_arm">',
        '  <material name="orange"><color rgba="1.0 0.45 0.05 1"/></material>',
    ]
    for link in links:
        out.append(f'  <link name="{link}">')
        out.append(inertial.rstrip("\n"))
        out.extend(c.rstrip("\n") for c in caps[link])
        if names[link]:
            out.append(
                "    <collision_checking>"
                + "".join(f'<capsule name="{n}"/>' for n in names[link])
                + "</collision_checking>"
            )
        out.append("  </link>")
    for i, (alpha, a, d, lo, hi) in enumerate(TABLE_I, start=1):
        xyz = (a, -math.sin(alpha) * d, math.cos(alpha) * d)
        xyz = tuple(0.0 if abs(v) < 1e-15 else v for v in xyz)
        out.append(
            f'  <joint name="joint{i}" type="revolute">'
            f'<parent link="{links[i - 1]}"/><child link="{links[i]}"/>'
            f'<origin xyz="{_fmt(xyz)}" rpy="{alpha:.17g} 0 0"/><axis xyz="0 0 1"/>'
            f'<limit lower="{math.radians(lo):.17g}" upper="{math.radians(hi):.17g}" '
            f'effort="1000" velocity="{math.radians(VELOCITY_DEG_S[i - 1]):.17g}"/></joint>'
        )
    out.append('  <link name="ee"/>')
    out.append(
        '  <joint name="ee_joint" type="fixed"><parent link="link6"/><child link="ee"/>'
        f'<origin xyz="0 0 {tool_length:.12g}" rpy="0 0 0"/></joint>'
    )
    out.append("</robot>")
    return "\n".join(out) + "\n"


def main() -> None:
    """Write the URDF file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tool-length", type=float, default=0.0, help="[m] wrist centre to ee")
    default_out = Path(__file__).resolve().parents[1] / "urdf" / "six_axis_arm.urdf"
    parser.add_argument("--out", type=Path, default=default_out)
    args = parser.parse_args()
    args.out.write_text(build_urdf(args.tool_length))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
