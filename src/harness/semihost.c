/* Arm semihosting (bkpt 0xAB): the file I/O of the replay harness and its exit status. */
#include <stdint.h>

int sh_open(const char *name, int mode, int len);
int sh_read(int fd, void *buf, int n);
int sh_write(int fd, const void *buf, int n);
int sh_close(int fd);
void sh_exit(int code);

static int sh_call(int op, void *arg)
{
    register int r0 __asm("r0") = op;
    register void *r1 __asm("r1") = arg;
    __asm volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

/* SYS_OPEN: mode 1 is "rb", 5 is "wb". */
int sh_open(const char *name, int mode, int len)
{
    uint32_t a[3] = {(uint32_t)name, (uint32_t)mode, (uint32_t)len};
    return sh_call(0x01, a);
}

/* SYS_READ: the number of bytes not read (0 when all were). */
int sh_read(int fd, void *buf, int n)
{
    uint32_t a[3] = {(uint32_t)fd, (uint32_t)buf, (uint32_t)n};
    return sh_call(0x06, a);
}

/* SYS_WRITE: the number of bytes not written. */
int sh_write(int fd, const void *buf, int n)
{
    uint32_t a[3] = {(uint32_t)fd, (uint32_t)buf, (uint32_t)n};
    return sh_call(0x05, a);
}

int sh_close(int fd)
{
    uint32_t a[1] = {(uint32_t)fd};
    return sh_call(0x02, a);
}

/* SYS_EXIT_EXTENDED with ADP_Stopped_ApplicationExit: the emulator exits with `code`. */
void sh_exit(int code)
{
    uint32_t a[2] = {0x20026u, (uint32_t)code};
    (void)sh_call(0x20, a);
    for (;;) {
    }
}
