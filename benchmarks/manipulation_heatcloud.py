"""The learned heat cloud of a knife near a seated person (docs/img/manip-knife-seated.png).

    python benchmarks/manipulation_heatcloud.py [--out docs/img/manip-knife-seated.png]
        [--scenes 60] [--paths 8] [--seed 0] [--truth] [--no-exposure]
        [--heights 0.9 1.05 1.2 1.35]

Fits the attribute-pair model as benchmarks/recovery_manipulation.py does (one
seed, every scene for training), then draws, for a fixed scene (a table, a
seated person on its +x side, a laptop and a book, the robot holding a knife
on the -y side), the learned cost over the workspace: horizontal slices at
four heights (``--heights``) with the knife's axis pointing at the person (+x,
top row) and away from them (-x, bottom row), and the point cloud of the
costliest tenth of the reachable cells with the axis at the person. The colour
scale runs to the 99th percentile of the reachable cells' costs
(``SCALE_QUANTILE``), so a few costly cells do not darken the rest, and
brighter cells saturate. ``--truth`` draws the true cost instead; the fit is
refitted by the exposure-normalised EM (planit.manipulation.exposure) as in the
service, unless ``--no-exposure``. It prints where the costliest reachable cell
pointing at the person is, and how far it and the costliest tenth's centre are
from the person's face and chest, so two fits (or a fit and the truth) compare
in numbers as well as in the picture.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from planit.manipulation.em import EMConfig, Prior
from planit.manipulation.generator import HELD_KINDS, VOCABULARY
from planit.manipulation.heatcloud import CostGrid, cloud_image, cost_grid, slices_image
from planit.manipulation.params import N_PAIRS, pair_name
from planit.manipulation.pipeline import fit_study, simulate_study
from planit.manipulation.simulator import TRUE_PARAMS
from planit.manipulation.spec import (
    HeldObject,
    ManipulationScene,
    Person,
    Posture,
    RobotPose,
    SceneObject,
    Surface,
)
from planit.world.draw import write_png

HEIGHTS_M = (0.9, 1.05, 1.2, 1.35)
#: The colour scale's top: this quantile of the reachable cells' costs (both rows), so a
#: few costly cells do not darken the rest; cells above it saturate.
SCALE_QUANTILE = 0.99


def knife_scene() -> ManipulationScene:
    """The fixed scene of the picture."""
    surface = Surface(kind="table", center=(0.0, 0.0), size=(1.0, 0.8), height=0.74)
    size, attributes = VOCABULARY["laptop"]
    held_attributes, length = HELD_KINDS["knife"]
    return ManipulationScene(
        id="knife-seated",
        surface=surface,
        objects=(
            SceneObject(
                id="laptop",
                kind="laptop",
                position=(-0.3, 0.15, 0.74),
                size=size,
                attributes=attributes,
            ),
        ),
        people=(Person(id="person", posture=Posture.seated, position=(0.8, 0.0), yaw=math.pi),),
        robot=RobotPose(x=0.0, y=-0.65, theta=math.pi / 2),
        held=HeldObject(kind="knife", attributes=held_attributes, length=length),
        workspace=((-0.65, -0.55, 0.79), (1.0, 0.55, 1.6)),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("docs/img/manip-knife-seated.png"))
    ap.add_argument("--scenes", type=int, default=60)
    ap.add_argument("--paths", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--truth", action="store_true")
    ap.add_argument(
        "--heights", type=float, nargs="+", default=list(HEIGHTS_M), help="slice heights, m"
    )
    ap.add_argument(
        "--exposure",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="the exposure-normalised refit (the service's default)",
    )
    ap.add_argument(
        "--note-distance",
        action="store_true",
        help="the note's distance term, not the density in space",
    )
    args = ap.parse_args()
    if args.truth:
        params, what = TRUE_PARAMS, "true"
    else:
        rng = np.random.default_rng(args.seed)
        study = simulate_study(rng, n_scenes=args.scenes, paths_per_scene=args.paths)
        _, result = fit_study(
            study,
            range(len(study.scenes)),
            rng,
            EMConfig(prior=Prior(5.0), volume=not args.note_distance),
            exposure=args.exposure,
        )
        params, what = result.params, "learned"
    scene = knife_scene()
    at, away = (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0)
    g_at, g_away = cost_grid(scene, params, at), cost_grid(scene, params, away)
    reachable = np.concatenate([g.values[g.reachable] for g in (g_at, g_away)])
    top = float(np.quantile(reachable, SCALE_QUANTILE))
    rows = [
        slices_image(
            scene,
            g_at,
            at,
            args.heights,
            top=top,
            title=f"{what} cost, knife pointing at the seated person (+x); head at z = 1.20 m",
        ),
        slices_image(
            scene,
            g_away,
            away,
            args.heights,
            top=top,
            title=f"{what} cost, knife pointing away (-x)",
        ),
    ]
    left = np.concatenate(rows, axis=0)
    cloud = cloud_image(
        scene, g_at, quantile=0.9, title=f"{what}: costliest 10% of reachable cells, pointing at"
    )
    h = max(left.shape[0], cloud.shape[0])
    canvas = np.full((h, left.shape[1] + cloud.shape[1], 3), 255, dtype=np.uint8)
    canvas[: left.shape[0], : left.shape[1]] = left
    canvas[: cloud.shape[0], left.shape[1] :] = cloud
    write_png(canvas, args.out)
    print(f"wrote {args.out} ({canvas.shape[1]}x{canvas.shape[0]}); top of scale {top:.3g}")
    report_peak(scene, g_at, g_away)
    for name in ("sharp-human_head", "sharp-human_body"):
        i = [pair_name(a) for a in range(N_PAIRS)].index(name)
        print(
            f"  {what} {name}: g {params.g[i]:.2f} m, sd {math.sqrt(params.s2[i]):.2f} m, "
            f"Beta({params.alpha[i]:.2f}, {params.beta[i]:.2f}), kappa {params.kappa[i]:.2f}, "
            f"eta {params.eta[i]:.3f}"
        )


#: How near the face a reachable cell counts as "at the face" in the printed summary: this
#: close to the head's centre, and this close to its height (above the head's top the note's
#: h̄ jumps from 1 to about 0.3, so a cell over the crown is another place to the model).
NEAR_FACE_M = 0.3
FACE_HEIGHT_M = 0.1


def report_peak(scene: ManipulationScene, at: CostGrid, away: CostGrid) -> None:
    """Where the cost of the knife pointing at the person is highest among reachable cells,
    and the mean cost near the face pointing at the person and away."""
    person = scene.people[0]
    points = at.points()
    near = (
        at.reachable.ravel()
        & (np.linalg.norm(points - person.head, axis=1) <= NEAR_FACE_M)
        & (np.abs(points[:, 2] - person.head[2]) <= FACE_HEIGHT_M)
    )
    at_face, away_face = (float(g.values.ravel()[near].mean()) for g in (at, away))
    elsewhere = float(at.values.ravel()[at.reachable.ravel() & ~near].mean())
    print(
        f"  mean cost within {NEAR_FACE_M} m of the face and {FACE_HEIGHT_M} m of its height: "
        f"pointing at {at_face:.3f}, away "
        f"{away_face:.3f}; pointing at, elsewhere in reach {elsewhere:.3f}"
    )
    values = np.where(at.reachable.ravel(), at.values.ravel(), -np.inf)
    top_tenth = values >= np.quantile(values[np.isfinite(values)], 0.9)
    centre = np.average(points[top_tenth], axis=0, weights=values[top_tenth])
    for name, at in (("costliest cell", points[int(np.argmax(values))]), ("top tenth", centre)):
        face, chest = (float(np.linalg.norm(at - p)) for p in (person.head, person.body))
        print(
            f"  {name}: ({at[0]:.2f}, {at[1]:.2f}, {at[2]:.2f}) m, {face:.2f} m from the face, "
            f"{chest:.2f} m from the chest"
        )


if __name__ == "__main__":
    main()
