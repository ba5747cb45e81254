/* The machine's own limit: a bare 1 kHz loop sleeping to absolute deadlines (clock_nanosleep on
 * CLOCK_MONOTONIC), SCHED_FIFO where allowed, optionally spinning the last SPIN_US before each
 * deadline as hapnet's --spin-us does. Prints one JSON line: lateness (wake minus deadline) p50,
 * p99 and max in µs, how many wakes were more than a period late, and the policy it got. Given a
 * PORT, it is also a C sender: a 64-byte datagram to 127.0.0.1:PORT at every EVERY-th deadline,
 * right after the wake (the reference for hapnet's packet pacing, bench/bench_pacing.py).
 *
 * Usage: cref_loop SECONDS [SPIN_US [PRIORITY [PORT EVERY]]]   (bench/cref.py builds and runs it)
 */
#define _GNU_SOURCE
#include <errno.h>
#include <sched.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#define PERIOD_NS 1000000LL

static int64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static int compare(const void *a, const void *b) {
    int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s SECONDS [SPIN_US [PRIORITY [PORT EVERY]]]\n", argv[0]);
        return 2;
    }
    double seconds = atof(argv[1]);
    int64_t spin_ns = argc > 2 ? atoll(argv[2]) * 1000LL : 0;
    int priority = argc > 3 ? atoi(argv[3]) : 50;
    int port = argc > 5 ? atoi(argv[4]) : 0;
    long every = argc > 5 ? atol(argv[5]) : 0;
    int sock = -1;
    struct sockaddr_in to = {.sin_family = AF_INET, .sin_port = htons((uint16_t)port)};
    char payload[64] = {0};
    if (port > 0 && every > 0) {
        sock = socket(AF_INET, SOCK_DGRAM, 0);
        if (sock < 0 || inet_pton(AF_INET, "127.0.0.1", &to.sin_addr) != 1) return 1;
    }
    size_t ticks = (size_t)(seconds * 1000.0);
    if (ticks == 0) {
        fprintf(stderr, "SECONDS must give at least one tick\n");
        return 2;
    }
    int64_t *late = calloc(ticks, sizeof *late);
    if (late == NULL) return 1;
    const char *policy = "SCHED_OTHER";
    struct sched_param param = {.sched_priority = priority};
    if (sched_setscheduler(0, SCHED_FIFO, &param) == 0) policy = "SCHED_FIFO";
    mlockall(MCL_CURRENT | MCL_FUTURE);
    int64_t deadline = now_ns() + 2 * PERIOD_NS;
    size_t overruns = 0;
    for (size_t i = 0; i < ticks; i++, deadline += PERIOD_NS) {
        int64_t wake = deadline - spin_ns;
        struct timespec ts = {.tv_sec = wake / 1000000000LL, .tv_nsec = wake % 1000000000LL};
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {
        }
        int64_t t = now_ns();
        while (t < deadline) t = now_ns();
        late[i] = t - deadline;
        if (sock >= 0 && i % (size_t)every == 0)
            sendto(sock, payload, sizeof payload, 0, (struct sockaddr *)&to, sizeof to);
        if (late[i] > PERIOD_NS) {
            overruns++;
            while (deadline + PERIOD_NS < t) deadline += PERIOD_NS; /* skip, as hapnet's pacer */
        }
    }
    qsort(late, ticks, sizeof *late, compare);
    printf("{\"p50_us\": %.1f, \"p99_us\": %.1f, \"max_us\": %.1f, \"ticks\": %zu, "
           "\"overruns\": %zu, \"policy\": \"%s\"}\n",
           late[ticks / 2] / 1e3, late[(ticks * 99) / 100] / 1e3, late[ticks - 1] / 1e3, ticks,
           overruns, policy);
    free(late);
    if (sock >= 0) close(sock);
    return 0;
}
