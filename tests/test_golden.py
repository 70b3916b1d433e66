"""No-behaviour-change guard: fixed-seed numbers and the checkpoint format of every shipped observation encoder.

For each encoder (VGDP and its fusion ablations, the RGB, RGB-D and point-cloud baselines) on the small test config:
the training losses of a few SGD steps and the first action `select_action` returns must match
``tests/data/golden/<name>.json``, and a checkpoint as ``save_pretrained`` wrote it (``<name>_checkpoint.json``:
its config.json and its weights' keys, shapes and dtypes) must still load. A refactor that means to change nothing
thus proves it. After an intended change, rewrite the files with ``VGDP_WRITE_GOLDEN=1 python -m pytest
tests/test_golden.py`` and say why in the commit (a changed checkpoint manifest means old checkpoints break).
"""

import json
import os
import tempfile
from pathlib import Path

import lerobot
import pytest
import torch
from policy_helpers import online_frame, small_config, training_batch
from safetensors.torch import load_file, save_file

from lerobot_vgdp.geometry.atomic_io import write_bytes_atomically
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy

GOLDEN = Path(__file__).parent / "data" / "golden"
WRITE = os.environ.get("VGDP_WRITE_GOLDEN") == "1"
WRITE_COMMAND = "VGDP_WRITE_GOLDEN=1 python -m pytest tests/test_golden.py"

# Every registered (encoder, fusion) pair; the file name is the key.
ENCODERS = {
    "vgdp": {"encoder": "vgdp", "fusion": "cross_attention"},
    "vgdp_concat": {"encoder": "vgdp", "fusion": "concat"},
    "vgdp_early": {"encoder": "vgdp", "fusion": "early"},
    "rgb": {"encoder": "rgb"},
    "rgbd": {"encoder": "rgbd"},
    "pointcloud": {"encoder": "pointcloud"},
}
STEPS = 3
BATCH_SIZE = 8  # 24 per-sample modality-dropout draws: each VGDP run drops each branch it may drop at least once
# Plain SGD, not the policy's Adam preset: Adam's first steps move every weight by about ±lr whatever the size of its
# gradient, so a gradient that is rounding noise flips sign with a kernel's summation order. Measured with oneDNN off
# (another convolution kernel, as on another CPU): Adam moved the rgbd third loss by 3.5e-5 relative and the action by
# 1.1e-2, SGD by 1.5e-6 and 1.6e-3. lr=0.01 still moves the second and third losses by 4e-3 to 8e-2 relative to lr=0,
# so what the gradients are is in them.
SGD_LR = 0.01
# Measured drift of these numbers (CPU, one thread): none between LeRobot 0.6.1 / torch 2.11 and LeRobot 0.7.1 /
# torch 2.14 (identical bits). What another CPU's kernels or thread count could do was measured by proxy, with oneDNN
# off and with every initial weight scaled by 1 ± 2^-23 (one float32 rounding): at most 2.7e-6 relative on a loss
# (vgdp_early, third step; the first step's forward-only loss 2.4e-7) and 1.6e-3 on an action (rgbd; 1e-5 to 1e-4
# for most encoders). The tolerances are about ten times that. The losses are the fine check: the absent-RGB
# embedding's init std 0.02 → 0.021 in fusion.py moved vgdp's third loss by 1.6e-4 relative, five times the
# tolerance. The action is a coarser check of the inference path (EMA weights, DDIM sampling, action queue).
LOSS_TOLERANCE = {"rtol": 3e-5, "atol": 0.0}
ACTION_TOLERANCE = {"rtol": 0.0, "atol": 2e-2}  # actions lie in [-1, 1] (clip_sample)


def golden_numbers(overrides: dict) -> dict:
    """The losses of STEPS SGD steps (each followed by the EMA update, as in LeRobot's trainer) and the first action
    of the EMA model after `reset()`, all from fixed seeds."""
    torch.manual_seed(0)  # the weights and the training-randomness seed
    policy = VGDPPolicy(small_config(**overrides)).train()
    batch = training_batch(policy.config, batch_size=BATCH_SIZE, seed=0)
    optimizer = torch.optim.SGD(policy.get_optim_params(), lr=SGD_LR)
    losses = []
    for _ in range(STEPS):
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        policy.update()
        losses.append(loss.item())
    policy.eval()
    policy.reset()
    torch.manual_seed(0)  # the diffusion noise of the sampled chunk
    action = policy.select_action(online_frame(batch))
    return {"overrides": overrides, "batch_size": BATCH_SIZE, "steps": STEPS, "sgd_lr": SGD_LR, "losses": losses,
            "action": action.tolist()}


def checkpoint_manifest(overrides: dict) -> dict:
    """What `save_pretrained` writes for the small config: config.json and key → [shape, dtype] of the weights."""
    torch.manual_seed(0)
    with tempfile.TemporaryDirectory() as folder:
        VGDPPolicy(small_config(**overrides)).save_pretrained(folder)
        config = json.loads((Path(folder) / "config.json").read_text())
        weights = load_file(Path(folder) / "model.safetensors")
    state_dict = {key: [list(t.shape), str(t.dtype).removeprefix("torch.")] for key, t in weights.items()}
    return {"config": dict(sorted(config.items())), "state_dict": state_dict}


