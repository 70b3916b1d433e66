"""benchmarks/cpu_compute.py: its variants change what they name and nothing else, and its shares add up."""

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import cpu_compute  # noqa: E402

TINY = ["--image-size=32", "--num-points=64", "--batch-size=2", "--rounds=1"]


def compiled(module: torch.nn.Module) -> bool:
    return module._compiled_call_impl is not None


def compiled_names(policy) -> list[str]:
    """The modules of the trained model that are compiled, by name."""
    return sorted(name for name, module in policy.model.named_modules() if compiled(module))


@pytest.mark.parametrize("variant", ["unet", "resnet", "point", "all"])
def test_each_compile_variant_compiles_only_the_modules_it_names(variant):
    policy = cpu_compute.variant_policy(cpu_compute.parse_args(TINY), variant)
    named = {id(module): name for name, module in policy.model.named_modules()}
    expected = [named[id(module)] for kind, modules in cpu_compute.heavy_modules(policy).items()
                if variant in (kind, "all") for module in modules]
    assert expected and compiled_names(policy) == sorted(expected)


def test_the_unet_variant_is_what_compile_model_compiles():
    args = cpu_compute.parse_args(TINY)
    _, policy = cpu_compute.policy_speed.make_policies(args, cpu_compute.policy_speed.UNETS["cpu"], "DDIM", 10,
                                                       compile_model=True)
    assert compiled_names(policy) == compiled_names(cpu_compute.variant_policy(args, "unet")) == ["head.unet"]


def test_channels_last_variant_changes_only_the_resnet_layout_and_starts_from_the_eager_weights():
    args = cpu_compute.parse_args(TINY)
    eager, channels_last = cpu_compute.make_vgdp(args), cpu_compute.variant_policy(args, "channels_last")
    conv = cpu_compute.heavy_modules(channels_last)["resnet"][0].conv1.weight
    assert conv.is_contiguous(memory_format=torch.channels_last) and not conv.is_contiguous()
    for (name, a), b in zip(eager.state_dict().items(), channels_last.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, msg=name)
    assert compiled_names(channels_last) == []


def test_operator_shares_cover_the_whole_step_with_convolutions_and_the_optimizer_in_it():
    shares = cpu_compute.operator_shares(cpu_compute.parse_args(TINY))
    assert list(shares) == [*cpu_compute.OPERATOR_KINDS, "other"]
    assert sum(shares.values()) == pytest.approx(1.0)
    for kind in ("convolution backward", "convolution forward", "matrix products", "optimizer"):
        assert shares[kind] > 0, (kind, shares)
