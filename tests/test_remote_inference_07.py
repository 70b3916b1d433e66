"""LeRobot 0.7's remote inference cannot carry a depth map yet, which is why the plugin serves through 0.6's async
inference only (docs/real_robot.md, section 11). This test fails once LeRobot lifts that limit, so the docs and
`vgdp-policy-server` can move to 0.7's server then."""

import pytest

from lerobot_vgdp.lerobot_compat import is_lerobot_07

if not is_lerobot_07():
    pytest.skip("LeRobot 0.7's remote inference", allow_module_level=True)
from lerobot.rollout import context  # noqa: E402


def test_the_remote_rollout_refuses_a_depth_map_feature():
    depth = {"dtype": "video", "shape": [64, 64, 1], "names": ["height", "width", "channels"],
             "info": {"is_depth_map": True}}
    with pytest.raises(ValueError, match="RGB features need HWC uint8 with three channels"):
        context._feature_spec("observation.images.front_depth", depth, "depth in mm")
    rgb = {"dtype": "video", "shape": [64, 64, 3], "names": ["height", "width", "channels"]}
    assert context._feature_spec("observation.images.front", rgb, "rgb").kind == "rgb"
