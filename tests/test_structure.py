"""The package's structure: rooms (first-level subpackages and top-level modules) stacked in floors, every import
running downward or within its room, no import circle, and no room reaching into another's underscored names.
docs/extending.md ("Where a change goes") draws the same floors."""
import ast
from pathlib import Path

import mecanum_twin

PKG = Path(mecanum_twin.__file__).resolve().parent

# Floors, lowest first: a room imports only rooms on lower floors, or within itself.
FLOORS = (
    ("data",),
    ("io",),
    ("compiled",),
    ("model",),
    ("blocks",),
    ("plants",),
    ("sim",),
    ("logs", "recording", "robot"),
    ("live",),
    ("studies",),
    ("cli",),
    ("__init__",),
)
FLOOR = {room: i for i, rooms in enumerate(FLOORS) for room in rooms}


def _modules():
    mods = {}
    for f in PKG.rglob("*.py"):
        parts = ("mecanum_twin",) + f.relative_to(PKG).with_suffix("").parts
        mods[parts[:-1] if parts[-1] == "__init__" else parts] = f
    return mods


def _imports(mods):
    """(importer, imported module, imported names) for every import of the package's own modules, deferred ones
    too."""
    out = []
    for m, f in mods.items():
        package = m if f.name == "__init__.py" else m[:-1]
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                out += [(m, tuple(a.name.split(".")), ()) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = package[: len(package) - (node.level - 1)] if node.level else ()
                t = tuple(base) + tuple(node.module.split(".") if node.module else ())
                for a in node.names:
                    out.append((m, t + (a.name,) if t + (a.name,) in mods else t, (a.name,)))
    return [(m, t, n) for m, t, n in out if t and t[0] == "mecanum_twin"]


def _room(parts):
    return parts[1] if len(parts) > 1 else "__init__"


def _resolve(t, mods):
    while t and t not in mods:
        t = t[:-1]
    return t


def test_every_room_has_a_floor():
    rooms = {_room(m) for m in _modules()}
    assert rooms <= set(FLOOR), f"rooms without a floor: {sorted(rooms - set(FLOOR))}"


def test_imports_run_downward():
    mods = _modules()
    up = [f"{'.'.join(m)} -> {'.'.join(t)}" for m, t, _ in _imports(mods)
          if _room(m) != _room(_resolve(t, mods)) and FLOOR[_room(_resolve(t, mods))] >= FLOOR[_room(m)]]
    assert not up, "imports that run up or sideways:\n" + "\n".join(sorted(set(up)))


def test_no_room_imports_another_rooms_private_names():
    mods = _modules()
    hidden = [f"{'.'.join(m)} imports {'.'.join(t)}.{n[0]}" for m, t, n in _imports(mods)
              if n and n[0].startswith("_") and not n[0].startswith("__") and _room(t) != _room(m)]
    assert not hidden, "\n".join(hidden)


def test_no_import_circle():
    mods = _modules()
    edges = {}
    for m, t, _ in _imports(mods):
        t = _resolve(t, mods)
        if t != m:
            edges.setdefault(m, set()).add(t)
    state, circles = {}, []

    def visit(v, path):
        state[v] = 1
        for w in edges.get(v, ()):
            if state.get(w) == 1:
                circles.append(" -> ".join(".".join(x) for x in path[path.index(w):] + [w]))
            elif w not in state:
                visit(w, path + [w])
        state[v] = 2

    for v in mods:
        if v not in state:
            visit(v, [v])
    assert not circles, "import circles:\n" + "\n".join(circles)
