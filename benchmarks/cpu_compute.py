"""Where the cpu preset's VGDP train step spends its compute, and what compiling each part or channels_last buys.

The step is the study presets' VGDP (``policy_speed.py``'s model at 64², batch 32, 512 points, UNet 64/128/256,
one forward, backward and fused Adam step, VGDP's optimizer preset, on a cached-cloud batch). It prints:

1. the share of the eager step's CPU time per kind of operator (``torch.profiler``): convolutions forward and
   backward, matrix products, normalization, the optimizer, everything else (mostly element-wise work). Only the
   element-wise part is what inductor's fusion can make faster; convolutions run in oneDNN compiled or not.
2. the UNet compiled (what ``--policy.compile_model`` compiles, as LeRobot's diffusion policy does), the ResNet
   backbone (its crop stays eager) and the point encoder each compiled alone, all three together, and the ResNet
   in channels_last, each against an eager VGDP of the same initial weights in the same run (alternating rounds,
   medians), as ``policy_speed.py``'s ratio lines (``ratio``: time against eager; below 1 is faster).

    .venv/bin/python benchmarks/cpu_compute.py | tee benchmarks/results/cpu_compute.txt
    .venv/bin/python benchmarks/cpu_compute.py --image-size 32 --num-points 64 --batch-size 4 --variants  # shares only
"""

import argparse
from collections import defaultdict

import policy_speed  # the sibling benchmark's model, batch, step and ratio line
import torch
from torch.profiler import ProfilerActivity, profile

from lerobot_vgdp.policy.encoders import DP3PointEncoder, ResNetImageEncoder
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy
from lerobot_vgdp.study.provenance import hardware, project_commit

# Operator name fragments per kind, matched in this order; the first match wins.
OPERATOR_KINDS = {
    "convolution backward": ("convolution_backward",),
    "convolution forward": ("convolution",),
    "matrix products": ("addmm", "::mm", "bmm", "linear"),
    "normalization": ("group_norm", "layer_norm"),
    "optimizer": ("adam",),
}
VARIANTS = ("unet", "resnet", "point", "all", "channels_last")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--num-points", type=int, default=512)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=VARIANTS)
    args = parser.parse_args(argv)
    args.device = "cpu"
    return args


def make_vgdp(args) -> VGDPPolicy:
    torch.manual_seed(0)
    _, vgdp = policy_speed.make_policies(args, policy_speed.UNETS["cpu"], "DDIM", 10)
    return vgdp


def training_step(policy: VGDPPolicy, data: dict[str, torch.Tensor]):
    """``policy_speed.py``'s step with the optimizer ``lerobot-train`` builds for VGDP (its preset: fused Adam)."""
    optimizer = policy.config.get_optimizer_preset().build(policy.get_optim_params())
    return policy_speed.training_step(policy, data, optimizer=optimizer)


def operator_shares(args) -> dict[str, float]:
    """Self CPU time per operator kind over three eager steps, as fractions of the total."""
    step = training_step(make_vgdp(args), policy_speed.batch(args, args.batch_size))
    step()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(3):
            step()
    totals: dict[str, float] = defaultdict(float)
    for event in prof.key_averages():
        kind = next((k for k, names in OPERATOR_KINDS.items() if any(n in event.key for n in names)), "other")
        totals[kind] += event.self_cpu_time_total
    whole = sum(totals.values())
    return {kind: totals[kind] / whole for kind in (*OPERATOR_KINDS, "other")}


def heavy_modules(policy: VGDPPolicy) -> dict[str, list[torch.nn.Module]]:
    """What a compile could target, by kind: the UNet, the ResNet backbones, the point encoders."""
    modules: dict[str, list[torch.nn.Module]] = {"unet": [policy.model.head.unet], "resnet": [], "point": []}
    for module in policy.model.observation_encoder.modules():
        if isinstance(module, ResNetImageEncoder):
            modules["resnet"].append(module.backbone)
        elif isinstance(module, DP3PointEncoder):
            modules["point"].append(module)
    return modules


def variant_policy(args, variant: str) -> VGDPPolicy:
    vgdp = make_vgdp(args)
    if variant == "channels_last":
        for backbone in heavy_modules(vgdp)["resnet"]:
            backbone.to(memory_format=torch.channels_last)
        return vgdp
    for kind, modules in heavy_modules(vgdp).items():
        if variant in (kind, "all"):
            for module in modules:
                module.compile(mode=vgdp.config.compile_mode)
    return vgdp


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    print(f"# {project_commit()} on {hardware(torch.get_num_threads())}")
    print(f"VGDP train step on cpu, threads={torch.get_num_threads()} image={args.image_size}² "
          f"points={args.num_points} batch={args.batch_size} UNet {policy_speed.UNETS['cpu']} rounds={args.rounds}")
    for kind, share in operator_shares(args).items():
        print(f"  eager step share, {kind:<22} {share * 100:5.1f} %")
    train = policy_speed.batch(args, args.batch_size)
    for variant in args.variants:
        policy_speed.compare(f"VGDP train step, {variant}", ("eager", training_step(make_vgdp(args), train)),
                             (variant, training_step(variant_policy(args, variant), train)), args.rounds, args.device)


if __name__ == "__main__":
    main()
