/* bench/pcprof: ../shared/tools/qemu-insn-count/insn_count.c with one more
 * counter per code address (the first 2 MiB from $PCPROF_BASE, default 0;
 * 0x10000000 for the MPS3 AN547's Cortex-M55 code memory), written at exit
 * to $PCPROF_OUT (default pcs.txt) as "hexaddr count" lines;
 * bench/pcprof/report.py reads them. With $PCPROF_WINDOW=k only the instructions
 * of window k (0-based, see below) are written. Everything else (total, windows,
 * symbols) is the shared tool's. */
/* Exact executed-instruction counter for Debian qemu-system-arm 7.2 (plugin API v1).
 *  - total instructions executed
 *  - flat per-ELF-symbol profile (qemu_plugin_insn_symbol uses the -kernel ELF symtab)
 *  - "windows": insns executed from reaching PC start= to reaching PC stop=
 *    (each arrival at stop closes one window; counts the marker call/return insns too,
 *     so calibrate with an empty window)
 * Build: gcc -O2 -shared -fPIC -fvisibility=hidden -o libinsncount.so insn_count.c
 * Use:   qemu-system-arm ... -d plugin -plugin ./libinsncount.so,start=0xADDR,stop=0xADDR
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "qemu-plugin-v1-min.h"

QEMU_PLUGIN_EXPORT int qemu_plugin_version = QEMU_PLUGIN_VERSION;

#define MAXSYM 4096
typedef struct { char *name; uint64_t count; } Sym;
static Sym syms[MAXSYM];
static int nsyms;
static uint64_t total, t_start;
static uint64_t start_addr = ~0ull, stop_addr = ~0ull;
#define MAXWIN 64
static uint64_t windows[MAXWIN];
static int nwin;

static uint64_t *slot_for(const char *name)
{
    if (!name) name = "<nosym>";
    for (int i = 0; i < nsyms; i++)
        if (strcmp(syms[i].name, name) == 0) return &syms[i].count;
    if (nsyms == MAXSYM) return &syms[MAXSYM - 1].count;
    syms[nsyms].name = strdup(name);
    return &syms[nsyms++].count;
}

/* per-address counts of the first 2 MiB of code from base (Thumb: 2-byte steps);
 * snap: the counts at the start of window `only`, then that window's own counts */
static uint64_t pcs[1u << 20], snap[1u << 20];
static uint64_t base;
static int only = -1;

/* exec callbacks run before this insn's inline adds (registered first) */
static void on_start(unsigned int vcpu, void *u)
{
    t_start = total;
    if (nwin == only) memcpy(snap, pcs, sizeof pcs);
}
static void on_stop(unsigned int vcpu, void *u)
{
    if (nwin == only)
        for (unsigned i = 0; i < (1u << 20); i++) snap[i] = pcs[i] - snap[i];
    if (nwin < MAXWIN) windows[nwin++] = total - t_start;
}
static void tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    size_t n = qemu_plugin_tb_n_insns(tb);
    for (size_t i = 0; i < n; i++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        uint64_t pc = qemu_plugin_insn_vaddr(insn);
        if (pc == start_addr)
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_start, QEMU_PLUGIN_CB_NO_REGS, NULL);
        if (pc == stop_addr)
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_stop, QEMU_PLUGIN_CB_NO_REGS, NULL);
        qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64, &total, 1);
        if (pc >= base && pc - base < (1u << 21)) qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64, &pcs[(pc - base) >> 1], 1);
        qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64,
                                                   slot_for(qemu_plugin_insn_symbol(insn)), 1);
    }
}

static int by_count(const void *a, const void *b)
{
    uint64_t x = ((const Sym *)a)->count, y = ((const Sym *)b)->count;
    return x < y ? 1 : x > y ? -1 : 0;
}

static void at_exit(qemu_plugin_id_t id, void *p)
{
    char buf[600];
    snprintf(buf, sizeof buf, "insn_count: total %llu\n", (unsigned long long)total);
    qemu_plugin_outs(buf);
    for (int i = 0; i < nwin; i++) {
        snprintf(buf, sizeof buf, "insn_count: window[%d] %llu\n", i, (unsigned long long)windows[i]);
        qemu_plugin_outs(buf);
    }
    { const uint64_t *c = only >= 0 ? snap : pcs; FILE *f = fopen(getenv("PCPROF_OUT") ? getenv("PCPROF_OUT") : "pcs.txt", "w"); for (unsigned i = 0; i < (1u<<20); i++) if (c[i]) fprintf(f, "%llx %llu\n", (unsigned long long)(base + (i << 1)), (unsigned long long)c[i]); fclose(f); }
    qsort(syms, nsyms, sizeof syms[0], by_count);
    for (int i = 0; i < nsyms && i < 12; i++) {
        snprintf(buf, sizeof buf, "insn_count: sym %12llu  %s\n", (unsigned long long)syms[i].count, syms[i].name);
        qemu_plugin_outs(buf);
    }
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info,
                                           int argc, char **argv)
{
    if (getenv("PCPROF_BASE")) base = strtoull(getenv("PCPROF_BASE"), NULL, 0);
    if (getenv("PCPROF_WINDOW")) only = atoi(getenv("PCPROF_WINDOW"));
    for (int i = 0; i < argc; i++) {
        if (!strncmp(argv[i], "start=", 6)) start_addr = strtoull(argv[i] + 6, NULL, 0) & ~1ull;
        else if (!strncmp(argv[i], "stop=", 5)) stop_addr = strtoull(argv[i] + 5, NULL, 0) & ~1ull;
        else { fprintf(stderr, "insn_count: unknown arg %s\n", argv[i]); return -1; }
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, tb_trans);
    qemu_plugin_register_atexit_cb(id, at_exit, NULL);
    return 0;
}
