"""The shell commands the README and docs/ document, as argv lists (tests/test_docs_commands.py parses them,
tests/test_fresh_shell.py runs the simulated ones)."""

import re
import shlex
from pathlib import Path

from lerobot_vgdp.configs import training_configs

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def documented_commands() -> list[tuple[str, list[str]]]:
    """(page, argv) of every command line of every ```bash block, continuation lines joined, comments dropped."""
    commands = []
    for page in PAGES:
        for block in re.findall(r"```bash\n(.*?)```", page.read_text(), re.S):
            for line in re.sub(r"\\\n\s*", " ", block).splitlines():
                argv = shlex.split(expand_substitutions(line), comments=True)
                while argv and re.fullmatch(r"[A-Z_]+=\S*", argv[0]):  # VAR=value prefixes
                    argv = argv[1:]
                if argv:
                    commands.append((page.name, argv))
    return commands


def expand_substitutions(line: str) -> str:
    """The shell's ``$(...)`` of the docs: a shipped config's path, ``which``, and the node rank."""
    line = re.sub(r"\$\(vgdp-configs path (\w+)\)", lambda m: str(training_configs()[m[1]]), line)
    return re.sub(r"\$\(which ([\w-]+)\)", r"\1", line).replace("$NODE_RANK", "0")
