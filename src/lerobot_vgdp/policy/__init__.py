"""The ``vgdp`` policy: config, model and processors, laid out as LeRobot's factory looks them up.

``from lerobot_vgdp.policy import VGDPConfig, VGDPPolicy, make_vgdp_pre_post_processors`` as in LeRobot's policy
packages; the model and processor modules load on first use, so that importing the plugin (every LeRobot CLI
does) or the study tools does not load the network code.
"""

import importlib

_EXPORTS = {
    "VGDPConfig": "lerobot_vgdp.policy.configuration_vgdp",
    "VGDPPolicy": "lerobot_vgdp.policy.modeling_vgdp",
    "make_vgdp_pre_post_processors": "lerobot_vgdp.policy.processor_vgdp",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
