"""The Foxglove layout files of the twins (``layouts/<twin>.foxglove.json``, installed in the
package's share directory): built here with foxglove-sdk's layout types (``foxglove.layouts``) from
the twin's view profile (twin_runtime.views.profile).

A layout splits the window in two: for a twin with a 3D scene, the 3D panel of ``<prefix>scene``
(frame ``world``) on the left; on the right a tab per profile tab (figs. 9-11, commands; actuator,
valve) of Plot panels, one per plot, each series ``<topic>.data``. test/test_views_layouts.py holds
that the shipped files are what ``layout_json`` gives and name only topics the graphs publish.

    python -m twin_runtime.views.layouts layouts/      # (re)write the shipped files
"""
from __future__ import annotations

import json
import os
import sys
from typing import List

from .foxglove_bridge import scene_topic
from .profile import profiles
from .scene import FRAME

__all__ = ["layout_json", "layout_topics", "write_all", "FILE_PATTERN"]

FILE_PATTERN = "{twin}.foxglove.json"


def layout_json(profile: dict) -> str:
    """The layout of ``profile`` as Foxglove layout JSON text (indented, sorted for diffs)."""
    import foxglove.layouts as fl
    tabs = []
    for tab, plots in profile["plots"]:
        items = [fl.SplitItem(content=fl.PlotPanel(
            title=title, config=fl.PlotConfig(paths=[fl.PlotSeries(value=f"{t}.data", label=t)
                                                     for t in topics])))
                 for title, topics in plots]
        tabs.append(fl.TabItem(title=tab, content=fl.SplitContainer(direction="column",
                                                                   items=items)))
    content = fl.TabContainer(tabs=tabs)
    if profile.get("scene"):
        three = fl.ThreeDeePanel(title=f"{profile['twin']} line (3D)", config=fl.ThreeDeeConfig(
            follow_tf=FRAME, fixed_frame=FRAME,
            topics={scene_topic(profile): fl.BaseRendererSceneUpdateTopicSettings(visible=True)}))
        content = fl.SplitContainer(direction="row", items=[
            fl.SplitItem(proportion=1, content=three), fl.SplitItem(proportion=1, content=content)])
    text = fl.Layout(content=content).to_json()
    return json.dumps(json.loads(text), indent=1, sort_keys=True) + "\n"


def layout_topics(text: str) -> List[str]:
    """Every topic a layout names: its plot series' topics and its 3D panel's topics."""
    out = []

    def walk(node):
        if isinstance(node, dict):
            for k, v in node.items():
                if k == "value" and isinstance(v, str) and v.startswith("/"):
                    out.append(v.rsplit(".", 1)[0])
                elif k == "topics" and isinstance(v, dict):
                    out.extend(v)
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)
    walk(json.loads(text))
    return out


def write_all(directory: str) -> List[str]:
    os.makedirs(directory, exist_ok=True)
    paths = []
    for name, prof in profiles().items():
        path = os.path.join(directory, FILE_PATTERN.format(twin=name))
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(layout_json(prof))
        paths.append(path)
    return paths


if __name__ == "__main__":
    for p in write_all(sys.argv[1] if len(sys.argv) > 1 else "layouts"):
        print(p)
