"""The ``vgdp-*`` console commands, one module each.

``--help`` never imports torch, LeRobot or MuJoCo (importing them takes 10-20 s on a loaded 2-core machine): the
argparse commands import their heavy modules after parsing, and the draccus ones (whose flags are typed by
LeRobot's config classes, which import torch) print their docstring and their config's ``Args`` read from source.
"""

import ast
import importlib
import sys
from pathlib import Path

HELP_FLAGS = ("-h", "--help")
PACKAGE_ROOT = Path(__file__).resolve().parent.parent
# The module LeRobot's plugin discovery (``register_third_party_plugins``) imports: the distribution's name.
PLUGIN_MODULE = "lerobot_policy_vgdp"


def register_plugin() -> None:
    """Makes the plugin's LeRobot types known (``--policy.type=vgdp``, its processor steps, ``--env.type=vgdp_franka``,
    ``--robot.type=franka``, the RGB-D cameras, ``--teleop.type=gello``) the way LeRobot's own commands do: by
    importing :data:`PLUGIN_MODULE`, which calls :func:`lerobot_vgdp.register`. Every ``vgdp-*`` command that parses
    or loads those types calls this first, so it works from a fresh shell and never depends on what another module
    imported before it."""
    importlib.import_module(PLUGIN_MODULE)


def help_requested(argv: list[str]) -> bool:
    return any(arg in HELP_FLAGS for arg in argv)


def config_args_section(source: Path, class_name: str) -> str:
    """The docstring of ``class_name`` in ``source``, read with ``ast`` so nothing is imported."""
    tree = ast.parse(source.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef) and node.name == class_name:
            return ast.get_docstring(node) or ""
    raise LookupError(f"{source} defines no class {class_name!r}")


def print_light_help(prog: str, usage: str, config_source: str | None = None, config_class: str | None = None,
                     file=None) -> None:
    """``usage`` (a module docstring), then the flags documented in ``config_class`` of ``config_source`` (a path
    inside the ``lerobot_vgdp`` package), each as ``--name``."""
    out = file or sys.stdout
    print(f"usage: {prog} [flags]\n\n{usage.strip()}", file=out)
    if config_source and config_class:
        section = config_args_section(PACKAGE_ROOT / config_source, config_class)
        _, _, args = section.partition("Args:")
        print("\nflags:", file=out)
        for line in args.strip("\n").splitlines():
            stripped = line.strip()
            name, colon, text = stripped.partition(":")
            is_flag = colon and line.startswith(" " * 4) and not line.startswith(" " * 8) and name.isidentifier()
            print(f"  --{name}:{text}" if is_flag else f"      {stripped}", file=out)
