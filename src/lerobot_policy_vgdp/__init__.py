"""The module LeRobot's plugin discovery imports (the distribution ``lerobot_policy_vgdp``): it registers VGDP."""

import lerobot_vgdp

lerobot_vgdp.register()
