"""lanelet2 maps read safely: every reference checked in Python first, lanelet2 run in a child process.

lanelet2 (C++) trusts the file it is given: a way that names a node the file does not hold, a
lanelet with two left bounds or none, a way with no nodes or an ``<nd>`` without ``ref`` end the
process with signal 11 (SIGSEGV) while the map loads or its routing graph is built — no message,
not even the file's name. So:

1. :func:`check_osm` reads the OSM XML with the standard library (expat: no entities fetched, no
   code) and refuses, in one line naming the file, the line and the element, what lanelet2 cannot
   take: an element without a whole-number ``id``, a node without finite ``lat`` / ``lon`` within
   ±90 / ±180°, an id defined twice, a way with no node or an ``<nd>`` whose ``ref`` the file does
   not hold, a relation member whose ``type`` is not node / way / relation or whose ``ref`` the file
   does not hold, a ``<tag>`` without ``k`` / ``v``, a relation without a ``type`` tag, a lanelet
   (``type=lanelet``) without exactly one
   ``left`` and one ``right`` way, a ``regulatory_element`` member of a lanelet that is not a
   regulatory element, a ``multipolygon`` without an ``outer`` way.
2. :func:`read_lanelet2` then loads the checked file in a child process (``python -m
   mtp.data.sources.lanelet2_map <file>``), which prints the map's primitives as JSON (plain data:
   numbers, strings, lists). A crash we did not foresee is then an error naming the map and the
   signal, never the end of the caller. Cost: one Python start and lanelet2 import per map
   (docs/BENCHMARKS.md, "Reading maps safely"); maps are cached per process by the reader.

Frames: lanelet2's ``UtmProjector(Origin(0, 0))``, as INTERACTION's own tools project these maps
(metres; the tracks' frame).
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
import xml.parsers.expat
from pathlib import Path

# A child that takes longer than this on one map is stopped (the largest INTERACTION map loads in 0.1 s).
CHILD_TIMEOUT_S = 120.0
MEMBER_TYPES = ("node", "way", "relation")


class MapError(ValueError):
    """A map that cannot be read: one line naming the file and what is wrong."""


def check_osm(path: str | Path) -> dict[str, int]:
    """Refuse (:class:`MapError`) an OSM file whose references or tags lanelet2 cannot take (see the
    module docstring); returns the counts of nodes, ways and relations it holds."""
    path = Path(path)
    nodes: set[int] = set()
    ways: dict[int, int] = {}                          # way id -> line
    relations: dict[int, dict] = {}                    # id -> {"line", "tags", "members"}
    refs: list[tuple[int, str, int, str, int]] = []    # (line, what, id, member type, ref)
    stack: list[tuple[str, dict]] = []                 # the open node / way / relation
    state = {"root": None}

    def fail(line: int, what: str) -> None:
        raise MapError(f"{path}: line {line}: {what}")

    def whole(attrs: dict, key: str, line: int, element: str) -> int:
        text = attrs.get(key)
        try:
            return int(text)
        except (TypeError, ValueError):
            fail(line, f"<{element}> {key}={text!r} is not a whole number" if text is not None
                 else f"<{element}> has no {key}")

    def start(name: str, attrs: dict) -> None:
        line = parser.CurrentLineNumber
        if state["root"] is None:
            state["root"] = name
            if name != "osm":
                fail(line, f"the root element is <{name}>, not <osm> (not an OSM map)")
            return
        if name in ("node", "way", "relation"):
            eid = whole(attrs, "id", line, name)
            if name == "node":
                if eid in nodes:
                    fail(line, f"node {eid} is defined twice")
                for key, bound in (("lat", 90.0), ("lon", 180.0)):
                    if key not in attrs:
                        fail(line, f"node {eid} has no {key}")
                    try:
                        value = float(attrs[key])
                    except ValueError:
                        fail(line, f"node {eid}: {key}={attrs[key]!r} is not a number")
                    if not math.isfinite(value) or abs(value) > bound:
                        fail(line, f"node {eid}: {key}={attrs.get(key)} is not a finite angle within ±{bound:g}°")
                nodes.add(eid)
            elif name == "way":
                if eid in ways:
                    fail(line, f"way {eid} is defined twice")
                ways[eid] = line
            else:
                if eid in relations:
                    fail(line, f"relation {eid} is defined twice")
                relations[eid] = {"line": line, "tags": {}, "members": []}
            stack.append((name, {"id": eid, "line": line, "nodes": 0}))
            return
        if not stack:
            return
        kind, element = stack[-1]
        if name == "nd" and kind == "way":
            refs.append((line, "way", element["id"], "node", whole(attrs, "ref", line, "nd")))
            element["nodes"] += 1
        elif name == "member" and kind == "relation":
            mtype = attrs.get("type")
            if mtype not in MEMBER_TYPES:
                fail(line, f"relation {element['id']}: a member of type {mtype!r} (expected node, way or relation)")
            ref = whole(attrs, "ref", line, "member")
            refs.append((line, "relation", element["id"], mtype, ref))
            relations[element["id"]]["members"].append((mtype, ref, str(attrs.get("role", "")), line))
        elif name == "tag":
            if "k" not in attrs or "v" not in attrs:
                fail(line, f"{kind} {element['id']}: a <tag> without k and v")
            if kind == "relation":
                relations[element["id"]]["tags"][attrs["k"]] = attrs["v"]

    def end(name: str) -> None:
        if stack and name == stack[-1][0]:
            kind, element = stack.pop()
            if kind == "way" and element["nodes"] == 0:
                fail(element["line"], f"way {element['id']} has no nodes")

    parser = xml.parsers.expat.ParserCreate()
    parser.StartElementHandler, parser.EndElementHandler = start, end
    # No DTD, no entity: an OSM map has none, and an entity could only make the file larger than it is.
    parser.EntityDeclHandler = lambda name, *_: fail(parser.CurrentLineNumber, f"an XML entity declaration ({name})")
    try:
        with open(path, "rb") as f:
            parser.ParseFile(f)
    except OSError as e:
        raise MapError(f"{path}: cannot read the map ({e.strerror or e})") from None
    except xml.parsers.expat.ExpatError as e:
        raise MapError(f"{path}: not a readable OSM XML file ({xml.parsers.expat.errors.messages[e.code]} at line "
                       f"{e.lineno})") from None
    if state["root"] is None:
        raise MapError(f"{path}: the file holds no XML element (not an OSM map)")
    held = {"node": nodes, "way": ways, "relation": relations}
    for line, what, eid, mtype, ref in refs:
        if ref not in held[mtype]:
            fail(line, f"{what} {eid} names {mtype} {ref}, which the file does not hold")
    for rid, rel in relations.items():
        kind = rel["tags"].get("type")
        members = rel["members"]
        if kind is None:
            fail(rel["line"], f"relation {rid} has no type tag (lanelet, multipolygon, regulatory_element, …)")
        if kind == "lanelet":
            for role in ("left", "right"):
                bounds = [m for m in members if m[2] == role]
                if len(bounds) != 1 or bounds[0][0] != "way":
                    fail(rel["line"], f"lanelet {rid} has {len(bounds)} '{role}' members"
                         + (f" ({bounds[0][0]})" if len(bounds) == 1 else "") + " (expected exactly one way)")
            for mtype, ref, role, line in members:
                if role == "regulatory_element" and (
                        mtype != "relation" or relations[ref]["tags"].get("type") != "regulatory_element"):
                    fail(line, f"lanelet {rid}: its regulatory_element member {mtype} {ref} is not a "
                         "type=regulatory_element relation")
        elif kind == "multipolygon" and not any(m[2] == "outer" and m[0] == "way" for m in members):
            fail(rel["line"], f"multipolygon {rid} has no 'outer' way")
    return {"nodes": len(nodes), "ways": len(ways), "relations": len(relations)}


def read_lanelet2(path: str | Path, timeout_s: float = CHILD_TIMEOUT_S) -> dict:
    """The primitives of a checked map (:func:`check_osm` first), read by lanelet2 in a child process:
    ``{"lanelets": [{"id", "centre", "left", "right", "succ", "pred"}], "lines": [{"type", "subtype",
    "points"}], "areas": [{"subtype", "outer": [points, ...]}], "errors": [...], "num_errors"}``,
    points as ``[[x, y], ...]`` in metres (``UtmProjector(Origin(0, 0))``), successors and
    predecessors from lanelet2's routing graph (German vehicle rules). A child that crashes, hangs
    or prints anything else is a :class:`MapError` naming the map."""
    path = Path(path)
    check_osm(path)
    try:
        done = subprocess.run([sys.executable, "-m", "mtp.data.sources.lanelet2_map", str(path)],
                              capture_output=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        raise MapError(f"{path}: lanelet2 did not finish reading the map in {timeout_s:g} s (stopped)") from None
    if done.returncode < 0:
        import signal

        try:
            sig = signal.Signals(-done.returncode).name
        except ValueError:
            sig = f"signal {-done.returncode}"
        raise MapError(f"{path}: lanelet2 crashed reading the map ({sig}) although its references check out; "
                       "the map is damaged in a way mtp does not test for")
    try:
        out = json.loads(done.stdout)
    except ValueError:
        out = None
    if not isinstance(out, dict):
        last = (done.stderr.decode(errors="replace").strip().splitlines() or ["no output"])[-1]
        raise MapError(f"{path}: lanelet2 could not read the map (exit {done.returncode}: {last[:300]})")
    if "error" in out:
        raise MapError(f"{path}: cannot read the lanelet2 map ({out['error']})")
    return out


def _child(path: str) -> dict:
    """In the child: lanelet2 reads ``path``; its primitives as plain data (see :func:`read_lanelet2`)."""
    try:
        import lanelet2
        from lanelet2.io import Origin
        from lanelet2.projection import UtmProjector
    except ImportError as e:
        return {"error": f"lanelet2 is not importable: {e}"}
    try:
        lmap, errors = lanelet2.io.loadRobust(path, UtmProjector(Origin(0, 0)))
    except Exception as e:  # noqa: BLE001 - lanelet2 raises its own error types for unreadable files
        return {"error": f"{type(e).__name__}: {' '.join(str(e).split())}"}
    rules = lanelet2.traffic_rules.create(lanelet2.traffic_rules.Locations.Germany,
                                          lanelet2.traffic_rules.Participants.Vehicle)
    graph = lanelet2.routing.RoutingGraph(lmap, rules)

    def xy(linestring) -> list:
        return [[p.x, p.y] for p in linestring]

    def attr(prim, key):
        return prim.attributes[key] if key in prim.attributes else None

    lanelets = [{"id": int(ll.id), "centre": xy(ll.centerline), "left": xy(ll.leftBound), "right": xy(ll.rightBound),
                 "succ": [int(s.id) for s in graph.following(ll) if not s.inverted()],
                 "pred": [int(s.id) for s in graph.previous(ll) if not s.inverted()]} for ll in lmap.laneletLayer]
    lines = [{"type": attr(ls, "type"), "subtype": attr(ls, "subtype"), "points": xy(ls)}
             for ls in lmap.lineStringLayer]
    areas = [{"subtype": attr(a, "subtype"), "outer": [xy(b) for b in a.outerBound]} for a in lmap.areaLayer]
    return {"lanelets": lanelets, "lines": lines, "areas": areas, "errors": [str(e) for e in errors[:3]],
            "num_errors": len(errors)}


if __name__ == "__main__":
    json.dump(_child(sys.argv[1]), sys.stdout)
