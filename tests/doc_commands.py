"""The commands the documentation shows, collected from the pages themselves (README.md and every
docs/*.md), so that a command is covered the day it is written.

A fenced block marked `sh`, `bash` or `shell` is a script that runs from the clone (cwd = the clone,
the running Python's environment first on PATH), in order within its page, with `set -e`:

- a line with placeholders (`[--option ...]`, `a|b`, `...`, an upper-case word such as NAME, DIR,
  PATH, S, N) is a synopsis: not run, but its command and every option it names must exist
  (checked against the command line's parser);
- `pip install ...` (the set-up, which .ci/run does) and `python -m pytest ...` (the test suite,
  which CI runs as its own job) are left out of a chain (`pip install -e . && CMD` runs CMD);
- the line before a block may carry a marker, an HTML comment the rendered page does not show:
  `<!-- doc-test: skip REASON -->`     not run here (e.g. socketcan hardware, `sudo ip link`);
  `<!-- doc-test: synopsis -->`        every line is a synopsis;
  `<!-- doc-test: ci CMD ARGS; ... -->` the harness's `CMD` commands of the block run with ARGS
                                        appended (a documented smaller option: `--limit 6`,
                                        `--duration 3`), and `(exit N)` in the marker: the block
                                        ends with status N (a shortened run misses its targets).
  `<!-- doc-test: synopsis all -->`    ... and it shows every command of the command line.
An inline command (`python -m test_harness ...` or `vehicle4wd ...` in backticks) is checked like a
synopsis line. A block that backgrounds a process (`&`) or uses sudo must carry a marker.

`python tests/doc_commands.py PAGE...` prints the scripts the pages' blocks run (.ci/wheel_test
runs the README's from the wheel in an empty folder).
"""
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHELLS = ("sh", "bash", "shell")
MARKER = re.compile(r"<!--\s*doc-test:\s*(.*?)\s*-->")
HARNESS = (("python", "-m", "test_harness"), ("vehicle4wd",))
PLACEHOLDER = re.compile(r"\[-|\.\.\.|\S\|\S")          # [--option ...], ..., a|b
WORD_PLACEHOLDER = re.compile(r"^[A-Z][A-Z0-9_]*(\.\w+)?$")        # NAME, DIR, S, OLD.fmu (harness arguments)
LEFT_OUT = (re.compile(r"^pip install\b"), re.compile(r"^python -m pytest\b"))


@dataclass
class Block:
    page: str
    line: int                        # of the opening fence
    text: str
    marker: str = ""
    lines: list = field(default_factory=list)     # logical lines (continuations joined)

    @property
    def id(self):
        return f"{self.page}:{self.line}"

    @property
    def skip(self):
        m = re.match(r"skip\b\s*(.*)", self.marker)
        return (m.group(1) or "marked skip") if m else None

    @property
    def expected_status(self):
        m = re.search(r"\(exit (\d+)", self.marker)
        return int(m.group(1)) if m else 0

    def ci_args(self):
        """{harness command: [args appended]} of a `ci` marker."""
        m = re.match(r"ci\s+(.*?)\s*(\(exit.*)?$", self.marker)
        if not m:
            return {}
        out = {}
        for part in m.group(1).split(";"):
            words = shlex.split(part)
            if words:
                out[words[0]] = words[1:]
        return out


def pages(root=ROOT):
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def logical_lines(text):
    """Lines of a block with backslash continuations joined and here-documents kept whole."""
    out, pending, heredoc = [], "", None
    for raw in text.splitlines():
        if heredoc is not None:
            out[-1] += "\n" + raw
            if raw.strip() == heredoc:
                heredoc = None
            continue
        line = pending + raw
        if line.rstrip().endswith("\\"):
            pending = line.rstrip()[:-1] + " "
            continue
        pending = ""
        if line.strip():
            out.append(line)
            m = re.search(r"<<-?\s*'?(\w+)'?", line)
            if m:
                heredoc = m.group(1)
    return out


def strip_comment(line):
    """The line without a trailing `# comment` (outside quotes)."""
    quote = None
    for i, c in enumerate(line):
        if c in "'\"" and quote in (None, c):
            quote = None if quote == c else c
        elif c == "#" and quote is None and (i == 0 or line[i - 1].isspace()):
            return line[:i].rstrip()
    return line.rstrip()


