/* The target's double arithmetic, probed: reads records (op, a, b) of three doubles from
 * ops.bin (op 0: a + b, 1: a - b, 2: a * b, 3: a / b) and writes each result to res.bin, for
 * the host to compare with IEEE 754. */
int sh_open(const char *name, int mode, int len);
int sh_read(int fd, void *buf, int n);
int sh_write(int fd, const void *buf, int n);
int sh_close(int fd);

int main(void)
{
    int fi = sh_open("ops.bin", 1, 7);
    int fo = sh_open("res.bin", 5, 7);
    if (fi < 0 || fo < 0) {
        return 2;
    }
    double rec[3];
    while (sh_read(fi, rec, (int)sizeof rec) == 0) {
        volatile double a = rec[1];
        volatile double b = rec[2];
        double r;
        if (rec[0] == 0.0) {
            r = a + b;
        } else if (rec[0] == 1.0) {
            r = a - b;
        } else if (rec[0] == 2.0) {
            r = a * b;
        } else {
            r = a / b;
        }
        if (sh_write(fo, &r, (int)sizeof r) != 0) {
            return 3;
        }
    }
    (void)sh_close(fi);
    return sh_close(fo) == 0 ? 0 : 3;
}
