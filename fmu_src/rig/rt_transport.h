/* CAN for the rig runner: SocketCAN raw sockets (can0, vcan0 ...) and, for tests and machines
 * without a CAN module, a loopback transport: each CAN frame one UDP datagram on 127.0.0.1 in
 * SocketCAN's struct can_frame layout (16 bytes: identifier u32 little endian with bit 31 =
 * extended, bit 30 = remote, bit 29 = error frame; length u8; 3 bytes padding; 8 data bytes),
 * the format of the python-can bus class test_harness/hil/udp_bus.py. Non-blocking. */
#ifndef RT_TRANSPORT_H
#define RT_TRANSPORT_H

#include <stddef.h>
#include <stdint.h>

#define RT_CAN_EXTENDED 1u
#define RT_CAN_REMOTE 2u
#define RT_CAN_ERROR 4u
#define RT_UDP_DATAGRAM 16

typedef struct {
    uint32_t id;
    uint8_t dlc;
    uint8_t flags;               /* RT_CAN_* */
    uint8_t data[8];
} RtCanFrame;

typedef struct RtTransport RtTransport;

/* "socketcan:IFACE" or "IFACE" (SocketCAN), "udp:LOCALPORT:PEERPORT[,PEERPORT...]" (loopback:
 * receives on 127.0.0.1:LOCALPORT, sends each frame to every peer port). NULL with a message. */
RtTransport* rt_transport_open(const char* spec, char* err, size_t n);
int rt_transport_recv(RtTransport* t, RtCanFrame* frame);       /* 1 a frame, 0 none waiting, -1 error */
int rt_transport_send(RtTransport* t, const RtCanFrame* frame); /* 0 sent, -1 not (errno) */
const char* rt_transport_channel(const RtTransport* t);         /* "vcan0", "udp" (the candump channel) */
void rt_transport_close(RtTransport* t);

/* the 16-byte datagram of a frame and back (the loopback format) */
void rt_udp_encode(const RtCanFrame* frame, uint8_t out[RT_UDP_DATAGRAM]);
int rt_udp_decode(const uint8_t* in, size_t n, RtCanFrame* frame);   /* 0 ok, -1 not a frame */

#endif /* RT_TRANSPORT_H */
