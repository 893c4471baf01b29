"""The file formats, in one room: the CDR codec of the graph's messages (:mod:`.cdr`), the MCAP
writer (:mod:`.mcap_writer`), its recovery (:mod:`.mcap_recover`), the reader
(:mod:`.mcap_reader`) and the ``ros2msg`` schemas (:mod:`.msg_definitions`). Each is checked
against the mcap library, mcap-ros2-support and rosbags on the same files
(``tests/test_formats.py``)."""
