/* Every window of executed instructions, for QEMU 7.2's TCG plugin API v1
 * (the header of ../../../shared/tools/qemu-insn-count/).
 *
 * Like ../shared/tools/qemu-insn-count/insn_count.c (start=/stop= addresses
 * of the firmware's `cm_start`/`cm_stop` markers), but with no limit on the
 * number of windows: each arrival at stop= closes one window, and at exit
 * every window's count is written, one per line, to out= (default
 * insn_windows.txt), with the total, the number of windows and the largest
 * on stderr. A window counts the marker call and return instructions too:
 * calibrate with an empty window.
 *
 * Build: gcc -O2 -shared -fPIC -I<dir of qemu-plugin-v1-min.h> -o libinsnwindows.so insn_windows.c
 * Use:   qemu-system-arm ... -d plugin -plugin ./libinsnwindows.so,start=0xADDR,stop=0xADDR,out=FILE
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "qemu-plugin-v1-min.h"

QEMU_PLUGIN_EXPORT int qemu_plugin_version = QEMU_PLUGIN_VERSION;

static uint64_t total, opened;
static uint64_t start_pc = ~0ull, stop_pc = ~0ull;
static uint64_t *wins;
static size_t nwins, capwins;
static const char *out_path = "insn_windows.txt";

static void on_start(unsigned int vcpu, void *u) { opened = total; }

static void on_stop(unsigned int vcpu, void *u)
{
    if (nwins == capwins) {
        size_t cap = capwins ? 2 * capwins : 4096;
        uint64_t *w = realloc(wins, cap * sizeof *w);
        if (!w) return;
        wins = w;
        capwins = cap;
    }
    wins[nwins++] = total - opened;
}

static void tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    size_t n = qemu_plugin_tb_n_insns(tb);
    for (size_t i = 0; i < n; i++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        uint64_t pc = qemu_plugin_insn_vaddr(insn);
        /* Registered before the count, so a marker sees the total before it. */
        if (pc == start_pc)
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_start, QEMU_PLUGIN_CB_NO_REGS, NULL);
        if (pc == stop_pc)
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_stop, QEMU_PLUGIN_CB_NO_REGS, NULL);
        qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64, &total, 1);
    }
}

static void at_exit(qemu_plugin_id_t id, void *p)
{
    uint64_t max = 0;
    size_t at = 0;
    FILE *f = fopen(out_path, "w");
    for (size_t i = 0; i < nwins; i++) {
        if (wins[i] > max) {
            max = wins[i];
            at = i;
        }
        if (f) fprintf(f, "%llu\n", (unsigned long long)wins[i]);
    }
    if (f) fclose(f);
    fprintf(stderr, "insn_windows: total %llu, %zu windows, largest %llu (window %zu), written to %s\n",
            (unsigned long long)total, nwins, (unsigned long long)max, at, out_path);
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info,
                                           int argc, char **argv)
{
    for (int i = 0; i < argc; i++) {
        if (!strncmp(argv[i], "start=", 6)) start_pc = strtoull(argv[i] + 6, NULL, 0) & ~1ull;
        else if (!strncmp(argv[i], "stop=", 5)) stop_pc = strtoull(argv[i] + 5, NULL, 0) & ~1ull;
        else if (!strncmp(argv[i], "out=", 4)) out_path = strdup(argv[i] + 4);
        else { fprintf(stderr, "insn_windows: unknown argument %s\n", argv[i]); return -1; }
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, tb_trans);
    qemu_plugin_register_atexit_cb(id, at_exit, NULL);
    return 0;
}
