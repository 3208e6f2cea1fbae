"""The flight stack's imports go one way: mission ← offboard/px4 ← record/publish/report ←
commands ← cli, and no product module imports the simulated autopilot (flightstack.testing).

Read from the source (every ``import`` and ``from ... import``, also inside functions), so a
lazy import cannot hide a back edge."""

import ast
import pathlib

import flightstack

ROOT = pathlib.Path(flightstack.__file__).parent

#: layer of each part (a lower number may not import a higher one; equal numbers apart from
#: "offboard" and "px4", which are independent of each other, may import each other)
LAYERS = {
    "exitcodes": 0,
    "mission": 1,
    "offboard": 2,
    "px4": 2,
    "record": 3,
    "publish": 3,
    "report": 4,
    "commands": 5,
    "cli": 6,
}


def part(module: str) -> str | None:
    """The part of a ``flightstack.…`` module name (None for other packages)."""
    bits = module.split(".")
    if bits[0] != "flightstack" or len(bits) < 2:
        return None
    return bits[1]


def imports(path: pathlib.Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
            found += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return found


def product_files():
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        if rel.parts[0] == "testing" or rel.name == "__init__.py" and len(rel.parts) == 1:
            continue
        yield path, rel.parts[0].removesuffix(".py")


def test_every_part_has_a_layer():
    parts = {rel for _, rel in product_files()}
    assert parts == set(LAYERS), f"parts without a layer: {parts - set(LAYERS)}"


def test_imports_go_one_way():
    bad = []
    for path, own in product_files():
        for line, name in imports(path):
            other = part(name)
            if other is None or other == own or other not in LAYERS | {"testing": 0}:
                continue
            if other == "testing":
                bad.append(f"{path}:{line}: imports the simulated autopilot ({name})")
            elif LAYERS[other] > LAYERS[own] or {own, other} == {"offboard", "px4"}:
                bad.append(f"{path}:{line}: {own} imports {name} ({other} is above it)")
    assert not bad, "\n".join(bad)


def test_the_mission_layer_uses_neither_mavsdk_nor_files():
    for path in sorted((ROOT / "mission").glob("*.py")):
        names = {n for _, n in imports(path)}
        assert not any(n.split(".")[0] in {"mavsdk", "pymavlink", "asyncio"} for n in names), path
        text = path.read_text()
        assert "open(" not in text and "write_text" not in text and "read_text" not in text, path
