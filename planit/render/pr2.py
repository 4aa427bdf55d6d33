"""Our own PR2 model, written as URDF by code.

Proportions follow the real robot: a 0.668 m square base about 0.3 m high with
its laser at the front, a torso column at the back (torso down: 1.33 m
overall), a pan-tilt head with the stereo camera pair, and two arms with the
PR2's big round shoulders, upper arm, elbow, forearm, wrist and a two-finger
gripper, held forward and bent as when the robot drives. Colours are the
PR2's: white shell panels, grey links, black base and head details.

The links are joined by fixed joints: the navigation videos move the base only.
The manipulation videos use :mod:`planit.render.pr2_arm`, the same body with a
jointed right arm. A full PR2 description can be rendered instead
(``VideoSettings.robot_urdf``, the ``PLANIT_ROBOT_URDF`` setting).
"""

from __future__ import annotations

import hashlib
import tempfile
from dataclasses import dataclass
from pathlib import Path

WHITE = "0.93 0.93 0.92 1"
LIGHT = "0.75 0.76 0.78 1"
GREY = "0.45 0.46 0.5 1"
DARK = "0.12 0.12 0.14 1"
ACCENT = "0.25 0.45 0.75 1"


@dataclass(frozen=True)
class Link:
    name: str
    geometry: str  # URDF <geometry> body
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    colour: str = GREY


def box_geometry(x: float, y: float, z: float) -> str:
    return f'<box size="{x:.3f} {y:.3f} {z:.3f}"/>'


def cylinder_geometry(r: float, length: float) -> str:
    return f'<cylinder radius="{r:.3f}" length="{length:.3f}"/>'


def sphere_geometry(r: float) -> str:
    return f'<sphere radius="{r:.3f}"/>'


HALF_PI = 1.5708
#: Lateral offset of the arms' shoulders from the base's centre line, m.
SHOULDER_Y = 0.19


def body_links() -> list[Link]:
    """The base, torso, yoke and head, positioned in the base frame (x forward, z up,
    origin on the floor)."""
    half_pi = HALF_PI
    return [
        # Base: black skirt with white top panel, wheels hinted by dark corners, laser in front.
        Link("base_body", box_geometry(0.668, 0.668, 0.24), (0.0, 0.0, 0.17), colour=DARK),
        Link("base_top", box_geometry(0.64, 0.64, 0.04), (0.0, 0.0, 0.31), colour=WHITE),
        Link("base_laser", box_geometry(0.06, 0.1, 0.06), (0.3, 0.0, 0.27), colour=ACCENT),
        # Torso column at the back, and the spine covers.
        Link("torso", box_geometry(0.26, 0.3, 0.6), (-0.1, 0.0, 0.63), colour=LIGHT),
        Link("torso_cover", box_geometry(0.05, 0.32, 0.55), (-0.25, 0.0, 0.63), colour=WHITE),
        # Shoulder yoke carrying the arms and the head.
        Link("yoke", box_geometry(0.3, 0.5, 0.16), (-0.05, 0.0, 1.0), colour=WHITE),
        # Head: pan cylinder, tilt box, stereo cameras, projector.
        Link("head_pan", cylinder_geometry(0.07, 0.1), (-0.05, 0.0, 1.13), colour=GREY),
        Link("head_tilt", box_geometry(0.2, 0.34, 0.14), (-0.03, 0.0, 1.25), colour=WHITE),
        Link("head_face", box_geometry(0.02, 0.3, 0.1), (0.08, 0.0, 1.25), colour=DARK),
        Link(
            "camera_l", cylinder_geometry(0.025, 0.05), (0.1, 0.06, 1.25), (0.0, half_pi, 0.0), DARK
        ),
        Link(
            "camera_r",
            cylinder_geometry(0.025, 0.05),
            (0.1, -0.06, 1.25),
            (0.0, half_pi, 0.0),
            DARK,
        ),
        Link("projector", box_geometry(0.04, 0.08, 0.04), (0.06, 0.0, 1.33), colour=GREY),
    ]


