"""``kideepc view`` against the real nodes: a Foxglove WebSocket client sees every channel, and
the shipped layout names only topics the live view serves and (live-only ones aside) a bag holds.

One run for the module: ``recorder``, ``kideepc view --port 0``, ``controller`` and ``ugv_sim``
(sim clock) in a leased domain; a ``websockets`` client (subprotocol ``foxglove.sdk.v1``, the
frames of ``foxglove.websocket.v1``) subscribes to every channel the view advertises until each
has delivered a message.
"""

from __future__ import annotations

import asyncio
import json
import re
import struct
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from ros_fixtures import ros_session
from websockets.asyncio.client import connect

from kideepc_ros.bag import bag_topics, jazzy_typestore
from kideepc_ros.launch import processes
from kideepc_ros.view import FORWARDED_TOPICS, LIVE_TOPICS, TICK_TOPIC, layout_path

WATCH_TIMEOUT = 240.0
"""Wall seconds for every channel to deliver (collection, then tracking, on 2 busy cores)."""
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
"""foxglove-sdk 0.30 accepts only the first; its frames are those of the second."""
MESSAGE_DATA = 1
"""Binary opcode of a message: opcode (1 byte), subscription id (u32), log time (u64), data."""


async def _watch(url: str, expected: set[str], timeout: float) -> dict[str, dict[str, Any]]:
    """Subscribe to every advertised channel until each (and every ``expected`` topic) has a
    message or ``timeout``; per topic: schema, encoding, message count, first payload.

    As a client must: channels the server unadvertises are dropped, and a channel still
    silent a second after its subscription is subscribed again (a subscription that raced
    the channel's registration is refused by the server with a status message)."""
    channels: dict[int, dict[str, Any]] = {}
    by_subscription: dict[int, int] = {}
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout

    async def subscribe(socket, ids: list[int]) -> None:
        subscriptions = []
        for channel_id in ids:
            by_subscription[len(by_subscription) + 1] = channel_id
            subscriptions.append({"id": len(by_subscription), "channelId": channel_id})
            channels[channel_id]["subscribed"] = loop.time()
        if subscriptions:
            await socket.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    async with connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as socket:
        assert socket.subprotocol in SUBPROTOCOLS
        while loop.time() < deadline:
            topics = {c["topic"] for c in channels.values()}
            if expected <= topics and all(c["count"] for c in channels.values()):
                break
            await subscribe(socket, [i for i, c in channels.items()
                                     if not c["count"] and loop.time() - c["subscribed"] > 1.0])
            try:
                frame = await asyncio.wait_for(socket.recv(),
                                               min(1.0, max(deadline - loop.time(), 0.0)))
            except TimeoutError:
                continue
            if isinstance(frame, str):
                message = json.loads(frame)
                if message["op"] == "advertise":
                    new = [c for c in message["channels"] if c["id"] not in channels]
                    for channel in new:
                        channels[channel["id"]] = {**channel, "count": 0, "first": b"",
                                                   "subscribed": 0.0}
                    await subscribe(socket, [c["id"] for c in new])
                elif message["op"] == "unadvertise":
                    for channel_id in message["channelIds"]:
                        channels.pop(channel_id, None)
            elif frame[0] == MESSAGE_DATA:
                subscription, _log_time = struct.unpack_from("<IQ", frame, 1)
                channel = channels.get(by_subscription[subscription])
                if channel is not None:
                    channel["count"] += 1
                    channel["first"] = channel["first"] or bytes(frame[13:])
    return {c["topic"]: {"schema": c.get("schemaName", ""), "encoding": c["encoding"],
                         "count": c["count"], "first": c["first"]} for c in channels.values()}


