"""Training past one process: two CPU ranks of LeRobot's own trainer, and the point-cloud cache they share.

`lerobot-train` builds an `accelerate.Accelerator`, which joins the process group that `torchrun` (or
`accelerate launch --multi_gpu`, which runs torchrun) sets up; on CPU the backend is gloo. The slow test runs
`torchrun --standalone --nproc_per_node=2` on this file, whose `__main__` is LeRobot's `lerobot-train` entry
with an observer added (`_observe_this_rank`): after every EMA update each rank writes a digest of its whole
state dict, the dataset indices it trained on and the cache entries it wrote. That is how the test sees rank 1,
which saves nothing. The fast test hammers one cache folder from two processes with the same entries.
"""

import json
import multiprocessing
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import xxhash
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_pre_post_processors
from safetensors.torch import load_file
from tabletop_dataset import write_tabletop_dataset

from lerobot_vgdp.geometry.cache import PointCloudCache
from lerobot_vgdp.lerobot_compat import no_experiment_tracker
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy

BIN = Path(sys.executable).parent
REPO_ID = "local/vgdp_two_scenes"
# Observer output folder of the two-rank run; set only in the ranks' environment.
OBSERVE_ENV = "VGDP_TEST_OBSERVE_DIR"
# Two alternating box positions: every frame of the dataset shows one of two scenes, so both ranks' shards
# need the same two cache entries whatever frames the sampler gives them.
SCENES = ([0.05, 0.05], [-0.1, 0.15])
EPISODES, FRAMES, SIZE = 2, 6, 32
STEPS, BATCH = 3, 2  # 3 steps x 2 ranks x 2 samples = the 12 frames: one epoch, split between the ranks
TRAIN_ARGS = [
    "--policy.type=vgdp", "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.down_dims=[32,64]",
    "--policy.num_points=256", f"--dataset.repo_id={REPO_ID}", f"--batch_size={BATCH}", "--num_workers=0",
    "--log_freq=1", *no_experiment_tracker(),
]


def write_two_scene_dataset(root: Path) -> None:
    """A tabletop RGB-D dataset whose frames alternate between two scenes (the state still moves)."""
    write_tabletop_dataset(root, episodes=EPISODES, frames=FRAMES, size=SIZE, repo_id=REPO_ID, scenes=SCENES)


def run(command: list[str], env: dict[str, str], timeout: int = 600) -> str:
    result = subprocess.run(command, capture_output=True, text=True, env=env, timeout=timeout)
    output = result.stdout + result.stderr
    assert result.returncode == 0, f"{command[0]} failed:\n{output[-8000:]}"
    return output


def tensor_digest(tensor: torch.Tensor) -> str:
    return xxhash.xxh3_64_hexdigest(tensor.detach().cpu().contiguous().numpy().tobytes())


def cache_entries(root: Path) -> dict[str, np.ndarray]:
    """Every cloud file under a cache root, by its path relative to the root, loaded as the cache loads it."""
    return {str(path.relative_to(root)): np.load(path, allow_pickle=False) for path in sorted(root.rglob("*.npy"))}


def fresh_clouds(checkpoint: Path, dataset_root: Path, cache_root: Path, monkeypatch) -> None:
    """Runs every dataset window through the checkpoint's preprocessor with an empty cache, as the trainer does
    (LeRobot's batch: uint8 images scaled to [0, 1], `index` in the batch), so every cloud is computed anew."""
    monkeypatch.setenv("VGDP_CACHE_DIR", str(cache_root))
    policy = VGDPPolicy.from_pretrained(checkpoint)
    preprocessor, _ = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    meta = LeRobotDatasetMetadata(REPO_ID, root=dataset_root)
    dataset = LeRobotDataset(REPO_ID, root=dataset_root, return_uint8=True,
                             delta_timestamps=resolve_delta_timestamps(policy.config, meta))
    for batch in torch.utils.data.DataLoader(dataset, batch_size=4):
        for key in dataset.meta.camera_keys:
            if batch[key].dtype == torch.uint8:
                batch[key] = batch[key].float() / 255.0
        preprocessor(batch)


