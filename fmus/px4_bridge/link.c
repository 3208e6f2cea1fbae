/* TCP server and clock of the PX4 bridge (see link.h). POSIX.1-2008: sockets, poll,
 * clock_gettime(CLOCK_MONOTONIC), nanosleep. On other systems every call fails with a message
 * saying so. */
#define _POSIX_C_SOURCE 200809L

#include "link.h"

#include "../common/cosim_model.h"

#if defined(_WIN32)

double link_now(void)
{
    return 0.0;
}

void link_sleep_until(double t)
{
    (void)t;
}

int link_listen(const char *address, int port, int *fd, int *bound, char *msg, size_t len)
{
    (void)address, (void)port, (void)fd, (void)bound;
    return cosim_fail(msg, len, "px4_bridge: TCP sockets are implemented for POSIX systems only");
}

int link_accept(int fd, double timeout, int *conn, char *msg, size_t len)
{
    (void)fd, (void)timeout, (void)conn;
    return cosim_fail(msg, len, "px4_bridge: TCP sockets are implemented for POSIX systems only");
}

int link_send(int fd, const uint8_t *data, size_t n, double timeout, char *msg, size_t len)
{
    (void)fd, (void)data, (void)n, (void)timeout;
    return cosim_fail(msg, len, "px4_bridge: TCP sockets are implemented for POSIX systems only");
}

long link_recv(int fd, uint8_t *buf, size_t cap, double timeout, char *msg, size_t len)
{
    (void)fd, (void)buf, (void)cap, (void)timeout;
    return cosim_fail(msg, len, "px4_bridge: TCP sockets are implemented for POSIX systems only");
}

void link_close(int fd)
{
    (void)fd;
}

#else

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#ifndef MSG_NOSIGNAL
#define MSG_NOSIGNAL 0 /* macOS: SO_NOSIGPIPE is set on the socket instead */
#endif

double link_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void link_sleep_until(double t)
{
    double now = link_now();
    while (now < t) {
        struct timespec ts;
        double d = t - now;
        ts.tv_sec = (time_t)d;
        ts.tv_nsec = (long)((d - (double)ts.tv_sec) * 1e9);
        nanosleep(&ts, NULL);
        now = link_now();
    }
}

static int nonblocking(int fd)
{
    int flags = fcntl(fd, F_GETFL, 0);
    return flags < 0 ? -1 : fcntl(fd, F_SETFL, flags | O_NONBLOCK);
}

/* poll one fd for events within timeout s (a negative timeout: 0); 1 ready, 0 not, -1 error */
static int wait_for(int fd, short events, double timeout)
{
    struct pollfd p;
    int ms = timeout > 0.0 ? (int)ceil(timeout * 1000.0) : 0, r;
    p.fd = fd;
    p.events = events;
    p.revents = 0;
    do {
        r = poll(&p, 1, ms);
    } while (r < 0 && errno == EINTR);
    return r < 0 ? -1 : r > 0;
}

int link_listen(const char *address, int port, int *fd, int *bound, char *msg, size_t len)
{
    struct sockaddr_in sa;
    socklen_t sl = sizeof sa;
    int s, one = 1;
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    sa.sin_port = htons((uint16_t)port);
    if (inet_pton(AF_INET, address, &sa.sin_addr) != 1) {
        return cosim_fail(msg, len, "address must be an IPv4 address like 127.0.0.1, got '%s'",
                          address);
    }
    s = socket(AF_INET, SOCK_STREAM, 0);
    if (s < 0) {
        return cosim_fail(msg, len, "cannot open a TCP socket: %s", strerror(errno));
    }
    setsockopt(s, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    if (bind(s, (struct sockaddr *)&sa, sizeof sa) != 0) {
        int e = errno;
        close(s);
        return cosim_fail(msg, len, "cannot listen on %s:%d for PX4: %s", address, port,
                          strerror(e));
    }
    if (listen(s, 1) != 0 || nonblocking(s) != 0) {
        int e = errno;
        close(s);
        return cosim_fail(msg, len, "cannot listen on %s:%d for PX4: %s", address, port,
                          strerror(e));
    }
    getsockname(s, (struct sockaddr *)&sa, &sl);
    *fd = s;
    *bound = ntohs(sa.sin_port);
    return 0;
}

int link_accept(int fd, double timeout, int *conn, char *msg, size_t len)
{
    int c, one = 1, r = wait_for(fd, POLLIN, timeout);
    if (r < 0) {
        return cosim_fail(msg, len, "waiting for PX4 to connect: %s", strerror(errno));
    }
    if (r == 0) {
        return 0;
    }
    c = accept(fd, NULL, NULL);
    if (c < 0) {
        if (errno == EAGAIN || errno == EWOULDBLOCK || errno == ECONNABORTED || errno == EINTR) {
            return 0;
        }
        return cosim_fail(msg, len, "accepting PX4's connection: %s", strerror(errno));
    }
    setsockopt(c, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
#ifdef SO_NOSIGPIPE
    setsockopt(c, SOL_SOCKET, SO_NOSIGPIPE, &one, sizeof one);
#endif
    if (nonblocking(c) != 0) {
        int e = errno;
        close(c);
        return cosim_fail(msg, len, "configuring PX4's connection: %s", strerror(e));
    }
    *conn = c;
    return 1;
}

int link_send(int fd, const uint8_t *data, size_t n, double timeout, char *msg, size_t len)
{
    double deadline = link_now() + timeout;
    while (n > 0) {
        ssize_t k = send(fd, data, n, MSG_NOSIGNAL);
        if (k > 0) {
            data += k;
            n -= (size_t)k;
            continue;
        }
        if (k < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) {
            double left = deadline - link_now();
            if (left <= 0.0) {
                return cosim_fail(msg, len, "PX4 took no data for %g s (connection stalled)",
                                  timeout);
            }
            wait_for(fd, POLLOUT, left);
            continue;
        }
        if (k < 0 && (errno == EPIPE || errno == ECONNRESET)) {
            return cosim_fail(msg, len, "PX4 closed the simulator connection");
        }
        return cosim_fail(msg, len, "sending to PX4: %s", strerror(errno));
    }
    return 0;
}

long link_recv(int fd, uint8_t *buf, size_t cap, double timeout, char *msg, size_t len)
{
    ssize_t k;
    int r = wait_for(fd, POLLIN, timeout);
    if (r < 0) {
        return cosim_fail(msg, len, "waiting for PX4: %s", strerror(errno));
    }
    if (r == 0) {
        return 0;
    }
    k = recv(fd, buf, cap, 0);
    if (k > 0) {
        return (long)k;
    }
    if (k == 0 || errno == ECONNRESET) {
        return cosim_fail(msg, len, "PX4 closed the simulator connection");
    }
    if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) {
        return 0;
    }
    return cosim_fail(msg, len, "receiving from PX4: %s", strerror(errno));
}

void link_close(int fd)
{
    close(fd);
}

#endif
