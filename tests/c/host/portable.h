/* The few operating-system calls of the plain C importers (fmu_host.c, benchmarks/c_loop.c), for POSIX and for
 * Windows (mingw-w64; the Windows build runs under wine64 in tests/platforms): shared libraries and a monotonic
 * clock. Everything else in the importers is ISO C. */
#ifndef HOST_PORTABLE_H
#define HOST_PORTABLE_H

#include <stdio.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>

typedef HMODULE SharedLibrary;

static inline SharedLibrary library_open(const char *path) { return LoadLibraryA(path); }
static inline void library_close(SharedLibrary lib) { FreeLibrary(lib); }

/* GetProcAddress returns a function pointer as FARPROC; the caller copies it into the right type. */
static inline void *library_symbol(SharedLibrary lib, const char *name)
{
    FARPROC function = GetProcAddress(lib, name);
    void *address = NULL;
    if (function && sizeof function == sizeof address) memcpy(&address, &function, sizeof address);
    return address;
}

static inline const char *library_error(void)
{
    static char message[64];
    snprintf(message, sizeof message, "Windows error %lu", (unsigned long)GetLastError());
    return message;
}

static inline double monotonic_seconds(void)
{
    LARGE_INTEGER count, frequency;
    QueryPerformanceCounter(&count);
    QueryPerformanceFrequency(&frequency);
    return (double)count.QuadPart / (double)frequency.QuadPart;
}
#else
#include <dlfcn.h>
#include <time.h>

typedef void *SharedLibrary;

static inline SharedLibrary library_open(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static inline void library_close(SharedLibrary lib) { dlclose(lib); }
/* dlsym returns an object pointer; POSIX guarantees that it converts to the function's type. */
static inline void *library_symbol(SharedLibrary lib, const char *name) { return dlsym(lib, name); }
static inline const char *library_error(void) { const char *e = dlerror(); return e ? e : "unknown error"; }

static inline double monotonic_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
#endif
#endif
