"""A PlotJuggler layout for a bag: ``pneumatic-twins layout plotjuggler BAG`` writes BAG/layout.xml.

The file is PlotJuggler 3's layout XML (what its "Save layout" writes): a ``tabbed_widget`` of tabs,
each a ``Container`` with one vertical ``DockSplitter`` of ``DockArea`` plots (``mode="TimeSeries"``),
each plot's ``curve`` elements named ``<topic>/data`` (the name PlotJuggler's MCAP and ROS 2 bag
loaders give a std_msgs/Float64 field), then ``previouslyLoaded_Datafiles`` naming the bag's MCAP
(relative to the layout, ``DataLoad MCAP``), so ``plotjuggler -n -l BAG/layout.xml`` loads the bag
and draws the plots. The plots are the twin's view profile's (twin_runtime.views.profile: figs.
9-11 of the Aeromovel paper and its commands, or the anti-stall actuator and valve signals), each
kept only with the topics the bag has; each plot's range is the data's.
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from typing import List, Optional, Tuple

from ..bag.reader import info, mcap_path, read_topics
from .errors import ViewError
from .profile import profile_for_topics

__all__ = ["layout_xml", "write_layout", "curve_topics"]

COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b")


def _tabs_in_bag(bag) -> Tuple[dict, List[tuple]]:
    inf = info(bag)
    have = {t["name"] for t in inf["topics"] if t["count"] and t["type"] == "std_msgs/msg/Float64"}
    prof = profile_for_topics(t["name"] for t in inf["topics"])
    if prof is None:
        raise ViewError(f"{bag}: no twin's topics in this bag: nothing to lay out")
    tabs = []
    for tab, plots in prof["plots"]:
        kept = [(title, [t for t in topics if t in have]) for title, topics in plots]
        kept = [p for p in kept if p[1]]
        if kept:
            tabs.append((tab, kept))
    if not tabs:
        raise ViewError(f"{bag}: none of the {prof['twin']} plots' topics is in this bag")
    return inf, tabs


def layout_xml(bag, layout_dir: Optional[str] = None) -> str:
    """The layout's XML text for ``bag`` (its MCAP referred to relative to ``layout_dir``)."""
    inf, tabs = _tabs_in_bag(bag)
    layout_dir = layout_dir or os.fspath(bag)
    t0 = inf["start_ns"] / 1e9
    t1 = inf["end_ns"] / 1e9
    # every plotted topic in one pass over the bag (per topic, each read decodes every chunk)
    series = read_topics(bag, [t for _tab, plots in tabs for _title, ts in plots for t in ts])
    root = ET.Element("root")
    tw = ET.SubElement(root, "tabbed_widget", {"name": "Main Window", "parent": "main_window"})
    for tab_name, tab_plots in tabs:
        tab = ET.SubElement(tw, "Tab", {"tab_name": tab_name, "containers": "1"})
        cont = ET.SubElement(tab, "Container")
        n = len(tab_plots)
        split = ET.SubElement(cont, "DockSplitter", {
            "orientation": "-", "count": str(n), "sizes": ";".join([f"{1.0 / n:.6f}"] * n)})
        for title, topics in tab_plots:
            area = ET.SubElement(split, "DockArea", {"name": title})
            plot = ET.SubElement(area, "plot", {"mode": "TimeSeries", "style": "Lines",
                                                "flip_x": "false", "flip_y": "false"})
            lo, hi = _value_range(series, topics)
            ET.SubElement(plot, "range", {"left": f"{0.0:.6f}", "right": f"{t1 - t0:.6f}",
                                          "bottom": f"{lo:.6f}", "top": f"{hi:.6f}"})
            ET.SubElement(plot, "limitY")
            for i, t in enumerate(topics):
                ET.SubElement(plot, "curve", {"name": f"{t}/data", "color": COLORS[i % len(COLORS)]})
    ET.SubElement(tw, "currentTabIndex", {"index": "0"})
    ET.SubElement(root, "use_relative_time_offset", {"enabled": "1"})
    plugins = ET.SubElement(root, "Plugins")
    ET.SubElement(plugins, "plugin", {"ID": "DataLoad MCAP"})
    prev = ET.SubElement(root, "previouslyLoaded_Datafiles")
    rel = os.path.relpath(mcap_path(bag), layout_dir)
    fi = ET.SubElement(prev, "fileInfo", {"filename": rel, "prefix": ""})
    ET.SubElement(fi, "plugin", {"ID": "DataLoad MCAP"})
    ET.SubElement(root, "customMathEquations")
    ET.SubElement(root, "snippets")
    ET.indent(root, " ")
    return "<?xml version='1.0' encoding='UTF-8'?>\n" + ET.tostring(root, encoding="unicode") + "\n"


def _value_range(series, topics) -> Tuple[float, float]:
    """The plot's value range over ``topics`` ({topic: (t_s, values)}), padded by 5 %."""
    lo, hi = float("inf"), float("-inf")
    for t in topics:
        _ts, v = series.get(t, ((), ()))
        if len(v):
            lo, hi = min(lo, float(v.min())), max(hi, float(v.max()))
    pad = 0.05 * (hi - lo) if hi > lo else max(1.0, abs(hi)) * 0.05
    return lo - pad, hi + pad


def write_layout(bag, output: Optional[str] = None) -> str:
    """Write the layout (default BAG/layout.xml); its path."""
    path = output or os.path.join(os.fspath(bag), "layout.xml")
    text = layout_xml(bag, os.path.dirname(os.path.abspath(path)))
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    return path


def curve_topics(xml_text: str) -> List[str]:
    """The topics a layout's curves name (``<topic>/data`` -> topic), in order."""
    root = ET.fromstring(xml_text)
    return [c.get("name")[:-len("/data")] for c in root.iter("curve")]
