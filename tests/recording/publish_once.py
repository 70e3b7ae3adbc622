"""For test_format.py: publish the first message of every topic of the short run (as message
objects, so this process's rmw serializes them), again every 0.2 s until killed.
Usage: publish_once.py KEY=VALUE ... (scenario overrides)"""

import sys
import time

import rclpy

from railsim_node.recording.schemas import message_class
from railsim_node.ros.messages import MessageBuilder, clock_message
from railsim_node.ros.topics import load_topic_map
from railsim_node.sim import Simulation, load_scenario

sim = Simulation(load_scenario(None, sys.argv[1:]))
builder = MessageBuilder(sim, load_topic_map())
types, qos = builder.topic_types(), builder.qos()
firsts = {}
for topic, msg, _ in builder.messages(sim.step(5000)):
    firsts.setdefault(topic, msg)
firsts["/clock"] = clock_message(123_456_789)
rclpy.init()
node = rclpy.create_node("publish_once")
pubs = {t: node.create_publisher(message_class(types[t]), t, qos[t]) for t in firsts}
while True:  # until the test has one of each (late joiners, best-effort /clock)
    time.sleep(0.2)
    for topic, msg in firsts.items():
        pubs[topic].publish(msg)
