/* SocketCAN and UDP-loopback transports of the rig runner (rt_transport.h). */
#include <errno.h>
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <netinet/in.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>
#include <arpa/inet.h>

#include "rt_transport.h"

#define MAX_PEERS 8

struct RtTransport {
    int fd;
    int udp;
    char channel[IFNAMSIZ + 8];
    struct sockaddr_in peers[MAX_PEERS];
    int npeers;
};

void rt_udp_encode(const RtCanFrame* frame, uint8_t out[RT_UDP_DATAGRAM])
{
    uint32_t id = frame->id & (frame->flags & RT_CAN_EXTENDED ? 0x1FFFFFFFu : 0x7FFu);
    int i;
    if (frame->flags & RT_CAN_EXTENDED) id |= 0x80000000u;
    if (frame->flags & RT_CAN_REMOTE) id |= 0x40000000u;
    if (frame->flags & RT_CAN_ERROR) id |= 0x20000000u;
    memset(out, 0, RT_UDP_DATAGRAM);
    for (i = 0; i < 4; i++) out[i] = (uint8_t)(id >> (8 * i));
    out[4] = frame->dlc > 8 ? 8 : frame->dlc;
    memcpy(out + 8, frame->data, out[4]);
}

int rt_udp_decode(const uint8_t* in, size_t n, RtCanFrame* frame)
{
    uint32_t id = 0;
    int i;
    if (n != RT_UDP_DATAGRAM || in[4] > 8) return -1;
    for (i = 0; i < 4; i++) id |= (uint32_t)in[i] << (8 * i);
    frame->flags = (uint8_t)((id & 0x80000000u ? RT_CAN_EXTENDED : 0u) | (id & 0x40000000u ? RT_CAN_REMOTE : 0u)
                             | (id & 0x20000000u ? RT_CAN_ERROR : 0u));
    frame->id = id & (frame->flags & RT_CAN_EXTENDED ? 0x1FFFFFFFu : 0x7FFu);
    frame->dlc = in[4];
    memset(frame->data, 0, sizeof frame->data);
    memcpy(frame->data, in + 8, frame->dlc);
    return 0;
}

static int parse_port(const char* text, char** end)
{
    long port = strtol(text, end, 10);
    return *end != text && port > 0 && port < 65536 ? (int)port : -1;
}

static RtTransport* open_udp(const char* spec, char* err, size_t n)
{
    RtTransport* t = calloc(1, sizeof *t);
    struct sockaddr_in local;
    char* end;
    int port = parse_port(spec, &end);
    if (!t) { snprintf(err, n, "out of memory"); return NULL; }
    t->udp = 1;
    snprintf(t->channel, sizeof t->channel, "udp");
    if (port < 0 || *end != ':') {
        snprintf(err, n, "--can udp:%s: expected udp:LOCALPORT:PEERPORT[,PEERPORT...]", spec);
        free(t);
        return NULL;
    }
    do {
        int peer = parse_port(end + 1, &end);
        if (peer < 0 || t->npeers == MAX_PEERS || (*end != ',' && *end != '\0')) {
            snprintf(err, n, "--can udp:%s: expected udp:LOCALPORT:PEERPORT[,PEERPORT...] (at most %d peers)", spec,
                     MAX_PEERS);
            free(t);
            return NULL;
        }
        memset(&t->peers[t->npeers], 0, sizeof t->peers[0]);
        t->peers[t->npeers].sin_family = AF_INET;
        t->peers[t->npeers].sin_port = htons((uint16_t)peer);
        t->peers[t->npeers].sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        t->npeers++;
    } while (*end == ',');
    t->fd = socket(AF_INET, SOCK_DGRAM, 0);
    memset(&local, 0, sizeof local);
    local.sin_family = AF_INET;
    local.sin_port = htons((uint16_t)port);
    local.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (t->fd < 0 || bind(t->fd, (struct sockaddr*)&local, sizeof local) != 0
        || fcntl(t->fd, F_SETFL, fcntl(t->fd, F_GETFL) | O_NONBLOCK) != 0) {
        snprintf(err, n, "cannot open the loopback transport on 127.0.0.1:%d: %s", port, strerror(errno));
        if (t->fd >= 0) close(t->fd);
        free(t);
        return NULL;
    }
    return t;
}

