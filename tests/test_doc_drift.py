"""The docs name only what exists: every ``--flag`` in README.md and docs/*.md is a flag of the
command it is used with, and every ``pp.NAME`` / ``md2.NAME`` / ``scd.NAME`` is a public name."""

import re
from pathlib import Path

import pytest

import plnet_plugin as pp
from plnet_plugin import cli
from plnet_plugin.adapters import monodepth2 as md2
from plnet_plugin.adapters import sc_depth as scd

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: flags of other programs that the docs name, with the program
OTHER_TOOLS = {
    "--nproc_per_node": "torchrun",
    "--nnodes": "torchrun",
    **{flag: "a Monodepth2 checkout's options.py" for flag in (
        "--batch_size", "--num_workers", "--no_cuda", "--weights_init", "--min_depth", "--max_depth", "--log_dir",
        "--model_name", "--frame_ids", "--load_weights_folder", "--predictive_mask", "--num_epochs",
        "--log_frequency", "--learning_rate")},
    "--dataset_name": "an SC-Depth checkout's config.py",
    "--model_version": "an SC-Depth checkout's config.py",
}
#: module prefixes of the docs' examples -> their public names
MODULES = {"pp": set(pp.__all__), "md2": set(md2.__all__), "scd": set(scd.__all__)}

COMMAND = re.compile(r"(?:^|[\s`(])(?:\S*/)?(?:plnet|-m plnet_plugin)\s+(" + "|".join(cli.COMMANDS) + r")\b([^`\n#|;&]*)")
SCRIPT = re.compile(r"python\s+((?:benchmarks|examples)/\w+\.py)\b([^`\n#|;&]*)")
FLAG = re.compile(r"(?<![\w-])--[a-zA-Z][\w-]*")
NAME = re.compile(r"(?<![\w.])(" + "|".join(MODULES) + r")\.([A-Za-z_]\w*)")


def command_flags() -> dict[str, set[str]]:
    """The flags of each ``plnet`` sub-command, from its real parser."""
    return {name: {flag for action in cli.command_parser(name)._actions for flag in action.option_strings}
            for name in cli.COMMANDS}


def contexts(text: str) -> list[str]:
    """The lines of a Markdown text in which a command can stand: each line of a code block (with
    backslash continuations joined) and each prose paragraph as one line."""
    out = []
    for number, part in enumerate(re.split(r"^```.*$", text, flags=re.M)):
        if number % 2:
            out.extend(part.replace("\\\n", " ").splitlines())
        else:
            out.extend(" ".join(paragraph.split()) for paragraph in part.split("\n\n"))
    return out


def drift(text: str, flags: dict[str, set[str]]) -> list[str]:
    """What ``text`` names that does not exist."""
    known = set().union(*flags.values())
    problems = []
    for line in contexts(text):
        taken = []
        for match in COMMAND.finditer(line):
            command = match.group(1)
            problems += [f"plnet {command} {flag}" for flag in FLAG.findall(match.group(2)) if flag not in flags[command]]
            taken.append(match.span(2))
        for match in SCRIPT.finditer(line):
            source = (ROOT / match.group(1)).read_text() if (ROOT / match.group(1)).is_file() else ""
            problems += [f"python {match.group(1)} {flag}" for flag in FLAG.findall(match.group(2))
                         if f'"{flag}"' not in source]
            taken.append(match.span(2))
        for match in FLAG.finditer(line):
            flag = match.group(0)
            if not any(start <= match.start() < end for start, end in taken) and flag not in known | set(OTHER_TOOLS):
                problems.append(f"{flag} (no command has it)")
        problems += [f"{module}.{name}" for module, name in NAME.findall(line) if name not in MODULES[module]]
    return problems


@pytest.fixture(scope="module")
def flags():
    return command_flags()


@pytest.mark.parametrize("doc", DOCS, ids=lambda path: path.name)
def test_the_docs_name_only_flags_and_names_that_exist(doc, flags):
    assert drift(doc.read_text(), flags) == []


@pytest.mark.parametrize("text, problem", [
    ("```bash\nplnet train --steps 10 --no-such-flag 3\n```", "plnet train --no-such-flag"),
    ("Run `plnet eval --checkpoint C --steps 3`.", "plnet eval --steps"),
    ("```bash\nplnet demo --out d \\\n    --workers 2\n```", "plnet demo --workers"),
    ("The old flag `--no-such-flag` is gone.", "--no-such-flag (no command has it)"),
    ("`python benchmarks/bench_sampling.py --no-such-flag`", "python benchmarks/bench_sampling.py --no-such-flag"),
    ("`pp.no_such_function(x)`", "pp.no_such_function"),
    ("`scd.NoSuchModule()`", "scd.NoSuchModule"),
])
def test_a_doc_that_names_a_removed_flag_or_name_fails(text, problem, flags):
    assert drift(text, flags) == [problem]
