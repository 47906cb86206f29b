"""Print pip's index configuration as `uv pip install` arguments, one per line (scripts/setup.sh).

pip reads index URLs, find-links and constraint files from its configuration files and PIP_*
variables; uv reads neither. `pip config list` shows both (``global.find-links='/opt/wheels'``,
``:env:.constraint='...'``); each value may hold several entries separated by blanks. The
index strategy is pip's: the best version over every index, not the first index that has one.
"""

from __future__ import annotations

import shlex
import subprocess
import sys

FLAGS = {"index-url": "--index-url", "extra-index-url": "--extra-index-url", "find-links": "--find-links",
         "constraint": "--constraint"}


def uv_args(pip_config_list: str) -> list[str]:
    """`pip config list` text -> uv arguments (each entry once, in order; one default index, the last)."""
    index_url: str | None = None
    entries: list[tuple[str, str]] = []
    for line in pip_config_list.splitlines():
        key, sep, value = line.partition("=")
        name = key.rsplit(".", 1)[-1]
        if not sep or name not in FLAGS or not value.strip():
            continue
        for entry in shlex.split(value)[0].split():
            if name == "index-url":
                index_url = entry
            elif (name, entry) not in entries:
                entries.append((name, entry))
    args = ["--index-strategy", "unsafe-best-match"] + (["--index-url", index_url] if index_url else [])
    return args + [a for name, entry in entries for a in (FLAGS[name], entry)]


def main() -> None:
    listed = subprocess.run([sys.executable, "-m", "pip", "config", "list"], capture_output=True, text=True,
                            check=True).stdout
    print("\n".join(uv_args(listed)))


if __name__ == "__main__":
    main()
