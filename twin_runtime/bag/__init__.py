"""rosbag2 MCAP bags: ``recorder`` (writes them), ``reader`` (reads them, ``info``), ``cdr`` (the
serialisation), ``definitions`` (the message definitions stored as schemas), ``recorder_node`` (the
recorder as a node, for ``ros2 launch ... record:=DIR``)."""
