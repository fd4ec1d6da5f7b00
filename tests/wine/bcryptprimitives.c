/* A stand-in for Windows' bcryptprimitives.dll, for Wine 8.0 (Debian bookworm), which lacks it.
 *
 * Windows 10 and later have bcryptprimitives.dll; Rust's standard library (both in the FMU's
 * DLL and in the test host) imports ProcessPrng from it for its random hash keys. Wine added the
 * DLL only in version 9, so tests/run_all.sh builds this file with MinGW-w64 into the Wine
 * prefix's system32. It is test equipment: the FMU neither ships nor needs it on Windows. */
#include <windows.h>

/* RtlGenRandom (advapi32's SystemFunction036): the system's cryptographic generator. */
BOOLEAN WINAPI SystemFunction036(PVOID buffer, ULONG length);

__declspec(dllexport) BOOL WINAPI ProcessPrng(PBYTE data, SIZE_T length)
{
    while (length > 0) {
        ULONG n = length > 0x40000000 ? 0x40000000 : (ULONG)length;
        if (!SystemFunction036(data, n))
            return FALSE;
        data += n;
        length -= n;
    }
    return TRUE;
}
