"""Training-step time and `select_action` latency of VGDP vs LeRobot's own DiffusionPolicy, same run.

Both policies get the same horizon (16), observation/action steps (2/8), UNet widths, image size, batch, random
crop and GroupNorm backbone (trained from scratch). VGDP additionally encodes a point cloud and keeps an EMA. A
training step reads the cloud from a batch (as from the cache after the first epoch); `select_action` starts from
a raw camera frame (RGB, depth in mm, state) and runs each policy's own saved preprocessor first, so VGDP's latency
includes the online depth → metres → cloud step (FPS, never cached for live frames), as on the robot. Measurements
alternate between the two (rounds of A, B, A, B, ...) and report medians, so that load from other processes
affects both alike. Prints one line per measurement with the ratio VGDP / DP.

``--variants amp compile`` also times VGDP under mixed precision (``--policy.use_amp``: LeRobot's autocast,
bfloat16 on a CPU, float16 on CUDA) and with ``--policy.compile_model``, each against the eager float32 VGDP in the
same run. On a CPU compiling takes minutes and may not pay off: there it mainly shows that compile works.

    python benchmarks/policy_speed.py                  # CPU, LeRobot's default UNet and a CPU-sized one
    python benchmarks/policy_speed.py --device cuda --unet paper --image-size 256 --batch-size 64 --variants amp compile
"""

import argparse
import statistics
import time
from collections.abc import Callable
from contextlib import nullcontext

import numpy as np
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy
from lerobot.policies.factory import make_pre_post_processors

from lerobot_vgdp.constants import POINTCLOUD_KEY, POINTCLOUD_VALID_KEY
from lerobot_vgdp.geometry.camera import CameraIntrinsics, look_at_extrinsics
from lerobot_vgdp.geometry.synthetic import render_tabletop
from lerobot_vgdp.policy.configuration_vgdp import VGDPConfig
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy

UNETS = {"lerobot": (512, 1024, 2048), "paper": (256, 512, 1024), "cpu": (64, 128, 256)}
RGB, DEPTH, STATE = "observation.images.front", "observation.images.front_depth", "observation.state"
HORIZON, N_OBS, N_ACTION, STATE_DIM = 16, 2, 8, 8
EXTRINSICS = look_at_extrinsics(eye=[1.0, 0.0, 0.8], target=[0.35, 0.0, 0.0])
WORKSPACE = [[-0.2, -0.6, 0.01], [1.0, 0.6, 0.6]]
BOXES = [([0.2, -0.1, 0.0], [0.3, 0.0, 0.1]), ([0.4, 0.1, 0.0], [0.5, 0.2, 0.06])]


def intrinsics(size: int) -> CameraIntrinsics:
    return CameraIntrinsics.from_fovy(60.0, size, size)


def features(size: int) -> tuple[dict, dict]:
    inputs = {
        RGB: PolicyFeature(FeatureType.VISUAL, (3, size, size)),
        STATE: PolicyFeature(FeatureType.STATE, (STATE_DIM,)),
    }
    return inputs, {"action": PolicyFeature(FeatureType.ACTION, (STATE_DIM,))}


def make_policies(args, down_dims, scheduler: str, steps: int, **vgdp_options) -> tuple[DiffusionPolicy, VGDPPolicy]:
    crop = (int(args.image_size * 0.9),) * 2
    common = {"device": args.device, "horizon": HORIZON, "n_obs_steps": N_OBS, "n_action_steps": N_ACTION,
              "down_dims": down_dims, "num_inference_steps": steps}
    dp_config = DiffusionConfig(
        crop_shape=crop, noise_scheduler_type=scheduler, pretrained_backbone_weights=None, use_group_norm=True,
        **common,
    )
    dp_config.input_features, dp_config.output_features = features(args.image_size)
    size = args.image_size
    vgdp_config = VGDPConfig(
        crop_ratio=0.9, inference_scheduler=scheduler, num_points=args.num_points, use_group_norm=True,
        camera_intrinsics=intrinsics(size).to_dict(), camera_extrinsics=EXTRINSICS.tolist(),
        workspace_bounds=WORKSPACE, **common, **vgdp_options,
    )
    inputs, outputs = features(size)
    vgdp_config.input_features = {**inputs, DEPTH: PolicyFeature(FeatureType.VISUAL, (1, size, size))}
    vgdp_config.output_features = outputs
    return DiffusionPolicy(dp_config).to(args.device), VGDPPolicy(vgdp_config).to(args.device)


def batch(args, batch_size: int) -> dict[str, torch.Tensor]:
    """A preprocessed training batch (B, n_obs_steps, ...), the cloud as the cached step delivers it."""
    lead, size, device = (batch_size, N_OBS), args.image_size, args.device
    return {
        RGB: torch.rand(*lead, 3, size, size, device=device),
        DEPTH: torch.rand(*lead, 1, size, size, device=device),
        STATE: torch.randn(*lead, STATE_DIM, device=device),
        POINTCLOUD_KEY: torch.rand(*lead, args.num_points, 3, device=device),
        POINTCLOUD_VALID_KEY: torch.ones(*lead, dtype=torch.bool, device=device),
        "action": torch.randn(batch_size, HORIZON, STATE_DIM, device=device),
        "action_is_pad": torch.zeros(batch_size, HORIZON, dtype=torch.bool, device=device),
    }


