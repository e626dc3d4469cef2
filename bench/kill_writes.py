"""Kill `drive rig -o` and `drive export glb` at random moments. Prints JSON.

Each round starts the command as its own process (writing over the output of an earlier,
different run), sends SIGTERM, SIGINT or SIGKILL at a random moment within the command's
measured run time, and checks what is left: the rig pair must read back as one complete rig or
be refused as a mixed pair ("does not belong"), never accepted mixed; a GLB must be absent or
whole (its header's length equal to the file's); after SIGTERM and SIGINT no temporary file may
remain (SIGKILL runs no clean-up, so its leftovers are counted apart).

    .venv/bin/python bench/kill_writes.py [--rounds 20] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]
DRIVE = [sys.executable, "-m", "drive_core.cli"]
SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGKILL)


def rig_check(out: Path) -> str:
    """'whole', 'refused mixed' or 'accepted mixed'/'broken: ...' for the rig pair at `out`."""
    from drive_core.errors import DriveFormatError
    from drive_core.rig import read_rig

    if not out.exists():
        return "absent"
    try:
        rig = read_rig(out)
    except DriveFormatError as exc:
        return "refused mixed" if "does not belong" in str(exc) else f"broken: {exc}"
    return "whole" if rig.skin is not None and rig.skin.joint_index.max() < len(rig.skeleton) else "accepted mixed"


def glb_check(out: Path) -> str:
    if not out.exists():
        return "absent"
    data = out.read_bytes()
    if len(data) < 12 or data[:4] != b"glTF":
        return "broken: not a GLB"
    return "whole" if struct.unpack("<I", data[8:12])[0] == len(data) else "broken: short"


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def run_rounds(kind: str, argv_for, check, folder: Path, rounds: int, rng: np.random.Generator) -> dict:
    """Kill `rounds` runs of the command `argv_for(round)` (a list) at random moments."""
    start = time.perf_counter()
    subprocess.run(argv_for(0), check=True, capture_output=True, cwd=REPO)
    full = time.perf_counter() - start
    outcomes: dict[str, int] = {}
    left_after = {"SIGTERM": 0, "SIGINT": 0, "SIGKILL": 0}
    for r in range(rounds):
        sig = SIGNALS[r % len(SIGNALS)]
        proc = subprocess.Popen(argv_for(r + 1), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=REPO)
        time.sleep(float(rng.uniform(0.3, full * 1.05)))
        proc.send_signal(sig)
        proc.wait(timeout=120)
        state = check()
        outcomes[state] = outcomes.get(state, 0) + 1
        left = leftovers(folder)
        if left:
            left_after[sig.name] += 1
            for name in left:
                (folder / name).unlink()
    return {"command": kind, "full_run_s": round(full, 2), "rounds": rounds, "outcomes": outcomes,
            "rounds_with_temporary_files_left": left_after}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from rigged_fixtures import write_rigged_character

    rng = np.random.default_rng(args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        files = write_rigged_character(tmp / "in", n_splats=20_000)
        rig_out, glb_out = tmp / "rig" / "out.rig.json", tmp / "glb" / "out.glb"
        rig_out.parent.mkdir(), glb_out.parent.mkdir()
        rig = run_rounds("drive rig -o",
                         lambda r: DRIVE + ["rig", str(files.splats), "-o", str(rig_out), "--seed", str(r % 2)],
                         lambda: rig_check(rig_out), rig_out.parent, args.rounds, rng)
        motion = str(REPO / "assets" / "motions" / "walk.bvh")
        glb = run_rounds("drive export glb",
                         lambda r: DRIVE + ["export", "glb", str(files.splats), "--rig", str(files.splat_rig),
                                            "-o", str(glb_out)] + (["--motion", motion] if r % 2 else []),
                         lambda: glb_check(glb_out), glb_out.parent, args.rounds, rng)
    print(json.dumps({"rig": rig, "export_glb": glb}, indent=1))


if __name__ == "__main__":
    main()
