/* The machine's memory latency against the size of what is read at random: one dependent
 * load after another (a pointer chase over one 64-byte line per step, in a random cycle),
 * so no load can start before the one before it ends. Where the time per load jumps is
 * where a working set stops fitting the caches one core gets; the exact engine's speed at
 * 10^5 discs is set by it (notes/exact.md, "Speed").
 *
 *   cc -O2 -o /tmp/latency experiments/latency.c && /tmp/latency 1 2 4 6 8 16 64
 *
 * Each size (MB) is timed 3 times over 2e7 loads; the lines are in 2 MB pages where the
 * kernel grants them (madvise), so the figure is the caches', not the TLB's. */
#include <stdio.h>
#include <stdlib.h>
#include <sys/mman.h>
#include <time.h>

static unsigned long long rnd_state = 0x2545f4914f6cdd1dULL;

static unsigned long long rnd(void) {
  rnd_state ^= rnd_state << 13;
  rnd_state ^= rnd_state >> 7;
  rnd_state ^= rnd_state << 17;
  return rnd_state;
}

int main(int argc, char **argv) {
  const size_t line = 64 / sizeof(size_t), page = 2u << 20;
  for (int a = 1; a < argc; a++) {
    size_t mb = (size_t)atoi(argv[a]), n = mb * 1024 * 1024 / 64;
    if (n < 2) continue;
    size_t bytes = (n * 64 + page - 1) / page * page;
    size_t *mem = aligned_alloc(page, bytes), *order = malloc(n * sizeof(size_t));
    if (!mem || !order) return 1;
    madvise(mem, bytes, MADV_HUGEPAGE);
    for (size_t i = 0; i < n; i++) order[i] = i;
    for (size_t i = n - 1; i > 0; i--) {
      size_t j = rnd() % (i + 1), t = order[i];
      order[i] = order[j];
      order[j] = t;
    }
    for (size_t i = 0; i < n; i++) mem[order[i] * line] = order[(i + 1) % n] * line;
    printf("%4zu MB:", mb);
    for (int rep = 0; rep < 3; rep++) {
      struct timespec t0, t1;
      const long loads = 20000000;
      size_t k = 0;
      clock_gettime(CLOCK_MONOTONIC, &t0);
      for (long i = 0; i < loads; i++) k = mem[k];
      clock_gettime(CLOCK_MONOTONIC, &t1);
      double ns = ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / loads;
      printf(" %6.1f%s", ns, k == (size_t)-1 ? "!" : "");
    }
    printf(" ns a load\n");
    free(mem);
    free(order);
  }
  return 0;
}
