"""The MCAP format's constants (https://mcap.dev/spec).

One definition for what :mod:`.writer` writes and :mod:`.bag`'s indexed reader reads.
"""

from __future__ import annotations

import numpy as np

#: The first and last 8 bytes of an MCAP file.
MAGIC = b'\x89MCAP0\r\n'

# Record opcodes.
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX = 1, 2, 3, 4, 5, 6, 7
CHUNK_INDEX, ATTACHMENT_INDEX, STATISTICS, METADATA_INDEX = 8, 0x0A, 0x0B, 0x0D
SUMMARY_OFFSET, DATA_END = 0x0E, 0x0F

#: A Message record before its data: opcode, length, channel, sequence, log and publish time.
MESSAGE_PREFIX = np.dtype([('opcode', 'u1'), ('length', '<u8'), ('channel', '<u2'),
                           ('sequence', '<u4'), ('log_time', '<u8'), ('publish_time', '<u8')])

#: A Footer record: opcode, length, summary start, summary offset start, summary CRC.
FOOTER_RECORD_SIZE = 1 + 8 + 8 + 8 + 4