def arm_links(side: str) -> list[Link]:
    """One arm (``side`` "l" or "r") held forward and bent as when the robot drives."""
    half_pi = HALF_PI
    y = SHOULDER_Y if side == "l" else -SHOULDER_Y
    sign = 1 if y > 0 else -1
    return [
        # The PR2's big round shoulder, then the upper arm reaching forward and down.
        Link(f"{side}_shoulder", sphere_geometry(0.12), (0.0, y, 0.94), colour=WHITE),
        Link(
            f"{side}_shoulder_lift",
            cylinder_geometry(0.09, 0.18),
            (0.02, y, 0.94),
            (half_pi, 0, 0),
            LIGHT,
        ),
        Link(
            f"{side}_upper_arm",
            cylinder_geometry(0.07, 0.36),
            (0.2, y, 0.88),
            (0.0, 1.85, 0.0),
            WHITE,
        ),
        Link(f"{side}_elbow", sphere_geometry(0.07), (0.37, y, 0.82), colour=GREY),
        Link(
            f"{side}_forearm",
            cylinder_geometry(0.055, 0.3),
            (0.46, y - sign * 0.02, 0.69),
            (0, 2.45, 0),
            LIGHT,
        ),
        Link(
            f"{side}_wrist",
            cylinder_geometry(0.045, 0.08),
            (0.53, y - sign * 0.03, 0.57),
            (0, 2.45, 0),
            GREY,
        ),
        Link(
            f"{side}_palm",
            box_geometry(0.08, 0.1, 0.06),
            (0.57, y - sign * 0.03, 0.52),
            colour=DARK,
        ),
        Link(
            f"{side}_finger_a",
            box_geometry(0.09, 0.015, 0.02),
            (0.64, y - sign * 0.03 + 0.03, 0.5),
            colour=GREY,
        ),
        Link(
            f"{side}_finger_b",
            box_geometry(0.09, 0.015, 0.02),
            (0.64, y - sign * 0.03 - 0.03, 0.5),
            colour=GREY,
        ),
    ]


def _links() -> list[Link]:
    """Every visual piece of the fixed-joint model."""
    return [*body_links(), *arm_links("l"), *arm_links("r")]


def materials_xml(links: list[Link]) -> tuple[list[str], dict[str, str]]:
    """URDF ``<material>`` lines for the links' colours, and each colour's material name."""
    colours = sorted({link.colour for link in links})
    lines = [
        f'  <material name="c{i}"><color rgba="{c}"/></material>' for i, c in enumerate(colours)
    ]
    return lines, {colour: f"c{i}" for i, colour in enumerate(colours)}


BASE_LINK_XML = (
    '  <link name="base_link"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" '
    'ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
)


def link_xml(name: str, visuals: list[Link], material: dict[str, str]) -> list[str]:
    """A URDF ``<link>`` drawn by ``visuals``, each placed in the link's own frame."""
    out = [
        f'  <link name="{name}">',
        '    <inertial><mass value="0.1"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" '
        'iyz="0" izz="0.001"/></inertial>',
    ]
    for visual in visuals:
        xyz = " ".join(f"{v:.3f}" for v in visual.xyz)
        rpy = " ".join(f"{v:.4f}" for v in visual.rpy)
        out.append(
            f'    <visual><origin xyz="{xyz}" rpy="{rpy}"/><geometry>{visual.geometry}</geometry>'
            f'<material name="{material[visual.colour]}"/></visual>'
        )
    out.append("  </link>")
    return out


def pr2_urdf() -> str:
    """The URDF text of our PR2."""
    links = _links()
    out = ['<?xml version="1.0"?>', '<robot name="planit_pr2">']
    lines, material = materials_xml(links)
    out += [*lines, BASE_LINK_XML]
    for link in links:
        out += link_xml(link.name, [link], material)
        out.append(
            f'  <joint name="{link.name}_joint" type="fixed"><parent link="base_link"/>'
            f'<child link="{link.name}"/></joint>'
        )
    out.append("</robot>")
    return "\n".join(out) + "\n"


def write_urdf(text: str, stem: str) -> Path:
    """``text`` written once to a temporary file named by its content, for ``loadURDF``."""
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / f"{stem}_{digest}.urdf"
    if not path.exists():
        tmp = path.with_suffix(f".{digest}.tmp")
        tmp.write_text(text)
        tmp.replace(path)
    return path


def pr2_urdf_path() -> Path:
    """Our URDF written once to a temporary file named by its content, for ``loadURDF``."""
    return write_urdf(pr2_urdf(), "planit_pr2")
