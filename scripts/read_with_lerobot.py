"""Run in the readers' environment (scripts/check_lerobot_readers.sh): iterate every frame of
an export with LeRobot's own LeRobotDataset, images decoded, and print what frame 0 holds.

usage: read_with_lerobot.py ROOT v2.1|v3.0 RGB0.npy
"""

import json
import sys
import time

import numpy as np

root, version, rgb0_path = sys.argv[1:4]
if version == "v3.0":  # the standalone v3.0 reader (lerobot-dataset)
    from ledataset.datasets.lerobot_dataset import LeRobotDataset
else:  # lerobot 0.3.3, the v2.1 reader
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

ds = LeRobotDataset("local/safenight", root=root, download_videos=False)
t0 = time.perf_counter()
state0: list[float] = []
for i in range(len(ds)):
    item = ds[i]
    if i == 0:
        state0 = item["observation.state"].numpy().tolist()
        rgb0 = (item["observation.images.rgb"].numpy() * 255).round().astype(np.uint8)
        np.save(rgb0_path, rgb0.transpose(1, 2, 0))
out = {
    "codebase_version": ds.meta.info["codebase_version"],
    "frames": len(ds),
    "episodes": ds.num_episodes,
    "iterate_s": round(time.perf_counter() - t0, 2),
    "state0": state0,
}
print(json.dumps(out))
