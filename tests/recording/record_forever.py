"""A recording process for the crash tests: WrenchStamped at 10 kHz of sim time, written in
10 ms blocks through `Recorder`, sim time paced at about real time; after each block it prints
the last stamp written (ns) on stdout. Usage: record_forever.py FILE FLUSH_INTERVAL_S"""

import sys
import time

from geometry_msgs.msg import WrenchStamped
from rclpy.qos import QoSProfile

from railsim_node.recording import Recorder

BLOCK = 100           # samples per block
DT_NS = 100_000       # 10 kHz

path, flush = sys.argv[1], float(sys.argv[2])
rec = Recorder(path, {"/f": "geometry_msgs/msg/WrenchStamped"}, {"/f": QoSProfile(depth=100)},
               "name: forever\n", flush_interval_s=flush)
i = 0
start = time.perf_counter()
while True:
    for _ in range(BLOCK):
        t = i * DT_NS
        m = WrenchStamped()
        m.header.stamp.sec, m.header.stamp.nanosec = t // 10**9, t % 10**9
        m.wrench.force.z = float(i)
        rec.write("/f", m, t)
        i += 1
    print(t, flush=True)
    ahead = t / 1e9 - (time.perf_counter() - start)
    if ahead > 0:
        time.sleep(ahead)
