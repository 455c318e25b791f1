"""Run in the readers' environment (scripts/install_readers.sh): iterate every frame of an export
with LeRobot's own LeRobotDataset, images decoded, and save what each frame holds.

usage: read_with_lerobot.py ROOT v2.1|v3.0 OUT.npz
OUT.npz: per frame `state`, `episode_index`, `timestamp` and `rgb` (H x W x 3, uint8); a summary
line of JSON on stdout.
"""

import json
import sys
import time

import numpy as np

root, version, out_path = sys.argv[1:4]
if version == "v3.0":  # the standalone v3.0 reader (lerobot-dataset)
    from ledataset.datasets.lerobot_dataset import LeRobotDataset
else:  # lerobot 0.3.3, the v2.1 reader
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

ds = LeRobotDataset("local/safenight", root=root, download_videos=False)
t0 = time.perf_counter()
cols: dict[str, list] = {"state": [], "episode_index": [], "timestamp": [], "rgb": []}
for i in range(len(ds)):
    item = ds[i]
    cols["state"].append(item["observation.state"].numpy())
    cols["episode_index"].append(int(item["episode_index"]))
    cols["timestamp"].append(float(item["timestamp"]))
    rgb = (item["observation.images.rgb"].numpy() * 255).round().astype(np.uint8)
    cols["rgb"].append(rgb.transpose(1, 2, 0))
np.savez(out_path, **{k: np.stack(v) for k, v in cols.items()})
summary = {
    "codebase_version": ds.meta.info["codebase_version"],
    "frames": len(ds),
    "episodes": ds.num_episodes,
    "iterate_s": round(time.perf_counter() - t0, 2),
}
print(json.dumps(summary))
