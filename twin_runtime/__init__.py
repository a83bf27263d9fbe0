"""twin_runtime: the node contract, the local and rclpy backends, messages, parameters, graphs, CLI.

Python API (imported lazily, so ``import twin_runtime`` stays cheap)::

    from twin_runtime import build_local
    built = build_local("aeromovel", sets=["aeromovel_plant.tick_s=0.05"])   # or a graph file path
    built.graph.add_listener(lambda topic, msg, t_ns: ..., topics=["/aeromovel/vehicle/speed"])
    built.run(duration_s=60.0)            # sim time; built.graph.now_ns, .message_counts()
    built.summary_result()                # the graph's summary hook, if any

Modules: ``msg`` (message classes), ``node`` (``run_node`` for ``main()``), ``params`` (ROS 2 params
YAML, ``declare_params``, ParameterError), ``graph`` (graph files), ``clock`` (sim time, pacing,
lockstep), ``cli`` (``pneumatic-twins``), ``launch_support`` (the launch files), ``progress``.
Folders: ``backends/`` (``local``: LocalGraph / LocalNode; ``rclpy_backend``), ``bag/`` (rosbag2 MCAP:
``recorder``, ``reader``, ``cdr``, ``definitions``, ``recorder_node``), ``field/`` (``importer``,
``player``, ``replay``), ``sweep/`` (parameter sweeps).
"""

_LAZY = {
    "LocalGraph": "backends.local", "LocalNode": "backends.local", "CallbackError": "backends.local",
    "build_local": "graph", "load_graph": "graph", "BuiltGraph": "graph",
    "run_node": "node",
    "declare_params": "params", "ParameterError": "params", "GraphError": "params",
}

__all__ = sorted(_LAZY)


def __getattr__(name):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'twin_runtime' has no attribute {name!r}")
    import importlib
    return getattr(importlib.import_module(f"{__name__}.{mod}"), name)
