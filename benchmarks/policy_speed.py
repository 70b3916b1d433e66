"""Training-step time and `select_action` latency of VGDP vs LeRobot's own DiffusionPolicy, same run.

Both policies get the same horizon (16), observation/action steps (2/8), UNet widths, image size and batch;
VGDP additionally encodes a point cloud (from the cache, as in training after the first epoch) and keeps an EMA.
Measurements alternate between the two policies (rounds of A, B, A, B, ...) and report medians, so that
load from other processes affects both alike. Prints one line per measurement with the ratio VGDP / DP.

    python benchmarks/policy_speed.py                  # CPU, LeRobot's default UNet and a CPU-sized one
    python benchmarks/policy_speed.py --device cuda --unet paper --image-size 256 --batch-size 64
"""

import argparse
import statistics
import time
from collections.abc import Callable

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

from lerobot_vgdp.policy.configuration_vgdp import POINTCLOUD_KEY, POINTCLOUD_VALID_KEY, VGDPConfig
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy

UNETS = {"lerobot": (512, 1024, 2048), "paper": (256, 512, 1024), "cpu": (64, 128, 256)}
RGB, DEPTH, STATE = "observation.images.front", "observation.images.front_depth", "observation.state"
HORIZON, N_OBS, N_ACTION, STATE_DIM = 16, 2, 8, 8


def features(size: int) -> tuple[dict, dict]:
    inputs = {
        RGB: PolicyFeature(FeatureType.VISUAL, (3, size, size)),
        STATE: PolicyFeature(FeatureType.STATE, (STATE_DIM,)),
    }
    return inputs, {"action": PolicyFeature(FeatureType.ACTION, (STATE_DIM,))}


def make_policies(args, down_dims, scheduler: str, steps: int) -> tuple[DiffusionPolicy, VGDPPolicy]:
    crop = (int(args.image_size * 0.9),) * 2
    common = {"device": args.device, "horizon": HORIZON, "n_obs_steps": N_OBS, "n_action_steps": N_ACTION,
              "down_dims": down_dims, "num_inference_steps": steps}
    dp_config = DiffusionConfig(
        crop_shape=crop, noise_scheduler_type=scheduler, pretrained_backbone_weights=None, **common
    )
    dp_config.input_features, dp_config.output_features = features(args.image_size)
    size = args.image_size
    vgdp_config = VGDPConfig(
        crop_ratio=0.9, inference_scheduler=scheduler, num_points=args.num_points,
        camera_intrinsics={"fx": 1.0, "fy": 1.0, "cx": 0.0, "cy": 0.0, "width": size, "height": size},
        camera_extrinsics=torch.eye(4).tolist(), **common,
    )
    inputs, outputs = features(size)
    vgdp_config.input_features = {**inputs, DEPTH: PolicyFeature(FeatureType.VISUAL, (1, size, size))}
    vgdp_config.output_features = outputs
    return DiffusionPolicy(dp_config).to(args.device), VGDPPolicy(vgdp_config).to(args.device)


def batch(args, batch_size: int, with_time: bool) -> dict[str, torch.Tensor]:
    lead = (batch_size, N_OBS) if with_time else (batch_size,)
    size, device = args.image_size, args.device
    data = {
        RGB: torch.rand(*lead, 3, size, size, device=device),
        DEPTH: torch.rand(*lead, 1, size, size, device=device),
        STATE: torch.randn(*lead, STATE_DIM, device=device),
        POINTCLOUD_KEY: torch.rand(*lead, args.num_points, 3, device=device),
        POINTCLOUD_VALID_KEY: torch.ones(*lead, dtype=torch.bool, device=device),
    }
    if with_time:
        data["action"] = torch.randn(batch_size, HORIZON, STATE_DIM, device=device)
        data["action_is_pad"] = torch.zeros(batch_size, HORIZON, dtype=torch.bool, device=device)
    return data


def timed(fn: Callable[[], None], device: str) -> float:
    if device == "cuda":
        torch.cuda.synchronize()
    start = time.perf_counter()
    fn()
    if device == "cuda":
        torch.cuda.synchronize()
    return time.perf_counter() - start


def training_step(policy, data) -> Callable[[], None]:
    optimizer = torch.optim.Adam(policy.get_optim_params(), lr=1e-4)
    policy.train()

    def step():
        loss, _ = policy.forward(dict(data))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if hasattr(policy, "update"):
            policy.update()

    return step


def first_action(policy, data) -> Callable[[], None]:
    """`select_action` right after `reset()`: a full denoising of one chunk."""
    policy.eval()

    def act():
        policy.reset()
        with torch.no_grad():
            policy.select_action(dict(data))

    return act


def compare(name: str, dp_fn, vgdp_fn, rounds: int, device: str) -> float:
    dp_fn(), vgdp_fn()  # warm-up
    dp_times, vgdp_times = [], []
    for _ in range(rounds):
        dp_times.append(timed(dp_fn, device))
        vgdp_times.append(timed(vgdp_fn, device))
    dp, vgdp = statistics.median(dp_times), statistics.median(vgdp_times)
    print(f"{name:<46} DP {dp * 1e3:8.1f} ms   VGDP {vgdp * 1e3:8.1f} ms   ratio {vgdp / dp:5.2f}x")
    return vgdp / dp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--unet", nargs="+", default=["lerobot", "cpu"], choices=list(UNETS))
    parser.add_argument("--image-size", type=int, default=96)
    parser.add_argument("--num-points", type=int, default=4096)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    torch.manual_seed(0)
    print(f"device={args.device} threads={torch.get_num_threads()} image={args.image_size}² points={args.num_points} "
          f"batch={args.batch_size} horizon={HORIZON} n_obs={N_OBS} n_action={N_ACTION}")
    for unet in args.unet:
        dims = UNETS[unet]
        dp, vgdp = make_policies(args, dims, "DDPM", 100)
        train = batch(args, args.batch_size, with_time=True)
        compare(f"train step, UNet {unet} {dims}", training_step(dp, train), training_step(vgdp, train),
                args.rounds, args.device)
        frame = batch(args, 1, with_time=False)
        for scheduler, steps in (("DDIM", 10), ("DDPM", 100)):
            dp, vgdp = make_policies(args, dims, scheduler, steps)
            compare(f"select_action {scheduler}-{steps}, UNet {unet}", first_action(dp, frame),
                    first_action(vgdp, frame), args.rounds if steps <= 10 else max(2, args.rounds // 2), args.device)


if __name__ == "__main__":
    main()
