"""The package's layers, read from its own imports: no module imports from a higher layer,
and no module reaches into another's private names."""

import ast
from pathlib import Path

import cubli_drake

PACKAGE = Path(cubli_drake.__file__).parent
# Low to high (docs/architecture.md).
LAYERS = ["model", "laws", "systems", "station", "control", "viz", "scenario", "analysis",
          "experiments", "cli"]


def _layer(module: str) -> int:
    """The layer of ``cubli_drake.<layer>...`` (or of ``cubli_drake.cli``)."""
    parts = module.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS else -1


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        name = ".".join(rel.parts)
        if name.endswith(".__init__"):
            name = name[: -len(".__init__")]
        if name in ("cubli_drake", "cubli_drake.__main__"):
            continue  # the package's re-exports and entry point sit above every layer
        yield name, path


def _imports(name: str, path: Path):
    """(imported module, imported names, line) of every import in the file, relative
    imports resolved."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, [], node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            yield mod, [a.name for a in node.names], node.lineno


def test_no_module_imports_from_a_higher_layer():
    found = []
    modules = list(_modules())
    assert len(modules) > 40
    for name, path in modules:
        mine = _layer(name)
        assert mine >= 0, f"{name} is in no layer of {LAYERS}"
        for mod, names, line in _imports(name, path):
            if not mod.startswith("cubli_drake"):
                continue
            targets = [mod] + [f"{mod}.{n}" for n in names if mod == "cubli_drake"]
            for target in targets:
                theirs = _layer(target)
                if theirs > mine:
                    found.append(f"{path.relative_to(PACKAGE.parent)}:{line} ({LAYERS[mine]}) "
                                 f"imports {target} ({LAYERS[theirs]})")
    assert not found, "\n".join(found)


def test_no_module_imports_another_modules_private_names():
    found = []
    for name, path in _modules():
        for mod, names, line in _imports(name, path):
            if not mod.startswith("cubli_drake") or mod == name:
                continue
            for n in names:
                if n.startswith("_") and not (n.startswith("__") and n.endswith("__")):
                    found.append(f"{path.relative_to(PACKAGE.parent)}:{line} imports {mod}.{n}")
    assert not found, "\n".join(found)
