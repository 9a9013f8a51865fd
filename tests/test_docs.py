"""The README and docs/ stay true: links resolve, every ``tacbpm-*`` flag they show exists, the README stays
short, and the two commands CI runs from it (``.ci/run``) do not change by accident.

No simulation: the flags are checked against each command's ``--help``, produced in-process once per command.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import io
import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
MAX_README_LINES = 200

# The first two ```bash blocks of README.md, which .ci/run extracts and runs verbatim on a clean clone. Change
# them here and in the README together, on purpose.
CI_SETUP = (
    "(command -v chromium >/dev/null || (apt-get update -qq && apt-get install -y -qq chromium) >/dev/null 2>&1"
    " || true) && python3 -m venv .venv && . .venv/bin/activate && pip install torch==2.13.0"
    ' && pip install -e ".[dev]" && export WARP_CACHE_PATH=$PWD/.cache/warp && tacbpm-pipeline --preset tiny'
    " && python tools/zoo.py eval --episodes 32 --num-envs 32 --out runs/zoo\n"
)
CI_TESTS = ". .venv/bin/activate && export WARP_CACHE_PATH=$PWD/.cache/warp && python -m pytest\n"

FENCE_RE = re.compile(r"^```[^\n]*\n(.*?)^```[ \t]*$", re.S | re.M)
INLINE_RE = re.compile(r"`([^`]+)`")
LINK_RE = re.compile(r"!?\[(?:[^\]]*)\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FLAG_RE = re.compile(r"(?<![\w-])--[A-Za-z0-9][\w.-]*")
STOP_RE = re.compile(r"&&|\|\||\||;|(?:^|\s)#")


# ----------------------------------------------------------------------------------------------- commands


def scripts() -> dict[str, str]:
    """``[project.scripts]`` of pyproject.toml: command -> ``module:function``."""
    text = (ROOT / "pyproject.toml").read_text()
    section = re.search(r"^\[project\.scripts\]\n(.*?)(?:^\[|\Z)", text, re.S | re.M)
    assert section, "pyproject.toml has no [project.scripts]"
    return dict(re.findall(r'^([\w-]+)\s*=\s*"([^"]+)"', section.group(1), re.M))


SCRIPTS = scripts()
# `python -m tacbpm.cli.train` / `torchrun ... -m tacbpm.cli.train` are the same command as tacbpm-train.
MODULES = {ep.split(":")[0]: cmd for cmd, ep in SCRIPTS.items() if ep.endswith(":main")}
COMMAND_RE = re.compile(
    r"(?<![\w./-])(?:(" + "|".join(map(re.escape, SCRIPTS)) + r")|-m\s+(" + "|".join(map(re.escape, MODULES)) + r"))"
    r"(?![\w-])"
)


@functools.cache
def help_text(command: str) -> str:
    """``command --help`` (stdout and stderr), from its entry point in this process."""
    module, function = SCRIPTS[command].split(":")
    main = getattr(importlib.import_module(module), function)
    out, saved = io.StringIO(), os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "120"
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out), pytest.raises(SystemExit) as done:
            main(["--help"])
    finally:
        if saved is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = saved
    assert done.value.code in (0, None), f"{command} --help exited with {done.value.code}:\n{out.getvalue()}"
    assert "--help" in out.getvalue(), f"{command} --help printed no help:\n{out.getvalue()[-2000:]}"
    return out.getvalue()


@functools.cache
def help_flags(command: str) -> tuple[frozenset[str], frozenset[str]]:
    """The flags ``command --help`` lists, and the groups that may hold flags it does not list.

    Such a group is a tyro subcommand slot (``[ENV.TACTILE.TAXELS]`` in the usage line, ``env.tactile.taxels:``
    choices: its flags appear once it is chosen) or a flag that a preset may turn into a section of its own (a
    reward term given as ``{weight: ..., params: ...}``: ``--env.reward.object-rot-dist-inv.weight``).
    """
    text = help_text(command)
    flags = set()
    for line in text.splitlines():
        for cell in re.split(r"[│|]", line):  # tyro may lay its option panels side by side
            for item in cell.strip().split(", "):  # "-h, --help", "--progress, --no-progress"
                if not re.match(r"--?[A-Za-z]", item):
                    break
                flags.add(item.split()[0].split("=")[0])
    open_groups = {g.lower() for g in re.findall(r"\[([A-Z][A-Z0-9._-]*)\]", text)}
    open_groups |= set(re.findall(r"(?<![\w.-])([a-z][\w.-]*):[a-z]", text))
    open_groups |= {f[2:] for f in flags}
    return frozenset(flags), frozenset(open_groups)


def flag_known(command: str, flag: str) -> bool:
    """``flag`` is listed by ``command --help``, or is ``--group.name`` of a group that may hold more flags."""
    flags, open_groups = help_flags(command)
    if flag in flags:
        return True
    group = flag[2:].rpartition(".")[0]
    return bool(group) and group in open_groups


# ----------------------------------------------------------------------------------------------- checks


def code_commands(text: str) -> list[str]:
    """The shell lines of ``text``'s code: each line of a fenced block (``\\`` continuations joined), and each
    inline code span (line breaks inside it read as spaces)."""
    lines = []
    for block in FENCE_RE.findall(text):
        lines += block.replace("\\\n", " ").splitlines()
    prose = FENCE_RE.sub("", text)
    lines += [span.replace("\n", " ") for span in INLINE_RE.findall(prose)]
    return lines


def command_flags(line: str) -> list[tuple[str, str]]:
    """``(command, flag)`` for every ``--flag`` that follows a ``tacbpm-*`` command on ``line``, up to the next
    ``&&``, ``|``, ``;``, comment or command."""
    found = []
    matches = list(COMMAND_RE.finditer(line))
    for i, match in enumerate(matches):
        command = match.group(1) or MODULES[match.group(2)]
        end = matches[i + 1].start() if i + 1 < len(matches) else len(line)
        rest = line[match.end() : end]
        stop = STOP_RE.search(rest)
        rest = rest[: stop.start()] if stop else rest
        found += [(command, flag.rstrip(".-")) for flag in FLAG_RE.findall(rest)]
    return found


def unknown_flags(text: str) -> list[str]:
    """``command --flag`` for each flag that ``text`` shows after a command whose ``--help`` does not know it."""
    bad = []
    for line in code_commands(text):
        for command, flag in command_flags(line):
            if not flag_known(command, flag):
                bad.append(f"{command} {flag}  (in: {line.strip()[:160]})")
    return bad


def slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    text = re.sub(r"[`*_]{1,2}(?=\S)|(?<=\S)[`*_]{1,2}", "", heading.strip()).lower()
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", text)
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(text: str) -> set[str]:
    """The anchors of ``text``'s headings (a repeated heading gets ``-1``, ``-2``, ... as on GitHub)."""
    seen: dict[str, int] = {}
    out = set()
    for heading in re.findall(r"^#{1,6}\s+(.+?)\s*#*\s*$", FENCE_RE.sub("", text), re.M):
        base = slug(heading)
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def dead_links(text: str, base: Path) -> list[str]:
    """The relative links and images of ``text`` (a Markdown file in folder ``base``) whose file, or whose
    ``#anchor`` in a Markdown file, does not exist. Web and mail links are not followed."""
    prose = INLINE_RE.sub("", FENCE_RE.sub("", text))
    bad = []
    for target in LINK_RE.findall(prose):
        if re.match(r"[a-z][a-z0-9+.-]*:", target, re.I):  # http:, https:, mailto:, ...
            continue
        path, _, anchor = target.partition("#")
        file = (base / path).resolve() if path else None
        if file is not None and not file.exists():
            bad.append(f"{target}  (no {file.relative_to(ROOT) if file.is_relative_to(ROOT) else file})")
            continue
        if anchor:
            page = text if file is None else file.read_text() if file.suffix == ".md" else None
            if page is not None and anchor not in anchors(page):
                bad.append(f"{target}  (no heading with anchor #{anchor})")
    return bad


