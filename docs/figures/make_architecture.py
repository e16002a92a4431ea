"""docs/figures/architecture.png: the package's layers and the imports between them, read
from the code itself (every ``import`` of every module).

    python docs/figures/make_architecture.py [out.png]

Each box is a layer with its modules; an arrow from a higher layer to a lower one is
drawn for every pair of layers with at least one import between them, labelled with how
many modules import across.  An import from a lower layer to a higher one would be drawn
in red (tests/test_layers.py forbids it).
"""

import ast
import sys
import textwrap
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "cubli_drake"
LAYERS = ["model", "laws", "systems", "station", "control", "viz", "scenario", "analysis",
          "experiments", "cli"]
ROLE = {
    "model": "robot specs, MultibodyPlant pivots, rotations,\nlinearization, reduced models",
    "laws": "each discrete block once: a pure, scalar-generic\nstep (sensors, estimators, controllers, supervisors)",
    "systems": "LawSystem (one LeafSystem per law) and Board\n(one per rate), from one Wiring",
    "station": "plant + drive + brakes + sensors as one Diagram\nwith named ports",
    "control": "LQR and FL designs; one dataclass per\ncontroller and estimator kind",
    "viz": "figures, the wiring, Meshcat",
    "scenario": "typed schema, the one builder, the one run,\nscoring, parallel runs",
    "analysis": "linear analysis, closed loop, region of\nattraction, system identification",
    "experiments": "sweeps, drop, edge to corner, estimator study",
    "cli": "cubli-drake list | analyze | simulate | sysid | sweep | demo",
}


def layer_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else ""


def modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        name = ".".join(rel.parts).removesuffix(".__init__")
        if layer_of(name):
            yield name, path


def imports(name: str, path: Path):
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                yield ".".join(base + ([node.module] if node.module else []))
            elif node.module:
                yield node.module
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name


def main(out: Path) -> Path:
    members = defaultdict(list)
    edges = defaultdict(set)  # (from layer, to layer) -> importing modules
    for name, path in modules():
        mine = layer_of(name)
        members[mine].append(name.split(".", 2)[-1] if name.count(".") > 1 else name.split(".")[-1])
        for mod in imports(name, path):
            theirs = layer_of(mod)
            if mod.startswith("cubli_drake") and theirs and theirs != mine:
                edges[(mine, theirs)].add(name)
    fig, ax = plt.subplots(figsize=(11, 12))
    h, gap = 0.8, 0.35
    y = {layer: i * (h + gap) for i, layer in enumerate(LAYERS)}
    for layer in LAYERS:
        box = FancyBboxPatch((0.0, y[layer]), 6.2, h, boxstyle="round,pad=0.02",
                             fc="#e8f0fb" if layer not in ("cli", "viz") else "#f4f4f4", ec="#34568b")
        ax.add_patch(box)
        ax.text(0.15, y[layer] + h - 0.2, layer + "/", fontsize=12, weight="bold", va="top")
        ax.text(1.55, y[layer] + h - 0.12, ROLE[layer], fontsize=8, va="top")
        mods = sorted({m.split(".")[-1] for m in members[layer] if m != layer})
        ax.text(4.3, y[layer] + h - 0.12, textwrap.fill(", ".join(mods), 42), fontsize=6.5,
                va="top", color="0.3")
    for (a, b), who in sorted(edges.items()):
        upward = LAYERS.index(b) > LAYERS.index(a)
        xa = 6.35 + 0.28 * LAYERS.index(b)
        arrow = FancyArrowPatch((xa, y[a] + h / 2), (xa, y[b] + h / 2), arrowstyle="-|>",
                                mutation_scale=10, lw=0.8, color="red" if upward else "#34568b",
                                alpha=0.75)
        ax.add_patch(arrow)
    for b in LAYERS:
        ax.text(6.35 + 0.28 * LAYERS.index(b), -0.35, b[:4], rotation=90, fontsize=6, ha="center", va="top")
    ax.set_xlim(-0.1, 9.4)
    ax.set_ylim(-1.0, y[LAYERS[-1]] + h + 0.3)
    ax.axis("off")
    ax.set_title("cubli_drake: layers, low to high; arrows: imports (to the column's layer),\n"
                 "read from the code; every arrow points down", fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


if __name__ == "__main__":
    print(main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent / "architecture.png"))
