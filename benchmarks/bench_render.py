"""Rendering speed for one typical room at 480x360, 10 fps, on one core.

    .venv/bin/python benchmarks/bench_render.py [--seconds 12]

Prints, all measured in this run:
- seconds to produce one 12 s video (scene, frames, VP9 encoding, poster) and
  its ratio to real time (target <= 1.0);
- scene updating plus rendering against bare ``getCameraImage`` calls on the
  same scene (target <= 1.3);
- encoding seconds and file size for VP9 and VP8 separately.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=12.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

    from planit.dataset import generate_rooms, sample_room
    from planit.planning.sampler import SamplerConfig
    from planit.render.camera import room_camera
    from planit.render.scene import Scene
    from planit.render.video import VideoSettings, open_writer, render_video

    # A typical room: a living room with two activities, and its longest path, retimed to 12 s.
    rooms = generate_rooms(0, 6, args.seed)
    room = next(r for r in rooms if len(r.spec.activities) == 2).spec
    path = max(
        sample_room(room, args.seed, SamplerConfig(n_trajectories=6)), key=lambda t: t.duration_s
    )
    waypoints = np.array(path.waypoints)
    waypoints[:, 3] *= args.seconds / waypoints[-1, 3]
    settings = VideoSettings(width=480, height=360, fps=10.0)
    out = Path(tempfile.mkdtemp(prefix="planit-bench-"))

    info = render_video(room, waypoints, out / "v.webm", out / "p.jpg", settings)
    print(
        f"room {room.id}: {len(room.objects)} objects, {len(room.humans)} people; "
        f"renderer {info.renderer}"
    )
    print(
        f"one {args.seconds:.0f} s video, {info.n_frames} frames at 480x360: {info.seconds:.2f} s "
        f"= {info.seconds / args.seconds:.2f} x real time (target <= 1.0)"
    )

    camera = room_camera(room, settings.width, settings.height)
    times = [i / settings.fps for i in range(info.n_frames)]
    with Scene(room) as scene:
        scene.set_time(0.0, waypoints)
        start = time.perf_counter()
        for _ in times:
            scene.render(camera)
        bare = time.perf_counter() - start
        frames = []
        start = time.perf_counter()
        for t in times:
            scene.set_time(t, waypoints)
            frames.append(scene.render(camera))
        animated = time.perf_counter() - start
    print(
        f"scene update + render {animated:.2f} s vs bare getCameraImage {bare:.2f} s: "
        f"ratio {animated / bare:.2f} (target <= 1.3)"
    )
    for codec in ("vp9", "vp8"):
        target = out / f"{codec}.webm"
        writer = open_writer(target, VideoSettings(codec=codec))
        start = time.perf_counter()
        for frame in frames:
            writer.write(frame)
        writer.release()
        seconds = time.perf_counter() - start
        print(f"{codec}: encoding {seconds:.2f} s, {target.stat().st_size / 1024:.0f} KiB")


if __name__ == "__main__":
    main()
