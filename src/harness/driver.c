/* The replay driver on the target: from the state in state.bin where there is one (else the
 * initial state), (w[N_W], x[N_X]) as doubles per sample from in.bin (and N_SHIFT frame
 * shifts, applied before the sample's step), the state after the last to state_out.bin, u, s,
 * the N_EST estimates and the faults as doubles per sample to out.bin, and the stack of one
 * step (bytes, measured on a copy of the state before the first sample) to stack.bin. */
#include <stdint.h>
#include "PREFIX.h"

int sh_open(const char *name, int mode, int len);
int sh_read(int fd, void *buf, int n);
int sh_write(int fd, const void *buf, int n);
int sh_close(int fd);

#define PAINT 0xC5C5C5C5u
#define PAINTED 1024

static double in[N_W + N_X + N_SHIFT];
static double out[N_EST + 3];

/* Paints PAINTED words below the stack pointer, runs one step on a copy of the state, and
 * returns how many bytes below the stack pointer it wrote. */
static __attribute__((noinline)) uint32_t step_stack(const PREFIX_state *st, const REAL *w, const REAL *x)
{
    PREFIX_state copy = *st;
    uint32_t *sp;
    /* volatile: the compiler must not turn the painting into a call of memset, whose own
     * frame below the stack pointer it would paint over. */
    volatile uint32_t *p;
    __asm volatile("mov %0, sp" : "=r"(sp));
    for (p = sp - PAINTED; p < sp; p++) {
        *p = PAINT;
    }
    (void)PREFIX_step(&copy, w, x);
    for (p = sp - PAINTED; p < sp && *p == PAINT; p++) {
    }
    return (uint32_t)((uintptr_t)sp - (uintptr_t)p);
}

int main(void)
{
    REAL w[N_W];
    REAL x[N_X];
    PREFIX_state st;
    int i;
    int first = 1;
    int fi = sh_open("in.bin", 1, 6);
    int fo = sh_open("out.bin", 5, 7);
    int fs = sh_open("stack.bin", 5, 9);
    if (fi < 0 || fo < 0 || fs < 0) {
        return 2;
    }
    PREFIX_init(&st);
    /* A state saved by an earlier run (state.bin), to continue from: the instruction count
     * replays a window from the middle of the run in the state the run reached there. */
    {
        int fr = sh_open("state.bin", 1, 9);
        if (fr >= 0) {
            if (sh_read(fr, &st, (int)sizeof st) != 0) {
                return 4;
            }
            (void)sh_close(fr);
        }
    }
    while (sh_read(fi, in, (int)sizeof in) == 0) {
        REBASE
        for (i = 0; i < N_W; i++) {
            w[i] = (REAL)in[i];
        }
        for (i = 0; i < N_X; i++) {
            x[i] = (REAL)in[N_W + i];
        }
        if (first) {
            uint32_t used = step_stack(&st, w, x);
            if (sh_write(fs, &used, (int)sizeof used) != 0) {
                return 3;
            }
            first = 0;
        }
        out[0] = (double)PREFIX_step(&st, w, x);
        out[1] = (double)PREFIX_surface(&st);
        for (i = 0; i < N_EST; i++) {
            out[2 + i] = (double)PREFIX_estimates(&st)[i];
        }
        out[N_EST + 2] = (double)PREFIX_faults(&st);
        if (sh_write(fo, out, (int)sizeof out) != 0) {
            return 3;
        }
    }
    (void)sh_close(fi);
    (void)sh_close(fs);
    {
        int fw = sh_open("state_out.bin", 5, 13);
        if (fw < 0 || sh_write(fw, &st, (int)sizeof st) != 0) {
            return 3;
        }
        (void)sh_close(fw);
    }
    return sh_close(fo) == 0 ? 0 : 3;
}
