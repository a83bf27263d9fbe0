"""Test helper (not a test module): a Foxglove WebSocket protocol client (foxglove.sdk.v1), written
from the protocol's description with the `websockets` library, independent of foxglove-sdk."""
import json
import struct
import threading
import time

OP_MESSAGE_DATA = 0x01
OP_TIME = 0x02


class FoxgloveClient:
    """Connects, collects serverInfo / advertise, subscribes to every channel, records messages."""

    def __init__(self, port: int, host: str = "127.0.0.1"):
        from websockets.sync.client import connect
        self.ws = connect(f"ws://{host}:{port}", subprotocols=["foxglove.sdk.v1"],
                          max_size=None).__enter__()
        self.server_info = json.loads(self.ws.recv(timeout=5))
        self.channels = {}          # id -> channel dict
        self.messages = []          # (topic, log_time_ns, payload bytes)
        self.times = []
        self._sub_topic = {}
        self._lock = threading.Lock()
        self.last_rx = time.monotonic()
        # the advertise of the channels that exist now
        adv = json.loads(self.ws.recv(timeout=5))
        assert adv["op"] == "advertise", adv
        for ch in adv["channels"]:
            self.channels[ch["id"]] = ch
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def subscribe_all(self):
        subs = []
        for i, (cid, ch) in enumerate(sorted(self.channels.items())):
            subs.append({"id": i + 1, "channelId": cid})
            self._sub_topic[i + 1] = ch["topic"]
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        self._thread.start()

    def _loop(self):
        try:
            while True:
                m = self.ws.recv()
                self.last_rx = time.monotonic()
                if isinstance(m, bytes):
                    if m[0] == OP_MESSAGE_DATA:
                        sub, t = struct.unpack_from("<IQ", m, 1)
                        with self._lock:
                            self.messages.append((self._sub_topic[sub], t, m[13:]))
                    elif m[0] == OP_TIME:
                        self.times.append(struct.unpack_from("<Q", m, 1)[0])
                else:
                    doc = json.loads(m)
                    if doc.get("op") == "advertise":
                        for ch in doc["channels"]:
                            self.channels[ch["id"]] = ch
        except Exception:  # noqa: BLE001 - closed
            pass

    def wait_quiet(self, quiet_s=0.5, timeout_s=20.0):
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            if time.monotonic() - self.last_rx > quiet_s:
                return
            time.sleep(0.05)

    def close(self):
        self.ws.close()
        if self._thread.is_alive():
            self._thread.join(2)