static RtTransport* open_socketcan(const char* iface, char* err, size_t n)
{
    RtTransport* t = calloc(1, sizeof *t);
    struct ifreq ifr;
    struct sockaddr_can addr;
    if (!t) { snprintf(err, n, "out of memory"); return NULL; }
    if (strlen(iface) == 0 || strlen(iface) >= IFNAMSIZ) {
        snprintf(err, n, "--can %s: not a network interface name", iface);
        free(t);
        return NULL;
    }
    snprintf(t->channel, sizeof t->channel, "%s", iface);
    t->fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (t->fd < 0) {
        snprintf(err, n, "cannot open CAN interface %s: no SocketCAN raw socket: %s (kernel modules can, can_raw "
                 "loaded? docs/hil.md, the rig recipe; --can udp:... is the loopback transport)", iface,
                 strerror(errno));
        free(t);
        return NULL;
    }
    memset(&ifr, 0, sizeof ifr);
    memcpy(ifr.ifr_name, iface, strlen(iface));
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    if (ioctl(t->fd, SIOCGIFINDEX, &ifr) != 0 || (addr.can_ifindex = ifr.ifr_ifindex,
                                                  bind(t->fd, (struct sockaddr*)&addr, sizeof addr) != 0)
        || fcntl(t->fd, F_SETFL, fcntl(t->fd, F_GETFL) | O_NONBLOCK) != 0) {
        snprintf(err, n, "cannot open CAN interface %s: %s (see docs/hil.md, the rig recipe: ip link add/set up)",
                 iface, strerror(errno));
        close(t->fd);
        free(t);
        return NULL;
    }
    return t;
}

RtTransport* rt_transport_open(const char* spec, char* err, size_t n)
{
    if (strncmp(spec, "udp:", 4) == 0) return open_udp(spec + 4, err, n);
    if (strncmp(spec, "socketcan:", 10) == 0) return open_socketcan(spec + 10, err, n);
    return open_socketcan(spec, err, n);
}

int rt_transport_recv(RtTransport* t, RtCanFrame* frame)
{
    for (;;) {
        if (t->udp) {
            uint8_t buffer[64];
            ssize_t got = recv(t->fd, buffer, sizeof buffer, 0);
            if (got < 0) return errno == EAGAIN || errno == EWOULDBLOCK ? 0 : errno == EINTR ? 0 : -1;
            if (rt_udp_decode(buffer, (size_t)got, frame) == 0) return 1;
            /* not a frame: skipped */
        } else {
            struct can_frame cf;
            ssize_t got = read(t->fd, &cf, sizeof cf);
            if (got < 0) return errno == EAGAIN || errno == EWOULDBLOCK ? 0 : errno == EINTR ? 0 : -1;
            if (got != (ssize_t)sizeof cf) continue;
            frame->flags = (uint8_t)((cf.can_id & CAN_EFF_FLAG ? RT_CAN_EXTENDED : 0u)
                                     | (cf.can_id & CAN_RTR_FLAG ? RT_CAN_REMOTE : 0u)
                                     | (cf.can_id & CAN_ERR_FLAG ? RT_CAN_ERROR : 0u));
            frame->id = cf.can_id & (cf.can_id & CAN_EFF_FLAG ? CAN_EFF_MASK : CAN_SFF_MASK);
            frame->dlc = cf.can_dlc > 8 ? 8 : cf.can_dlc;
            memcpy(frame->data, cf.data, 8);
            return 1;
        }
    }
}

int rt_transport_send(RtTransport* t, const RtCanFrame* frame)
{
    if (t->udp) {
        uint8_t buffer[RT_UDP_DATAGRAM];
        int i, status = 0;
        rt_udp_encode(frame, buffer);
        for (i = 0; i < t->npeers; i++)
            if (sendto(t->fd, buffer, sizeof buffer, MSG_DONTWAIT, (struct sockaddr*)&t->peers[i],
                       sizeof t->peers[i]) != (ssize_t)sizeof buffer && errno != ECONNREFUSED)
                status = -1;
        return status;
    } else {
        struct can_frame cf;
        memset(&cf, 0, sizeof cf);
        cf.can_id = frame->id | (frame->flags & RT_CAN_EXTENDED ? CAN_EFF_FLAG : 0u);
        cf.can_dlc = frame->dlc;
        memcpy(cf.data, frame->data, frame->dlc);
        return write(t->fd, &cf, sizeof cf) == (ssize_t)sizeof cf ? 0 : -1;
    }
}

const char* rt_transport_channel(const RtTransport* t) { return t->channel; }

void rt_transport_close(RtTransport* t)
{
    if (!t) return;
    if (t->fd >= 0) close(t->fd);
    free(t);
}
