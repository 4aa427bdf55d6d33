"""Our own PR2 model, written as URDF by code.

Proportions follow the real robot: a 0.668 m square base about 0.3 m high with
its laser at the front, a torso column at the back (torso down: 1.33 m
overall), a pan-tilt head with the stereo camera pair, and two arms with the
PR2's big round shoulders, upper arm, elbow, forearm, wrist and a two-finger
gripper, held forward and bent as when the robot drives. Colours are the
PR2's: white shell panels, grey links, black base and head details.

The links are joined by fixed joints: the videos move the base only. A full PR2
description can be rendered instead (``VideoSettings.robot_urdf``, the
``PLANIT_ROBOT_URDF`` setting).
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
class _Link:
    name: str
    geometry: str  # URDF <geometry> body
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    colour: str = GREY


def _box(x: float, y: float, z: float) -> str:
    return f'<box size="{x:.3f} {y:.3f} {z:.3f}"/>'


def _cyl(r: float, length: float) -> str:
    return f'<cylinder radius="{r:.3f}" length="{length:.3f}"/>'


def _sphere(r: float) -> str:
    return f'<sphere radius="{r:.3f}"/>'


def _links() -> list[_Link]:
    """Every visual piece, positioned in the base frame (x forward, z up, origin on the floor)."""
    half_pi = 1.5708
    parts = [
        # Base: black skirt with white top panel, wheels hinted by dark corners, laser in front.
        _Link("base_body", _box(0.668, 0.668, 0.24), (0.0, 0.0, 0.17), colour=DARK),
        _Link("base_top", _box(0.64, 0.64, 0.04), (0.0, 0.0, 0.31), colour=WHITE),
        _Link("base_laser", _box(0.06, 0.1, 0.06), (0.3, 0.0, 0.27), colour=ACCENT),
        # Torso column at the back, and the spine covers.
        _Link("torso", _box(0.26, 0.3, 0.6), (-0.1, 0.0, 0.63), colour=LIGHT),
        _Link("torso_cover", _box(0.05, 0.32, 0.55), (-0.25, 0.0, 0.63), colour=WHITE),
        # Shoulder yoke carrying the arms and the head.
        _Link("yoke", _box(0.3, 0.5, 0.16), (-0.05, 0.0, 1.0), colour=WHITE),
        # Head: pan cylinder, tilt box, stereo cameras, projector.
        _Link("head_pan", _cyl(0.07, 0.1), (-0.05, 0.0, 1.13), colour=GREY),
        _Link("head_tilt", _box(0.2, 0.34, 0.14), (-0.03, 0.0, 1.25), colour=WHITE),
        _Link("head_face", _box(0.02, 0.3, 0.1), (0.08, 0.0, 1.25), colour=DARK),
        _Link("camera_l", _cyl(0.025, 0.05), (0.1, 0.06, 1.25), (0.0, half_pi, 0.0), DARK),
        _Link("camera_r", _cyl(0.025, 0.05), (0.1, -0.06, 1.25), (0.0, half_pi, 0.0), DARK),
        _Link("projector", _box(0.04, 0.08, 0.04), (0.06, 0.0, 1.33), colour=GREY),
    ]
    for side, y in (("l", 0.19), ("r", -0.19)):
        sign = 1 if y > 0 else -1
        parts += [
            # The PR2's big round shoulder, then the upper arm reaching forward and down.
            _Link(f"{side}_shoulder", _sphere(0.12), (0.0, y, 0.94), colour=WHITE),
            _Link(
                f"{side}_shoulder_lift", _cyl(0.09, 0.18), (0.02, y, 0.94), (half_pi, 0, 0), LIGHT
            ),
            _Link(f"{side}_upper_arm", _cyl(0.07, 0.36), (0.2, y, 0.88), (0.0, 1.85, 0.0), WHITE),
            _Link(f"{side}_elbow", _sphere(0.07), (0.37, y, 0.82), colour=GREY),
            _Link(
                f"{side}_forearm",
                _cyl(0.055, 0.3),
                (0.46, y - sign * 0.02, 0.69),
                (0, 2.45, 0),
                LIGHT,
            ),
            _Link(
                f"{side}_wrist",
                _cyl(0.045, 0.08),
                (0.53, y - sign * 0.03, 0.57),
                (0, 2.45, 0),
                GREY,
            ),
            _Link(
                f"{side}_palm", _box(0.08, 0.1, 0.06), (0.57, y - sign * 0.03, 0.52), colour=DARK
            ),
            _Link(
                f"{side}_finger_a",
                _box(0.09, 0.015, 0.02),
                (0.64, y - sign * 0.03 + 0.03, 0.5),
                colour=GREY,
            ),
            _Link(
                f"{side}_finger_b",
                _box(0.09, 0.015, 0.02),
                (0.64, y - sign * 0.03 - 0.03, 0.5),
                colour=GREY,
            ),
        ]
    return parts


def pr2_urdf() -> str:
    """The URDF text of our PR2."""
    links = _links()
    out = ['<?xml version="1.0"?>', '<robot name="planit_pr2">']
    colours = sorted({link.colour for link in links})
    for i, colour in enumerate(colours):
        out.append(f'  <material name="c{i}"><color rgba="{colour}"/></material>')
    material = {colour: f"c{i}" for i, colour in enumerate(colours)}
    out.append(
        '  <link name="base_link"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" '
        'ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
    )
    for link in links:
        xyz = " ".join(f"{v:.3f}" for v in link.xyz)
        rpy = " ".join(f"{v:.4f}" for v in link.rpy)
        out += [
            f'  <link name="{link.name}">',
            '    <inertial><mass value="0.1"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" '
            'iyz="0" izz="0.001"/></inertial>',
            f'    <visual><origin xyz="{xyz}" rpy="{rpy}"/><geometry>{link.geometry}</geometry>'
            f'<material name="{material[link.colour]}"/></visual>',
            "  </link>",
            f'  <joint name="{link.name}_joint" type="fixed"><parent link="base_link"/>'
            f'<child link="{link.name}"/></joint>',
        ]
    out.append("</robot>")
    return "\n".join(out) + "\n"


def pr2_urdf_path() -> Path:
    """Our URDF written once to a temporary file named by its content, for ``loadURDF``."""
    text = pr2_urdf()
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / f"planit_pr2_{digest}.urdf"
    if not path.exists():
        tmp = path.with_suffix(f".{digest}.tmp")
        tmp.write_text(text)
        tmp.replace(path)
    return path
