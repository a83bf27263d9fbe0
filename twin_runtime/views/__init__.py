"""Views of a running or recorded twin: subscribers like any other node, read-only, on 127.0.0.1.

* ``profile``: what each twin shows (entry point group ``pneumatic_twins.views``);
* ``tap``: subscriptions to a graph's topics with a wall-clock rate cap, the views' input;
* ``bag_source``: a recorded bag played back, paced; ``errors``: the one-line errors and bind rules;
* ``foxglove_bridge`` / ``scene``: the Foxglove WebSocket server (ros2msg + CDR) and the 3D scene;
* ``synoptic_server`` / ``synoptic_data`` / ``assets/``: the synoptic web page, its server and data;
* ``nodes``: the views as nodes of a graph (``synoptic`` is a node executable for ``ros2 run``);
* ``layouts`` / ``plotjuggler``: the Foxglove layout files and the PlotJuggler layout of a bag;
* ``cli``: ``pneumatic-twins view``, ``layout``, and the hooks of ``run --live`` and ``bag view``.

docs/views.md describes them.
"""
