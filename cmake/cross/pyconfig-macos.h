/* pyconfig.h for compiling a CPython 3.11 / 3.13 extension module for macOS (arm64 or x86-64)
 * with zig's clang, written for HandSculpt's cross builds (scripts/cross_wheels.py).
 *
 * CPython's Include/ headers are the same on every platform; only pyconfig.h differs. This one
 * states what the public headers read on macOS: LP64 type sizes, the headers libSystem has. It is
 * not the python.org build's pyconfig.h: nothing here configures the interpreter itself. The
 * module does not link libpython: Python's symbols are resolved when the interpreter loads it
 * (-undefined dynamic_lookup). */
#ifndef HANDSCULPT_PYCONFIG_MACOS_H
#define HANDSCULPT_PYCONFIG_MACOS_H

#if !defined(__APPLE__) || !defined(__LP64__)
#error "this pyconfig.h is for 64-bit macOS only"
#endif

#define SIZEOF_SHORT 2
#define SIZEOF_INT 4
#define SIZEOF_LONG 8
#define SIZEOF_LONG_LONG 8
#define SIZEOF_VOID_P 8
#define SIZEOF_SIZE_T 8
#define SIZEOF_TIME_T 8
#define SIZEOF_OFF_T 8
#define SIZEOF_FPOS_T 8
#define SIZEOF_PID_T 4
#define SIZEOF_UINTPTR_T 8
#define SIZEOF_FLOAT 4
#define SIZEOF_DOUBLE 8
#if defined(__aarch64__)
#define SIZEOF_LONG_DOUBLE 8
#else
#define SIZEOF_LONG_DOUBLE 16
#endif
#define SIZEOF__BOOL 1
#define SIZEOF_WCHAR_T 4
#define ALIGNOF_SIZE_T 8
#define ALIGNOF_LONG 8
#define ALIGNOF_MAX_ALIGN_T 16

#define HAVE_SSIZE_T 1
#define PYLONG_BITS_IN_DIGIT 30
#define HAVE_BUILTIN_ATOMIC 1
#define HAVE_STD_ATOMIC 1

#define STDC_HEADERS 1
#define HAVE_STDDEF_H 1
#define HAVE_STDLIB_H 1
#define HAVE_STDINT_H 1
#define HAVE_INTTYPES_H 1
#define HAVE_UNISTD_H 1
#define HAVE_WCHAR_H 1
#define HAVE_SYS_TYPES_H 1
#define HAVE_SYS_STAT_H 1
#define HAVE_SYS_TIME_H 1
#define HAVE_SYS_SELECT_H 1
#define HAVE_ERRNO_H 1
#define HAVE_FCNTL_H 1
#define HAVE_SIGNAL_H 1
#define HAVE_PTHREAD_H 1
#define HAVE_CLOCK_GETTIME 1
#define HAVE_DYNAMIC_LOADING 1
#define WITH_PYMALLOC 1
#define WITH_DOC_STRINGS 1
#define Py_ENABLE_SHARED 1

#endif /* HANDSCULPT_PYCONFIG_MACOS_H */
