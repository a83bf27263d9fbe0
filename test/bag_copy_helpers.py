"""Copies of a bag as another recorder would have written it (for the reader's tests)."""
import numpy as np


def wall_stamped_copy(src, dst, seed=0, spread=0.45, drop=(), late=()):
    """``src`` as ``ros2 bag record`` writes it: each message logged at the wall-clock time it was
    received. The run is paced at a real-time factor drawn per tick in 0.5-8 from an epoch start;
    a tick's messages keep their order, spread over ``spread`` of the wall time to the tick before
    and after its /clock (the plant's outputs just before it, the other nodes' answers after).
    A recorder that does not keep up: the messages ``(topic, sim time ns)`` in ``drop`` are left
    out, those in ``late`` logged just after the next tick's /clock (received in a burst with it).
    Written by the ``mcap`` library's own writer: an independent copy of every record."""
    from mcap.reader import make_reader
    from mcap.writer import Writer
    from twin_runtime.bag.reader import mcap_path
    rng = np.random.default_rng(seed)
    with open(mcap_path(src), "rb") as f:
        rd = make_reader(f)
        summ = rd.get_summary()
        msgs = [(ch.topic, m) for _sc, ch, m in rd.iter_messages(log_time_order=True)]
    groups = {}
    for topic, m in msgs:
        groups.setdefault(m.log_time, []).append((topic, m))
    wall, w, prev = {}, 1_798_000_000 * 10**9, None
    for t in sorted(groups):
        if prev is not None:
            w += int((t - prev) / rng.uniform(0.5, 8.0))
        wall[t], prev = w, t
    ticks = sorted(wall)
    with open(dst, "wb") as f:
        wr = Writer(f)
        wr.start("ros2", "pneumatic_twins test")
        sids = {i: wr.register_schema(s.name, s.encoding, s.data) for i, s in summ.schemas.items()}
        cids = {i: wr.register_channel(c.topic, c.message_encoding, sids[c.schema_id], c.metadata)
                for i, c in summ.channels.items()}
        for k, t in enumerate(ticks):
            g = groups[t]
            after = (wall[ticks[min(k + 1, len(ticks) - 1)]] - wall[t]) or 10**6
            before = (wall[t] - wall[ticks[max(k - 1, 0)]]) or 10**6
            ic = next((i for i, (topic, _m) in enumerate(g) if topic == "/clock"), len(g))
            for i, (topic, m) in enumerate(g):
                if (topic, t) in drop:
                    continue
                lt = wall[t] + int(spread * (after if i > ic else before) * (i - ic) / len(g))
                if (topic, t) in late:
                    lt = wall[ticks[k + 1]] + 1000
                wr.add_message(cids[m.channel_id], log_time=lt, data=m.data, publish_time=lt)
        wr.finish()
    return {t: wall[t] for t in ticks}