@pytest.mark.slow
def test_two_cpu_ranks_train_one_checkpoint_a_single_process_run_loads(tmp_path, monkeypatch):
    write_two_scene_dataset(tmp_path / "data")
    cache_root, observed = tmp_path / "shared_cache", tmp_path / "observed"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1",
           "VGDP_CACHE_DIR": str(cache_root), OBSERVE_ENV: str(observed)}
    data = [f"--dataset.root={tmp_path / 'data'}"]
    output = run([str(BIN / "torchrun"), "--standalone", "--nproc_per_node=2", __file__, *TRAIN_ARGS, *data,
                  f"--steps={STEPS}", f"--save_freq={STEPS}", f"--output_dir={tmp_path / 'ddp'}"], env)

    # Both ranks trained, each on its own half of the epoch.
    assert f"Effective batch size: {BATCH} x 2 " in output  # 0.6: "... x 2 = 4", 0.7: "... x 2 dp workers ..."
    ranks = [json.loads((observed / f"rank{rank}.json").read_text()) for rank in (0, 1)]
    for rank in ranks:
        assert rank["world_size"] == 2 and rank["ema_updates"] == STEPS and rank["forwards"] == STEPS
        assert len(rank["indices"]) == STEPS * BATCH
    assert not set(ranks[0]["indices"]) & set(ranks[1]["indices"])
    assert sorted(ranks[0]["indices"] + ranks[1]["indices"]) == list(range(EPISODES * FRAMES))

    # One checkpoint, written by rank 0, holding exactly the state both ranks ended with: gradients were
    # averaged, so the raw weights agree, and the EMA (updated by every rank on its unwrapped policy) too.
    checkpoints = tmp_path / "ddp" / "checkpoints"
    assert sorted(p.name for p in checkpoints.iterdir()) == [f"{STEPS:06d}", "last"]
    checkpoint = checkpoints / "last" / "pretrained_model"
    saved = load_file(checkpoint / "model.safetensors")
    assert ranks[0]["digests"] == ranks[1]["digests"]
    assert {key: tensor_digest(value) for key, value in saved.items()} == ranks[0]["digests"]
    assert saved["ema_updates"].item() == STEPS and saved["training_randomness.forwards"].item() == STEPS
    ema = {key.removeprefix("ema_model."): v for key, v in saved.items() if key.startswith("ema_model.")}
    raw = {key.removeprefix("model."): v for key, v in saved.items() if key.startswith("model.")}
    assert ema.keys() == raw.keys() and all(torch.isfinite(v.float()).all() for v in saved.values())
    assert any(not torch.equal(ema[key], raw[key]) for key in raw)  # the EMA lags the trained weights
    state = json.loads((checkpoints / "last" / "training_state" / "training_step.json").read_text())
    processes = state.get("num_processes", state.get("dp_world_size"))  # LeRobot 0.6.1 / 0.7 name it so
    assert (state["step"], processes, state["batch_size"]) == (STEPS, 2, BATCH)

    # The same files a single-process run writes, and they load and act the same way.
    env_single = {**env, "VGDP_CACHE_DIR": str(tmp_path / "single_cache")}
    env_single.pop(OBSERVE_ENV)
    run([str(BIN / "lerobot-train"), *TRAIN_ARGS, *data, "--steps=1", "--save_freq=1",
         f"--output_dir={tmp_path / 'single'}"], env_single)
    single = tmp_path / "single" / "checkpoints" / "last" / "pretrained_model"
    single_weights = load_file(single / "model.safetensors")
    assert {k: (v.shape, v.dtype) for k, v in saved.items()} == {k: (v.shape, v.dtype) for k, v in
                                                                   single_weights.items()}
    assert sorted(p.name for p in checkpoint.iterdir()) == sorted(p.name for p in single.iterdir())
    for name in ("config.json", "policy_preprocessor.json", "policy_postprocessor.json"):
        assert json.loads((checkpoint / name).read_text()) == json.loads((single / name).read_text()), name
    policy = VGDPPolicy.from_pretrained(checkpoint)
    loaded = policy.state_dict()
    assert all(torch.equal(loaded[key], value) for key, value in saved.items())
    preprocessor, postprocessor = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    frame = LeRobotDataset(REPO_ID, root=tmp_path / "data")[3]
    action = postprocessor(policy.select_action(preprocessor({k: v for k, v in frame.items()
                                                              if k.startswith("observation.")})))
    assert action.shape == (1, 8) and torch.isfinite(action).all()

    # The cache both ranks filled at once: every entry is whole and equals a computation from scratch.
    assert not [p for p in cache_root.rglob("*") if p.name.endswith(".tmp")]
    shared = cache_entries(cache_root)
    fresh_clouds(checkpoint, tmp_path / "data", tmp_path / "fresh_cache", monkeypatch)
    fresh = cache_entries(tmp_path / "fresh_cache")
    assert len(fresh) == len(SCENES) and shared.keys() == fresh.keys()
    for name, cloud in fresh.items():
        np.testing.assert_array_equal(shared[name], cloud, err_msg=name)
    written = [set(rank["cache_puts"]) for rank in ranks]
    assert written[0] | written[1] == {Path(name).name.split(".")[0] for name in fresh}, written  # <frame>.<cloud>.npy


