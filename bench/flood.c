/* A UDP flooder for bench/bench_flood.py: sendmmsg in batches, paced every millisecond, since
 * Python cannot send 100k datagrams a second on this machine.
 *
 *   flood DST_IP PORT RATE_PER_S SECONDS FILE [SOURCES]
 *
 * FILE holds the datagrams to cycle through, each as a 2-byte big-endian length and its bytes
 * ("-": random 60-byte datagrams). SOURCES > 0 sends from that many source addresses in turn,
 * 127.1.x.y (all local on Linux), one batch of at most 8 each: a flood that spoofs many hosts,
 * as seen by the receiver. Prints the number of datagrams the kernel accepted. Sends only to
 * DST_IP (the bench gives it a loopback address).
 */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <netinet/in.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/uio.h>
#include <time.h>
#include <unistd.h>

#define BATCH 64
#define MAX_DATAGRAMS 200000
#define MAX_SOURCES 4096

static uint8_t *payloads[MAX_DATAGRAMS];
static size_t sizes[MAX_DATAGRAMS];

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec / 1e9;
}

static size_t load(const char *path) {
    if (strcmp(path, "-") == 0) {
        for (size_t i = 0; i < 1024; i++) {
            payloads[i] = malloc(60);
            for (size_t j = 0; j < 60; j++) payloads[i][j] = (uint8_t)rand();
            sizes[i] = 60;
        }
        return 1024;
    }
    FILE *f = fopen(path, "rb");
    if (!f) { perror(path); exit(2); }
    size_t n = 0;
    uint8_t len_be[2];
    while (n < MAX_DATAGRAMS && fread(len_be, 1, 2, f) == 2) {
        size_t size = ((size_t)len_be[0] << 8) | len_be[1];
        payloads[n] = malloc(size ? size : 1);
        if (fread(payloads[n], 1, size, f) != size) break;
        sizes[n++] = size;
    }
    fclose(f);
    if (n == 0) { fprintf(stderr, "%s: no datagrams\n", path); exit(2); }
    return n;
}

int main(int argc, char **argv) {
    if (argc != 6 && argc != 7) {
        fprintf(stderr, "usage: flood DST_IP PORT RATE_PER_S SECONDS FILE|- [SOURCES]\n");
        return 2;
    }
    struct sockaddr_in dst = {.sin_family = AF_INET, .sin_port = htons(atoi(argv[2]))};
    if (inet_pton(AF_INET, argv[1], &dst.sin_addr) != 1) { fprintf(stderr, "bad ip\n"); return 2; }
    double rate = atof(argv[3]), seconds = atof(argv[4]);
    size_t count = load(argv[5]);
    int sources = argc == 7 ? atoi(argv[6]) : 0;
    if (sources < 0 || sources > MAX_SOURCES) { fprintf(stderr, "bad SOURCES\n"); return 2; }
    static int socks[MAX_SOURCES];
    int nsocks = sources > 0 ? sources : 1;
    for (int i = 0; i < nsocks; i++) {
        socks[i] = socket(AF_INET, SOCK_DGRAM, 0);
        if (socks[i] < 0) { perror("socket"); return 2; }
        int small = 4096; /* the cookie replies it gets: the kernel drops what does not fit */
        setsockopt(socks[i], SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
        if (sources > 0) {
            struct sockaddr_in src = {.sin_family = AF_INET, .sin_port = 0};
            src.sin_addr.s_addr = htonl((127u << 24) | (1u << 16) | ((unsigned)(i / 200) << 8)
                                        | (unsigned)(i % 200 + 1));
            if (bind(socks[i], (struct sockaddr *)&src, sizeof src) < 0) {
                perror("bind");
                return 2;
            }
        }
        if (connect(socks[i], (struct sockaddr *)&dst, sizeof dst) < 0) {
            perror("connect");
            return 2;
        }
    }
    int batch_max = sources > 0 ? 8 : BATCH;
    int turn = 0;
    struct mmsghdr msgs[BATCH];
    struct iovec iov[BATCH];
    double start = now_s(), due = 0;
    unsigned long long sent = 0, next = 0;
    while (now_s() - start < seconds) {
        double elapsed = now_s() - start;
        due = rate * elapsed;
        while ((double)sent < due) {
            int batch = (int)(due - (double)sent);
            if (batch > batch_max) batch = batch_max;
            if (batch < 1) batch = 1;
            memset(msgs, 0, sizeof msgs);
            for (int i = 0; i < batch; i++) {
                size_t at = (size_t)(next++ % count);
                iov[i].iov_base = payloads[at];
                iov[i].iov_len = sizes[at];
                msgs[i].msg_hdr.msg_iov = &iov[i];
                msgs[i].msg_hdr.msg_iovlen = 1;
            }
            int sock = socks[turn];
            turn = (turn + 1) % nsocks;
            int done = sendmmsg(sock, msgs, batch, 0);
            if (done <= 0) { sent += batch; continue; } /* ECONNREFUSED etc.: counted as tried */
            sent += (unsigned long long)done;
        }
        struct timespec pause = {0, 1000000};
        nanosleep(&pause, NULL);
    }
    printf("%llu\n", sent);
    return 0;
}
