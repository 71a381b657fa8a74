"""The picture of the code: arrows run one way, cli -> planner -> controller, fields, and every
room may use the shared base; the base imports no room; no module imports another's private
name. Read from the source with ast, not from the running modules."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROOMS = {"fieldplan.controller": ROOT / "controller", "fieldplan.fields": ROOT / "fields",
         "fieldplan.planner": ROOT / "planner"}
#: What each part may import of the others.
MAY_USE = {"base": set(), "fieldplan.controller": {"base"}, "fieldplan.fields": {"base"},
           "fieldplan.planner": {"base", "fieldplan.controller", "fieldplan.fields"},
           "cli": {"base", "fieldplan.controller", "fieldplan.fields", "fieldplan.planner", "cli"}}
CLI = {"fieldplan.cli", "fieldplan.options", "fieldplan.serving"}


def _modules():
    for f in sorted((ROOT / "fieldplan").glob("*.py")):
        name = f"fieldplan.{f.stem}"
        if f.stem != "__init__" and not f.is_symlink():
            yield name, f, "cli" if name in CLI else "base"
    yield "fieldplan.cli", ROOT / "cli.py", "cli"
    for room, folder in ROOMS.items():
        for f in sorted(folder.glob("*.py")):
            yield (room if f.stem == "__init__" else f"{room}.{f.stem}"), f, room


def _part(module):
    if module in CLI:
        return "cli"
    for room in ROOMS:
        if module == room or module.startswith(room + "."):
            return room
    return "base"


def _imports(name, path):
    """(imported module, imported names) of every fieldplan import of a file, relative ones resolved."""
    pkg = name if path.stem == "__init__" else name.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod == "fieldplan" or mod.startswith("fieldplan."):
                yield mod, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("fieldplan"):
                    yield a.name, []


def test_arrows_run_one_way_and_no_private_name_crosses_a_module():
    wrong, private = [], []
    known = {n for n, _, _ in _modules()} | set(ROOMS)
    for name, path, part in _modules():
        for mod, names in _imports(name, path):
            target = _part(mod)
            targets = [(mod, target)]
            if mod == "fieldplan":                  # a room or module by name, the base's names, or the API
                targets = [(f"fieldplan.{n}", _part(f"fieldplan.{n}") if f"fieldplan.{n}" in known else "cli")
                           for n in names if n not in ("__version__", "FieldplanError")]
            wrong += [f"{name} -> {m}" for m, t in targets if t != part and t not in MAY_USE[part]]
            private += [f"{name} imports {mod}.{n}" for n in names if n.startswith("_") and n != "__version__"]
    assert wrong == []
    assert private == []


def test_every_module_is_seen():
    names = [n for n, _, _ in _modules()]
    assert len(names) > 60 and "fieldplan.planner.survey" in names and "fieldplan.options" in names