def _layout_topics() -> set[str]:
    """Every topic the shipped layout names (3D topics, plot series, log and diagnostics)."""
    topics: set[str] = set()
    for key, config in json.loads(layout_path().read_text())["configById"].items():
        topics |= set(config.get("topics", {}))
        topics |= {re.match(r"(/[^.{\[]+)", s["value"]).group(1)  # type: ignore[union-attr]
                   for s in config.get("paths", [])}
        if "topicToRender" in config:
            topics.add(config["topicToRender"])
        assert key.split("!")[0] in {"3D", "Plot", "RosOut", "DiagnosticSummary"}, key
    return topics


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The channels the client saw, the bag's topics, the children's exit codes and logs."""
    log_dir = tmp_path_factory.mktemp("view")
    bag = log_dir / "bag"
    with ros_session(log_dir) as ros:
        ros.start("recorder", f"output:={bag}")
        ros.children["view"] = processes.start(
            [sys.executable, "-m", "kideepc_ros.cli", "view", "--port", "0"], ros.env,
            log_dir / "view.log")
        url_line = re.compile(r"Foxglove WebSocket on (ws://\S+)")
        assert ros.spin_until(lambda: bool(url_line.search(ros.log("view"))), 60.0,
                              alive=("view", "recorder")), ros.logs()
        url = url_line.search(ros.log("view")).group(1)  # type: ignore[union-attr]
        ros.collect_records()
        ros.start("controller", "clock_mode:=sim", "use_sim_time:=true")
        ros.wait_subscriptions_matched(alive=("controller",))
        # The probe, the recorder and the view on /diagnostics; recorder, view, controller
        # on odom: then the run starts with everyone listening.
        assert ros.spin_until(lambda: ros.node.count_subscribers("/diagnostics") >= 3
                              and ros.node.count_subscribers("/odom") >= 3, 30.0,
                              alive=("view", "recorder", "controller")), ros.logs()
        ros.start("ugv_sim", "clock_mode:=sim", "step_timeout:=30.0", "subscribers:=2")
        expected = set(FORWARDED_TOPICS) | set(LIVE_TOPICS)
        seen = asyncio.run(_watch(url, expected, WATCH_TIMEOUT))
        ros.check_alive()
        codes = {name: ros.stop(name) for name in ("controller", "recorder", "ugv_sim", "view")}
        yield {"channels": seen, "bag": bag_topics(bag), "codes": codes, "logs": ros.logs(),
               "view_log": ros.log("view")}


def test_every_advertised_channel_delivers(live: dict[str, Any]) -> None:
    channels = live["channels"]
    listing = "\n".join(f"  {topic:<28} {c['schema']:<38} {c['encoding']:<9} {c['count']}"
                        for topic, c in sorted(channels.items()))
    print(f"\nchannels advertised by kideepc view (topic, schema, encoding, messages):\n"
          f"{listing}")
    assert set(FORWARDED_TOPICS) | set(LIVE_TOPICS) <= set(channels), (listing, live["logs"])
    silent = [topic for topic, c in channels.items() if not c["count"]]
    assert not silent, f"no message on {silent}\n{listing}\n{live['logs']}"
    odom = channels["/odom"]
    assert (odom["schema"], odom["encoding"]) == ("nav_msgs/msg/Odometry", "cdr")
    decoded = jazzy_typestore().deserialize_cdr(odom["first"], "nav_msgs/msg/Odometry")
    assert decoded.header.frame_id == "odom"
    tick = json.loads(channels[TICK_TOPIC]["first"])
    assert channels[TICK_TOPIC]["encoding"] == "json" and {"solve_ms", "pe_rank"} <= set(tick)
    assert channels["/kideepc/travelled_path"]["schema"] == "foxglove.PosesInFrame"
    assert channels["/kideepc/log"]["schema"] == "foxglove.Log"


def test_view_exits_cleanly_on_sigint(live: dict[str, Any]) -> None:
    assert live["codes"] == dict.fromkeys(live["codes"], 0), live["logs"]
    assert "stopped (SIGINT)" in live["view_log"]
    assert "Traceback" not in live["view_log"]


def test_layout_topics_are_in_the_bag_and_the_live_view(live: dict[str, Any]) -> None:
    topics = _layout_topics()
    bag = set(live["bag"])
    print(f"\nlayout topics: {sorted(topics)}\nbag topics: {sorted(bag)}")
    assert topics <= set(live["channels"]), topics - set(live["channels"])
    recorded = topics - set(LIVE_TOPICS)
    assert recorded <= bag, f"not in the bag: {recorded - bag} (bag: {sorted(bag)})"
    assert recorded, "the layout shows nothing a bag holds"
    assert Path(layout_path()).is_file()
