"""The envelope the pythonfmu FMUs' loader (fmu_src/vehicle4wd_loader/loader.c) puts around a serialized FMU
state: magic "V4PS", format version 2, payload size (uint64), CRC-32 (zlib's) of the identity and the
payload, the identity's length; little-endian, 24 bytes; then the FMU's identity ("<modelIdentifier>
FMI 2.0 <GUID>") and the adapter's own bytes (JSON). Tests that craft states use it to reach the
adapter's own validation behind the envelope's."""
import struct
import zlib

MAGIC, VERSION, HEADER = 0x53503456, 2, struct.Struct("<IIQII")


def split(data):
    """(identity, payload) of a serialized state whose envelope checks."""
    data = bytes(data)
    magic, version, size, crc, id_size = HEADER.unpack_from(data)
    rest = data[HEADER.size:]
    assert (magic, version, size, crc) == (MAGIC, VERSION, len(rest) - id_size, zlib.crc32(rest))
    return rest[:id_size], rest[id_size:]


def unwrap(data):
    return split(data)[1]


def identity_of(data):
    return split(data)[0].decode()


def wrap(payload, identity):
    identity = identity.encode() if isinstance(identity, str) else identity
    return HEADER.pack(MAGIC, VERSION, len(payload), zlib.crc32(identity + payload), len(identity)) + identity + payload
