/* QEMU mps2-an386 (Cortex-M4F): vector table, reset (FPU on, .data and
 * .bss), semihosting console and exit, and a HardFault that exits 3.
 * Nothing here is interaug's: a real board has its vendor's start-up. */
#include <stdint.h>

#include "board.h"

extern int main(void);
extern uint32_t __data_load, __data_start, __data_end, __bss_start, __bss_end, __stack_top;

static int semihost(int op, const void *arg)
{
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void board_write(const char *s) { semihost(0x04 /* SYS_WRITE0 */, s); }

void board_exit(int code)
{
    /* SYS_EXIT_EXTENDED with ADP_Stopped_ApplicationExit: QEMU exits with `code`. */
    const uint32_t block[2] = {0x20026u, (uint32_t)code};
    semihost(0x20, block);
    for (;;) {
    }
}

void Reset_Handler(void) __attribute__((noreturn));
void Reset_Handler(void)
{
    /* CP10 and CP11 full access before any floating-point instruction. */
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    uint32_t *src = &__data_load;
    for (uint32_t *d = &__data_start; d < &__data_end;) {
        *d++ = *src++;
    }
    for (uint32_t *d = &__bss_start; d < &__bss_end;) {
        *d++ = 0;
    }
    board_exit(main());
}

static void HardFault_Handler(void)
{
    board_write("interaug C example: HardFault\n");
    board_exit(3);
}

static void Default_Handler(void)
{
    board_write("interaug C example: unexpected exception\n");
    board_exit(4);
}

__attribute__((section(".vectors"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))&__stack_top,
    Reset_Handler,
    Default_Handler,   /* NMI */
    HardFault_Handler, /* HardFault */
    HardFault_Handler, /* MemManage */
    HardFault_Handler, /* BusFault */
    HardFault_Handler, /* UsageFault */
    0, 0, 0, 0,
    Default_Handler, /* SVCall */
    Default_Handler, /* DebugMon */
    0,
    Default_Handler, /* PendSV */
    Default_Handler, /* SysTick */
};
