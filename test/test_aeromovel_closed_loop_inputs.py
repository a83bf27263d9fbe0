"""Bad input on the closed-loop graph: a wrong controller parameter is one line with exit code 2;
a malformed set-point is rejected with a throttled warning and the commands stay finite."""
import io
import math

import pytest

from twin_runtime import cli
from twin_runtime.graph import build_local
from twin_runtime.msg import Float64, Float64MultiArray


@pytest.mark.parametrize("setting,text", [
    ("aeromovel_trajectory_controller.profile.v_max_mps=-1.0",
     "key 'profile.v_max_mps' = -1.0: accepted > 0 m/s and <= 30 m/s"),
    ("aeromovel_trajectory_controller.profile.d_max_mps2=1.5",
     "key 'profile.d_max_mps2' = 1.5: accepted <= profile.a_max_mps2 = 1 m/s^2"),
    # a cross-field refusal names the key the user set, the other as its bound
    ("aeromovel_trajectory_controller.profile.a_max_mps2=0.5",
     "key 'profile.a_max_mps2' = 0.5: accepted >= profile.d_max_mps2 = 0.7 m/s^2"),
    ("aeromovel_trajectory_controller.cascade.mode=3", "key 'cascade.mode' = 3"),
    ("aeromovel_trip_sequencer.mode=fast", "key 'mode' = 'fast': accepted open_loop or closed_loop"),
    ("aeromovel_trip_sequencer.closed_loop.rearm_after_s=-1.0", "key 'closed_loop.rearm_after_s'"),
    ("aeromovel_trip_sequencer.closed_loop.arrival_window_m=0.0",
     "key 'closed_loop.arrival_window_m' = 0.0: accepted > 0 m"),
    ("aeromovel_trip_sequencer.closed_loop.creep_speed_mps=9.0",
     "key 'closed_loop.creep_speed_mps' = 9.0: accepted > 0 m/s and <= 5 m/s"),
    ("aeromovel_trip_sequencer.closed_loop.max_creeps=1.5", "key 'closed_loop.max_creeps'"),
    ("aeromovel_trajectory_controller.cascade.slide_slip=2.0",
     "key 'cascade.slide_slip' = 2.0: accepted >= 0 and <= 1"),
])
def test_a_bad_controller_parameter_is_one_line_and_exit_code_2(capsys, setting, text):
    rc = cli.main(["run", "aeromovel_closed_loop", "--duration", "0.1", "--quiet", "--set", setting])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and text in err[0] and setting.split(".")[0] in err[0]


def test_a_malformed_setpoint_is_rejected_with_a_throttled_warning():
    log = io.StringIO()
    b = build_local("aeromovel_closed_loop", log_stream=log)
    op = b.graph.create_node("operator")
    pub = op.create_publisher(Float64MultiArray, "/aeromovel/trip/setpoint", 10)
    commands = []
    op.create_subscription(Float64, "/aeromovel/valves/vp1/command",
                           lambda m: commands.append(m.data), 10)
    op.create_timer(0.05, lambda: pub.publish(Float64MultiArray(data=[math.nan, 0.0])))
    b.run(20.0)
    warns = [r for r in b.graph.logs if r[1] == "WARN" and "/aeromovel/trip/setpoint" in r[3]]
    assert 1 <= len(warns) <= 8                      # ~400 bad messages: 3 lines, then one per 100
    assert "malformed set-point" in warns[0][3]
    assert commands and all(math.isfinite(c) for c in commands)
    # the sequencer's own set-points still drive the leg: the vehicle is on its way
    assert b.instances["aeromovel_plant"]._good["position_m"] > 50.0