def to_json(value, indent: int = 0) -> str:
    """JSON with one entry per line and short lists inline, so that a diff of a rewritten file names the key."""
    flat = json.dumps(value)
    if not isinstance(value, dict | list) or not value or (isinstance(value, list) and len(flat) <= 100):
        return flat
    pad = " " * (indent + 1)
    if isinstance(value, dict):
        items = [f"{pad}{json.dumps(key)}: {to_json(item, indent + 1)}" for key, item in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + " " * indent + "}"
    return "[\n" + ",\n".join(pad + to_json(item, indent + 1) for item in value) + "\n" + " " * indent + "]"


def read_golden(name: str) -> dict:
    path = GOLDEN / f"{name}.json"
    if not path.is_file():
        pytest.fail(f"The golden file tests/data/golden/{name}.json is missing; write it with `{WRITE_COMMAND}`.")
    return json.loads(path.read_text())


def golden_or_rewrite(name: str, actual: dict) -> dict:
    """The committed golden content of ``name``; with VGDP_WRITE_GOLDEN=1 ``actual`` replaces it and the test skips."""
    if WRITE:
        actual = {**actual, "written_with": {"lerobot": lerobot.__version__, "torch": torch.__version__}}
        write_bytes_atomically(GOLDEN / f"{name}.json", (to_json(actual) + "\n").encode())
        pytest.skip(f"VGDP_WRITE_GOLDEN=1: rewrote tests/data/golden/{name}.json (review its diff, then commit it)")
    return read_golden(name)


def checkpoint_config(policy: VGDPPolicy, folder: Path) -> dict:
    """config.json as ``policy`` saves it now."""
    policy.save_pretrained(folder)
    return json.loads((folder / "config.json").read_text())


@pytest.mark.parametrize("name", ENCODERS)
def test_fixed_seed_losses_and_action_are_unchanged(name):
    actual = golden_numbers(ENCODERS[name])
    expected = golden_or_rewrite(name, actual)
    hint = f"{name}: %s differ from tests/data/golden/{name}.json; if the change is intended, run `{WRITE_COMMAND}`"
    settings = ("overrides", "batch_size", "steps", "sgd_lr")
    assert {k: actual[k] for k in settings} == {k: expected.get(k) for k in settings}, hint % "settings"
    for quantity, tolerance in (("losses", LOSS_TOLERANCE), ("action", ACTION_TOLERANCE)):
        torch.testing.assert_close(torch.tensor(actual[quantity]), torch.tensor(expected[quantity]), **tolerance,
                                   msg=lambda detail, q=quantity: f"{hint % q}.\n{detail}")


@pytest.mark.parametrize("name", ENCODERS)
def test_saved_weights_keep_the_keys_and_shapes_of_the_manifest(name):
    actual = checkpoint_manifest(ENCODERS[name])
    expected = golden_or_rewrite(f"{name}_checkpoint", actual)["state_dict"]
    current = actual["state_dict"]
    problems = [f"  {key}: in old checkpoints, gone now (renamed or removed?)" for key in expected
                if key not in current]
    problems += [f"  {key}: new, old checkpoints lack it" for key in current if key not in expected]
    problems += [f"  {key}: old {expected[key]}, now {current[key]}" for key in expected
                 if key in current and current[key] != expected[key]]
    assert not problems, (f"{name}: the saved weights differ from tests/data/golden/{name}_checkpoint.json, so "
                          "checkpoints saved before no longer load:\n" + "\n".join(problems))


@pytest.mark.parametrize("name", ENCODERS)
def test_a_checkpoint_of_the_manifest_loads(name, tmp_path):
    """A folder as an older release saved it (the manifest's config.json, weights of its keys, shapes and dtypes)
    loads into the current policy: a renamed or removed config field, key or shape is an error here."""
    manifest = read_golden(f"{name}_checkpoint")
    (tmp_path / "config.json").write_text(json.dumps(manifest["config"]))
    generator = torch.Generator().manual_seed(0)
    weights = {key: (torch.randn(shape, generator=generator) * 0.02).to(getattr(torch, dtype))
               for key, (shape, dtype) in manifest["state_dict"].items()}
    save_file(weights, tmp_path / "model.safetensors")
    # strict: LeRobot's default only logs missing and unexpected keys, and would act with fresh weights for them.
    policy = VGDPPolicy.from_pretrained(tmp_path, strict=True)
    loaded = policy.state_dict()
    for key, tensor in weights.items():
        torch.testing.assert_close(loaded[key], tensor, rtol=0, atol=0, msg=f"{name}: {key} did not load as saved")
    resaved = checkpoint_config(policy, tmp_path / "resaved")
    resaved["pretrained_path"] = None  # LeRobot 0.7's loader records where the checkpoint came from
    changed = {key: (value, resaved.get(key)) for key, value in manifest["config"].items() if resaved.get(key) != value}
    assert not changed, f"{name}: config fields read back otherwise than saved (saved, now): {changed}"
