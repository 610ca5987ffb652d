/* LD_PRELOAD library for the benchmarks: the process, its threads and the programs it starts see a CPU
 * without AVX-512 (nor AMX, nor AVX10), through Linux's CPUID faulting.
 *
 * ONNX Runtime's MLAS and other libraries choose their kernels from what the cpuid instruction reports, and
 * offer no switch like oneDNN's ONEDNN_MAX_CPU_ISA. On a CPU with the cpuid_fault flag (/proc/cpuinfo),
 * arch_prctl(ARCH_SET_CPUID, 0) makes every cpuid instruction of this thread (and of the threads it creates)
 * raise SIGSEGV. The handler below runs the real cpuid with faulting briefly off, clears the AVX-512 feature
 * bits of leaf 7, and resumes after the instruction. Execve turns faulting off again; LD_PRELOAD, inherited
 * through the environment, turns it back on in the new program.
 *
 *   gcc -O2 -shared -fPIC -o avx2_cpuid.so avx2_cpuid.c
 *   LD_PRELOAD=$PWD/avx2_cpuid.so python -c "import numpy; print(numpy._core._multiarray_umath.__cpu_features__['AVX512F'])"
 *
 * Each answered cpuid costs a signal and two system calls, a few microseconds; the libraries ask at start-up
 * (about a hundred times for numpy and torch), not per call. AVX2_CPUID_REPORT=1 prints the count at exit.
 */
#define _GNU_SOURCE
#include <asm/prctl.h>
#include <cpuid.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/syscall.h>
#include <ucontext.h>
#include <unistd.h>

/* leaf 7, sub-leaf 0 */
#define EBX_AVX512 ((1u << 16) | (1u << 17) | (1u << 21) | (1u << 26) | (1u << 27) | (1u << 28) | (1u << 30) | (1u << 31))
#define ECX_AVX512 ((1u << 1) | (1u << 6) | (1u << 11) | (1u << 12) | (1u << 14))
#define EDX_AVX512_AMX ((1u << 2) | (1u << 3) | (1u << 8) | (1u << 22) | (1u << 23) | (1u << 24) | (1u << 25))
/* leaf 7, sub-leaf 1: AVX512_BF16 in EAX, AVX10 in EDX */
#define EAX1_AVX512 (1u << 5)
#define EDX1_AVX10 (1u << 19)

static unsigned long trapped; /* cpuid instructions answered, for AVX2_CPUID_REPORT */

static long set_cpuid(int enabled) { return syscall(SYS_arch_prctl, ARCH_SET_CPUID, enabled); }

static void on_segv(int sig, siginfo_t *info, void *context) {
    (void)info;
    greg_t *regs = ((ucontext_t *)context)->uc_mcontext.gregs;
    const unsigned char *ip = (const unsigned char *)regs[REG_RIP];
    if (ip[0] != 0x0f || ip[1] != 0xa2) { /* a real fault: let it kill the process as it would have */
        signal(sig, SIG_DFL);
        return;
    }
    unsigned leaf = (unsigned)regs[REG_RAX], sub = (unsigned)regs[REG_RCX], a, b, c, d;
    set_cpuid(1);
    __cpuid_count(leaf, sub, a, b, c, d);
    set_cpuid(0);
    if (leaf == 7 && sub == 0) {
        b &= ~EBX_AVX512;
        c &= ~ECX_AVX512;
        d &= ~EDX_AVX512_AMX;
    } else if (leaf == 7 && sub == 1) {
        a &= ~EAX1_AVX512;
        d &= ~EDX1_AVX10;
    }
    regs[REG_RAX] = a;
    regs[REG_RBX] = b;
    regs[REG_RCX] = c;
    regs[REG_RDX] = d;
    regs[REG_RIP] += 2;
    __atomic_add_fetch(&trapped, 1, __ATOMIC_RELAXED);
}

__attribute__((destructor)) static void report(void) {
    if (getenv("AVX2_CPUID_REPORT") == NULL)
        return;
    char line[96];
    int n = snprintf(line, sizeof line, "avx2_cpuid.so: answered %lu cpuid instructions\n", trapped);
    if (n > 0 && write(2, line, (size_t)n) < 0) { }
}

__attribute__((constructor)) static void hide_avx512(void) {
    struct sigaction action;
    memset(&action, 0, sizeof action);
    action.sa_sigaction = on_segv;
    action.sa_flags = SA_SIGINFO | SA_NODEFER;
    if (sigaction(SIGSEGV, &action, NULL) != 0 || set_cpuid(0) != 0) {
        static const char message[] = "avx2_cpuid.so: this CPU or kernel has no CPUID faulting; AVX-512 stays visible\n";
        if (write(2, message, sizeof message - 1) < 0) { }
        _exit(3);
    }
}
