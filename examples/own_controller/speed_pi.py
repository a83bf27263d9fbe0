"""A controller of one's own against the Aeromovel twin (docs/control.md, "Your own controller").

A PI speed controller on Vp1 (its reference ramped up at ``a_ref_mps2``) with the blower at a
fixed speed, the PPU inverted at the junction (pull before it, push after), and a braking law that
holds the deceleration a stop at Fazenda needs, v^2 / (2 d), on the disc brake; below 0.5 m/s it
vents both chambers (Va1 and Va2 open: the brake alone cannot hold the vehicle against the air)
and holds at least HOLD_FRACTION of the brake. It reads only the measured topics and publishes
every command of the plant every tick (the plant's watchdog wants each within
``command_timeout_s``). A demonstration, not a tuned controller: it overshoots its speed reference
(the chambers' air takes seconds to follow Vp1) and stops within about a metre on the embedded
runtime, within a few metres under ROS without lockstep (its samples of the encoder come as the
scheduler delivers them).

Embedded runtime (no ROS): ``pneumatic-twins run examples/own_controller/speed_pi.graph.yaml``.
Under ROS 2: ``ros2 launch pneumatic_twins aeromovel.launch.py without:=aeromovel_trip_sequencer``
in one terminal and ``python3 examples/own_controller/speed_pi.py --ros-args -p use_sim_time:=true``
in another.
"""
from twin_runtime.msg import Float64, String

from aeromovel_twin import topics as T

BRAKE_MAX_PA = 9.4e6           # the disc brake's largest pressure [Pa]
BRAKE_DECEL_AT_MAX_MPS2 = 3.0  # the law's gain: the deceleration it asks for at BRAKE_MAX_PA [m/s^2]
HOLD_FRACTION = 0.3            # the brake held below 0.5 m/s, a fraction of BRAKE_MAX_PA


class SpeedPI:
    """A user's PI speed controller on Vp1 with a braking law to a stop at Fazenda."""

    def __init__(self, node):
        p = {name: node.declare_parameter(name, value).value for name, value in (
            ("v_ref_mps", 10.0), ("a_ref_mps2", 0.6), ("kp", 0.05), ("ki", 0.01),
            ("blower_speed_radps", 110.0), ("target_m", 655.0), ("ppu_m", 490.0),
            ("brake_from_mps2", 0.5))}
        self.p = p
        self.x = self.v = None
        self.integral = 0.0
        self.v_cmd = 0.0                # the speed reference, ramped up at a_ref_mps2 [m/s]
        self.v_f = 0.0                  # the measured speed, low-passed [m/s]
        node.create_subscription(Float64, T.MEASURED_POSITION, self._on_x, 10)
        node.create_subscription(Float64, T.MEASURED_SPEED, self._on_v, 10)
        self.pubs = {k: node.create_publisher(String if k == "ppu_mode" else Float64, topic, 10)
                     for k, topic in T.COMMANDS.items()}
        self.braking = self.rest = False
        node.create_timer(0.05, self.tick)

    def _on_x(self, msg):
        self.x = msg.data

    def _on_v(self, msg):
        self.v = msg.data

    def tick(self):
        if self.x is None or self.v is None:
            return
        p, dt = self.p, 0.05
        d = p["target_m"] - self.x                      # distance left to the stop [m]
        a_stop = self.v * self.v / (2.0 * max(d, 0.5))  # the deceleration that stops there
        # the braking starts (and stays) on the speed filtered over ~0.5 s: one noisy sample of
        # the encoder's speed (under ROS the samples come at the mercy of the scheduler) must not
        self.v_f += (self.v - self.v_f) * dt / 0.5
        a_f = self.v_f * self.v_f / (2.0 * max(d, 0.5))
        self.braking = self.braking or a_f >= p["brake_from_mps2"] or d < 0.5
        # slow (0.5 m/s) while braking: vent both chambers (latched: the run ends there; the air
        # behind would push the vehicle on or back, the brake alone cannot hold it) and hold at
        # least HOLD_FRACTION of the brake
        self.rest = rest = self.rest or (self.braking and abs(self.v) < 0.5)
        if self.braking:
            vp1 = 0.0
            brake = min(BRAKE_MAX_PA, BRAKE_MAX_PA * a_stop / BRAKE_DECEL_AT_MAX_MPS2)
            if rest:
                brake = max(brake, HOLD_FRACTION * BRAKE_MAX_PA)
        else:
            self.v_cmd = min(p["v_ref_mps"], self.v_cmd + p["a_ref_mps2"] * dt)
            e = self.v_cmd - self.v
            self.integral = min(max(self.integral + p["ki"] * e * dt, 0.0), 1.0)
            vp1, brake = min(max(p["kp"] * e + self.integral, 0.0), 1.0), 0.0
        push = self.x > p["ppu_m"]
        cmd = {"vp1": vp1, "vp2": 0.0, "va1": 1.0 if rest or not push else 0.0,
               "va2": 1.0 if rest or push else 0.0, "ppu_mode": "push" if push and not rest else "pull",
               "blower_speed_radps": p["blower_speed_radps"], "brake_pressure_pa": brake}
        for k, pub in self.pubs.items():
            value = cmd[k]
            pub.publish(String(data=value) if k == "ppu_mode" else Float64(data=float(value)))


def main(args=None):
    from twin_runtime.node import run_node
    run_node(SpeedPI, "speed_pi", args)


if __name__ == "__main__":
    main()
