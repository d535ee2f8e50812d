"""Text chunks (``tEXt``) of PNG files: how a saved picture carries its save id."""
from __future__ import annotations

import struct
import zlib

_PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
#: The signature and the IHDR chunk (length, type, 13 bytes, CRC) [bytes].
_PNG_HEADER_BYTES = 8 + 4 + 4 + 13 + 4


def png_with_text(data: bytes, keyword: str, text: str) -> bytes:
    """The PNG ``data`` with a ``tEXt`` chunk ``keyword``: ``text`` (Latin-1) after its
    header. Raises ValueError when ``data`` is not a PNG."""
    if not (data.startswith(_PNG_SIGNATURE) and data[12:16] == b'IHDR'):
        raise ValueError('not a PNG image')
    body = keyword.encode('latin-1') + b'\0' + text.encode('latin-1')
    chunk = struct.pack('>I', len(body)) + b'tEXt' + body + \
        struct.pack('>I', zlib.crc32(b'tEXt' + body))
    return data[:_PNG_HEADER_BYTES] + chunk + data[_PNG_HEADER_BYTES:]


def png_text(data: bytes) -> dict[str, str]:
    """The ``tEXt`` chunks before the image data of the PNG ``data``, by keyword; {} when
    ``data`` is not a PNG."""
    out: dict[str, str] = {}
    if not data.startswith(_PNG_SIGNATURE):
        return out
    pos = len(_PNG_SIGNATURE)
    while pos + 8 <= len(data):
        length, kind = struct.unpack('>I4s', data[pos:pos + 8])
        if kind in (b'IDAT', b'IEND'):
            break
        if kind == b'tEXt':
            keyword, _, text = data[pos + 8:pos + 8 + length].partition(b'\0')
            out[keyword.decode('latin-1')] = text.decode('latin-1')
        pos += 12 + length
    return out