def collect(root=ROOT):
    """Every shell block of the pages, with its marker and its logical lines."""
    blocks = []
    for path in pages(root):
        text = path.read_text()
        for m in re.finditer(r"^```(\w*)[^\n]*\n(.*?)^```", text, flags=re.S | re.M):
            if m.group(1) not in SHELLS:
                continue
            before = text[:m.start()].rstrip().splitlines()
            marker = MARKER.search(before[-1]) if before else None
            block = Block(str(path.relative_to(root)), text[:m.start()].count("\n") + 1, m.group(2),
                          marker.group(1) if marker else "")
            block.lines = logical_lines(block.text)
            blocks.append(block)
    return blocks


def inline_commands(root=ROOT):
    """[(page:line, command)] of the harness commands shown inline (in backticks)."""
    found = []
    for path in pages(root):
        for n, line in enumerate(path.read_text().splitlines(), 1):
            for span in re.findall(r"`([^`]+)`", line):
                if harness_args(span.split()):
                    found.append((f"{path.relative_to(root)}:{n}", span))
    return found


def synopsis_lines(block):
    """The block's synopsis lines, a line opening with `[` joined to the one before."""
    out = []
    for line in block.lines:
        if not is_synopsis(line, block):
            continue
        if out and line.lstrip().startswith("["):
            out[-1] += " " + line.strip()
        else:
            out.append(line)
    return out


def harness_args(words):
    """The arguments after `python -m test_harness` / `vehicle4wd` (None: not a harness command)."""
    for prefix in HARNESS:
        if tuple(words[:len(prefix)]) == prefix:
            return list(words[len(prefix):])
    return None


def segments(line):
    """The commands of a line split at `&&`, `||`, `;` and `|` outside quotes and $(...), as
    [command, separator, command, ...]."""
    out, start, quote, depth, i = [], 0, None, 0, 0
    while i < len(line):
        c = line[i]
        if quote:
            quote = None if c == quote else quote
        elif c in "'\"":
            quote = c
        elif line.startswith("$(", i):
            depth += 1
        elif c == ")" and depth:
            depth -= 1
        elif depth == 0:
            sep = next((t for t in ("&&", "||", ";", "|") if line.startswith(t, i)), None)
            if sep:
                out += [line[start:i], sep]
                start = i + len(sep)
                i += len(sep)
                continue
        i += 1
    return out + [line[start:]]


def has_placeholder(line):
    """A synopsis line: [--option ...], a|b, ..., or an upper-case word as a harness argument."""
    line = strip_comment(line)
    if PLACEHOLDER.search(line):
        return True
    args = harness_args(line.split())
    return bool(args) and any(WORD_PLACEHOLDER.match(a) for a in args)


def is_synopsis(line, block):
    return block.marker.startswith("synopsis") or ("\n" not in line and has_placeholder(line))


def script(block):
    """The bash script a block runs as (synopsis lines and left-out commands removed, the `ci`
    arguments appended), or None when nothing of it runs."""
    ci = block.ci_args()
    lines = []
    for line in block.lines:
        if is_synopsis(line, block):
            continue
        if "\n" in line:                       # a here-document: as written
            lines.append(line)
            continue
        parts, kept = segments(strip_comment(line)), []
        for i in range(0, len(parts), 2):
            cmd = parts[i].strip()
            if not cmd or any(p.match(cmd) for p in LEFT_OUT):
                continue
            args = harness_args(cmd.split())
            if args and args[0] in ci:
                cmd += " " + " ".join(shlex.quote(a) for a in ci[args[0]])
            if kept and i > 0:
                kept.append(parts[i - 1].strip())
            kept.append(cmd)
        if kept:
            lines.append(" ".join(kept))
    return "\n".join(lines) if lines else None


def synopsis_problems(line, parser):
    """What a synopsis line names that the command line does not have ([] if all exist)."""
    words = strip_comment(line).replace("|", " ").replace("[", " ").replace("]", " ").split()
    args = harness_args(words)
    if args is None:
        return []
    sub = parser._subparsers._group_actions[0].choices
    if not args or args[0] not in sub:
        return [f"no command {args[0] if args else ''!r} (commands: {', '.join(sub)})"]
    known = {opt for action in sub[args[0]]._actions for opt in action.option_strings}
    if not known:             # a command that hands its arguments to another program (`rt`): it exists
        return []
    return [f"{args[0]}: no option {w}" for w in args if w.startswith("--") and w.split("=")[0] not in known]


if __name__ == "__main__":
    import sys

    for block in collect():
        if block.page in sys.argv[1:] and not block.skip and script(block):
            print(f"# {block.id}\n{script(block)}")