def camera_frame(size: int) -> dict[str, torch.Tensor]:
    """One raw observation as a robot delivers it: RGB in [0, 1], depth in mm of a tabletop scene, state."""
    depth_m, _ = render_tabletop(intrinsics(size), EXTRINSICS, BOXES)
    return {
        RGB: torch.rand(3, size, size),
        DEPTH: torch.from_numpy((depth_m * 1000.0).astype(np.float32))[None],
        STATE: torch.randn(STATE_DIM),
    }


def timed(fn: Callable[[], None], device: str) -> float:
    cuda = torch.device(device).type == "cuda"
    if cuda:
        torch.cuda.synchronize()
    start = time.perf_counter()
    fn()
    if cuda:
        torch.cuda.synchronize()
    return time.perf_counter() - start


def autocast(device: str, amp: bool):
    return torch.autocast(device_type=torch.device(device).type) if amp else nullcontext()


def training_step(policy, data, amp: bool = False, optimizer: torch.optim.Optimizer | None = None
                  ) -> Callable[[], None]:
    """One forward, backward and optimizer step (by default plain Adam, the same for every policy compared)."""
    if optimizer is None:
        optimizer = torch.optim.Adam(policy.get_optim_params(), lr=1e-4)
    policy.train()

    def step():
        with autocast(str(data[STATE].device), amp):
            loss, _ = policy.forward(dict(data))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if hasattr(policy, "update"):
            policy.update()

    return step


def first_action(policy, frame: dict[str, torch.Tensor], amp: bool = False) -> Callable[[], None]:
    """Preprocessor + `select_action` right after `reset()`: a full denoising of one chunk from a raw frame."""
    policy.eval()
    preprocessor, _ = make_pre_post_processors(policy.config, dataset_stats=None)
    frame = {key: value for key, value in frame.items() if key in policy.config.input_features}

    def act():
        policy.reset()
        with torch.no_grad(), autocast(policy.config.device, amp):
            policy.select_action(preprocessor(dict(frame)))

    return act


def compare(name: str, baseline: tuple[str, Callable], candidate: tuple[str, Callable], rounds: int,
            device: str) -> float:
    (base_name, base_fn), (name_b, fn_b) = baseline, candidate
    base_fn(), fn_b()  # warm-up (and, for a compiled model, the compilation)
    base_times, times = [], []
    for _ in range(rounds):
        base_times.append(timed(base_fn, device))
        times.append(timed(fn_b, device))
    base, other = statistics.median(base_times), statistics.median(times)
    print(f"{name:<44} {base_name} {base * 1e3:8.1f} ms   {name_b} {other * 1e3:8.1f} ms   ratio {other / base:5.2f}x")
    return other / base


def against_dp(args, unet: str) -> None:
    dims = UNETS[unet]
    dp, vgdp = make_policies(args, dims, "DDPM", 100)
    train = batch(args, args.batch_size)
    compare(f"train step, UNet {unet} {dims}", ("DP", training_step(dp, train)),
            ("VGDP", training_step(vgdp, train)), args.rounds, args.device)
    frame = camera_frame(args.image_size)
    for scheduler, steps in (("DDIM", 10), ("DDPM", 100)):
        dp, vgdp = make_policies(args, dims, scheduler, steps)
        rounds = args.rounds if steps <= 10 else max(2, args.rounds // 2)
        compare(f"preprocess + select_action {scheduler}-{steps}, UNet {unet}", ("DP", first_action(dp, frame)),
                ("VGDP", first_action(vgdp, frame)), rounds, args.device)


def against_eager_fp32(args, unet: str, variant: str) -> None:
    """VGDP with AMP or compiled against the eager float32 VGDP, same weights' shapes, same inputs."""
    dims = UNETS[unet]
    options = {"compile_model": True} if variant == "compile" else {}
    amp = variant == "amp"
    _, eager = make_policies(args, dims, "DDIM", 10)
    _, other = make_policies(args, dims, "DDIM", 10, **options)
    train = batch(args, args.batch_size)
    compare(f"VGDP train step, UNet {unet}, {variant}", ("fp32", training_step(eager, train)),
            (variant, training_step(other, train, amp)), args.rounds, args.device)
    frame = camera_frame(args.image_size)
    compare(f"VGDP preprocess + select_action DDIM-10, {variant}", ("fp32", first_action(eager, frame)),
            (variant, first_action(other, frame, amp)), args.rounds, args.device)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--unet", nargs="+", default=["lerobot", "cpu"], choices=list(UNETS))
    parser.add_argument("--image-size", type=int, default=96)
    parser.add_argument("--num-points", type=int, default=4096)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--variants", nargs="*", default=[], choices=["amp", "compile"],
                        help="also time VGDP with AMP / compiled against eager float32 VGDP")
    args = parser.parse_args()
    torch.manual_seed(0)
    print(f"device={args.device} threads={torch.get_num_threads()} image={args.image_size}² points={args.num_points} "
          f"batch={args.batch_size} horizon={HORIZON} n_obs={N_OBS} n_action={N_ACTION} rounds={args.rounds}")
    for unet in args.unet:
        against_dp(args, unet)
        for variant in args.variants:
            against_eager_fp32(args, unet, variant)


if __name__ == "__main__":
    main()