# ----------------------------------------------------------------------------------------------- tests


def test_the_readme_is_short():
    lines = README.read_text().count("\n")
    assert lines <= MAX_README_LINES, f"README.md has {lines} lines; move reference text into docs/"


def test_the_readme_starts_with_the_two_commands_ci_runs():
    text = README.read_text()
    blocks = re.findall(r"```bash\n(.*?)```", text, flags=re.S)  # as .ci/run reads them
    assert blocks[:2] == [CI_SETUP, CI_TESTS], "the first two ```bash blocks of README.md are what .ci/run runs"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page):
    assert dead_links(page.read_text(), page.parent) == []


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_flag_shown_exists(page):
    assert unknown_flags(page.read_text()) == []


def test_every_docs_page_is_linked_from_the_readme():
    linked = {(ROOT / target.partition("#")[0]).resolve() for target in LINK_RE.findall(README.read_text())}
    assert [p.name for p in PAGES[1:] if p.resolve() not in linked] == []


def test_the_checks_find_a_dead_link_and_a_made_up_flag(tmp_path):
    (tmp_path / "there.md").write_text("# A page\n\n## Its part\n")
    planted = (
        "# Planted\n\n"
        "[fine](there.md), [fine too](there.md#its-part), [web](https://example.com/x), [here](#planted),\n"
        "[dead](no/such/page.md), [dead anchor](there.md#no-such-part), ![dead image](nothing.png)\n\n"
        "```bash\n"
        "tacbpm-train --no-such-flag --num-envs 8 && tacbpm-eval --checkpoint a.pt --objects x  # --not-checked\n"
        "```\n\n"
        "Also `tacbpm-play --replay r.mcap --made-up-too` and `tacbpm-train --agent.learning-rat 1e-4`, while\n"
        "`tacbpm-train --env.tactile.taxels.rows 8 --env.reward.goal-reached.weight 5` take open groups.\n"
    )
    links = dead_links(planted, tmp_path)
    assert [b.split()[0] for b in links] == ["no/such/page.md", "there.md#no-such-part", "nothing.png"]
    flags = [" ".join(b.split()[:2]) for b in unknown_flags(planted)]
    assert flags == ["tacbpm-train --no-such-flag", "tacbpm-play --made-up-too", "tacbpm-train --agent.learning-rat"]


@pytest.mark.parametrize("command", sorted(SCRIPTS))
def test_usage_names_the_command_not_the_interpreter_path(command):
    """Was: ``usage: /path/to/venv/bin/tacbpm-train ...`` (argparse's default program name is argv[0])."""
    assert re.search(rf"usage: {re.escape(command)}\b", help_text(command)), help_text(command)[:300]
