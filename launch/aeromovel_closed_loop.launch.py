"""ros2 launch pneumatic_twins aeromovel_closed_loop.launch.py [real_time_factor:=1.0]: the nodes of config/aeromovel_closed_loop.graph.yaml."""
from twin_runtime.launch_support import twin_launch_description


def generate_launch_description():
    return twin_launch_description("aeromovel_closed_loop")
