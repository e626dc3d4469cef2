"""Animation benchmark. Prints JSON:

* LBS of 100k, 500k and 1M Gaussians per frame: the whole GLSL prepare pass with the LBS hook
  (LBS + projection + SH; the same pass without skinning beside it) vs the numpy twin of the LBS
  alone (drive_core.animation.lbs.skin_gaussians: means, covariances, SH);
* the spring-bone cost per frame for the character's hair and cloth chains;
* end-to-end `drive animate` frames per second at 1280x720 (walk clip, orbit camera) for a
  character of --animate-splats splats, the median of --rounds runs, beside the same runs drawing
  into the RGBA16F target still images use (the baseline), the two alternated.

    .venv/bin/python bench/animate.py [--sizes 100000 500000 1000000] [--frames 10] [--animate-splats 20000]
                                      [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from drive_core.workflows import animate
from drive_core.workflows.animate import animate_file
from drive_core.animation.lbs import skin_gaussians
from drive_core.pose import skinning_matrices
from drive_core.animation.springs import simulate
from drive_core.animation.retarget import retarget
from drive_core.data.synthetic import generate_character
from drive_core.io import save_gaussians
from drive_core.io.bvh import read_bvh
from drive_core.render.offscreen import OffscreenTarget, shared_headless_context
from drive_core.render.splat_renderer import SplatRenderer
from drive_core.render.views import framed_camera
from drive_core.resources import asset_path
from drive_core.rig import Rig, write_rig

WALK = asset_path("motions", "walk.bvh")


def median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(times))


def lbs_case(ctx, character, bones: np.ndarray, frames: int) -> dict:
    g, skin = character.gaussians, character.skin
    lo, hi = g.robust_bounds()
    cam = framed_camera(lo, hi, 30.0, 1280, 720)
    renderer = SplatRenderer(ctx)
    target = OffscreenTarget(ctx, 1280, 720, float_color=False)
    renderer.set_gaussians(g)
    renderer.set_skin(skin.joint_index, skin.joint_weight)
    renderer.set_bone_matrices(bones[0])
    try:
        def prepare(skinned: bool) -> float:
            if skinned:
                renderer.set_skin(skin.joint_index, skin.joint_weight)
            else:
                renderer.clear_skin()
            times = []
            for f in range(frames):
                renderer.set_bone_matrices(bones[f % len(bones)])
                target.begin()
                times.append(renderer.render(cam, measure=True).prepare_ms)
            return float(np.median(times))

        prepare(True)  # warm-up
        with_lbs, without = prepare(True), prepare(False)
    finally:
        target.release()
        renderer.release()
    numpy_ms = median_ms(lambda: skin_gaussians(g, bones[1], skin.joint_index, skin.joint_weight), 3)
    return {"splats": len(g), "glsl_prepare_with_lbs_ms": with_lbs, "glsl_prepare_without_lbs_ms": without,
            "numpy_lbs_ms": numpy_ms, "numpy_lbs_over_glsl_prepare_with_lbs": numpy_ms / with_lbs}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[100_000, 500_000, 1_000_000])
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--animate-splats", type=int, default=20_000)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    ctx = shared_headless_context()
    result = {"renderer": ctx.info["GL_RENDERER"], "machine": platform.machine(), "lbs": []}

    for n in args.sizes:
        character = generate_character(seed=2, n_splats=n)
        motion = retarget(read_bvh(WALK), character.skeleton).motion
        bones = skinning_matrices(motion, character.skeleton)
        result["lbs"].append(lbs_case(ctx, character, bones, args.frames))
        print(json.dumps(result["lbs"][-1]), flush=True)

    character = generate_character(seed=2, n_splats=args.animate_splats)
    motion = retarget(read_bvh(WALK), character.skeleton).motion
    secondary = sum(g != "body" for g in character.skeleton.groups)
    t0 = time.perf_counter()
    simulate(motion, character.skeleton)
    springs_ms = 1e3 * (time.perf_counter() - t0) / motion.frame_count
    result["springs"] = {"secondary_joints": secondary, "fps": motion.fps, "ms_per_frame": springs_ms}

    with tempfile.TemporaryDirectory() as tmp:
        ply, rig = Path(tmp) / "char.ply", Path(tmp) / "char.rig.json"
        save_gaussians(ply, character.gaussians)
        write_rig(rig, Rig(character.skeleton, character.skin, source=ply.name))
        seconds = {True: [], False: []}  # VIDEO_TARGET_FLOAT -> seconds of each run
        shipped = animate.VIDEO_TARGET_FLOAT
        try:
            for _ in range(args.rounds):
                for float_target in (shipped, not shipped):
                    animate.VIDEO_TARGET_FLOAT = float_target
                    t0 = time.perf_counter()
                    count = animate_file(ply, rig, WALK, output=Path(tmp) / "walk.mp4", camera="orbit",
                                         size=(1280, 720), fps=24, progress=False)
                    seconds[float_target].append(time.perf_counter() - t0)
        finally:
            animate.VIDEO_TARGET_FLOAT = shipped
    median = {k: float(np.median(v)) for k, v in seconds.items()}
    result["animate_end_to_end"] = {"splats": len(character.gaussians), "frames": count, "size": [1280, 720],
                                    "video_target": "RGBA16F" if shipped else "RGBA8",
                                    "seconds": median[shipped], "fps": count / median[shipped],
                                    "runs_s": seconds[shipped],
                                    "baseline_target": "RGBA8" if shipped else "RGBA16F",
                                    "baseline_seconds": median[not shipped], "baseline_fps": count / median[not shipped],
                                    "baseline_runs_s": seconds[not shipped]}
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
