"""The wiring picture of a built scenario: every system in its group, every connection.

``wiring_graph(sd)`` reads a ``ScenarioDiagram`` (``build``) into a
``cubli_drake.viz.wiring.WiringGraph``; ``write_wiring_svg(sd, path)`` draws it.  The
subdiagrams (the station) are opened, so a box is a leaf system and an arrow a
connection of the Diagram (``connection_map``, through the subdiagrams' exported
ports).

The groups come from the diagram, not from a list of names.  Each law (a ``LawSystem``,
or one law on a ``Board``) and each other leaf system gets one role:

- plant: the station's MultibodyPlant (and SceneGraph), and whatever else in the
  station acts on the plant without being commanded (the hand, the disturbances);
- actuators: in the station, on a path from one of its input ports (the commands) to
  the plant (the brake servos, the drive, the motors);
- sensors: the rest of the station from which an output port of the station is
  reached without passing through the plant (the IMUs, their error laws, the encoders);
- estimator, controller, supervisor: the firmware laws outside the station, by their
  place in the builder's firmware order (``ScenarioDiagram.wiring``) relative to the
  controller law (``ScenarioDiagram.controller``): before it (filters, estimator,
  wheel observer), it, after it (jump or catch supervisor, excitation); other systems
  outside the station that command it (a brake schedule, motors off) are supervisors;
- logging: what reaches neither the station nor a law (the logger, Meshcat).

A system running laws of several roles (a board, ``form="board"``) is drawn once, in a
group named after all of them (``estimator + controller + supervisor``); with
``form="laws"`` every law is its own box in its own role, the picture of paper 000
Fig. 11.
"""

from collections import defaultdict
from pathlib import Path
from typing import Dict, List, Set, Tuple

from pydrake.systems.framework import Diagram, InputPortIndex, OutputPortIndex

from ..viz.wiring import Edge, Node, WiringGraph, write_svg
from .builder import ScenarioDiagram

ROLES = ("sensors", "estimator", "controller", "supervisor", "actuators", "plant", "logging")


def _kind(system) -> str:
    laws = getattr(system, "laws", None)
    if laws is not None:
        if len(laws) == 1 and laws[0].name == system.get_name():
            return type(laws[0]).__name__
        return "board: " + ", ".join(law.name for law in laws)
    return type(system).__name__.split("_\U0001d4e3")[0]  # MultibodyPlant_𝓣float𝓤 -> MultibodyPlant


def _leaves(diagram: Diagram, prefix: str = "") -> Dict[str, object]:
    """{path: leaf system} below ``diagram`` (a subdiagram's leaves as "sub/leaf")."""
    out = {}
    for s in diagram.GetSystems():
        path = prefix + s.get_name()
        if isinstance(s, Diagram):
            out.update(_leaves(s, path + "/"))
        else:
            out[path] = s
    return out


class _Resolver:
    """A leaf's path, and a subdiagram port traced to the leaf ports behind it."""

    def __init__(self, root: Diagram):
        self.root = root
        self.path = {}  # system pathname -> path below the root
        self._index(root, "")

    def _index(self, diagram, prefix):
        for s in diagram.GetSystems():
            self.path[s.GetSystemPathname()] = prefix + s.get_name()
            if isinstance(s, Diagram):
                self._index(s, prefix + s.get_name() + "/")

    def source(self, system, index) -> Tuple[str, object, int]:
        while isinstance(system, Diagram):
            system, index = system.get_output_port_locator(OutputPortIndex(index))
        return self.path[system.GetSystemPathname()], system, index

    def sinks(self, system, index) -> List[Tuple[str, object, int]]:
        if isinstance(system, Diagram):
            return [leaf for sub, i in system.GetInputPortLocators(InputPortIndex(index)) for leaf in self.sinks(sub, i)]
        return [(self.path[system.GetSystemPathname()], system, index)]

    def connections(self, diagram=None):
        """Every connection, leaf output port -> leaf input port."""
        diagram = diagram or self.root
        for (dst, i), (src, o) in diagram.connection_map().items():
            s_path, s_sys, s_idx = self.source(src, o)
            for d_path, d_sys, d_idx in self.sinks(dst, i):
                yield s_path, s_sys, s_idx, d_path, d_sys, d_idx
        for s in diagram.GetSystems():
            if isinstance(s, Diagram):
                yield from self.connections(s)


def _reach(links, starts, allowed, stop=()) -> Set[tuple]:
    """The nodes of ``allowed`` reached from ``starts`` along ``links`` (node -> next
    nodes), not going on from a node of ``stop``."""
    seen, todo = set(), list(starts)
    while todo:
        n = todo.pop()
        if n in seen or n not in allowed:
            continue
        seen.add(n)
        if n not in stop:
            todo.extend(links.get(n, ()))
    return seen


