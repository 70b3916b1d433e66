"""Packed depth (``geometry/packed_depth.py``): uint16 mm ↔ three uint8 channels, exactly, and refused when damaged.

The packed image reaches the server's preprocessor as LeRobot 0.7's remote inference delivers every ``rgb`` feature:
the raw bytes through its codec, then ``PolicyRunner``'s CHW float32 / 255 batch. Both are reproduced here with
LeRobot's own code, so the round trip tested is the one a served checkpoint sees.
"""

import numpy as np
import pytest
import torch

from lerobot_vgdp.geometry.packed_depth import PackedDepthError, UnpackDepthStep, pack_depth, unpack_depth

EDGE_VALUES_MM = np.array([0, 1, 255, 256, 65535], dtype=np.uint16)
DEPTH, PACKED = "observation.images.front_depth", "observation.images.front_depth_packed"


def _frames() -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    every_edge = np.tile(EDGE_VALUES_MM, (4, 3))  # (4, 15): each edge value in several pixels
    random = [rng.integers(0, 65536, (48, 64), dtype=np.uint16) for _ in range(3)]
    sparse = rng.integers(200, 3000, (48, 64), dtype=np.uint16) * (rng.random((48, 64)) > 0.3)  # holes = 0
    return [every_edge, *random, sparse.astype(np.uint16), np.zeros((8, 8), np.uint16)]


def _through_lerobots_codec(packed: np.ndarray, encoding: str) -> np.ndarray:
    """The image as LeRobot 0.7's remote inference codec delivers it with ``--inference.encoding=<encoding>``."""
    pytest.importorskip("lerobot.remote_inference", reason="LeRobot 0.7's remote inference")
    from lerobot.remote_inference.codec import RGBImage, decode_message, encode_message
    from lerobot.transport import Envelope, MessageType

    message = Envelope(MessageType.OBSERVATION, "instance", "session", request_id="request",
                       body={"image": RGBImage(packed, encoding, 90)})
    return decode_message(encode_message(message)).body["image"]


def _as_the_server_receives_it(packed: np.ndarray) -> torch.Tensor:
    """LeRobot 0.7.1's path: raw image codec, then the runner's rgb conversion (CHW, float32 / 255, batch dim)."""
    pytest.importorskip("lerobot.inference", reason="LeRobot 0.7's policy runner")
    from lerobot.inference import ExecutionMode, FeatureSpec, ObservationSnapshot, PolicyCapabilities, PolicyRunner

    received = _through_lerobots_codec(packed, "raw")
    spec = FeatureSpec(PACKED, received.shape, "uint8", kind="rgb", semantics="packed depth")
    runner = PolicyRunner.__new__(PolicyRunner)  # only its batch conversion is used, no policy is needed
    runner.capabilities = PolicyCapabilities((ExecutionMode.CHUNK,), 1, 1, 0.1, (spec,),
                                             FeatureSpec("action", (1,), "float32", semantics="none"))
    runner.max_text_input, runner.robot_type = 100, ""
    return runner._batch(ObservationSnapshot({PACKED: received}, 0.0, ""))[PACKED]


@pytest.mark.parametrize("frame_index", range(6))
def test_depth_survives_packing_bit_exactly(frame_index):
    depth = _frames()[frame_index]
    packed = pack_depth(depth[..., None])
    assert packed.dtype == np.uint8 and packed.shape == (*depth.shape, 3)
    np.testing.assert_array_equal(unpack_depth(packed), depth)
    # The bytes as a local rollout's image conversion hands them over: CHW uint8 with a batch dimension.
    local_batch = torch.from_numpy(packed).permute(2, 0, 1)[None]
    observation = UnpackDepthStep(depth_key=DEPTH).observation({PACKED: local_batch})
    np.testing.assert_array_equal(observation[DEPTH][0, 0].numpy(), depth.astype(np.int32))


@pytest.mark.parametrize("frame_index", range(6))
def test_depth_survives_lerobots_remote_transport_bit_exactly(frame_index):
    depth = _frames()[frame_index]
    observation = UnpackDepthStep(depth_key=DEPTH).observation({PACKED: _as_the_server_receives_it(pack_depth(depth))})
    assert PACKED not in observation and observation[DEPTH].shape == (1, 1, *depth.shape)
    np.testing.assert_array_equal(observation[DEPTH][0, 0].numpy(), depth.astype(np.int32))


