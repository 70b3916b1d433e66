"""The differences between the LeRobot releases the plugin supports (0.6.1 and 0.7.x), in one place.

Everything else the plugin uses has the same name, signature and behaviour in both. Reading the version is light
(package metadata, no import of LeRobot), so the command-line tools can build LeRobot command lines with it.
"""

import functools
import importlib.metadata

from packaging.version import Version


def lerobot_version() -> Version:
    return Version(importlib.metadata.version("lerobot"))


def is_lerobot_07() -> bool:
    return lerobot_version() >= Version("0.7")


def base_config_saves_dtype() -> bool:
    """Whether LeRobot's ``PreTrainedConfig`` has the ``dtype`` field that 0.7 writes into every config.json. Where
    it has not (0.6.1), ``VGDPConfig`` declares it itself, so a checkpoint saved on 0.7 still loads."""
    from dataclasses import fields

    from lerobot.configs.policies import PreTrainedConfig

    return "dtype" in {f.name for f in fields(PreTrainedConfig)}


def no_experiment_tracker() -> list[str]:
    """The ``lerobot-train`` flag that keeps a run off the experiment tracker: 0.6 logs to Weights & Biases when
    asked, 0.7 to Trackio by default (and may push to a Hugging Face Space), and each refuses the other's flag."""
    return ["--trackio.enable=false"] if is_lerobot_07() else ["--wandb.enable=false"]


def install_model_card_section(section) -> None:
    """On 0.7, where the Hub model card is written by ``lerobot.common.train_utils.generate_model_card`` instead of
    the policy's own ``generate_model_card``, appends ``section(config)`` to the card of every VGDP checkpoint.
    On 0.6 the policy's method does it (``modeling_vgdp``); nothing is installed."""
    if not is_lerobot_07():
        return
    from lerobot.common import train_utils

    if getattr(train_utils.generate_model_card, "vgdp_section", False):
        return
    lerobot_card = train_utils.generate_model_card

    @functools.wraps(lerobot_card)
    def generate_model_card(*args, **kwargs):
        card = lerobot_card(*args, **kwargs)
        config = next((value for value in (*args, *kwargs.values()) if getattr(value, "type", None) == "vgdp"), None)
        if config is not None:
            card.text = card.text + section(config)
        return card

    generate_model_card.vgdp_section = True
    train_utils.generate_model_card = generate_model_card


def dynamixel_bus(port: str, motors: dict, baudrate: int):
    """A Dynamixel bus on ``port`` that opens at ``baudrate`` and writes that rate into the servos it sets up
    (``setup_motor``), with no calibration handed to it. 0.7: ``lerobot.motors.SerialMotorsBus`` (rustypot;
    ``DynamixelMotorsBus`` is a deprecated alias there), opening at its ``default_baudrate``. 0.6:
    ``DynamixelMotorsBus`` (the Dynamixel SDK), whose port opens at its port handler's rate instead."""
    if is_lerobot_07():
        from lerobot.motors import SerialMotorsBus

        bus = SerialMotorsBus(port=port, motors=motors, calibration=None)
    else:
        from lerobot.motors.dynamixel import DynamixelMotorsBus

        bus = DynamixelMotorsBus(port=port, motors=motors, calibration=None)
        bus.port_handler.baudrate = baudrate
    bus.default_baudrate = baudrate
    return bus


def metaworld_task_table() -> dict:
    """LeRobot's own Meta-World task table (``metaworld_config.json``: each ``*-v3`` task's language instruction,
    scripted-policy class and difficulty group), which its ``--env.type=metaworld`` reads: under ``lerobot/envs/``
    on 0.6, ``lerobot/sim/integrations/`` on 0.7. Read as JSON, so naming tasks needs neither Meta-World nor MuJoCo."""
    import json
    from importlib.resources import files

    folder = ("sim", "integrations") if is_lerobot_07() else ("envs",)
    return json.loads(files("lerobot").joinpath(*folder, "metaworld_config.json").read_text())
