/* pyconfig.h for compiling a CPython 3.11 / 3.13 extension module for 64-bit Windows with zig's
 * clang (x86_64-windows-gnu), written for HandSculpt's cross builds (scripts/cross_wheels.py).
 *
 * CPython's Include/ headers are the same on every platform; only pyconfig.h differs. This one
 * states what the public headers read: the platform macros, the LLP64 type sizes of the official
 * Windows build (MSVC), and a shared python3X.dll. It is not CPython's PC/pyconfig.h: nothing here
 * configures the interpreter itself. The ABI an extension sees is the structs of Include/ laid out
 * with these sizes; tests/python/test_cross_wheels.py checks the module in the real CPython. */
#ifndef HANDSCULPT_PYCONFIG_WINDOWS_H
#define HANDSCULPT_PYCONFIG_WINDOWS_H

#if !defined(_WIN64) || !defined(__x86_64__)
#error "this pyconfig.h is for 64-bit Windows (x86_64-windows-gnu) only"
#endif

#define MS_WIN32
#define MS_WIN64
#define MS_WINDOWS
#define NT_THREADS
#define WITH_THREAD
#define PLATFORM "win32"

/* python3X.dll: the API is imported from it (pyport.h, exports.h). */
#define Py_ENABLE_SHARED 1
#define HAVE_DECLSPEC_DLL

/* LLP64: long is 4 bytes, pointers and size_t 8. */
#define SIZEOF_SHORT 2
#define SIZEOF_INT 4
#define SIZEOF_LONG 4
#define SIZEOF_LONG_LONG 8
#define SIZEOF_VOID_P 8
#define SIZEOF_SIZE_T 8
#define SIZEOF_TIME_T 8
#define SIZEOF_OFF_T 4
#define SIZEOF_FPOS_T 8
#define SIZEOF_HKEY 8
#define SIZEOF_FLOAT 4
#define SIZEOF_DOUBLE 8
#define SIZEOF_LONG_DOUBLE 8 /* MSVC's; no public struct holds one */
#define SIZEOF__BOOL 1
#define SIZEOF_WCHAR_T 2
#define SIZEOF_PID_T SIZEOF_INT
#define ALIGNOF_SIZE_T 8
#define ALIGNOF_LONG 4
#define ALIGNOF_MAX_ALIGN_T 8

/* Py_ssize_t is the signed size type, 64 bits here (pyport.h: `ssize_t` where HAVE_SSIZE_T). */
#define HAVE_SSIZE_T 1
#define PYLONG_BITS_IN_DIGIT 30
#define HAVE_USABLE_WCHAR_T 1
#define Py_UNICODE_SIZE 2

/* Headers the public headers may include (mingw-w64 has them). */
#define STDC_HEADERS 1
#define HAVE_STDDEF_H 1
#define HAVE_STDLIB_H 1
#define HAVE_WCHAR_H 1
#define HAVE_SYS_TYPES_H 1
#define HAVE_SYS_STAT_H 1
#define HAVE_ERRNO_H 1
#define HAVE_FCNTL_H 1
#define HAVE_IO_H 1
#define HAVE_PROCESS_H 1
#define HAVE_SIGNAL_H 1
#define HAVE_DIRECT_H 1
#define DONT_HAVE_SIG_ALARM
#define DONT_HAVE_SIG_PAUSE

#define WITH_PYMALLOC 1
#define WITH_DOC_STRINGS 1
#define HAVE_DYNAMIC_LOADING
#define USE_SOCKET

#endif /* HANDSCULPT_PYCONFIG_WINDOWS_H */
