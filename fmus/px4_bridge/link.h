/* The bridge's TCP server and clock (POSIX sockets, CLOCK_MONOTONIC): a listening socket on
 * a loopback (or given) IPv4 address, one accepted connection, sends and receives with
 * timeouts, sleeping to an absolute time. Every failure is a one-line message. */
#ifndef COSIM_LINK_H
#define COSIM_LINK_H

#include <stddef.h>
#include <stdint.h>

/* cdef-begin */
/* seconds of a monotonic clock */
double link_now(void);
/* sleep until link_now() >= t (returns at once if it is already) */
void link_sleep_until(double t);
/* a non-blocking listening socket on address:port (port 0: any free one); 0 with *fd and the
 * bound port, or -1 with the message */
int link_listen(const char *address, int port, int *fd, int *bound, char *msg, size_t len);
/* 1 with *conn (non-blocking, TCP_NODELAY) when a peer connected within timeout s, 0 when
 * none did, -1 with the message */
int link_accept(int fd, double timeout, int *conn, char *msg, size_t len);
/* send all n bytes within timeout s: 0, or -1 with the message */
int link_send(int fd, const uint8_t *data, size_t n, double timeout, char *msg, size_t len);
/* receive what is there within timeout s: the byte count (> 0), 0 when nothing came, -1 when
 * the peer closed the connection or it failed (message) */
long link_recv(int fd, uint8_t *buf, size_t cap, double timeout, char *msg, size_t len);
void link_close(int fd);
/* cdef-end */

#endif
