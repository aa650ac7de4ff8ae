"""rosbag2 bags with MCAP storage: write crash-safely, open with clear errors, recover.

A bag is what ``ros2 bag record -s mcap`` writes: a directory with ``metadata.yaml``
(rosbag2 version 9) and ``<name>_0.mcap`` (profile ``ros2``, ``ros2msg`` schemas with the full
message definitions, CDR messages, channel metadata ``offered_qos_profiles`` and
``topic_type_hash``). The MCAP records come from the ``mcap`` library; reading goes through
rosbags' ``AnyReader``; nothing here imports rclpy.

Crash safety: :class:`BagWriter` closes its MCAP chunk and fsyncs the file at least every
``flush_period`` seconds, so a SIGKILL or power cut loses at most the messages of the chunk in
progress. Channel metadata carries everything ``metadata.yaml`` needs, so :func:`recover`
rebuilds a complete bag from the chunks that reached the disk.
"""

from .reader import RECOVER_HINT, BagMessage, bag_topics, check_bag, open_bag, read_messages
from .recover import RecoveryReport, recover
from .topics import BagError, BagTopic, jazzy_typestore, message_definition, topic_from_type
from .writer import ROSBAG2_VERSION, BagWriteError, BagWriter, free_space

__all__ = ["RECOVER_HINT", "ROSBAG2_VERSION", "BagError", "BagMessage", "BagTopic",
           "BagWriteError", "BagWriter", "RecoveryReport", "bag_topics", "check_bag",
           "free_space", "jazzy_typestore", "message_definition", "open_bag", "read_messages",
           "recover", "topic_from_type"]