def test_the_edge_values_are_each_other_nowhere():
    packed = pack_depth(EDGE_VALUES_MM[None])
    assert packed[0].tolist() == [[0, 0, 0], [0, 1, 255], [0, 255, 255], [1, 0, 255], [255, 255, 255]]


def test_raw_depth_passes_the_step_unchanged():
    depth = torch.randint(0, 4000, (1, 1, 8, 8), dtype=torch.int32)
    assert UnpackDepthStep(depth_key=DEPTH).observation({DEPTH: depth})[DEPTH] is depth


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (torch.zeros(1, 1, 8, 8, dtype=torch.uint8), rf"`{PACKED}` must be a \(B, 3, H, W\) tensor"),
        (torch.zeros(1, 4, 8, 8, dtype=torch.uint8), rf"`{PACKED}` must be a \(B, 3, H, W\) tensor"),
        (np.zeros((8, 8, 3), np.uint8), rf"`{PACKED}` must be a \(B, 3, H, W\) tensor .* got ndarray"),
        (torch.zeros(1, 3, 8, 8, dtype=torch.int32), rf"`{PACKED}`: packed depth must be uint8 .* got int32"),
        (torch.full((1, 3, 8, 8), 0.5), rf"`{PACKED}` holds values that are no whole bytes / 255"),
        (torch.full((1, 3, 8, 8), float("nan")), rf"`{PACKED}` holds values that are no whole bytes / 255"),
    ],
)
def test_a_packed_feature_of_the_wrong_shape_or_dtype_is_refused_by_name(value, match):
    with pytest.raises(PackedDepthError, match=match):
        UnpackDepthStep(depth_key=DEPTH).observation({PACKED: value})


def test_both_forms_at_once_are_refused():
    packed = torch.zeros(1, 3, 8, 8, dtype=torch.uint8)
    with pytest.raises(PackedDepthError, match=f"both `{DEPTH}` and its packed form `{PACKED}`"):
        UnpackDepthStep(depth_key=DEPTH).observation({PACKED: packed, DEPTH: torch.zeros(1, 1, 8, 8)})


def test_a_jpeg_encoded_packed_image_is_refused_not_unpacked():
    """What --inference.encoding=jpeg does to the bytes (LeRobot's own codec), caught before any cloud is built."""
    rng = np.random.default_rng(1)
    depth = (800 + rng.integers(0, 400, (48, 64)) * (rng.random((48, 64)) > 0.1)).astype(np.uint16)
    received = _through_lerobots_codec(pack_depth(depth), "jpeg")
    assert not np.array_equal(received, pack_depth(depth))  # JPEG did change the bytes
    with pytest.raises(PackedDepthError, match=f"`{PACKED}` holds .* keep lerobot-rollout's --inference.encoding=raw"):
        unpack_depth(received, PACKED)


@pytest.mark.parametrize(
    ("damage", "match"),
    [
        (lambda p: p.__setitem__((0, 0, 2), 254), "validity bytes other than 0 and 255"),
        (lambda p: p.__setitem__((0, 0, 2), 0), "depth where the validity byte says there is none"),
        (lambda p: p.__setitem__((0, 1), (0, 0, 255)), "none where it says there is"),
    ],
)
def test_a_damaged_pixel_is_caught(damage, match):
    packed = pack_depth(np.full((4, 4), 1234, np.uint16))
    damage(packed)
    with pytest.raises(PackedDepthError, match=match):
        unpack_depth(packed, PACKED)


@pytest.mark.parametrize(
    ("depth", "match"),
    [(np.ones((4, 4), np.float32), "integer depth map in mm"), (np.full((4, 4), 70000), r"\[0, 65535\] mm"),
     (np.ones((4, 4, 3), np.uint16), r"\(H, W\) or \(H, W, 1\)")],
)
def test_packing_refuses_what_is_no_millimetre_map(depth, match):
    with pytest.raises(PackedDepthError, match=match):
        pack_depth(depth, "front_depth")
