"""The 3D scene of the Aeromovel line for Foxglove's 3D panel (``foxglove.SceneUpdate``).

``scene_entities(geometry, state)`` returns plain data: one dict per entity (``id``, ``kind`` cube |
cylinder | text, ``x``/``y``/``z`` centre [m], ``size`` (sx, sy, sz) [m], ``color`` (r, g, b, a),
``text``), in the frame ``world`` with x along the guideway from Gasometro (the line's own
coordinate, line.* parameters), y across it, z up. The guideway runs between the two pipe ends; the
stations, the PPU and the atmospheric valves stand at their positions; the valves (Vp1, Vp2 at the
PPU, Va1, Va2 at theirs) are coloured by their opening, red closed to green open; the vehicle is a
box centred on ``state["position"]``. ``scene_update(entities, t_ns)`` turns them into the
foxglove-sdk message (kept apart so that the geometry is testable without the SDK).
"""
from __future__ import annotations

import math
from typing import Dict, List

__all__ = ["FRAME", "VEHICLE_LENGTH_M", "opening_color", "scene_entities", "scene_update"]

FRAME = "world"
VEHICLE_LENGTH_M = 10.0        # drawn length of the vehicle (the marker; not a model parameter)
_GUIDEWAY_Z = 5.5              # the elevated guideway's drawn height [m]
_GREY = (0.55, 0.55, 0.6, 1.0)


def opening_color(opening) -> tuple:
    """(r, g, b, a) of a valve opening 0..1: red closed, green open, grey when unknown."""
    if opening is None or not math.isfinite(opening):
        return _GREY
    o = min(1.0, max(0.0, float(opening)))
    return (1.0 - o, 0.2 + 0.6 * o, 0.15, 1.0)


def _cube(id_, x, y, z, size, color, kind="cube", text=""):
    return {"id": id_, "kind": kind, "x": float(x), "y": float(y), "z": float(z),
            "size": tuple(float(s) for s in size), "color": tuple(color), "text": text}


def scene_entities(geometry: Dict[str, float], state: Dict[str, float]) -> List[dict]:
    """The entities of the line ``geometry`` (line.* keys, m) with ``state`` (position [m], the
    valve openings vp1, vp2, va1, va2 [0..1]; a missing key draws the element grey / not at all)."""
    g = geometry
    out: List[dict] = []
    x0 = g.get("pipe_end_gasometro_m", g.get("gasometro_m", 0.0))
    x1 = g.get("pipe_end_fazenda_m", g.get("fazenda_m", x0 + 1.0))
    z = _GUIDEWAY_Z
    out.append(_cube("guideway", (x0 + x1) / 2, 0.0, z - 0.6, (x1 - x0, 2.0, 1.0), _GREY))
    for key, name in (("gasometro_m", "Gasometro"), ("fazenda_m", "Fazenda")):
        if key in g:
            out.append(_cube(f"station_{name.lower()}", g[key], -4.0, z, (20.0, 5.0, 3.0),
                             (0.3, 0.45, 0.8, 0.6)))
            out.append(_cube(f"label_{name.lower()}", g[key], -4.0, z + 4.0, (1, 1, 1),
                             (1, 1, 1, 1), kind="text", text=name))
    if "ppu_m" in g:
        out.append(_cube("ppu", g["ppu_m"], 0.0, z - 4.0, (8.0, 6.0, 4.0), (0.5, 0.5, 0.5, 1.0)))
        out.append(_cube("label_ppu", g["ppu_m"], 0.0, z - 8.0, (1, 1, 1), (1, 1, 1, 1),
                         kind="text", text="PPU"))
        for i, v in enumerate(("vp1", "vp2")):
            out.append(_cube(f"valve_{v}", g["ppu_m"] + (-2.0 if i == 0 else 2.0), 0.0, z - 1.6,
                             (1.5, 1.5, 1.2), opening_color(state.get(v)), kind="cylinder"))
    for v in ("va1", "va2"):
        key = f"{v}_m"
        if key in g:
            out.append(_cube(f"valve_{v}", g[key], 0.0, z - 1.6, (1.5, 1.5, 1.2),
                             opening_color(state.get(v)), kind="cylinder"))
            out.append(_cube(f"label_{v}", g[key], 0.0, z - 3.5, (1, 1, 1), (1, 1, 1, 1),
                             kind="text", text=v.capitalize()))
    x = state.get("position")
    if x is not None and math.isfinite(x):
        out.append(_cube("vehicle", x, 0.0, z + 1.4, (VEHICLE_LENGTH_M, 2.6, 2.8),
                         (0.95, 0.75, 0.1, 1.0)))
    return out


def scene_update(entities: List[dict], t_ns: int):
    """The ``foxglove.messages.SceneUpdate`` of ``entities`` at ``t_ns`` (sim time)."""
    from foxglove.messages import (Color, CubePrimitive, CylinderPrimitive, Pose, Quaternion,
                                   SceneEntity, SceneUpdate, TextPrimitive, Timestamp, Vector3)
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    stamp = Timestamp(sec=sec, nsec=nsec)
    ents = []
    for e in entities:
        pose = Pose(position=Vector3(x=e["x"], y=e["y"], z=e["z"]),
                    orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
        color = Color(r=e["color"][0], g=e["color"][1], b=e["color"][2], a=e["color"][3])
        size = Vector3(x=e["size"][0], y=e["size"][1], z=e["size"][2])
        kw = {}
        if e["kind"] == "cube":
            kw["cubes"] = [CubePrimitive(pose=pose, size=size, color=color)]
        elif e["kind"] == "cylinder":
            kw["cylinders"] = [CylinderPrimitive(pose=pose, size=size, bottom_scale=1.0,
                                                 top_scale=1.0, color=color)]
        else:
            kw["texts"] = [TextPrimitive(pose=pose, billboard=True, font_size=14.0,
                                         scale_invariant=True, color=color, text=e["text"])]
        ents.append(SceneEntity(timestamp=stamp, frame_id=FRAME, id=e["id"], **kw))
    return SceneUpdate(entities=ents)
