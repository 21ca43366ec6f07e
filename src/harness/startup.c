/* Bare-metal start of the replay harness: the vector table, .data copied and .bss cleared,
 * the FPU enabled, main, and its status returned to the emulator over semihosting. */
#include <stdint.h>

extern uint32_t _estack, _sidata, _sdata, _edata, _sbss, _ebss;
int main(void);
void sh_exit(int code);
void Reset_Handler(void);

void Reset_Handler(void)
{
    uint32_t *src = &_sidata;
    uint32_t *dst = &_sdata;
    while (dst < &_edata) {
        *dst++ = *src++;
    }
    for (dst = &_sbss; dst < &_ebss;) {
        *dst++ = 0u;
    }
    /* CPACR: full access to CP10 and CP11, the floating-point unit. */
    *(volatile uint32_t *)0xE000ED88u |= (0xFu << 20);
    __asm volatile("dsb\n\tisb" ::: "memory");
    sh_exit(main());
}

/* Any fault ends the run with status 70. */
static void Fault_Handler(void)
{
    sh_exit(70);
}

__attribute__((section(".isr_vector"), used)) const void *const vectors[16] = {
    &_estack,
    (const void *)Reset_Handler,
    (const void *)Fault_Handler, /* NMI */
    (const void *)Fault_Handler, /* HardFault */
    (const void *)Fault_Handler, /* MemManage */
    (const void *)Fault_Handler, /* BusFault */
    (const void *)Fault_Handler, /* UsageFault */
};