def wiring_graph(sd: ScenarioDiagram) -> WiringGraph:
    """The picture's graph of ``sd`` (module docstring)."""
    root = sd.diagram
    res = _Resolver(root)
    leaves = _leaves(root)
    station = sd.station.diagram
    st = res.path[station.GetSystemPathname()] + "/"
    blocks = {("station", b.law.name): b for b in sd.station.wiring.blocks}
    blocks.update({("firmware", b.law.name): b for b in sd.wiring.blocks})

    def scope(path):
        return "station" if path.startswith(st) else "firmware"

    # The graph of laws and plain systems: a law is ("law", scope, name).
    def out_node(path, system, index):
        laws = getattr(system, "laws", None)
        if laws is None:
            return ("sys", path)
        return ("law", scope(path), system.exported[index].rpartition(".")[0])

    def in_nodes(path, system, index):
        laws = getattr(system, "laws", None)
        if laws is None:
            return [("sys", path)]
        if len(laws) == 1:
            return [("law", scope(path), laws[0].name)]
        src = system.external_inputs[index]
        return [("law", scope(path), law.name) for law in laws
                if src in blocks[(scope(path), law.name)].inputs.values()]

    succ: Dict[tuple, Set[tuple]] = defaultdict(set)
    node_path: Dict[tuple, str] = {}
    for path, system in leaves.items():
        laws = getattr(system, "laws", None)
        if laws is None:
            node_path[("sys", path)] = path
            continue
        names = {law.name for law in laws}
        for law in laws:
            node_path[("law", scope(path), law.name)] = path
            for src in blocks[(scope(path), law.name)].inputs.values():
                a = src.rpartition(".")[0]
                if len(laws) > 1 and a in names:  # a connection inside the board
                    succ[("law", scope(path), a)].add(("law", scope(path), law.name))
    edges = []
    for s_path, s_sys, s_idx, d_path, d_sys, d_idx in res.connections():
        edges.append(Edge(s_path, s_sys.get_output_port(s_idx).get_name(),
                          d_path, d_sys.get_input_port(d_idx).get_name()))
        for d in in_nodes(d_path, d_sys, d_idx):
            succ[out_node(s_path, s_sys, s_idx)].add(d)

    pred: Dict[tuple, Set[tuple]] = defaultdict(set)
    for a, bs in list(succ.items()):
        for b in bs:
            pred[b].add(a)

    def reach(starts, allowed, stop=()):
        return _reach(succ, starts, allowed, stop)

    def reach_back(starts, allowed, stop=()):
        return _reach(pred, starts, allowed, stop)

    role: Dict[tuple, str] = {}
    inside = {n for n, p in node_path.items() if p.startswith(st)}
    cube = sd.station.cube
    plants = {res.path[s.GetSystemPathname()] for s in
              ([cube.plant] + ([cube.scene_graph] if cube.has_scene_graph else []))}
    plant_nodes = {("sys", p) for p in plants}
    station_in = [n for i in range(station.num_input_ports())
                  for p, s, k in res.sinks(station, i) for n in in_nodes(p, s, k)]
    station_out = [out_node(*res.source(station, i)) for i in range(station.num_output_ports())]
    actuators = (reach(station_in, inside, stop=plant_nodes) & reach_back(plant_nodes, inside)) - plant_nodes
    sensors = reach_back(station_out, inside - actuators, stop=plant_nodes) - plant_nodes - actuators
    for n in inside:
        role[n] = "actuators" if n in actuators else "sensors" if n in sensors else "plant"
    order = [b.law.name for b in sd.wiring.blocks]
    c = order.index(sd.controller.name) if sd.controller is not None else len(order)
    everything = set(node_path)
    commanded = set(station_in) | {n for n in everything - inside if n[0] == "law"}
    for n in everything - inside:
        if n[0] == "law":
            k = order.index(n[2])
            role[n] = "estimator" if k < c else "controller" if k == c else "supervisor"
        else:
            role[n] = "supervisor" if reach(succ.get(n, ()), everything) & commanded else "logging"

    roles_of: Dict[str, Set[str]] = defaultdict(set)
    for n, p in node_path.items():
        roles_of[p].add(role[n])
    groups = []
    nodes = []
    for path, system in leaves.items():
        group = " + ".join(r for r in ROLES if r in roles_of[path])
        if group not in groups:
            groups.append(group)
        nodes.append(Node(path, system.get_name(), _kind(system), group,
                          [system.get_input_port(i).get_name() for i in range(system.num_input_ports())],
                          [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]))
    rank = {r: i for i, r in enumerate(ROLES)}
    groups.sort(key=lambda g: min(rank[r] for r in g.split(" + ")))
    s = sd.scenario
    title = f"{root.get_name()}: {s.description}" if s.description else root.get_name()
    return WiringGraph(title, groups, nodes, edges)


def write_wiring_svg(sd: ScenarioDiagram, path: Path) -> Path:
    """``sd``'s wiring as an SVG file (``cubli_drake.viz.wiring``); returns the path."""
    return write_svg(wiring_graph(sd), path)
