"""Recording to rosbag2-compatible MCAP and reading it back (replay, recover, --from-recording).

    from railsim_node.recording import Recorder, Recording
    rec = Recorder(path, topic_types, qos, scenario_yaml)   # see writer.Recorder
    Recording(path).messages()                              # see reader.Recording
"""

from .reader import Recording, RecordingReadError
from .writer import BagWriter, Recorder, RecordingError

__all__ = ["BagWriter", "Recorder", "Recording", "RecordingError", "RecordingReadError"]
