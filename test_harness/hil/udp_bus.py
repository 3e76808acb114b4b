"""A python-can bus on the rig runner's loopback transport (fmu_src/rig/rt_transport.h): every
CAN frame one UDP datagram on 127.0.0.1 in SocketCAN's struct can_frame layout (16 bytes:
identifier u32 little endian with bit 31 extended, bit 30 remote, bit 29 error frame; length;
3 bytes padding; 8 data bytes). For tests and machines without a CAN module; a real rig uses
SocketCAN (interface "socketcan").

    can.Bus(interface="v4udp", channel="LOCALPORT:PEERPORT[,PEERPORT...]")

receives on 127.0.0.1:LOCALPORT and sends each frame to every peer port (the registered python-can
interface "v4udp", pyproject's can.interface entry point). A point-to-point link between two
nodes, or a star of them: each node lists the others as peers.
"""
import select
import socket
import struct
import time

import can

INTERFACE = "v4udp"
DATAGRAM = struct.Struct("<IB3x8s")      # 16 bytes
EXTENDED, REMOTE, ERROR = 0x80000000, 0x40000000, 0x20000000


def parse_channel(channel):
    """(local port, [peer ports]) of "LOCAL:PEER[,PEER...]"; ValueError otherwise."""
    try:
        local, peers = str(channel).split(":", 1)
        ports = [int(local)] + [int(p) for p in peers.split(",")]
    except ValueError:
        raise ValueError(f"{INTERFACE} channel {channel!r}: expected LOCALPORT:PEERPORT[,PEERPORT...]") from None
    if not all(0 < p < 65536 for p in ports):
        raise ValueError(f"{INTERFACE} channel {channel!r}: ports are 1..65535")
    return ports[0], ports[1:]


def pack(msg):
    flags = (EXTENDED if msg.is_extended_id else 0) | (REMOTE if msg.is_remote_frame else 0) | \
            (ERROR if msg.is_error_frame else 0)
    mask = 0x1FFFFFFF if msg.is_extended_id else 0x7FF
    data = bytes(msg.data)[:8]
    return DATAGRAM.pack((msg.arbitration_id & mask) | flags, len(data), data.ljust(8, b"\0"))


def unpack(datagram, channel=None, timestamp=None):
    """The can.Message of a datagram, None if it is not one."""
    if len(datagram) != DATAGRAM.size:
        return None
    word, dlc, data = DATAGRAM.unpack(datagram)
    if dlc > 8:
        return None
    extended = bool(word & EXTENDED)
    return can.Message(timestamp=time.time() if timestamp is None else timestamp,
                       arbitration_id=word & (0x1FFFFFFF if extended else 0x7FF), is_extended_id=extended,
                       is_remote_frame=bool(word & REMOTE), is_error_frame=bool(word & ERROR),
                       dlc=dlc, data=data[:dlc], channel=channel, is_rx=True)


class UdpLoopbackBus(can.BusABC):
    """python-can's side of the loopback transport (see the module's docstring)."""

    def __init__(self, channel, receive_own_messages=False, **kwargs):
        local, peers = parse_channel(channel)
        self.channel_info = f"{INTERFACE} 127.0.0.1:{local} -> {','.join(map(str, peers))}"
        self._peers = [("127.0.0.1", p) for p in peers]
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind(("127.0.0.1", local))
        except OSError as e:
            self._sock.close()
            raise can.CanInitializationError(f"{INTERFACE}: cannot bind 127.0.0.1:{local}: {e}") from e
        self._sock.setblocking(False)
        self._channel = channel
        super().__init__(channel=channel, **kwargs)

    def _recv_internal(self, timeout):
        if timeout is None or timeout > 0:
            ready, _, _ = select.select([self._sock], [], [], timeout)
            if not ready:
                return None, False
        while True:
            try:
                datagram = self._sock.recv(64)
            except (BlockingIOError, InterruptedError):
                return None, False
            msg = unpack(datagram, self._channel)
            if msg is not None:
                return msg, False

    def send(self, msg, timeout=None):
        datagram = pack(msg)
        for peer in self._peers:
            try:
                self._sock.sendto(datagram, peer)
            except ConnectionRefusedError:       # no one listening there yet: a bus without that node
                pass
            except OSError as e:
                raise can.CanOperationError(f"{INTERFACE}: send to {peer[1]}: {e}") from e

    def shutdown(self):
        super().shutdown()
        self._sock.close()
