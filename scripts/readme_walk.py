"""The README's walk, run as written in a fresh clone of the repository.

Usage: python scripts/readme_walk.py [--repo DIR] [--readme README.md] [--keep] [--only N]

Every ```sh block of the README runs, command by command and in order, except a block right after a
``<!-- readme_walk: skip ... -->`` line (the set-up, which the walk assumes). The repository is cloned
(its committed HEAD) into a temporary directory and the commands run from the clone's root, with
``tofnav`` on PATH running the clone's package with this interpreter.

A command contradicts the README, and the walk stops there with exit 1, when:
- it exits with another code than the README gives it (0, or N where its comment says ``# exit N:``);
- it prints a traceback;
- it exits 0 and an output it names (``-o``, ``--csv``, ``--report``, ``> FILE``) does not exist;
- it exits non-zero as the README says, but not with one ``tofnav: error:`` line on stderr.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

SKIP = "<!-- readme_walk: skip"
EXPECTED_EXIT = re.compile(r"#\s*exit (\d+):")
HEREDOC = re.compile(r"<<-?\s*'?\"?(\w+)'?\"?")
OUTPUT_FLAGS = ("-o", "--output", "--csv", "--report")


@dataclass(frozen=True)
class Command:
    """One command of the walk: its shell text (comments dropped), the exit code the README gives it."""

    text: str
    expected_exit: int
    line: int

    def outputs(self) -> list[str]:
        """The paths the command says it writes."""
        first_line = self.text.splitlines()[0]
        try:
            words = shlex.split(first_line, comments=True)
        except ValueError:
            return []
        found = [words[k + 1] for k, word in enumerate(words[:-1]) if word in OUTPUT_FLAGS]
        found += [words[k + 1] for k, word in enumerate(words[:-1]) if word == ">"]
        return found


def _strip_comment(line: str) -> str:
    """The line without a trailing ``# comment`` (outside quotes)."""
    quote = None
    for k, char in enumerate(line):
        if quote:
            quote = None if char == quote else quote
        elif char in "'\"":
            quote = char
        elif char == "#" and (k == 0 or line[k - 1].isspace()):
            return line[:k].rstrip()
    return line.rstrip()


def walk_commands(readme: str) -> list[Command]:
    """The commands of every ```sh block that is not marked to be skipped, in order."""
    commands: list[Command] = []
    lines = readme.splitlines()
    k = 0
    while k < len(lines):
        if lines[k].strip() != "```sh":
            k += 1
            continue
        skip = k > 0 and lines[k - 1].strip().startswith(SKIP)
        k += 1
        while k < len(lines) and lines[k].strip() != "```":
            line, number = lines[k], k + 1
            k += 1
            if skip or not line.strip() or line.lstrip().startswith("#"):
                continue
            expected = EXPECTED_EXIT.search(line)
            text = _strip_comment(line)
            while text.endswith("\\") and k < len(lines):
                text = text[:-1].rstrip() + " " + _strip_comment(lines[k]).strip()
                k += 1
            heredoc = HEREDOC.search(text)
            if heredoc is not None:
                body = []
                while k < len(lines) and lines[k] != heredoc.group(1):
                    body.append(lines[k])
                    k += 1
                k += 1
                text = "\n".join([text, *body, heredoc.group(1)])
            commands.append(Command(text, int(expected.group(1)) if expected else 0, number))
        k += 1
    return commands


def contradiction(command: Command, code: int, stdout: str, stderr: str, root: Path) -> str | None:
    """What the command's run contradicts in the README, or None."""
    if "Traceback (most recent call last)" in stdout + stderr:
        return "printed a traceback"
    if code != command.expected_exit:
        return f"exit {code}, the README gives {command.expected_exit}"
    if code == 0:
        missing = [path for path in command.outputs() if not (root / path).exists()]
        return f"exit 0 but no {', '.join(missing)}" if missing else None
    errors = [line for line in stderr.splitlines() if line.startswith("tofnav: error:")]
    return None if len(errors) == 1 else f"exit {code} with {len(errors)} error lines instead of one"


def _tofnav_on_path(directory: Path, clone: Path) -> dict[str, str]:
    shim = directory / "tofnav"
    shim.write_text(f'#!/bin/sh\nexec {shlex.quote(sys.executable)} -m tofnav_cli "$@"\n')
    shim.chmod(0o755)
    env = dict(os.environ)
    env["PATH"] = f"{directory}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = str(clone)
    env.pop("TOFNAV_DATASETS", None)
    return env


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repo", type=Path, default=Path(__file__).resolve().parents[1], help="repository to clone")
    parser.add_argument("--readme", default="README.md", help="the README inside the clone")
    parser.add_argument("--keep", action="store_true", help="keep the clone (its path is printed)")
    parser.add_argument("--only", type=int, default=None, help="run only the first N commands")
    args = parser.parse_args(argv)

    scratch = Path(tempfile.mkdtemp(prefix="readme-walk-"))
    clone = scratch / "clone"
    subprocess.run(["git", "clone", "--quiet", str(args.repo), str(clone)], check=True)
    (scratch / "bin").mkdir()
    env = _tofnav_on_path(scratch / "bin", clone)
    commands = walk_commands((clone / args.readme).read_text())[: args.only]
    print(f"{len(commands)} commands of {args.readme}, in {clone}", flush=True)
    started = time.monotonic()
    failed = None
    for command in commands:
        t0 = time.monotonic()
        run = subprocess.run(
            ["bash", "-c", command.text], cwd=clone, env=env, capture_output=True, text=True, check=False
        )
        problem = contradiction(command, run.returncode, run.stdout, run.stderr, clone)
        first = command.text.splitlines()[0]
        print(f"{'ok  ' if problem is None else 'FAIL'} {time.monotonic() - t0:7.1f} s  line {command.line}: {first}")
        if problem is not None:
            print(f"  {problem}\n--- stdout\n{run.stdout}--- stderr\n{run.stderr}", flush=True)
            failed = command
            break
    print(f"{'failed' if failed else 'passed'}: {time.monotonic() - started:.0f} s")
    if not args.keep and failed is None:
        shutil.rmtree(scratch, ignore_errors=True)
    else:
        print(f"kept: {scratch}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
