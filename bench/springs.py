"""Spring-bone and retargeting benchmark, one thread. Prints JSON:

* simulated frames per second (clip frames at 30 fps, the default ceil(240 / fps) = 8 substeps)
  for a synthetic character trimmed to 100 secondary joints (long hair and a pleated skirt, body
  colliders fitted to its splats) on a 4 s walk: the reference loop (`simulate_stepwise`, one
  `SpringRig.step` per substep) vs `simulate` (`SpringRig.run`'s wavefront), medians of
  several runs in this process, and the largest tail difference between the two; also `simulate`
  as of BEFORE_COMMIT (read from git: the per-level step before its helpers were made leaner);
* `retarget` of the longest shared BVH clip onto that rig: the version at BEFORE_COMMIT (read
  from git) vs the current one, medians;
* the studio's `ClipStream` on that clip and the whole character: seconds from the start to the
  first frame to show, and to the whole clip simulated with the play head left at frame 0 (so
  the worker rests between chunks once LEAD_S ahead; no window: the worker's own figures).

    .venv/bin/python bench/springs.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import threading
import time
import types
import warnings
from pathlib import Path

import numpy as np

from drive_core.animation.colliders import body_colliders
from drive_core.animation.procedural import walk_cycle
from drive_core.animation.retarget import retarget
from drive_core.animation.springs import SpringRig, simulate, simulate_stepwise
from drive_core.data.synthetic import generate_character
from drive_core.io.bvh import read_bvh
from drive_core.skeleton import Skeleton

REPO = Path(__file__).resolve().parents[1]
SHARED_BVH = REPO.parent / "shared" / "data" / "bvh"
#: The commit whose retarget.py is timed as "before".
BEFORE_COMMIT = "c918491"
SECONDARY = 100


def median_s(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def trimmed(skeleton: Skeleton, count: int) -> Skeleton:
    """The skeleton without its last secondary leaf joints, down to `count` secondary joints."""
    keep = len(skeleton)
    while (~skeleton.group_mask("body")[:keep]).sum() > count:
        if skeleton.groups[keep - 1] == "body" or (skeleton.parents[:keep] == keep - 1).any():
            raise SystemExit("the character's last joints are not secondary leaves")
        keep -= 1
    return Skeleton(skeleton.names[:keep], skeleton.parents[:keep], skeleton.positions[:keep], skeleton.groups[:keep])


def springs_case(repeats: int) -> tuple[dict, Skeleton]:
    character = generate_character(8, 4000)
    skeleton = trimmed(character.skeleton, SECONDARY)
    colliders = body_colliders(skeleton, character.skin.points)
    motion = retarget(walk_cycle(30, 4.0), skeleton).motion
    frames = motion.frame_count - 1  # frame 0 is the settled start
    new = median_s(lambda: simulate(motion, skeleton, colliders=colliders), repeats)
    old = median_s(lambda: simulate_stepwise(motion, skeleton, colliders=colliders), max(repeats // 2, 1))
    old_code = before("springs", "simulate")
    first = (median_s(lambda: old_code(motion, skeleton, colliders=colliders), max(repeats // 2, 1))
             if old_code is not None else None)
    rig = SpringRig(skeleton, colliders=colliders)
    gap = np.abs(rig.posed_tails(simulate(motion, skeleton, colliders=colliders)).astype(np.float64)
                 - rig.posed_tails(simulate_stepwise(motion, skeleton, colliders=colliders))).max()
    return {"secondary_joints": len(rig.joints), "levels": len(rig._levels), "colliders": len(colliders),
            "frames": frames, "fps": motion.fps, "substeps": 8,
            "reference_frames_per_s": frames / old, "frames_per_s": frames / new, "speedup": old / new,
            "before_commit": BEFORE_COMMIT, "before_frames_per_s": None if first is None else frames / first,
            "max_tail_difference_m": float(gap)}, skeleton


def before(module: str, name: str):
    """Function `name` of drive_core/animation/MODULE.py as of BEFORE_COMMIT, or None without git."""
    try:
        source = subprocess.run(["git", "show", f"{BEFORE_COMMIT}:drive_core/animation/{module}.py"], cwd=REPO,
                                capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    loaded = types.ModuleType(f"{module}_before")
    sys.modules[loaded.__name__] = loaded  # dataclasses look their module up
    exec(compile(source, f"{module}_before.py", "exec"), loaded.__dict__)
    return getattr(loaded, name)


def retarget_case(skeleton: Skeleton, repeats: int) -> dict | None:
    if not SHARED_BVH.is_dir():
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clips = {p: read_bvh(p) for p in sorted(SHARED_BVH.glob("*.bvh"))}
    path, source = max(clips.items(), key=lambda kv: kv[1].duration)
    old = before("retarget", "retarget")
    out = {"clip": path.name, "frames": source.frame_count, "seconds": source.duration,
           "retarget_s": median_s(lambda: retarget(source, skeleton), repeats)}
    if old is not None:
        out["before_commit"] = BEFORE_COMMIT
        out["retarget_before_s"] = median_s(lambda: old(source, skeleton), repeats)
        gap = np.abs(old(source, skeleton).motion.global_positions() - retarget(source, skeleton).motion.global_positions())
        out["max_joint_difference_m"] = float(gap.max())
    return out


def stream_case(path: Path) -> dict:
    from app.playback import ClipStream
    from drive_core.rig import Rig

    character = generate_character(8, 4000)
    stream = ClipStream(Rig(character.skeleton, character.skin), path)
    start = time.perf_counter()
    worker = threading.Thread(target=stream.run)
    worker.start()
    while stream.clip is None and worker.is_alive():
        time.sleep(0.001)
    first = time.perf_counter() - start
    worker.join()
    return {"clip": path.name, "secondary_joints": int((~character.skeleton.group_mask("body")).sum()),
            "first_frame_s": first, "simulated_s": time.perf_counter() - start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    springs, skeleton = springs_case(args.repeats)
    retargeted = retarget_case(skeleton, args.repeats)
    stream = stream_case(SHARED_BVH / retargeted["clip"]) if retargeted is not None else None
    print(json.dumps({"machine": platform.processor() or platform.machine(), "load_average": os.getloadavg(),
                      "springs": springs, "retarget": retargeted, "studio_stream": stream}, indent=1))


if __name__ == "__main__":
    main()