PARAMETERS = {"test": "concurrent writers"}
CLOUD_SHAPE = (256, 3)


def _write_and_read(root: str, seed: int, rounds: int, errors) -> None:
    """One writer: puts the same entries as the other writer, round after round, reading each back from disk."""
    clouds = {f"{key:032x}": np.random.default_rng(key).normal(size=CLOUD_SHAPE).astype(np.float32)
              for key in range(4)}
    rng = np.random.default_rng(seed)
    for _ in range(rounds):
        # A fresh cache object with no memory budget reads every get from disk, not from its own LRU.
        cache = PointCloudCache(PARAMETERS, CLOUD_SHAPE, root=root, max_memory_bytes=0)
        for key in rng.permutation(list(clouds)):
            cache.put(key, clouds[key])
            got = PointCloudCache(PARAMETERS, CLOUD_SHAPE, root=root, max_memory_bytes=0).get(key)
            if got is None or not np.array_equal(got, clouds[key]):
                errors.put(f"writer {seed}: entry {key} read back as {None if got is None else got[:1]}")


@pytest.mark.filterwarnings("ignore:This process .* is multi-threaded:DeprecationWarning")
def test_two_processes_writing_the_same_cache_entries_never_corrupt_one(tmp_path):
    # fork, not spawn: the children need only numpy and this module, which are already imported here.
    context = multiprocessing.get_context("fork")
    errors = context.Queue()
    writers = [context.Process(target=_write_and_read, args=(str(tmp_path), seed, 150, errors)) for seed in (0, 1)]
    for writer in writers:
        writer.start()
    for writer in writers:
        writer.join(timeout=120)
    assert [writer.exitcode for writer in writers] == [0, 0]
    found = []
    while not errors.empty():
        found.append(errors.get())
    assert not found, found[:5]
    entries = list(tmp_path.rglob("*.npy"))
    assert len(entries) == 4 and not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]
    cache = PointCloudCache(PARAMETERS, CLOUD_SHAPE, root=tmp_path)
    assert all(cache.get(path.name.split(".")[0]) is not None for path in entries)


def _observe_this_rank(folder: Path) -> None:
    """Test-only hooks of the two-rank run; they record, and change nothing the training computes."""
    from accelerate import Accelerator

    rank = int(os.environ["RANK"])
    seen: dict[str, list] = {"indices": [], "cache_puts": []}
    forward, update, put, end_training = (VGDPPolicy.forward, VGDPPolicy.update, PointCloudCache.put,
                                          Accelerator.end_training)

    def observed_forward(self, batch):
        if self.training:
            seen["indices"] += torch.as_tensor(batch["index"]).reshape(-1).tolist()
        return forward(self, batch)

    def observed_update(self):
        update(self)  # LeRobot calls it on the policy unwrapped from DDP, on every rank
        folder.mkdir(parents=True, exist_ok=True)
        record = {
            "world_size": torch.distributed.get_world_size(),
            "ema_updates": self.ema_updates.item(),
            "forwards": self.training_randomness.forwards.item(),
            "digests": {key: tensor_digest(value) for key, value in self.state_dict().items()},
            **seen,
        }
        (folder / f"rank{rank}.json").write_text(json.dumps(record))

    def observed_put(self, key, cloud):
        seen["cache_puts"].append(key)
        put(self, key, cloud)

    def end_training_then_exit(self):
        # torch 2.11 on CPU: a rank can deadlock at exit when DDP's reducer frees the gloo process group while
        # gloo's worker thread still waits for the GIL to free the last barrier (seen here with gdb in one of
        # two runs; docs/training.md). end_training is the last call of LeRobot's train(), the checkpoint and
        # this rank's record are complete: exiting here never reaches that teardown.
        end_training(self)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)

    VGDPPolicy.forward, VGDPPolicy.update, PointCloudCache.put = observed_forward, observed_update, observed_put
    Accelerator.end_training = end_training_then_exit


if __name__ == "__main__":  # one rank of the two-rank run: `lerobot-train` with the observer
    from lerobot.scripts.lerobot_train import main

    _observe_this_rank(Path(os.environ[OBSERVE_ENV]))
    main()
