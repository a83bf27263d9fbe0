"""Issue 7 watchdog target on the OPEN-LOOP graph: the trip sequencer removed mid-trip at full speed
(50 s, 12.5 m/s towards Fazenda, just after the PPU inversion; and 172 s on the return leg) -> the plant's safe state stops the
vehicle inside the pipe with no buffer contact, and the fault is published within 0.5 s + one tick
of the removal. docs/model-notes.md (Aeromovel §11) and docs/performance.md report the figures."""
import os

import pytest

from twin_runtime.graph import build_local

from aeromovel_twin.model.params import LineParams

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GRAPH = os.path.join(ROOT, "config", "aeromovel.graph.yaml")
T_REMOVE_S = 50.0
TICK_S = 0.05


def run_with_sequencer_removed(t_remove_s, duration_s):
    b = build_local(GRAPH, log_stream=open(os.devnull, "w"))
    plant = b.instances["aeromovel_plant"]
    b.graph.remove_node_at("aeromovel_trip_sequencer", t_remove_s)
    rec = {"faults": [], "ticks": []}

    def on(topic, msg, t_ns):
        if topic == "/aeromovel/plant/status":
            if msg.data != "ok":
                rec["faults"].append((t_ns * 1e-9, msg.data))
        else:                      # /clock: one plant tick, its outputs are plant._good
            o = plant._good
            rec["ticks"].append((t_ns * 1e-9, o["position_m"], o["speed_mps"], o["buffer_force_n"]))
    b.graph.add_listener(on, topics=["/aeromovel/plant/status", "/clock"])
    b.run(duration_s)
    return rec, b


@pytest.mark.parametrize("t_remove_s,towards", [(T_REMOVE_S, +1), (172.0, -1)])
def test_sequencer_removed_at_full_speed_safe_stop_without_buffer_impact_fault_in_time(t_remove_s,
                                                                                      towards):
    """GF leg at 50 s (12.5 m/s, Va2 ahead) and FG leg at 172 s (-13.0 m/s, Va1 ahead)."""
    rec, b = run_with_sequencer_removed(t_remove_s, t_remove_s + 40.0)
    ticks = rec["ticks"]
    v_removal = [v for t, x, v, f in ticks if abs(t - t_remove_s) < 1e-9][0]
    assert towards * v_removal > 11.0                                 # at full speed
    t_fault, text = rec["faults"][0]
    assert text.startswith("fault: command timeout /aeromovel/")
    assert t_remove_s < t_fault <= t_remove_s + 0.5 + TICK_S + 1e-9
    line = LineParams()
    assert all(line.pipe_end_gasometro_m < x < line.pipe_end_fazenda_m for _, x, _, _ in ticks)
    assert max(abs(f) for *_, f in ticks) == 0.0                       # never touches a buffer
    t_end, x_end, v_end, _ = ticks[-1]
    assert abs(v_end) < 1e-3                                           # stopped and held
    assert line.gasometro_m < x_end < line.fazenda_m                   # between the stations
    later = [x for t, x, v, f in ticks if t > t_end - 10.0]
    assert max(later) - min(later) < 0.01                              # not sucked back
    errors = [r for r in b.graph.logs if r[1] == "ERROR" and r[2] == "aeromovel_plant"]
    assert len(errors) == 1                                            # logged once
