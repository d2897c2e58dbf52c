"""A 1x player whose one consumer never acknowledges: the player process's CPU while its window
is full (docs/notes/s8-flow.md, "slow mode"). Run from the repository root with the PYTHONPATH
of the code to measure: `python tools/player_stall_cpu.py DOMAIN`."""
import os, time, sys
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from exo_msgs_py import topics
from exo_msgs_py.definitions import message_class
from exo_nodes.graph import new_context, make_executor
from exo_nodes.flow import FlowReporter
from exo_nodes.player import Player
from exo_msgs_py.mcap_io import BagReader
bag = "bags/chair_comfort.mcap"
ctx = new_context([], domain_id=int(sys.argv[1]))
chans = [t for t in BagReader(bag).topics if t != topics.INFO]
sink = Node("sink", context=ctx)  # never spun: takes nothing
for t in chans + [topics.CLOCK]:
    sink.create_subscription(message_class(topics.type_of(t)) if t != topics.CLOCK else message_class(topics.CLOCK_TYPE), t, lambda m: None, 10 if t == topics.CLOCK else 600, raw=True)
fake = Node("fake", context=ctx)
rep = FlowReporter(fake, chans, ["player"], 500)
player = Player(ctx, [Parameter("bag", value=bag), Parameter("rate", value=1.0), Parameter("consumers", value=["fake"]), Parameter("check", value="full")])
ex = make_executor(ctx); ex.add_node(player); ex.add_node(fake)
rep.announce_ready()
end = time.monotonic() + 30
while time.monotonic() < end and not (player._phase.name == "PLAYING" and player._flow.room() == 0):
    ex.spin_once(timeout_sec=0.01)
print("window full after %.1f s of the replay" % ((time.monotonic_ns() - player._start_wall_ns) / 1e9))
c0 = time.process_time(); t0 = time.monotonic()
while time.monotonic() - t0 < 5.0:
    ex.spin_once(timeout_sec=0.05)
print("process CPU while stalled: %.3f s per s (room %d)" % ((time.process_time() - c0) / (time.monotonic() - t0), player._flow.room()))
player.request_stop(); player.close(); ex.shutdown(); ctx.try_shutdown()
os._exit(0)
