"""The balise position fix's wiring, shared by the nodes that use the measured position (the
trajectory controller, the brake controller, the closed-loop trip sequencer): not a node itself."""
from __future__ import annotations

from twin_runtime.msg import Float64MultiArray

from aeromovel_twin.control.position_fix import PositionFix, PositionFixParams
from aeromovel_twin import topics as T

__all__ = ["attach_position_fix", "PositionFixParams"]


def attach_position_fix(node, values: dict, line, warnings) -> PositionFix:
    """A ``PositionFix`` of ``values`` (the node's ``position_fix`` section) on ``line``'s balises,
    fed by /aeromovel/measured/balise; a refused telegram is a throttled warning on
    ``warnings`` (a twin_runtime.throttle.WarningThrottle)."""
    fix = PositionFix(PositionFixParams.from_dict(values), line.balise_positions_m)

    def on_balise(msg):
        problem = fix.telegram(msg.data)
        if problem is not None:
            warnings.warning(T.MEASURED_BALISE, f"{T.MEASURED_BALISE}: {problem}")
    node.create_subscription(Float64MultiArray, T.MEASURED_BALISE, on_balise, 10)
    return fix
