/* What the golden example needs from the board: text out, an exit status.
 * board_mps2.c implements it for QEMU's mps2-an386 (semihosting). */
#ifndef BOARD_H
#define BOARD_H

#include <stdint.h>

/* Writes a NUL-terminated string to the console. */
void board_write(const char *s);
/* Ends the program with `code` (QEMU exits with it). */
void board_exit(int code) __attribute__((noreturn));

#endif
