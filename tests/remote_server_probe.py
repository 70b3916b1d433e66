"""LeRobot 0.7's ``lerobot-policy-server`` as shipped, recording what its policy runner computes (for a test).

    python tests/remote_server_probe.py RECORD_DIR [lerobot-policy-server flags...]

Diffusion sampling draws noise, so a chunk can be compared with local inference only under the same random state:
before each call of ``PolicyRunner.predict`` the probe seeds torch from the observation's id, then writes the
observation the server received, the seed and the canonical action chunk to ``RECORD_DIR/<observation id>.npz``
(the warm-up calls are not recorded). Nothing else of the server changes.
"""

import sys
import zlib
from pathlib import Path

import numpy as np
import torch
from lerobot.inference import PolicyRunner
from lerobot.scripts import lerobot_policy_server

WARMUP_ID = "warmup"  # lerobot/remote_inference/deployment.py's warm-up observations


def record_predictions(record_dir: Path) -> None:
    predict = PolicyRunner.predict

    def predict_and_record(self, observation, **kwargs):
        seed = zlib.crc32(observation.observation_id.encode())
        torch.manual_seed(seed)
        chunk = predict(self, observation, **kwargs)
        if observation.observation_id != WARMUP_ID:
            np.savez(record_dir / f"{observation.observation_id}.npz", seed=seed, task=observation.task,
                     actions=chunk.canonical_actions.numpy(), **observation.features)
        return chunk

    PolicyRunner.predict = predict_and_record


if __name__ == "__main__":
    record_dir = Path(sys.argv[1])
    record_dir.mkdir(parents=True, exist_ok=True)
    record_predictions(record_dir)
    sys.argv = ["lerobot-policy-server", *sys.argv[2:]]
    lerobot_policy_server.main()
