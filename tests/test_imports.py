"""No import circle anywhere in the project: the import graph of every module of its packages
(vehicle4wd, vehicle4wd_fmi_access, vehicle4wd_loader, parking_controller, the slave scripts,
vehicle4wd_build, test_harness), read from the sources (every `import` and `from ... import`,
at module level or inside a function), has no cycle. A package's __init__ counts as the module of
the package: a submodule importing a name of its own package's __init__ that imports the
submodule back is a circle (as `sil/realtime.py`'s `from . import ENGINES` was)."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {                    # import name -> source folder
    "vehicle4wd": ROOT / "fmu_src" / "vehicle4wd",
    "vehicle4wd_fmi_access": ROOT / "fmu_src" / "vehicle4wd_fmi_access",
    "vehicle4wd_loader": ROOT / "fmu_src" / "vehicle4wd_loader",
    "parking_controller": ROOT / "fmu_src" / "parking_controller",
    "vehicle4wd_build": ROOT / "vehicle4wd_build",
    "test_harness": ROOT / "test_harness",
}
SCRIPTS = sorted((ROOT / "fmu_src").glob("*.py"))      # the slave scripts, top-level modules


def modules(packages=PACKAGES, scripts=SCRIPTS):
    """{module name: (path, is a package __init__)} of every Python file of the packages."""
    found = {p.stem: (p, False) for p in scripts}
    for name, folder in packages.items():
        for path in sorted(folder.rglob("*.py")):
            if "__pycache__" in path.parts:
                continue
            parts = [name, *path.relative_to(folder).with_suffix("").parts]
            is_init = parts[-1] == "__init__"
            found[".".join(parts[:-1] if is_init else parts)] = (path, is_init)
    return found


def imports_of(name, path, is_init, known):
    """The project modules the module `name` imports (every import statement in it)."""
    package = name if is_init else name.rpartition(".")[0]
    targets = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            bases = [(a.name, ()) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(base + ([node.module] if node.module else []))
            else:
                base = node.module
            bases = [(base, [a.name for a in node.names])]
        else:
            continue
        for base, names in bases:
            # `import a.b.c` imports a, a.b and a.b.c; the deepest one known stands for them
            hits = [m for m in known if base == m or base.startswith(m + ".")]
            submodules = [f"{base}.{n}" for n in names if f"{base}.{n}" in known]
            targets.update(submodules)
            if hits and len(submodules) < len(names):     # names of the module itself, not submodules
                targets.add(max(hits, key=len))
            elif hits and not names:
                targets.add(max(hits, key=len))
    targets.discard(name)
    return targets


def import_graph(packages=PACKAGES, scripts=SCRIPTS):
    known = modules(packages, scripts)
    return {name: imports_of(name, path, is_init, known) for name, (path, is_init) in known.items()}


def circles(graph):
    """Every cycle found by a depth-first search, as a list of module names (first = last)."""
    found, state, stack = [], {}, []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == "open":
                found.append(stack[stack.index(n):] + [n])
            elif n not in state:
                visit(n)
        stack.pop()
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m)
    return found


def test_the_project_has_no_import_circle():
    graph = import_graph()
    assert len(graph) > 60, "the project's modules were not found"
    assert "test_harness.hil.bridge" in graph["test_harness.hil"]      # the graph is read right
    found = circles(graph)
    assert not found, "import circles:\n" + "\n".join(" -> ".join(c) for c in found)


def test_a_circle_is_found(tmp_path):
    """The check finds the circles the harness had: a package __init__ and a submodule importing
    a name of it (from inside a function), and two modules importing each other."""
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("from .realtime import run\nENGINES = {}\n")
    (pkg / "realtime.py").write_text("def run():\n    from . import ENGINES\n    return ENGINES\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "a.py").write_text("import pkg.sub.b\n")
    (pkg / "sub" / "b.py").write_text("def f():\n    from .a import g\n")
    (pkg / "fine.py").write_text("from . import realtime\nfrom .sub import a\n")
    found = {tuple(c) for c in circles(import_graph({"pkg": pkg}, []))}
    assert found == {("pkg", "pkg.realtime", "pkg"), ("pkg.sub.a", "pkg.sub.b", "pkg.sub.a")}
