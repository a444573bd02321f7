/* Minimal Cortex-M4F start-up for running a geoswarm self-test under
 * qemu-system-arm -M mps2-an386 with semihosting (newlib rdimon.specs).
 * Part of geoswarm's build tooling, not of the generated library. */
extern void _start(void);
void geoswarm_reset_handler(void);
void geoswarm_fault_handler(void);

static unsigned long geoswarm_stack[8192];

void geoswarm_reset_handler(void)
{
    /* CPACR: full access to CP10 and CP11, or the first FPU instruction faults. */
    *(volatile unsigned long *)0xE000ED88UL |= 0xFUL << 20;
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    _start();
    for (;;) {
    }
}

void geoswarm_fault_handler(void)
{
    for (;;) {
    }
}

__attribute__((section(".vectors"), used))
void (*const geoswarm_vectors[16])(void) = {
    (void (*)(void))(geoswarm_stack + sizeof geoswarm_stack / sizeof geoswarm_stack[0]),
    geoswarm_reset_handler,
    geoswarm_fault_handler, geoswarm_fault_handler, geoswarm_fault_handler,
    geoswarm_fault_handler, geoswarm_fault_handler, 0, 0, 0, 0,
    geoswarm_fault_handler, geoswarm_fault_handler, 0,
    geoswarm_fault_handler, geoswarm_fault_handler,
};
