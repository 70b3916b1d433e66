"""The plugin's config errors reach LeRobot's command line.

The plugin's configs check their values when they are built (``VGDPConfig.__post_init__``: "'fusion' must be one of
['cross_attention', 'concat', 'early'], got 'bogus'."). LeRobot parses ``--policy.*`` with draccus, whose
``decode_dataclass`` turns any ``ValueError`` of a constructor into "Couldn't instantiate class VGDPConfig using the
given arguments." and keeps the message only as the exception's cause, which ``lerobot-train`` (one line through
``parser.wrap``), ``lerobot-eval`` and ``lerobot-rollout`` (``--policy.path`` overrides) never print.
:func:`install_config_error_messages` wraps ``decode_dataclass`` so that, for the plugin's own config classes only,
that error carries the cause's message as a draccus ``DecodingError``, which ``parser.wrap`` prints as
``error: ...``. Every other class decodes and fails exactly as before.
"""

import functools

from draccus.parsers import decoding
from draccus.utils import DecodingError, ParsingError

PLUGIN_PACKAGE = "lerobot_vgdp"


def _is_plugin_config(cls) -> bool:
    return getattr(cls, "__module__", "").partition(".")[0] == PLUGIN_PACKAGE


def install_config_error_messages() -> None:
    """Makes draccus report a plugin config's own ``ValueError`` message (idempotent)."""
    decode_dataclass = decoding.decode_dataclass
    if getattr(decode_dataclass, "keeps_plugin_messages", False):
        return

    @functools.wraps(decode_dataclass)
    def decode_dataclass_keeping_plugin_messages(cls, d, path=()):
        try:
            return decode_dataclass(cls, d, path)
        except ParsingError as error:
            cause = error.__cause__
            if isinstance(error, DecodingError) or not isinstance(cause, ValueError) or not _is_plugin_config(cls):
                raise
            raise DecodingError(path, f"{cls.__name__}: {cause}") from cause

    decode_dataclass_keeping_plugin_messages.keeps_plugin_messages = True
    decoding.decode_dataclass = decode_dataclass_keeping_plugin_messages
