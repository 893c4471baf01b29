"""The file formats, in one room: the CDR codec of the graph's messages (:mod:`.cdr`), the MCAP
writer (:mod:`.mcap_writer`), its recovery (:mod:`.mcap_recover`), the reader
(:mod:`.mcap_reader`, on the mcap library's reader) and the ``ros2msg`` schemas
(:mod:`.msg_definitions`). Each is checked against the mcap library, mcap-ros2-support and
rosbags on the same files (``tests/test_formats.py``).

Every MCAP file the project writes goes through :class:`.mcap_writer.McapWriter`, and each of
its uses needs what the mcap library's ``Writer`` does not offer: the recorder and the
in-process backend write messages at the rate of the loop (one ``struct.pack`` per message, or
a block of samples at once, where the library builds a record object per message), and
recovery copies whole chunks without decompressing them (the library's Writer has no call for
a finished chunk). Where a test needs a file made by another writer, it uses the library's.
"""
